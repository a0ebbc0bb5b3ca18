"""The new-scene families in the evaluate stage: every call judged again, summaries, Table VII."""

import copy
import dataclasses

import numpy as np
import pytest

from hatraj.core.config import check_params
from hatraj.data.families import draw_family
from hatraj.evaluation.report import flat_metrics, markdown_tables, shifted_table
from hatraj.evaluation.shifted import (
    CALLS,
    judge,
    line_ok,
    plan_family,
    run_shifted,
    summarize_family,
)
from hatraj.planner.planner import Planner


def _call(valid: bool, ms: float, peak: float | None = 0.5, fallback: bool = False) -> dict:
    return {
        "planned": peak is not None,
        "valid": valid,
        "peak_ratio": peak,
        "fallback": fallback,
        "failure": None if valid else "x",
        "ms": ms,
        "stages": {},
    }


def test_summary_counts_the_hard_subset_rejections_and_limits():
    rows = [
        {"scene_id": "a", "line_ok": True, **{c: _call(True, 10.0) for c in CALLS}},
        {
            "scene_id": "b",
            "line_ok": False,
            "learned alone": _call(False, 30.0, peak=None),
            "RRTConnect alone": _call(True, 20.0),
            "default": _call(True, 40.0, fallback=True),
        },
        {
            "scene_id": "c",
            "line_ok": False,
            "learned alone": _call(False, 50.0, peak=0.9),  # planned, rejected on the meshes
            "RRTConnect alone": _call(True, 20.0, peak=1.2),  # over a limit
            "default": _call(False, 60.0, peak=None),
        },
    ]
    s = summarize_family(rows)
    assert (s["scenes"], s["hard"], s["line"]) == (3, 2, 33.3)
    la, rc, df = s["learned_alone"], s["rrtconnect_alone"], s["default"]
    assert la["success_strict"] == 33.3 and la["success_strict_hard"] == 0.0
    assert la["rejected_by_meshes"] == 1 and la["time_ms_median"] == 30.0
    assert rc["success_strict_hard"] == 100.0 and rc["outside_limits"] == 1
    assert df["fallback"] == 33.3 and df["success_strict"] == 66.7
    flat = flat_metrics({}, {}, None, {"wide": s})
    assert flat["shifted.wide.learned_alone.success_strict"] == 33.3
    assert flat["shifted.wide.hard"] == 2
    table = "\n".join(shifted_table({"wide": s}))
    assert "| wide | 3 | 2 | 33.3 | 33.3 (0) |" in table
    assert "Table VII" in markdown_tables({}, {}, {}, "cpu", None, {"wide": s})


def test_a_family_name_that_does_not_exist_is_named(params):
    p = copy.deepcopy(params)
    p["evaluate"]["shifted_families"] = ["nominal", "standing_on_table"]
    with pytest.raises(ValueError, match=r"evaluate\.shifted_families.*near_start"):
        check_params(p)


@pytest.fixture(scope="module")
def planner(ckpts):
    d, p = ckpts
    return Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)


@pytest.mark.slow
def test_every_call_is_judged_again_on_the_meshes(planner, collision):
    scene = draw_family(collision, planner.params, "nominal", 1, 77)[0]
    rows = plan_family(planner, [scene])
    assert len(rows) == 1 and set(CALLS) <= set(rows[0])
    q_goal = planner.solve_goal(scene, 0)
    assert rows[0]["line_ok"] == line_ok(planner, scene, q_goal)
    rc = rows[0]["RRTConnect alone"]
    assert rc["ms"] > 0 and "ik" in rc["stages"]
    res = planner.plan(scene, seed=0, sampler="rrtconnect")
    j = judge(planner, scene, res)
    assert j["valid"] == bool(res.success_strict and res.motion is not None)  # one verdict
    if j["valid"]:  # a returned motion: within the limits, every sample valid on the meshes
        assert j["peak_ratio"] <= 1 + 1e-6
        pos = res.motion.positions
        assert (collision.trajectories_verdict(pos[None], scene.capsules) < 0).all()
    nothing = dataclasses.replace(res, trajectory=None, motion=None)
    assert judge(planner, scene, nothing) == {
        "planned": False,
        "valid": False,
        "peak_ratio": None,
        "fallback": bool(res.fallback_used),
        "failure": res.failure or None,
    }


@pytest.mark.slow
def test_the_stage_plans_each_configured_family(planner):
    p = planner.params
    ev = dataclasses.replace(
        p.evaluate, shifted_families=("clutter",), shifted_scenes=1, shifted_seed=5
    )
    seen = []
    out = run_shifted(planner, dataclasses.replace(p, evaluate=ev), lambda *a: seen.append(a))
    assert list(out) == ["clutter"] and out["clutter"]["scenes"] == 1
    assert seen == [("shifted clutter", 1, 1)]
    assert np.isfinite(out["clutter"]["default"]["time_ms_median"])
    none = run_shifted(
        planner, dataclasses.replace(p, evaluate=dataclasses.replace(ev, shifted_scenes=0))
    )
    assert none == {}
