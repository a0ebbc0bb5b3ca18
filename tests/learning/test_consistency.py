import copy
import math

import pytest
import torch

from hatraj.core.config import ModelConfig, check_params, from_params
from hatraj.learning.condition import Condition
from hatraj.learning.consistency import ConsistencyModel, consistency_distillation_loss, ema_update
from hatraj.learning.datamodule import TrajectoryDataModule, collate_scenes
from hatraj.learning.ddpm import DiffusionModel, build_unet
from hatraj.learning.distill import distill_consistency
from hatraj.learning.train import HPARAM_SECTIONS, train_diffusion
from hatraj.sampling import consistency_sample, ddim_sample, sample, smoothing_projection

STEPS = (19, 13, 6, 0)  # Algorithm 2's four timesteps for the tiny K = 20 schedule


@pytest.fixture(scope="module")
def dm(tiny_splits):
    d = TrajectoryDataModule(tiny_splits, 8, 0, 0)
    d.setup()
    return d


def _hp(p, dm, lam=1e-6):
    hp = {k: p[k] for k in HPARAM_SECTIONS}
    hp.update(horizon=dm.horizon, lambda_jerk=lam, variant="test", distill=p["distill"])
    return hp


def _teacher(p, dm, robot, steps=0):
    torch.manual_seed(0)
    net = build_unet(from_params(ModelConfig, p["model"], "model"), dm.horizon)
    t = DiffusionModel(net, dm.normalizer, robot.chain, _hp(p, dm, 0.0))
    if steps:
        opt = torch.optim.Adam(t.net.parameters(), lr=2e-3)
        batch = collate_scenes([dm.train_ds[i] for i in range(len(dm.train_ds))])
        for _ in range(steps):
            loss, _ = t.loss(batch)
            opt.zero_grad()
            loss.backward()
            opt.step()
    return t


def test_only_the_student_gets_gradients(tiny_train_params, dm, robot):
    t = _teacher(tiny_train_params, dm, robot)
    m = ConsistencyModel(t.net, dm.normalizer, robot.chain, _hp(tiny_train_params, dm))
    batch = collate_scenes([dm.train_ds[i] for i in range(8)])
    loss, info = consistency_distillation_loss(m, batch)
    loss.backward()
    assert info["loss_cd"] >= 0 and "loss_jerk" in info
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in m.student.parameters())
    assert all(p.grad is None for p in m.teacher.parameters())
    assert all(p.grad is None for p in m.target.parameters())
    assert not m.teacher.training
    m.train()
    assert not m.teacher.training  # stays frozen in eval mode


def test_ema_target_moves_toward_the_student_by_the_decay():
    torch.manual_seed(0)
    target, online = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    before = copy.deepcopy(target.state_dict())
    ema_update(target, online, 0.9)
    for name, t in target.state_dict().items():
        torch.testing.assert_close(t, 0.9 * before[name] + 0.1 * online.state_dict()[name])


def test_consistency_sampler_shapes_and_errors(tiny_train_params, dm, robot):
    t = _teacher(tiny_train_params, dm, robot)
    cond = Condition.from_batch(collate_scenes([dm.val_ds[i] for i in range(2)]))
    kw = {"eps_fn": t.predict_eps, "normalizer": t.normalizer, "schedule": t.sched}
    res = consistency_sample(**kw, cond=cond, n=5, horizon=16, timesteps=STEPS, return_chain=True)
    assert res.trajectories.shape == (2, 5, 16, 6) and res.x0_chain.shape == (4, 2, 5, 16, 6)
    torch.testing.assert_close(res.trajectories[:, :, 0], cond.q_start[:, None].expand(2, 5, 6))
    # the in-sampler smoothing projection: with a network whose clean estimate is a fixed
    # rough trajectory (well inside the joint limits), the output lies in the span of 3
    # sine modes; without the projection it does not
    target = 0.3 * torch.randn(10, 16, 6, generator=torch.Generator().manual_seed(3))

    def oracle(x, k, c):
        ab = t.sched.alpha_bar[k].reshape(-1, 1, 1)
        return (x - ab.sqrt() * target) / (1 - ab).sqrt()

    def draw(modes):
        out = consistency_sample(
            eps_fn=oracle,
            normalizer=t.normalizer,
            schedule=t.sched,
            cond=cond,
            n=5,
            horizon=16,
            timesteps=STEPS,
            smooth_modes=modes,
        )
        return out.trajectories.reshape(10, 16, 6)

    sm, rough = draw(3), draw(0)
    assert sm.abs().max() < math.pi - 0.1
    torch.testing.assert_close(smoothing_projection(sm, 3), sm, rtol=0, atol=1e-5)
    assert (smoothing_projection(rough, 3) - rough).abs().max() > 1e-2
    # guidance.last_steps: the cost is evaluated only at the sampler's last M steps
    from hatraj.core.config import GuidanceConfig

    calls = []

    def cost(q):
        calls.append(1)
        return (q * q).sum((1, 2))

    for last, want in ((-1, 4), (1, 1), (2, 2)):
        calls.clear()
        g = GuidanceConfig(
            scale=0.1, power=0.0, max_grad_norm=1.0, last_steps=last, metric="euclidean"
        )
        consistency_sample(
            **kw, cond=cond, n=2, horizon=16, timesteps=STEPS, cost=cost, guidance=g
        )
        assert len(calls) == want
    with pytest.raises(ValueError, match="decreasing"):
        consistency_sample(**kw, cond=cond, n=1, horizon=16, timesteps=(0, 5))
    with pytest.raises(ValueError, match="diffusion steps"):
        consistency_sample(**kw, cond=cond, n=1, horizon=16, timesteps=(199, 0))


