"""The ``correct`` step: grazing candidates pushed out of the margin on the compiled capsule
distances keep their start and goal exactly; a valid candidate is never lost (the corrected
copies join the originals)."""

from __future__ import annotations

import numpy as np
import pytest

from hatraj.core.config import CorrectionConfig, check_params, from_params
from hatraj.planner.correction import correct_candidates, hinge_cost, least_colliding
from hatraj.planner.planner import Planner
from tests.planner.test_refinement import _blocked_line


@pytest.fixture()
def cfg(params):
    return from_params(CorrectionConfig, params["correction"], "correction")


def _pole_beside_the_sweep(collision, gap: float):
    """The arm pointing up swept by the base from -0.8 to 0.8 rad past a vertical pole whose
    mesh distance to the middle configuration is ``gap`` (inside the clearance)."""
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    a, b = up.copy(), up.copy()
    a[0], b[0] = -0.8, 0.8
    mid = 0.5 * (a + b)
    lo, hi = 0.0, 1.0
    for _ in range(40):
        y = 0.5 * (lo + hi)
        caps = np.array([[0.0, y, 0.3, 0.0, y, 1.2, 0.05]])
        d = collision.exact.check(mid[None], caps, clearance=0.5).distance[0]
        lo, hi = (y, hi) if d < gap else (lo, y)
    return a, b, caps


def test_a_grazing_sweep_is_pushed_out_of_the_margin_with_its_ends_exact(collision, cfg):
    a, b, caps = _pole_beside_the_sweep(collision, 0.004)  # 4 mm: inside the clearance
    line = np.linspace(a, b, 64)[None]
    out = correct_candidates(collision, line, caps, cfg)
    np.testing.assert_array_equal(out[:, 0], line[:, 0])
    np.testing.assert_array_equal(out[:, -1], line[:, -1])
    low0 = collision.fast.lower_bounds(line[0], caps, fine_below=cfg.margin)[1]
    low1 = collision.fast.lower_bounds(out[0], caps, fine_below=cfg.margin)[1]
    assert (low0 < 0).sum() > 10 and (low1 < 0).sum() == 0  # no waypoint in capsule contact
    assert (low1 >= cfg.margin).sum() > (low0 >= cfg.margin).sum()
    before = hinge_cost(collision, line[0], caps, cfg.margin).sum()
    assert hinge_cost(collision, out[0], caps, cfg.margin).sum() < 0.1 * before
    # each step moves a waypoint's joints by at most step_rad
    assert np.abs(out - line).max() <= cfg.steps * cfg.step_rad + 1e-12


def test_the_least_colliding_candidates_are_picked_first(collision, cfg):
    a, b, caps = _pole_beside_the_sweep(collision, 0.004)  # the sweep grazes the pole
    graze = np.linspace(a, b, 64)
    short = b.copy()
    short[0] = -0.4
    away = np.linspace(a, short, 64)  # the same arm swept only on the far side
    q = np.stack([graze, away, graze])
    c = hinge_cost(collision, q.reshape(-1, 6), caps, cfg.margin).reshape(3, 64).sum(1)
    assert c[0] == c[2] > c[1]
    assert list(least_colliding(collision, q, caps, -1, cfg.margin)) == [0, 1, 2]
    assert list(least_colliding(collision, q, caps, 5, cfg.margin)) == [0, 1, 2]
    assert list(least_colliding(collision, q, caps, 1, cfg.margin)) == [1]
    assert list(least_colliding(collision, q, caps, 2, cfg.margin)) == [0, 1]  # ties: in order


def test_a_candidate_clear_of_the_margin_is_left_as_it_is(collision, cfg):
    scene, a, b = _blocked_line(collision)
    far = scene.capsules.copy()
    far[:, :6] += 3.0  # the obstacle moved far away: nothing is within the margin
    line = np.linspace(a, b, 32)[None]
    np.testing.assert_array_equal(correct_candidates(collision, line, far, cfg), line)
    with pytest.raises(ValueError, match="batch, horizon, 6"):
        correct_candidates(collision, line[0], far, cfg)


