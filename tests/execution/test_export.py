"""Export of a planned motion: URScript servoj stream and JointTrajectory JSON, via the CLI."""

import json
import re

import numpy as np
import pytest
import yaml

from hatraj.cli import main
from hatraj.core.config import ExecutionConfig, from_params
from hatraj.execution import time_law
from hatraj.execution.export import joint_trajectory, motion_from_json, urscript


def _results(params, tmp_path, rate=125.0):
    ex = from_params(ExecutionConfig, params["execution"], "execution")
    s = np.linspace(0, 1, 32)[:, None]
    path = np.array([0.0, -1.57, 0.0, -1.57, 0.0, 0.0]) + s * np.array([0.8, 0.3, -0.4, 0, 0.5, 0])
    m = time_law(path, ex, rate_hz=rate)
    ok = {"scene_id": "a", "trajectory": path.tolist(), "motion": m.to_json()}
    bad = {"scene_id": "b", "trajectory": None, "failure": "IK found no valid goal: out of reach"}
    f = tmp_path / "results.jsonl"
    f.write_text(json.dumps(ok) + "\n" + json.dumps(bad) + "\n")
    pf = tmp_path / "params.yaml"
    pf.write_text(yaml.safe_dump(params))
    return f, pf, m


@pytest.mark.parametrize("rate", [125.0, 500.0])
def test_urscript_is_a_servoj_stream_at_the_controller_period(params, tmp_path, rate):
    f, pf, m = _results(params, tmp_path, rate)
    out = tmp_path / "motion.script"
    argv = ["export", str(f), "--scene-id", "a", "--params", str(pf), "--out", str(out)]
    assert main(argv) == 0
    lines = out.read_text().splitlines()
    assert lines[0] == "def hatraj_motion():" and lines[-1] == "hatraj_motion()"
    servo = [ln for ln in lines if ln.strip().startswith("servoj(")]
    assert len(servo) == len(m.positions) - 1
    pat = re.compile(r"^  servoj\(\[([^\]]+)\], 0, 0, ([0-9.]+), ([0-9.]+), ([0-9.]+)\)$")
    ex = params["execution"]
    for ln, q in zip(servo, m.positions[1:]):
        g = pat.match(ln)
        assert g, ln
        np.testing.assert_allclose([float(v) for v in g.group(1).split(",")], q, atol=1e-6)
        assert float(g.group(2)) == pytest.approx(1.0 / rate, abs=1e-4)
        assert float(g.group(3)) == pytest.approx(ex["servoj_lookahead"])
        assert float(g.group(4)) == pytest.approx(ex["servoj_gain"])


def test_joint_trajectory_json_round_trips(params, tmp_path):
    f, _, m = _results(params, tmp_path)
    out = tmp_path / "motion.json"
    assert main(["export", str(f), "--format", "json", "--out", str(out)]) == 0
    jt = json.loads(out.read_text())
    assert jt["joint_names"][0] == "shoulder_pan_joint" and len(jt["points"]) == len(m.positions)
    tfs = [p["time_from_start"] for p in jt["points"]]
    t = [d["sec"] + 1e-9 * d["nanosec"] for d in tfs]
    np.testing.assert_allclose(t, m.time_from_start, atol=1e-9)
    np.testing.assert_allclose([p["positions"] for p in jt["points"]], m.positions)
    back = motion_from_json(
        {
            "time_from_start": t,
            "positions": [p["positions"] for p in jt["points"]],
            "velocities": [p["velocities"] for p in jt["points"]],
            "accelerations": [p["accelerations"] for p in jt["points"]],
        }
    )
    assert joint_trajectory(back) == {k: jt[k] for k in ("joint_names", "points")}
    assert urscript(back, 0.1, 300).count("servoj(") == len(m.positions) - 1


def test_bad_input_exits_2_with_the_reason(params, tmp_path, capsys):
    f, _, _ = _results(params, tmp_path)
    out = tmp_path / "x.script"
    assert main(["export", str(f), "--scene-id", "b", "--out", str(out)]) == 2
    assert "no trajectory to export: IK found no valid goal" in capsys.readouterr().err
    assert main(["export", str(f), "--scene-id", "zz", "--out", str(out)]) == 2
    assert "no result with scene id 'zz'" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "none.jsonl"), "--out", str(out)]) == 2
    assert not out.exists()
    with pytest.raises(ValueError, match=r"motion\.positions"):
        motion_from_json({"time_from_start": [0.0], "positions": [[0.0] * 5]})
