import math

import numpy as np
import pytest
import torch

from hatraj.core.config import RefineConfig, from_params
from hatraj.data.metrics import joint_jerk_ms
from hatraj.data.scene import Scene
from hatraj.learning.condition import Condition
from hatraj.learning.datamodule import straight_line
from hatraj.planner.refinement import refine_trajectories, second_difference_cost
from hatraj.robot.kinematics import forward_kinematics
from hatraj.sampling import constraint_cost


def _cfg(params, **kw):
    section = dict(params["refine"])
    section.update(kw)
    return from_params(RefineConfig, section, "refine")


def _blocked_line(collision):
    """A straight joint line whose middle configuration pokes 5 mm into a small obstacle
    just beyond the tool."""
    from tests.robot.test_mesh_check import _obstacle_at_distance

    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    a, b = up.copy(), up.copy()
    a[0], b[0] = -0.8, 0.8
    obs = _obstacle_at_distance(collision, 0.5 * (a + b), -0.005)
    top = forward_kinematics(collision.chain, b).ee_pos
    scene = Scene("blocked", a, top, np.eye(3), obs, ["cup"])
    return scene, a, b


def test_refinement_clears_collisions_and_keeps_ends_and_limits(collision, params):
    scene, a, b = _blocked_line(collision)
    qs, qg = torch.tensor(a)[None].float(), torch.tensor(b)[None].float()
    line = straight_line(qs, qg, 32)
    cost = constraint_cost(collision, Condition.from_scenes([scene], b[None]))
    cfg = _cfg(params, iterations=100)
    out = refine_trajectories(line, cost, cfg)
    assert torch.equal(out[:, 0], line[:, 0]) and torch.equal(out[:, -1], line[:, -1])
    assert out.abs().max() <= math.pi
    assert float(cost(out)) < float(cost(line))
    assert collision.trajectories_verdict(line.double().numpy(), scene.capsules)[0] >= 0
    assert collision.trajectories_verdict(out.double().numpy(), scene.capsules)[0] == -1
    free = refine_trajectories(line, cost, cfg, fixed_goal=False)
    assert torch.equal(free[:, 0], line[:, 0])


def test_refinement_does_not_roughen_a_smooth_input(params):
    """With nothing to avoid, refinement only smooths: jerk and the second-difference cost
    do not increase."""
    t = torch.linspace(0, 1, 32)[:, None]
    q = 0.3 * torch.sin(math.pi * t) * torch.ones(6) + torch.linspace(-1, 1, 6)
    out = refine_trajectories(q[None], lambda x: 0.0 * x.sum((1, 2)), _cfg(params, iterations=50))
    j_in = joint_jerk_ms(q[None].double().numpy(), 0.04)[0]
    j_out = joint_jerk_ms(out.double().numpy(), 0.04)[0]
    assert j_out <= 1.05 * j_in
    assert float(second_difference_cost(out)) <= float(second_difference_cost(q[None])) + 1e-6


def test_refinement_with_zero_iterations_is_the_identity(collision, params):
    scene, a, b = _blocked_line(collision)
    line = straight_line(torch.tensor(a)[None].float(), torch.tensor(b)[None].float(), 8)
    cost = constraint_cost(collision, Condition.from_scenes([scene], b[None]))
    assert torch.equal(refine_trajectories(line, cost, _cfg(params, iterations=0)), line)
    with pytest.raises(ValueError, match="horizon"):
        refine_trajectories(line[0], cost, _cfg(params))


