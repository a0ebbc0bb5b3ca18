import copy
import dataclasses
from pathlib import Path

import pytest

from hatraj.core.config import (
    CollisionConfig,
    ConfigError,
    IKConfig,
    RobotConfig,
    SceneConfig,
    check_params,
    from_params,
    load_params,
)

ROOT = Path(__file__).resolve().parents[2]


def test_every_section_of_params_yaml_loads(params):
    for cls, name in [
        (RobotConfig, "robot"),
        (CollisionConfig, "collision"),
        (SceneConfig, "scene"),
        (IKConfig, "ik"),
    ]:
        cfg = from_params(cls, params[name], name)
        assert dataclasses.is_dataclass(cfg)


def test_unknown_key_is_named(params):
    section = dict(params["ik"], dampnig=0.1)
    with pytest.raises(ConfigError, match=r"ik\.dampnig"):
        from_params(IKConfig, section, "ik")


def test_missing_key_is_named(params):
    section = dict(params["ik"])
    del section["attempts"]
    with pytest.raises(ConfigError, match=r"missing key\(s\) ik\.attempts"):
        from_params(IKConfig, section, "ik")


def test_wrong_type_and_range(params):
    with pytest.raises(ConfigError, match=r"ik\.attempts must be an integer"):
        from_params(IKConfig, dict(params["ik"], attempts=2.5), "ik")
    with pytest.raises(ConfigError, match=r"collision\.resolution"):
        from_params(CollisionConfig, dict(params["collision"], resolution=-1.0), "collision")
    with pytest.raises(ConfigError, match=r"scene\.torso_distance"):
        from_params(SceneConfig, dict(params["scene"], torso_distance=[0.9, 0.5]), "scene")
    with pytest.raises(ConfigError, match=r"scene\.arm_types\[1\]"):
        from_params(SceneConfig, dict(params["scene"], arm_types=[[0.3, 0.2], [0.3]]), "scene")


def test_missing_section_and_file(tmp_path):
    with pytest.raises(ConfigError, match="section 'robot' is missing"):
        from_params(RobotConfig, None, "robot")
    with pytest.raises(ConfigError, match="not found"):
        load_params(tmp_path / "nope.yaml")


def _keys(d, prefix=""):
    out = set()
    for k, v in d.items():
        out.add(prefix + k)
        if isinstance(v, dict):
            out |= _keys(v, prefix + k + ".")
    return out


def test_paper_profile_has_the_same_keys_and_loads():
    from tests.conftest import ROOT

    small = load_params(ROOT / "params.yaml")
    paper = load_params(ROOT / "configs/paper.yaml")
    assert _keys(small) == _keys(paper)
    assert (paper["split"]["train"], paper["split"]["val"], paper["split"]["test"]) == (
        42000,
        5000,
        500,
    )
    assert paper["generate"]["rrt_fraction"] == 0.2
    from hatraj.core.config import GenerateConfig, SplitConfig

    for cls, name in [(GenerateConfig, "generate"), (SplitConfig, "split")]:
        from_params(cls, paper[name], name)


def test_the_root_model_types_every_section_and_names_what_is_wrong():
    import copy

    from hatraj.core.config import GuidanceConfig, Params, TrainConfig, check_params

    real = load_params(ROOT / "params.yaml")
    p = check_params(real)
    assert isinstance(p, Params) and isinstance(p.train, TrainConfig)
    assert isinstance(p.consistency_guidance, GuidanceConfig)
    assert check_params(load_params(ROOT / "configs" / "paper.yaml")).diffusion.steps == 200
    bad = copy.deepcopy(real)
    bad["trainr"] = {}  # a misspelt section
    with pytest.raises(ConfigError, match=r"unknown section.*trainr"):
        check_params(bad)
    bad = copy.deepcopy(real)
    del bad["refine"]
    with pytest.raises(ConfigError, match="'refine' is missing"):
        check_params(bad)
    bad = copy.deepcopy(real)
    bad["evaluate"]["n_candidates"] = "many"
    with pytest.raises(ConfigError, match=r"evaluate\.n_candidates"):
        check_params(bad)


def test_a_controller_rate_faster_than_the_physics_step_names_both_keys(params):
    """``execution.sim_timestep`` must fit in one controller period: raising
    ``execution.rate_hz`` past it names the rate too, with the fix."""
    p = copy.deepcopy(params)
    p["execution"]["rate_hz"] = 1001.0
    with pytest.raises(ConfigError, match=r"execution\.rate_hz"):
        check_params(p)


def test_overrides_set_typed_values_and_name_a_bad_key(params):
    from hatraj.core.config import apply_overrides

    before = copy.deepcopy(params)
    p = apply_overrides(params, ["planner.first_candidates=16", "planner.order=[fallback]"])
    typed = check_params(p)
    assert typed.planner.first_candidates == 16 and typed.planner.order == ("fallback",)
    assert params == before  # the input is not changed
    for bad, what in (
        ("planner.first_candidate=3", "unknown key planner.first_candidate"),
        ("planer.deadline_ms=3", "unknown key planer.deadline_ms"),
        ("planner.deadline_ms", "expected section.key=value"),
    ):
        with pytest.raises(ConfigError, match=what):
            apply_overrides(params, [bad])
    with pytest.raises(ConfigError, match=r"planner\.first_candidates"):
        check_params(apply_overrides(params, ["planner.first_candidates=0"]))
