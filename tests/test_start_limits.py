"""``benchmarks/start_limits.py``: the failed scenes of each report format, and its command."""

from tests.conftest import load_benchmark


def test_failures_are_read_from_every_report_format():
    s = load_benchmark("start_limits")
    shifted = {"per_scene": {"nominal": [
        {"scene_id": "a", "default": {"valid": True}, "learned alone": {"valid": False},
         "batch": {"pass_rate": 0.5}, "rrt10s": None},
        {"scene_id": "b", "default": {"valid": False}, "learned alone": {"valid": False}},
    ]}}  # fmt: skip
    assert s._failures(shifted) == {"default": {"b"}, "learned alone": {"a", "b"}}
    paired = {"per_scene": {"wide": [{"scene_id": "c", "A": {"strict": False},
                                      "B": {"strict": True}}]}}  # fmt: skip
    assert s._failures(paired) == {"A": {"c"}, "B": set()}
    alone = {"families": {"clutter": {"build/x/consistency-jerk.ckpt": {"failures": ["d"]}}}}
    assert s._failures(alone) == {"x": {"d"}}
    cmd = "python benchmarks/paired_setting.py --seed 221238 --n 40 --families nominal,wide"
    assert (s._arg(cmd, "--seed"), s._arg(cmd, "--n"), s._arg(cmd, "--families")) == (
        "221238",
        "40",
        "nominal,wide",
    )
    assert s._arg("x --seed 5", "--n", "100") == "100"
