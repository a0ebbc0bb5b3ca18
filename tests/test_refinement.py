import math

import numpy as np
import pytest
import torch

from hatraj.config import RefineConfig, from_params
from hatraj.data import straight_line
from hatraj.kinematics import forward_kinematics
from hatraj.metrics import joint_jerk_ms
from hatraj.refinement import refine_trajectories, second_difference_cost
from hatraj.sampling import Condition, constraint_cost
from hatraj.scene import Scene


def _cfg(params, **kw):
    section = dict(params["refine"])
    section.update(kw)
    return from_params(RefineConfig, section, "refine")


def _blocked_line(collision):
    """A straight joint line whose middle passes through an obstacle at the elbow."""
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    a, b = up.copy(), up.copy()
    a[0], b[0] = -0.8, 0.8
    top = forward_kinematics(collision.chain, up).ee_pos
    off = np.array([0.0, 0.02, -0.15])  # by the wrist, not exactly on the swept axis
    obs = np.array([[*(top + off), *(top + off + [0.0, 0.0, 0.05]), 0.03]])
    scene = Scene("blocked", a, top, np.eye(3), obs, ["pole"])
    return scene, a, b


def test_refinement_clears_collisions_and_keeps_ends_and_limits(collision, params):
    scene, a, b = _blocked_line(collision)
    qs, qg = torch.tensor(a)[None].float(), torch.tensor(b)[None].float()
    line = straight_line(qs, qg, 32)
    cost = constraint_cost(collision, Condition.from_scenes([scene], b[None]))
    cfg = _cfg(params, iterations=200, lr=0.02)
    out = refine_trajectories(line, cost, cfg)
    assert torch.equal(out[:, 0], line[:, 0]) and torch.equal(out[:, -1], line[:, -1])
    assert out.abs().max() <= math.pi
    assert float(cost(out)) < float(cost(line))
    assert collision.trajectories_verdict(line.double().numpy(), scene.capsules)[0] >= 0
    assert collision.trajectories_verdict(out.double().numpy(), scene.capsules)[0] == -1
    free = refine_trajectories(line, cost, cfg, fixed_goal=False)
    assert torch.equal(free[:, 0], line[:, 0])


def test_refinement_does_not_roughen_a_smooth_collision_free_input(collision, params):
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    t = torch.linspace(0, 1, 32)[:, None]
    q = torch.tensor(up).float() + 0.3 * torch.sin(math.pi * t) * torch.ones(6)
    scene = Scene("free", up, np.zeros(3), np.eye(3), np.zeros((0, 7)), [])
    cond = Condition.from_scenes([scene], q[-1:].double().numpy())
    cost = constraint_cost(collision, cond)
    out = refine_trajectories(q[None], cost, _cfg(params, iterations=50))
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
