"""`generate.backend: ray` on a local Ray instance: the same dataset as the local pool, a
killed worker retried, a shard that keeps failing named, Ray optional."""

from __future__ import annotations

import copy
import os
import signal
import sys
import threading
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from hatraj.core.config import ConfigError, check_params
from hatraj.data.generate import run_generate

pytestmark = pytest.mark.slow


def _content(out: Path) -> list:
    """Shard tables without the wall-clock column (everything else is deterministic)."""
    return [
        pq.read_table(f).replace_schema_metadata(None).drop_columns(["plan_time_s"])
        for f in sorted(out.glob("*.parquet"))
    ]


@pytest.fixture(scope="module")
def tiny(params):
    p = copy.deepcopy(params)
    p["generate"].update(n_scenes=12, shard_size=4, workers=2, max_retries=2)  # 3 shards
    return p


@pytest.fixture(scope="module")
def local_dataset(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    run_generate(check_params(tiny), out)
    return _content(out)


def _ray_params(tiny):
    p = copy.deepcopy(tiny)
    p["generate"]["backend"] = "ray"
    return p


def test_without_ray_the_backend_names_the_install(tiny, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ConfigError, match=r"generate\.backend.*pip install"):
        run_generate(check_params(_ray_params(tiny)), tmp_path)
    assert not list(tmp_path.glob("*.parquet"))


def _shard_workers() -> list[int]:
    """PIDs of Ray worker processes running a generate shard task."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes()
            except OSError:
                continue
            if cmd.startswith(b"ray::generate_shard"):
                pids.append(int(d.name))
    return pids


def test_ray_matches_the_local_pool_even_when_a_worker_is_killed(tiny, local_dataset, tmp_path):
    pytest.importorskip("ray", reason="Ray not installed: pip install -e '.[ray]'")
    monkey_env = os.environ.pop("RAY_ADDRESS", None)  # a local instance, never a real cluster
    try:
        out = tmp_path / "ray"
        rep = run_generate(check_params(_ray_params(tiny)), out)
        assert rep["shards_run"] == 3
        got = _content(out)
        assert len(got) == len(local_dataset) and all(
            a.equals(b) for a, b in zip(got, local_dataset)
        )
        # a second run, one worker SIGKILLed mid-shard: Ray reruns the shard
        killed: list[int] = []
        stop = threading.Event()

        def killer() -> None:
            while not stop.is_set() and not killed:
                pids = _shard_workers()
                if pids:
                    time.sleep(1.0)  # mid-shard: imports done, planning under way
                    alive = [p for p in pids if Path(f"/proc/{p}").exists()]
                    if alive:
                        os.kill(alive[0], signal.SIGKILL)
                        killed.append(alive[0])
                time.sleep(0.05)

        th = threading.Thread(target=killer, daemon=True)
        th.start()
        out2 = tmp_path / "ray-killed"
        try:
            rep = run_generate(check_params(_ray_params(tiny)), out2)
        finally:
            stop.set()
            th.join(5)
        assert killed, "no shard worker was seen: the kill never happened"
        assert rep["shards_run"] == 3 and not list(out2.glob(".shard-*"))
        got = _content(out2)
        assert all(a.equals(b) for a, b in zip(got, local_dataset)) and len(got) == 3
    finally:
        if monkey_env is not None:
            os.environ["RAY_ADDRESS"] = monkey_env


def _dies_on_shard_1(params, shard, out_dir, caps):
    """A task whose worker dies on shard 1 on every try (and notes each try)."""
    with open(Path(out_dir) / f"tries-{shard}", "a") as f:
        f.write("x")
    if shard == 1:
        os._exit(1)
    return {"shard": shard}


def test_a_shard_that_keeps_dying_is_reported_by_id(tmp_path):
    pytest.importorskip("ray", reason="Ray not installed: pip install -e '.[ray]'")
    from hatraj.data.ray_backend import ShardFailedError, ray_shards

    got = []
    with pytest.raises(ShardFailedError, match=r"shard\(s\) 1 failed") as err:
        for st in ray_shards({}, [0, 1, 2], str(tmp_path), None, 2, 2, _dies_on_shard_1):
            got.append(st["shard"])
    assert sorted(got) == [0, 2]  # the others still finished
    assert list(err.value.failed) == [1]
    assert (tmp_path / "tries-1").read_text() == "xxx"  # 1 try + max_retries = 2 retries
