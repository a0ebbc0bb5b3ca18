"""The human as a body tracker reports it: between the true human and the planner.

:class:`Observer` simulates a tracker on a scene's true human (``observation:``): frames at
``rate_hz``, each the keypoints (the capsules' distinct endpoints: pelvis, neck, shoulder,
elbow, wrist) at its capture time plus Gaussian noise (``noise_m`` per axis), delivered
``latency_s`` later, a frame lost with probability ``dropout``, the keypoints of
``occluded_capsules`` missing during ``occlusion_spans``; seeded per scene, so a run is
reproducible. Its estimate at the planner's instant ``t`` uses only frames delivered by
``t``: a constant-velocity Kalman filter per keypoint (``filter: kalman``; acceleration noise
``process_accel``), updated at each frame's capture time and predicted to ``t``, the capsule
radii grown by ``inflate_sigma`` position stds (the ``Z_d`` of the separation rule), or the
latest frame as it is (``filter: none``, the baseline). A track with no frame captured
within ``stale_s`` of ``t`` is stale: the closed loop brakes.
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from hatraj.core.config import ObservationConfig
from hatraj.data.human_motion import HumanMotion
from hatraj.data.scene import Scene

__all__ = ["Estimate", "Observer"]


@dataclasses.dataclass
class Estimate:
    """The tracked human at one instant: ``capsules [n, 7]`` (radii grown),
    ``velocity [n, 7]`` (m/s of each end; radii 0), ``std [n]`` (m, each capsule's larger
    endpoint std), ``age_s`` (since the newest frame's capture) and ``stale``."""

    capsules: np.ndarray
    velocity: np.ndarray
    std: np.ndarray
    age_s: float
    stale: bool


class Observer:
    """A seeded tracker of ``scene``'s true human with its filter (module doc)."""

    def __init__(self, scene: Scene, cfg: ObservationConfig, end_time: float) -> None:
        self.scene, self.cfg = scene, cfg
        caps0 = scene.at(0.0).capsules
        n = len(caps0)
        ends = np.concatenate([caps0[:, :3], caps0[:, 3:6]])  # [2n, 3]
        # the distinct keypoints: capsule ends that coincide (a shared elbow) are one
        self.point_of = np.zeros(2 * n, dtype=int)
        points: list[np.ndarray] = []
        for i, p in enumerate(ends):
            hit = [k for k, q in enumerate(points) if np.linalg.norm(p - q) < 1e-9]
            if hit:
                self.point_of[i] = hit[0]
            else:
                self.point_of[i] = len(points)
                points.append(p)
        m = len(points)
        self.n, self.m = n, m
        hidden = np.zeros(m, bool)
        names = list(scene.capsule_names)
        for c in cfg.occluded_capsules:
            if c in names:
                j = names.index(c)
                hidden[self.point_of[j]] = hidden[self.point_of[n + j]] = True
        rng = np.random.default_rng([cfg.seed, zlib.crc32(scene.scene_id.encode())])
        k = int(np.floor(end_time * cfg.rate_hz)) + 1
        self.capture = np.arange(k) / cfg.rate_hz
        self.arrive = self.capture + cfg.latency_s
        self.lost = rng.random(k) < cfg.dropout
        truth = np.stack([self._truth(t) for t in self.capture])  # [k, m, 3]
        self.meas = truth + rng.normal(0.0, 1.0, truth.shape) * cfg.noise_m
        for a, b in cfg.occlusion_spans:
            inside = (self.capture >= a) & (self.capture <= b)
            self.meas[np.ix_(inside, hidden)] = np.nan
        self.radius = caps0[:, 6].copy()
        self.reset()

    def _truth(self, t: float) -> np.ndarray:
        """The true keypoints ``[m, 3]`` at ``t``."""
        c = self.scene.at(t).capsules
        ends = np.concatenate([c[:, :3], c[:, 3:6]])
        out = np.zeros((self.m, 3))
        out[self.point_of] = ends
        return out

    def reset(self) -> None:
        """Forget every frame (the filter starts over)."""
        self._next = 0  # the next frame to take in
        self._t = None  # the filter's time (the last capture taken in)
        self._x = np.zeros((self.m, 2, 3))  # per keypoint: position, velocity (per axis)
        self._P = np.tile(np.diag([1e6, 1e6]), (self.m, 1, 1))  # shared by the 3 axes
        self._seen = np.zeros(self.m, bool)
        self._raw = np.full((self.m, 3), np.nan)
        self._last_capture = -np.inf

    def _predict(self, x, P, dt):
        q = self.cfg.process_accel**2
        F = np.array([[1.0, dt], [0.0, 1.0]])
        Q = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        x = np.einsum("ij,mjk->mik", F, x)
        P = np.einsum("ij,mjk,lk->mil", F, P, F) + Q
        return x, P

    def _take(self, t: float) -> None:
        """Take in every frame delivered by ``t``, in capture order."""
        r2 = max(self.cfg.noise_m, 1e-6) ** 2
        while self._next < len(self.capture) and self.arrive[self._next] <= t + 1e-12:
            k = self._next
            self._next += 1
            if self.lost[k]:
                continue
            tc, z = self.capture[k], self.meas[k]
            if self._t is not None:
                self._x, self._P = self._predict(self._x, self._P, tc - self._t)
            self._t = tc
            ok = np.all(np.isfinite(z), axis=1)
            if not ok.any():
                continue
            self._last_capture = tc
            self._raw[ok] = z[ok]
            first = ok & ~self._seen
            self._x[first, 0], self._x[first, 1] = z[first], 0.0
            self._P[first] = np.diag([r2, 1.0])
            upd = ok & self._seen
            if upd.any():
                P = self._P[upd]
                S = P[:, 0, 0] + r2
                K = P[:, :, 0] / S[:, None]  # [u, 2]
                innov = z[upd] - self._x[upd, 0]
                self._x[upd] += K[:, :, None] * innov[:, None, :]
                self._P[upd] = P - K[:, :, None] * P[:, None, 0, :]
            self._seen |= ok

    def estimate(self, t: float) -> Estimate:
        """The tracked human at the planner's instant ``t`` from the frames delivered by
        then (module doc); before any frame: the scene's capsules at t = 0, stale."""
        self._take(t)
        age = t - self._last_capture
        stale = bool(age > self.cfg.stale_s)
        if not self._seen.any():
            caps = self.scene.at(0.0).capsules.copy()
            return Estimate(caps, np.zeros_like(caps), np.zeros(self.n), float(age), True)
        if self.cfg.filter == "kalman":
            x, P = (
                self._predict(self._x, self._P, t - self._t)
                if self._t is not None
                else (
                    self._x,
                    self._P,
                )
            )
            pos, vel, std = x[:, 0], x[:, 1], np.sqrt(np.maximum(P[:, 0, 0], 0.0))
        else:
            pos, vel = self._raw.copy(), np.zeros((self.m, 3))
            std = np.full(self.m, self.cfg.noise_m)
        unseen = ~self._seen  # never measured (occluded from the start): the scene's own
        if unseen.any():
            pos[unseen] = self._truth(0.0)[unseen]
        ends, vends = pos[self.point_of], vel[self.point_of]
        n = self.n
        cstd = np.maximum(std[self.point_of[:n]], std[self.point_of[n:]])
        caps = np.concatenate(
            [ends[:n], ends[n:], (self.radius + self.cfg.inflate_sigma * cstd)[:, None]], axis=1
        )
        velc = np.concatenate([vends[:n], vends[n:], np.zeros((n, 1))], axis=1)
        return Estimate(caps, velc, cstd, float(age), stale)

    def seen_scene(self, t: float, period: float) -> tuple[Scene, bool]:
        """The scene as the planner sees it at ``t``: the estimated capsules now and one
        ``period`` before along the estimated velocity (what the replan reads its velocity
        from), the true goal; and whether the track is stale."""
        e = self.estimate(t)
        before = e.capsules - period * e.velocity
        human = HumanMotion(
            np.array([max(t - period, 0.0) - 1e-9 * (t < period), t + 1e-9 * (t < period)]),
            np.stack([before, e.capsules]),
            tuple(self.scene.capsule_names),
        )
        s = self.scene
        seen = Scene(
            s.scene_id, s.q_start, s.goal_position, s.goal_rotation, e.capsules,
            list(s.capsule_names), human, s.goal_motion,
        )  # fmt: skip
        return seen, e.stale
