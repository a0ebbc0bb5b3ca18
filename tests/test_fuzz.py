"""Property-based tests (hypothesis) of the user-facing input paths: scene JSON and
params values. Whatever the input, the answer is a valid object or the project's own
error naming the field — never another exception."""

import json
import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hatraj.core.config import ConfigError, SceneConfig, from_params
from hatraj.data.scene import JOINT_LIMITS, Scene, SceneError, load_scenes, scene_from_dict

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
    lo, hi = JOINT_LIMITS
    assert (s.q_start >= lo).all() and (s.q_start <= hi).all()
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
