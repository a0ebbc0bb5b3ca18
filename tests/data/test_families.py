"""The shifted scene families: reproducible from a seed, valid starts, reachable goals."""

import numpy as np
import pytest

from hatraj.core.config import check_params
from hatraj.data.families import FAMILIES, draw_family
from hatraj.robot.boundary import boundary_of
from hatraj.robot.ik import solve_ik


@pytest.fixture(scope="module")
def typed(params):
    return check_params(params)


@pytest.mark.parametrize("family", FAMILIES)
def test_a_family_is_drawn_reproducibly_with_valid_starts_and_reachable_goals(
    family, typed, collision
):
    a = draw_family(collision, typed, family, 2, 31)
    b = draw_family(collision, typed, family, 2, 31)
    assert [s.scene_id for s in a] == [s.scene_id for s in b]
    assert all(s.scene_id.startswith(f"{family}-31-") for s in a)
    for s, t in zip(a, b):
        np.testing.assert_array_equal(s.q_start, t.q_start)
        np.testing.assert_array_equal(s.capsules, t.capsules)
        v = collision.exact.check(s.q_start[None], s.capsules, clearance=0.05)
        if family == "near_start":  # collision-free, at the drawn distance from a boundary
            lo, hi = typed.families.near_distance
            assert lo <= v.distance[0] <= hi + 1e-4
            assert boundary_of(v.closest[0]) in typed.families.near_kinds
        else:
            assert collision.is_valid(s.q_start, s.capsules)
        rng = np.random.default_rng(0)
        ik = solve_ik(collision, s.goal_position, s.goal_rotation, typed.ik, rng, s.capsules)
        assert ik.success, ik.detail
    if family == "clutter":
        assert all(len(s.capsules) > 3 for s in a)
        assert any(n.startswith(("shelf", "post", "other_")) for s in a for n in s.capsule_names)
    if family == "seated":
        lo, hi = typed.families.seated_torso_bottom_height
        assert all(lo <= s.capsules[0, 2] <= hi for s in a)  # the torso's bottom end


def test_an_unknown_family_is_named(typed, collision):
    with pytest.raises(ValueError, match="family must be one of"):
        draw_family(collision, typed, "flying", 1, 0)


def test_a_family_draws_at_most_max_draws_per_scene_and_names_the_key(typed, collision):
    """A family whose goals are often out of reach (seated) gets
    ``families.max_draws_per_scene`` draws a scene; past them the error names the key."""
    import dataclasses

    d: dict[str, int] = {}
    few = dataclasses.replace(
        typed, families=dataclasses.replace(typed.families, max_draws_per_scene=1)
    )
    with pytest.raises(ValueError, match=r"families\.max_draws_per_scene"):
        draw_family(collision, few, "seated", 3, 31, discarded=d)
    assert sum(d.values()) >= 1  # the seated draws it skipped, by reason
    assert len(draw_family(collision, typed, "seated", 3, 31)) == 3


def test_hatraj_scenes_draws_a_family(tmp_path, capsys):
    """``hatraj scenes --family``: the family's scenes as JSONL, named by the family; the
    CLI's choices are the library's families."""
    import json

    from hatraj.cli import main
    from tests.conftest import ROOT

    out = tmp_path / "clutter.jsonl"
    args = ["scenes", "--family", "clutter", "--n", "2", "--seed", "4", "--out", str(out)]
    assert main([*args, "--params", str(ROOT / "params.yaml")]) == 0
    lines = [json.loads(x) for x in out.read_text().splitlines()]
    assert [d["scene_id"][:10] for d in lines] == ["clutter-4-"] * 2
    assert "family clutter" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["scenes", "--family", "flying", "--out", str(out)])
    err = capsys.readouterr().err
    assert all(f in err for f in FAMILIES), err  # the choices it names
