"""``benchmarks/paper_faithful_curve.py`` on a tiny pool: two sizes, every key written."""

import json

import numpy as np
import yaml

from tests.conftest import load_benchmark

KEYS = {
    "n_train",
    "success_paper",
    "success_strict",
    "raw_pos_err_median_m",
    "raw_pos_err_p10_m",
    "raw_rot_err_median_deg",
    "raw_rot_err_p10_deg",
    "train_steps",
    "distill_steps",
    "train_wall_s",
    "eval_wall_s",
    "command",
}


def _curve_module():
    return load_benchmark("paper_faithful_curve")


def test_the_extrapolation_fits_a_power_law_to_the_raw_errors():
    curve = _curve_module()
    ns = [1000, 2000, 4000]
    rows = [
        {
            "n_train": n,
            "success_paper": 10.0 * np.log10(n / 1000),  # a line in log N
            "raw_pos_err_median_m": 0.5 * (n / 1000) ** -0.5,  # exact power laws
            "raw_pos_err_p10_m": 0.2 * (n / 1000) ** -0.25,
            "raw_rot_err_median_deg": 100.0 * (n / 1000) ** -0.1,
        }
        for n in ns
    ]
    ex = curve.extrapolate(rows, target=16000)
    assert np.isclose(ex["success_paper"], 10.0 * np.log10(16))
    e = ex["errors"]
    assert np.isclose(e["raw_pos_err_median_m"]["value"], 0.5 * 16**-0.5)
    assert np.isclose(e["raw_pos_err_median_m"]["exponent"], -0.5)
    assert np.isclose(e["raw_pos_err_p10_m"]["value"], 0.2 * 16**-0.25)
    lo, hi = e["raw_rot_err_median_deg"]["leave_one_out_range"]
    assert np.isclose(lo, hi) and np.isclose(lo, 100.0 * 16**-0.1)
    rows[1]["raw_pos_err_median_m"] *= 2  # off the law: the leave-one-out refits spread
    lo, hi = curve.extrapolate(rows, 16000)["errors"]["raw_pos_err_median_m"][
        "leave_one_out_range"
    ]
    assert hi > lo * 1.5


def test_the_curve_on_a_tiny_pool_writes_rows_with_every_key(
    tiny_train_params, tiny_splits, collision, tmp_path, monkeypatch
):
    from hatraj.data.dataset import rows_to_table, write_table_atomic
    from tests.conftest import synthetic_rows

    splits = tmp_path / "splits"  # the tiny validation split; test scenes with valid starts
    splits.mkdir()
    (splits / "val.parquet").write_bytes((tiny_splits / "val.parquet").read_bytes())
    rows = synthetic_rows(200, 16, seed=5)
    ok = [r for r in rows if collision.is_valid(np.array(r["q_start"]), np.array(r["capsules"]))]
    write_table_atomic(rows_to_table(ok[:2]), splits / "test.parquet")
    curve = _curve_module()
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    p = json.loads(json.dumps(tiny_train_params))
    p["distill"].update(batch_size=8, sample_timesteps=[19, 13, 6, 0])
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(p))
    pool = tmp_path / "pool"
    pool.mkdir()
    (pool / "shard-00000.parquet").write_bytes((tiny_splits / "train.parquet").read_bytes())
    (pool / "generate.json").write_text("{}")  # a complete pool: nothing to generate
    out = tmp_path / "curve"
    argv = ["--params", str(params), "--pool", str(pool), "--sizes", "8,16"]
    argv += ["--steps-per-1000", "125", "--distill-steps-per-1000", "125", "--scenes", "2"]
    argv += ["--candidates", "3", "--splits", str(splits), "--work", str(tmp_path / "w")]
    report = curve.main([*argv, "--out", str(out)])
    saved = json.loads(out.with_suffix(".json").read_text())
    assert saved["rows"] == json.loads(json.dumps(report["rows"]))
    assert [r["n_train"] for r in saved["rows"]] == [8, 16]
    assert [r["train_steps"] for r in saved["rows"]] == [1, 2]
    for r in saved["rows"]:
        assert set(r) >= KEYS, KEYS - set(r)
        assert 0.0 <= r["success_paper"] <= 100.0 and r["raw_pos_err_median_m"] > 0.0
        assert "paper_faithful_curve.py" in r["command"]
    assert "fewer than 3 sizes" in saved["extrapolation"]["note"]
    assert "| 16 |" in out.with_suffix(".md").read_text()
    # resumed: the rows' students exist, so a rerun evaluates only
    again = curve.main([*argv, "--out", str(out)])
    assert [r["n_train"] for r in again["rows"]] == [8, 16]
    # the training wall time is kept for the resumed rows
    assert [r["train_wall_s"] for r in again["rows"]] == [
        r["train_wall_s"] for r in report["rows"]
    ]
    assert all(r["train_wall_s"] > 0 for r in again["rows"])
    # ... and its stored evaluation (the same scenes, candidates, student) is reused
    assert [r["eval_wall_s"] for r in again["rows"]] == [r["eval_wall_s"] for r in report["rows"]]
    fresh = curve.main([*argv, "--out", str(out), "--reevaluate"])
    assert fresh["rows"][0]["eval_wall_s"] != report["rows"][0]["eval_wall_s"]
    assert fresh["rows"][0]["success_paper"] == report["rows"][0]["success_paper"]