def test_distilled_student_matches_the_teacher_better_than_its_own_jumps(
    tiny_train_params, dm, robot
):
    p = copy.deepcopy(tiny_train_params)
    p["distill"].update(interval=2, ema_decay=0.9)
    teacher = _teacher(p, dm, robot, steps=300)
    m = ConsistencyModel(copy.deepcopy(teacher.net), dm.normalizer, robot.chain, _hp(p, dm, 0.0))
    opt = torch.optim.Adam(m.student.parameters(), lr=1e-3)
    batch = collate_scenes([dm.train_ds[i] for i in range(len(dm.train_ds))])
    torch.manual_seed(1)
    for _ in range(300):
        loss, _ = consistency_distillation_loss(m, batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        ema_update(m.target, m.student, m.cfg.ema_decay)
    cond = Condition.from_batch(collate_scenes([dm.train_ds[i] for i in range(4)]))
    n = 32
    # the teacher's full deterministic (DDIM) path from the same initial noise: what the
    # consistency function is distilled to reach in few steps
    kw = {
        "eps_fn": teacher.predict_eps,
        "normalizer": teacher.normalizer,
        "schedule": teacher.sched,
        "cond": cond,
        "n": n,
        "horizon": 16,
        "inpaint_goal": teacher.inpaint_goal,
    }
    ref = ddim_sample(**kw, generator=torch.Generator().manual_seed(5)).trajectories
    for steps in ((19,), STEPS):
        jumps = consistency_sample(
            **kw,
            timesteps=steps,
            generator=torch.Generator().manual_seed(5),
        ).trajectories
        student = sample(
            m, cond, n, generator=torch.Generator().manual_seed(5), timesteps=steps
        ).trajectories
        assert (student - ref).pow(2).mean() < (jumps - ref).pow(2).mean(), steps


def test_distill_stage_fast_dev_run_and_reload(tiny_train_params, tiny_splits, tmp_path):
    p = copy.deepcopy(tiny_train_params)
    p["distill"].update(batch_size=8, max_epochs=1)
    teacher = tmp_path / "diffusion-jerk.ckpt"
    train_diffusion(
        check_params(p), "jerk", tiny_splits, teacher, tmp_path / "w1", fast_dev_run=True
    )
    out = tmp_path / "consistency-jerk.ckpt"
    rep = distill_consistency(
        check_params(p), "jerk", teacher, tiny_splits, out, tmp_path / "w2", fast_dev_run=True
    )
    assert out.is_file() and rep["lambda_jerk"] == p["jerk"]["lambda_jerk"]
    m = ConsistencyModel.from_checkpoint(out)
    assert m.horizon == 16 and m.cfg.sample_timesteps == tuple(p["distill"]["sample_timesteps"])
    d = TrajectoryDataModule(tiny_splits, 8, 0, 0)
    d.setup()
    res = sample(m, Condition.from_batch(collate_scenes([d.val_ds[0]])), 3, timesteps=STEPS)
    assert res.trajectories.shape == (1, 3, 16, 6)