def test_the_correct_step_adds_copies_and_keeps_every_original(ckpts, collision, monkeypatch):
    d, p = ckpts
    params = {**p, "planner": {**p["planner"], "order": ["correct"], "line_first": False}}
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=params)
    scene = _blocked_line(collision)[0]
    seen: list[np.ndarray] = []
    import hatraj.planner.stages as stages

    real = stages.correct_candidates

    def spy(col, q, obs, c, stop=None):
        seen.append(np.array(q))
        return real(col, q, obs, c, stop)

    monkeypatch.setattr(stages, "correct_candidates", spy)
    r = planner.plan(scene, n_candidates=4, seed=0, fallback="none", deadline_ms=0.0)
    if r.selection is not None and len(seen):  # the first batch failed: corrected copies
        n_failed = len(seen[0])
        assert r.selection.n == 5 + n_failed  # the line, the 4 sampled, the copies
        assert r.timing_ms["correction"] > 0
    else:  # the first batch passed: nothing to correct
        assert r.success_strict and not seen


def test_a_second_correct_step_corrects_only_the_new_round(ckpts, collision, monkeypatch):
    d, p = ckpts
    order = ["correct", "more_candidates", "correct"]
    params = {
        **p,
        "planner": {**p["planner"], "order": order, "line_first": False, "first_candidates": 3},
        "correction": {**p["correction"], "candidates": -1},  # every failed one
    }
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=params)
    scene = _blocked_line(collision)[0]
    seen: list[np.ndarray] = []
    import hatraj.planner.stages as stages

    def spy(col, q, obs, c, stop=None):  # a correction that changes nothing: rounds fail on
        seen.append(np.array(q))
        return np.array(q)

    monkeypatch.setattr(stages, "correct_candidates", spy)
    r = planner.plan(scene, n_candidates=6, seed=0, fallback="none", deadline_ms=0.0)
    if not r.success_strict:  # both rounds failed: the second correction saw the new round only
        assert len(seen) == 2
        assert len(seen[0]) == 4 and len(seen[1]) == 3
        for q in seen[1]:
            assert not any(np.array_equal(q, o) for o in seen[0])
        assert r.selection.n == 4 + 4 + 3 + 3
    with pytest.raises(ValueError, match="correct at most twice"):
        check_params({**p, "planner": {**p["planner"], "order": ["correct"] * 3}})
    with pytest.raises(ValueError, match="each once"):
        check_params({**p, "planner": {**p["planner"], "order": ["refine", "refine"]}})


def test_slow_first_checks_still_leave_the_fallback_its_turn(ckpts, collision, monkeypatch):
    """The first batch's checks stop at the deadline less the fallback's reserve, and a step
    with no time left is skipped, not the rest of the order: the fallback still runs."""
    import time

    d, p = ckpts
    cfg = {"deadline_ms": 600.0, "fallback_reserve_ms": 300.0, "line_first": False}
    cfg["order"] = ["correct", "more_candidates", "fallback"]
    params = {**p, "planner": {**p["planner"], **cfg}}
    planner = Planner.load(d / "consistency-jerk.ckpt", device="cpu", params=params)
    scene = _blocked_line(collision)[0]
    import dataclasses

    real_check, real_fallback = planner._check, planner._fallback_stage
    ran = []

    def slow(*args, **kw):  # before the fallback: 150 ms a check, as on a start in the margin,
        if ran:  # and no sampled candidate passes
            return real_check(*args, **kw)
        time.sleep(0.15)
        sel = real_check(*args, **kw)
        return dataclasses.replace(sel, strict=sel.strict & False, best_strict=-1)

    def fallback(*args, **kw):
        ran.append(True)
        return real_fallback(*args, **kw)

    monkeypatch.setattr(planner, "_check", slow)
    monkeypatch.setattr(planner, "_fallback_stage", fallback)
    r = planner.plan(scene, n_candidates=16, seed=0)
    assert ran and r.timing_ms["fallback"] > 0, r.failure
