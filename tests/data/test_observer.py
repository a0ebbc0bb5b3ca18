"""The simulated body tracker and its filter: seeded (a run reproduces), predicted through
the latency (the filter beats the raw latest frame on a moving person), dropped and
occluded frames predicted, a stale track flagged; in the closed loop a latency past the
stale bound brakes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hatraj.core.config import ObservationConfig, from_params
from hatraj.data.human_motion import HumanMotion
from hatraj.data.observer import Observer
from hatraj.data.scene import Scene

CAPS = np.array(
    [
        [0.7, 0.0, 0.0, 0.7, 0.0, 0.5, 0.15],  # torso
        [0.7, -0.18, 0.45, 0.6, -0.2, 0.25, 0.05],  # upper arm
        [0.6, -0.2, 0.25, 0.45, -0.2, 0.3, 0.045],  # forearm (shares the elbow)
    ]
)


def _walking(speed: float = 0.6) -> Scene:
    """A person stepping toward the robot at ``speed`` m/s for 1 s."""
    move = CAPS.copy()
    move[:, [0, 3]] -= speed
    hm = HumanMotion(
        np.array([0.0, 1.0]), np.stack([CAPS, move]), ("torso", "upper_arm", "forearm")
    )
    return Scene(
        "walk", np.array([0.0, -1.57, 1.2, -1.2, -1.57, 0.0]), np.array([0.35, -0.2, 0.35]),
        np.eye(3), CAPS.copy(), ["torso", "upper_arm", "forearm"], hm,
    )  # fmt: skip


@pytest.fixture()
def cfg(params) -> ObservationConfig:
    return from_params(ObservationConfig, params["observation"], "observation")


def _error(obs: Observer, scene: Scene, times) -> float:
    errs = []
    for t in times:
        est = obs.estimate(t)
        truth = scene.at(t).capsules
        errs.append(np.abs(est.capsules[:, :6] - truth[:, :6]).max())
    return float(np.sqrt(np.mean(np.square(errs))))


def test_the_observer_is_seeded_and_the_filter_beats_the_raw_frame(cfg):
    scene = _walking()
    times = np.arange(0.3, 1.0, 0.1)
    a = [Observer(scene, cfg, 2.0).estimate(t).capsules for t in times]
    b = [Observer(scene, cfg, 2.0).estimate(t).capsules for t in times]
    np.testing.assert_array_equal(np.stack(a), np.stack(b))
    other = Observer(scene, dataclasses.replace(cfg, seed=cfg.seed + 1), 2.0)
    assert not np.array_equal(other.estimate(0.5).capsules, a[2])
    kalman = _error(Observer(scene, cfg, 2.0), scene, times)
    raw = _error(Observer(scene, dataclasses.replace(cfg, filter="none"), 2.0), scene, times)
    assert kalman < raw  # the raw frame is 100 ms old: 6 cm behind a person at 0.6 m/s
    est = Observer(scene, dataclasses.replace(cfg, inflate_sigma=2.0), 2.0).estimate(0.8)
    assert est.velocity[0, 0] == pytest.approx(-0.6, abs=0.25) and not est.stale
    np.testing.assert_allclose(est.capsules[:, 6], CAPS[:, 6] + 2.0 * est.std)  # Z_d


def test_occluded_and_late_frames(cfg):
    scene = _walking()
    hidden = dataclasses.replace(cfg, occlusion_spans=((0.3, 0.9),), noise_m=0.0, dropout=0.0)
    obs = Observer(scene, hidden, 2.0)
    est = obs.estimate(0.8)  # the wrist unseen since 0.3 s: predicted at constant velocity
    wrist = est.capsules[2, 3:6]
    assert np.linalg.norm(wrist - scene.at(0.8).capsules[2, 3:6]) < 0.03
    assert Observer(scene, cfg, 2.0).estimate(0.05).stale  # nothing delivered yet
    late = Observer(scene, dataclasses.replace(cfg, latency_s=0.5), 3.0)
    assert all(late.estimate(t).stale for t in (0.2, 0.8, 1.5))  # frames always 0.5 s old


def test_a_latency_past_the_stale_bound_brakes(ckpts, collision, cfg):
    from hatraj.data.generate import draw_scenes
    from hatraj.evaluation.follow import follow_scene
    from hatraj.planner.planner import Planner

    d, p = ckpts
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=p)
    scene = draw_scenes(collision, planner.params.scene, 1, 5, ik_cfg=planner.params.ik)[0]
    follow = dataclasses.replace(planner.params.follow, settle_s=1.0)
    row = follow_scene(planner, scene, cfg=follow, observe=dataclasses.replace(cfg, latency_s=0.5))
    assert {r["action"] for r in row["replans"]} == {"brake"}
    assert not np.any(np.asarray(row["executed"]["velocities"]))
    assert not row["success"]
