"""The planner served by ``mlflow models serve``: concurrent clients, every answer checked."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from hatraj.data.scene import Scene, scene_to_dict
from hatraj.planner.planner import Planner
from hatraj.robot.kinematics import forward_kinematics

UP = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
CLIENTS, PER_CLIENT = 8, 10


def _scenes(collision, n: int) -> list[Scene]:
    """``n`` scenes around the arm's upright pose: goals of random nearby configurations, a
    torso capsule in front."""
    rng = np.random.default_rng(5)
    caps = np.array([[0.8, 0.3, 0.0, 0.8, 0.3, 0.5, 0.15]])
    out = []
    for i in range(n):
        fk = forward_kinematics(collision.chain, UP + rng.uniform(-0.5, 0.5, 6))
        out.append(Scene(f"load-{i:02d}", UP.copy(), fk.ee_pos, fk.ee_rot, caps, ["torso"]))
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _post(url: str, body: bytes, timeout: float = 120.0) -> tuple[int, dict, float]:
    req = urllib.request.Request(url, body, {"Content-Type": "application/json"})
    t0 = time.perf_counter()
    with urllib.request.urlopen(req, timeout=timeout) as resp:
        data = json.loads(resp.read())
        return resp.status, data, time.perf_counter() - t0


def _comparable(result: dict) -> dict:
    """A planner result without its wall-clock fields."""
    return {k: v for k, v in result.items() if k not in ("timing_ms", "inference_ms")}


@pytest.mark.slow
def test_served_planner_answers_concurrent_clients_like_the_in_process_planner(
    ckpts, collision, tmp_path
):
    import mlflow
    import yaml

    from hatraj.tracking.pyfunc import log_planner_model

    d, p = ckpts
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump(p))
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    mlflow.set_tracking_uri(uri)
    mlflow.set_experiment("serve-test")
    scenes = _scenes(collision, PER_CLIENT)
    n_cand = 4
    with mlflow.start_run():
        info = log_planner_model(
            d / "consistency-jerk.ckpt",
            params_file,
            n_cand,
            scene_to_dict(scenes[0]),
            registered_model_name=None,
            work_dir=tmp_path,
        )
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    expected = {
        s.scene_id: _comparable(planner.plan(s, n_candidates=n_cand).to_json()) for s in scenes
    }

    port = _free_port()
    mlflow_bin = Path(sys.executable).with_name("mlflow")
    path = f"{mlflow_bin.parent}{os.pathsep}{os.environ.get('PATH', '')}"  # its uvicorn
    env = {**os.environ, "MLFLOW_TRACKING_URI": uri, "PATH": path}
    log = open(tmp_path / "serve.log", "w")  # noqa: SIM115 (closed in the finally below)
    server = subprocess.Popen(
        [str(mlflow_bin), "models", "serve", "-m", info.model_uri, "--env-manager", "local"]
        + ["--host", "127.0.0.1", "--port", str(port)],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.time() + 180
        while True:  # wait for the server to answer /ping
            if server.poll() is not None:
                log.flush()
                text = (tmp_path / "serve.log").read_text()[-3000:]
                raise AssertionError(f"server exited with {server.returncode}: {text}")
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/ping", timeout=2) as r:
                    if r.status == 200:
                        break
            except (urllib.error.URLError, ConnectionError, TimeoutError):
                pass
            assert time.time() < deadline, "server did not start within 180 s"
            time.sleep(0.5)

        url = f"http://127.0.0.1:{port}/invocations"
        answers: list[tuple[str, int, dict, float]] = []
        errors: list[BaseException] = []
        lock = threading.Lock()

        def client(c: int) -> None:
            try:
                for i in range(PER_CLIENT):
                    s = scenes[(c + i) % len(scenes)]
                    body = json.dumps(
                        {"dataframe_records": [{"scene": json.dumps(scene_to_dict(s))}]}
                    ).encode()
                    status, data, dt = _post(url, body)
                    with lock:
                        answers.append((s.scene_id, status, data, dt))
            except BaseException as exc:  # reported below, with the others
                with lock:
                    errors.append(exc)

        t0 = time.perf_counter()
        threads = [threading.Thread(target=client, args=(c,)) for c in range(CLIENTS)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=600)
        wall = time.perf_counter() - t0
        # a malformed scene: a clear error in the answer, and the server stays up
        bad = dict(scene_to_dict(scenes[0]), scene_id="bad", q_start=[0.0, 1.0])
        body = json.dumps({"dataframe_records": [{"scene": json.dumps(bad)}]}).encode()
        status, data, _ = _post(url, body)
        bad_answer = json.loads(data["predictions"][0]["result"])
        body = json.dumps(
            {"dataframe_records": [{"scene": json.dumps(scene_to_dict(scenes[1]))}]}
        ).encode()
        after = _post(url, body)
    finally:
        server.terminate()
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
        log.close()

    assert not errors, errors[:3]
    assert len(answers) == CLIENTS * PER_CLIENT  # every request answered
    for sid, status, data, _ in answers:
        assert status == 200
        (row,) = data["predictions"]
        result = json.loads(row["result"])
        assert set(result) >= {"scene_id", "success_strict", "trajectory", "timing_ms"}
        # a served plan carries a trajectory only when strictly valid, else the reason
        assert (result["trajectory"] is None) == (not result["success_strict"])
        assert bool(result["failure"]) == (not result["success_strict"])
        assert _comparable(result) == expected[sid], sid  # same seed, same plan
    assert status == 200 and "q_start" in bad_answer["error"]
    assert after[0] == 200
    assert _comparable(json.loads(after[1]["predictions"][0]["result"])) == expected["load-01"]
    lat = np.array([a[3] for a in answers])
    print(
        f"\nserved planner: {len(answers)} requests from {CLIENTS} clients in {wall:.1f} s: "
        f"{len(answers) / wall:.1f} requests/s, latency p50 {1e3 * np.median(lat):.0f} ms, "
        f"p95 {1e3 * np.percentile(lat, 95):.0f} ms"
    )