def test_sine_mode_refinement_clears_collisions_with_a_smooth_correction(collision, params):
    """``refine.modes`` K: the same blocked line is cleared, the ends are kept, and the
    correction is a combination of the lowest K sine modes (nothing outside their span)."""
    from hatraj.learning.sine_modes import sine_basis

    scene, a, b = _blocked_line(collision)
    line = straight_line(torch.tensor(a)[None].double(), torch.tensor(b)[None].double(), 32)
    cost = constraint_cost(collision, Condition.from_scenes([scene], b[None]))
    out = refine_trajectories(line, cost, _cfg(params, iterations=100, modes=6))
    assert torch.equal(out[:, 0], line[:, 0]) and torch.equal(out[:, -1], line[:, -1])
    assert collision.trajectories_verdict(out.numpy(), scene.capsules)[0] == -1
    corr = (out - line)[0, 1:-1]  # [T-2, 6]
    basis = sine_basis(32, 6)
    assert float(corr.abs().max()) > 1e-3  # it moved
    torch.testing.assert_close(basis @ (basis.T @ corr), corr, rtol=0, atol=1e-9)
    # waypoint-space refinement of the same line is not confined to those modes
    wp = refine_trajectories(line, cost, _cfg(params, iterations=100, modes=0))
    corr_wp = (wp - line)[0, 1:-1]
    assert float((corr_wp - basis @ (basis.T @ corr_wp)).abs().max()) > 1e-3
    # a free goal moves the last waypoint along a ramp, the start still fixed
    free = refine_trajectories(line, cost, _cfg(params, iterations=100, modes=6), False)
    assert torch.equal(free[:, 0], line[:, 0])


def test_sine_basis_is_orthonormal_and_zero_at_the_ends():
    from hatraj.learning.sine_modes import sine_basis

    basis = sine_basis(16, 5)
    assert basis.shape == (14, 5)
    torch.testing.assert_close(basis.T @ basis, torch.eye(5, dtype=basis.dtype))
    full = torch.cat([torch.zeros(1, 5, dtype=basis.dtype), basis, torch.zeros(1, 5)], 0)
    # each mode extended by its zero ends is a sine of the whole horizon
    k = torch.arange(1, 6, dtype=torch.float64)
    j = torch.arange(16, dtype=torch.float64)
    want = torch.sin(math.pi * j[:, None] * k / 15) * math.sqrt(2 / 15)
    torch.testing.assert_close(full, want)
    with pytest.raises(ValueError, match="modes"):
        sine_basis(16, 15)


def test_third_difference_cost_is_the_squared_jerk_and_its_weight_smooths(params):
    """``third_difference_cost`` vanishes on a quadratic, equals sum (jerk dt^3)^2 on a
    cubic; with ``refine.jerk_weight`` and nothing to avoid, refinement lowers it."""
    from hatraj.planner.refinement import third_difference_cost

    t = torch.linspace(0, 1, 16, dtype=torch.float64)[:, None]
    quad = (t**2).expand(16, 6)[None]
    assert float(third_difference_cost(quad)) == pytest.approx(0.0, abs=1e-20)
    h = float(t[1] - t[0])
    cubic = (t**3).expand(16, 6)[None]
    assert float(third_difference_cost(cubic)) == pytest.approx(13 * 6 * (6 * h**3) ** 2)
    rough = torch.sin(9 * math.pi * t).expand(16, 6)[None] * 0.01 + t
    cfg = _cfg(params, iterations=50, smooth_weight=0.0, jerk_weight=1.0, modes=0)
    out = refine_trajectories(rough, lambda x: 0.0 * x.sum((1, 2)), cfg)
    assert float(third_difference_cost(out)) < 0.5 * float(third_difference_cost(rough))
    assert torch.equal(out[:, 0], rough[:, 0]) and torch.equal(out[:, -1], rough[:, -1])


def test_a_deadline_inside_a_line_search_stops_at_the_next_cost_evaluation(collision, params):
    scene, a, b = _blocked_line(collision)
    qs, qg = torch.tensor(a)[None].float(), torch.tensor(b)[None].float()
    line = straight_line(qs, qg, 32)
    cost = constraint_cost(collision, Condition.from_scenes([scene], b[None]))
    evals = [0]

    def counted(x):
        evals[0] += 1
        return cost(x)

    for budget in (1, 2, 3, 5, 8):  # the deadline after this many cost evaluations
        evals[0] = 0
        out = refine_trajectories(
            line, counted, _cfg(params, iterations=100), stop=lambda b=budget: evals[0] >= b
        )
        assert evals[0] == budget  # not one evaluation more: a line search does not run on
        assert torch.equal(out[:, 0], line[:, 0]) and torch.equal(out[:, -1], line[:, -1])
        assert float(cost(out)) <= float(cost(line))  # an interrupted step is undone
        if budget == 1:  # the first step's line search interrupted: nothing has moved
            assert torch.equal(out, line)
