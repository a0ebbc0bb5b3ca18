"""``benchmarks/paper_faithful_curve.py`` on a tiny pool: two sizes, every key written."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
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
    "train_resumed",
    "pool_rows_drawn",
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
    (pool / "part-000").mkdir(parents=True)
    part = pool / "part-000"
    (part / "shard-00000.parquet").write_bytes((tiny_splits / "train.parquet").read_bytes())
    (part / "generate.json").write_text("{}")  # a complete part: nothing to generate
    out = tmp_path / "curve"
    argv = ["--params", str(params), "--pool", str(pool), "--sizes", "8,16"]
    argv += ["--pool-scenes", "10", "--pool-part-scenes", "10"]  # one part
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
    assert all(r["train_wall_s"] > 0 and r["train_resumed"] is False for r in again["rows"])
    n_pool = pq.read_metadata(part / "shard-00000.parquet").num_rows
    assert [r["pool_rows_drawn"] for r in again["rows"]] == [n_pool, n_pool]
    # ... and its stored evaluation (the same scenes, candidates, student) is reused
    assert [r["eval_wall_s"] for r in again["rows"]] == [r["eval_wall_s"] for r in report["rows"]]
    fresh = curve.main([*argv, "--out", str(out), "--reevaluate"])
    assert fresh["rows"][0]["eval_wall_s"] != report["rows"][0]["eval_wall_s"]
    assert fresh["rows"][0]["success_paper"] == report["rows"][0]["success_paper"]


def test_a_pool_is_split_into_parts_of_the_given_scenes():
    curve = _curve_module()
    assert curve.pool_parts(17600, 8800) == [8800, 8800]
    assert curve.pool_parts(10000, 8800) == [8800, 1200]
    assert curve.pool_parts(5, 8800) == [5]
    with pytest.raises(SystemExit, match="pool-part-scenes"):
        curve.pool_parts(10, 0)


def test_a_larger_pool_adds_parts_and_keeps_the_ones_made(params, tmp_path):
    curve = _curve_module()
    p = json.loads(json.dumps(params))
    p["generate"].update(shard_size=2, workers=1)
    pool = tmp_path / "pool"
    counts = curve.build_pool(p, pool, n_scenes=2, part_scenes=2)
    first = sorted((pool / "part-000").glob("shard-*.parquet"))
    made = {f: (f.stat().st_mtime_ns, f.read_bytes()) for f in first}
    more = curve.build_pool(p, pool, n_scenes=4, part_scenes=2)
    assert more[0] == counts[0] and len(more) == 2 and min(more) > 0
    assert {f: (f.stat().st_mtime_ns, f.read_bytes()) for f in first} == made  # untouched
    assert (pool / "part-001" / "generate.json").exists()
    seed = p["generate"]["seed"]
    for k in (0, 1):  # each part's scenes come from its own seed
        for f in (pool / f"part-{k:03d}").glob("shard-*.parquet"):
            ids = pq.read_table(f).column("scene_id").to_pylist()
            assert all(i.startswith(f"g{seed + 1 + k}-") for i in ids)


def test_a_row_draws_from_the_smallest_first_parts_that_hold_it(tiny_splits, tmp_path):
    from hatraj.data.dataset import rows_to_table, write_table_atomic
    from tests.conftest import synthetic_rows

    curve = _curve_module()
    pool = tmp_path / "pool"
    for k, seed in enumerate((1, 2)):
        (pool / f"part-{k:03d}").mkdir(parents=True)
        rows = synthetic_rows(12, 16, seed=seed)
        for r in rows:
            r["scene_id"] = f"part{k}-{r['scene_id']}"
        write_table_atomic(rows_to_table(rows), pool / f"part-{k:03d}" / "shard-00000.parquet")
    counts = [12, 12]
    val = tiny_splits / "val.parquet"

    def drawn(n: int) -> tuple[dict, list[str]]:
        dst = tmp_path / f"n{n}"
        info = curve.write_subset(pool, counts, val, dst, n, seed=7)
        assert json.loads((dst / "subset.json").read_text()) == info
        return info, pq.read_table(dst / "train.parquet").column("scene_id").to_pylist()

    info6, ids6 = drawn(6)
    info12, ids12 = drawn(12)
    info20, ids20 = drawn(20)
    assert info6 == info12 == {"pool_parts": 1, "pool_rows": 12}
    assert all(i.startswith("part0-") for i in ids12) and ids12[:6] == ids6  # nested
    assert info20 == {"pool_parts": 2, "pool_rows": 24} and len(set(ids20)) == 20
    assert any(i.startswith("part1-") for i in ids20)
    with pytest.raises(SystemExit, match="only 24 trajectories"):
        curve.write_subset(pool, counts, val, tmp_path / "n25", 25, seed=7)
