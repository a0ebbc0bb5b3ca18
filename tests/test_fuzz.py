"""Property-based tests (hypothesis) of the user-facing input paths: scene JSON and
params values. Whatever the input, the answer is a valid object or the project's own
error naming the field — never another exception."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from hatraj.core.config import (
    ConfigError,
    SceneConfig,
    check_params,
    from_params,
    load_params,
)
from hatraj.data.scene import Scene, SceneError, load_scenes, scene_from_dict

ROOT = Path(__file__).resolve().parents[1]
GOOD = {
    "scene_id": "s",
    "q_start": [0.0, -1.57, 0.0, -1.57, 0.0, 0.0],
    "goal_position": [0.4, 0.1, 0.3],
    "goal_rotation": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    "capsules": [{"name": "torso", "p1": [0.7, 0, 0], "p2": [0.7, 0, 0.5], "radius": 0.15}],
}

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=12), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=40,
)
keys = st.sampled_from([*GOOD, "extra"])
capsule_keys = st.sampled_from(["name", "p1", "p2", "radius"])


def _check_scene(s: Scene) -> None:
    assert s.q_start.shape == (6,) and np.isfinite(s.q_start).all()
    assert s.goal_rotation.shape == (3, 3) and np.isfinite(s.goal_rotation).all()
    assert s.capsules.ndim == 2 and s.capsules.shape[1] == 7 and np.isfinite(s.capsules).all()
    assert (s.capsules[:, 6] > 0).all() and len(s.capsule_names) == len(s.capsules)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key=keys, value=values, ckey=capsule_keys, cvalue=values, many=st.integers(0, 300))
def test_scene_json_mutations_give_a_valid_scene_or_a_scene_error(key, value, ckey, cvalue, many):
    d = json.loads(json.dumps(GOOD))
    d[key] = value
    if (
        isinstance(d.get("capsules"), list)
        and d["capsules"]
        and isinstance(d["capsules"][0], dict)
    ):
        d["capsules"][0][ckey] = cvalue
        d["capsules"] = d["capsules"] * max(many, 1) if many > 250 else d["capsules"]
    try:
        s = scene_from_dict(d)
    except SceneError as exc:
        assert str(exc)  # a message, naming the scene or field
    else:
        _check_scene(s)


@settings(max_examples=100, deadline=None)
@given(uid=st.text(min_size=1, max_size=20), cut=st.integers(0, 400))
def test_unicode_ids_and_truncated_files(uid, cut, tmp_path_factory):
    d = dict(GOOD, scene_id=uid)
    text = json.dumps(d) + "\n" + json.dumps(dict(GOOD, scene_id="second")) + "\n"
    path = tmp_path_factory.mktemp("fuzz") / "scenes.jsonl"
    path.write_text(text[: len(text) - cut])
    try:
        items = load_scenes(path)
    except SceneError:
        return  # empty or unreadable file: one clear error
    assert all(isinstance(it, Scene | SceneError) for it in items)
    for it in items:
        if isinstance(it, Scene):
            _check_scene(it)


@settings(max_examples=200, deadline=None)
@given(
    key=st.sampled_from(
        [
            "torso_radius",
            "torso_distance",
            "arm_types",
            "extra_obstacles",
            "max_start_tries",
            "goal_offset",
        ]
    ),
    value=values,
)
def test_params_values_give_a_config_or_an_error_naming_the_key(key, value, params):
    section = dict(params["scene"], **{key: value})
    try:
        cfg = from_params(SceneConfig, section, "scene")
    except ConfigError as exc:
        assert f"scene.{key}" in str(exc)
    else:
        v = getattr(cfg, key)
        flat = v if isinstance(v, tuple) else (v,)
        flat = [x for item in flat for x in (item if isinstance(item, tuple) else (item,))]
        assert all(math.isfinite(x) for x in flat if isinstance(x, float))


REAL = load_params(ROOT / "params.yaml")
SECTION_KEYS = [(s, k) for s in REAL for k in REAL[s]]


@settings(max_examples=400, deadline=None)
@given(sk=st.sampled_from(SECTION_KEYS), value=values)
def test_any_params_value_gives_params_or_an_error_naming_section_and_key(sk, value):
    """The root model over the whole file: one fuzzed value anywhere."""
    section, key = sk
    params = json.loads(json.dumps(REAL))
    params[section][key] = value
    try:
        check_params(params)
    except ConfigError as exc:
        assert f"{section}.{key}" in str(exc)


PLANNER_KEYS = [
    (s, k)
    for s in ("guidance", "consistency_guidance", "evaluate", "smoothing", "refine", "ik")
    for k in REAL[s]
    if not (s == "evaluate" and k in ("baselines", "figures", "device", "warmup"))
]


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(sk=st.sampled_from(PLANNER_KEYS), value=values, key=keys, svalue=values)
def test_cli_plan_exits_0_or_2_naming_the_field_never_a_traceback(
    sk, value, key, svalue, ckpts, tmp_path_factory, capsys
):
    """``hatraj plan`` on a fuzzed params value and a fuzzed scene next to a good one."""
    import yaml

    from hatraj.cli import main

    d, p = ckpts
    section, pkey = sk
    params = json.loads(json.dumps(p))
    params[section][pkey] = value
    work = tmp_path_factory.mktemp("cli")
    try:
        (work / "params.yaml").write_text(yaml.safe_dump(params))
    except yaml.YAMLError:
        return
    bad = json.loads(json.dumps(GOOD))
    bad[key] = svalue
    bad["scene_id"] = "bad"
    scenes = json.dumps(dict(GOOD, scene_id="good")) + "\n" + json.dumps(bad) + "\n"
    (work / "scenes.jsonl").write_text(scenes)
    argv = ["plan", "--checkpoint", str(d / "consistency-jerk.ckpt"), "--device", "cpu"]
    argv += ["--params", str(work / "params.yaml"), str(work / "scenes.jsonl")]
    argv += ["--out", str(work / "out.jsonl"), "--candidates", "4"]
    code = main(argv)
    err = capsys.readouterr().err
    assert code in (0, 1, 2) and "Traceback" not in err
    out = (work / "out.jsonl").read_text().splitlines() if (work / "out.jsonl").exists() else []
    if code in (0, 1):  # the fuzzed scene happened to be valid: both planned (1: one failed)
        assert [json.loads(line)["scene_id"] for line in out] == ["good", "bad"]
    elif "params.yaml" in err:  # the params value was refused, naming it; nothing planned
        assert err.startswith("hatraj: error:") and f"{section}.{pkey}" in err
    else:  # the good scene planned, the bad one named
        assert err.startswith("hatraj: error:") and "'bad'" in err, err
        assert [json.loads(line)["scene_id"] for line in out] == ["good"]


@settings(
    max_examples=15,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    dq_start=st.lists(st.floats(-0.6, 0.6), min_size=6, max_size=6),
    dq_goal=st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6),
    torso=st.tuples(st.floats(0.45, 0.9), st.floats(-0.5, 0.5), st.floats(0.08, 0.2)),
    seed=st.integers(0, 2**16),
)
def test_a_strict_success_always_passes_the_planners_own_strict_check(
    dq_start, dq_goal, torso, seed, ckpts, collision
):
    """Whatever the scene, a result marked ``success_strict`` starts at q_start, ends within
    the tolerances and passes the strict verdict (sampled or fallback trajectory)."""
    from hatraj.planner.planner import Planner
    from hatraj.robot.kinematics import forward_kinematics

    d, p = ckpts
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    fk = forward_kinematics(collision.chain, up + np.asarray(dq_goal))
    x, y, r = torso
    caps = np.array([[x, y, 0.0, x, y, 0.5, r]])
    scene = Scene("fuzz", up + np.asarray(dq_start), fk.ee_pos, fk.ee_rot, caps, ["torso"])
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    try:
        planner.check_scene(scene)
    except SceneError:
        event("start refused")
        return  # the start collides: refused before planning (tested elsewhere)
    res = planner.plan(scene, n_candidates=4, seed=seed, fallback="rrtconnect")
    event(f"success_strict={res.success_strict}")
    if not res.success_strict:
        return
    q = res.trajectory
    np.testing.assert_array_equal(q[0], scene.q_start)
    assert (np.abs(q) <= np.pi).all()
    # the one path verdict (a start inside the clearance margin may be left, never closed in)
    assert collision.trajectories_verdict(q[None], scene.capsules)[0] == -1
    end = forward_kinematics(collision.chain, q[-1])
    assert np.linalg.norm(end.ee_pos - scene.goal_position) < p["evaluate"]["position_tol"]
    cos = (np.trace(end.ee_rot.T @ scene.goal_rotation) - 1) / 2
    angle = math.degrees(math.acos(min(1.0, max(-1.0, cos))))
    assert angle < p["evaluate"]["orientation_tol_deg"]


EDGE_VALUES = [0, -1, 1, 2, 0.0, -1.0, 0.5, 1e9, -1e9, math.nan, math.inf, None, "x", [], [0],
               [1, 2, 3], [[0, 0]], True, {}]  # fmt: skip


@pytest.mark.parametrize("section", sorted(REAL))
def test_every_key_at_the_edge_values_gives_params_or_an_error_naming_it(section):
    """Every key of a section, one edge value at a time (zero, negative, huge, NaN, the
    wrong type): valid params or a ConfigError naming that section and key (the fuzz above
    samples the same space at random; a modulo by a zero ``model.groups`` and cross-field
    messages naming only the other key were found there)."""
    for key in REAL[section]:
        for value in EDGE_VALUES:
            params = json.loads(json.dumps(REAL))
            params[section][key] = value
            try:
                check_params(params)
            except ConfigError as exc:
                assert f"{section}.{key}" in str(exc), (key, value, str(exc))
