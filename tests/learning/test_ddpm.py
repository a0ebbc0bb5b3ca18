import copy
import math

import pytest
import torch

from hatraj.core.config import GuidanceConfig, ModelConfig, check_params, from_params
from hatraj.learning.condition import Condition
from hatraj.learning.datamodule import TrajectoryDataModule, collate_scenes
from hatraj.learning.ddpm import DiffusionModel, build_unet
from hatraj.learning.train import HPARAM_SECTIONS, lambda_for_variant, train_diffusion
from hatraj.sampling import constraint_cost, sample


def _module(p, dm, robot, lam):
    hp = {k: p[k] for k in HPARAM_SECTIONS}
    hp.update(horizon=dm.horizon, lambda_jerk=lam, variant="test")
    net = build_unet(from_params(ModelConfig, p["model"], "model"), dm.horizon)
    return DiffusionModel(net, dm.normalizer, robot.chain, hp)


@pytest.fixture(scope="module")
def dm(tiny_splits):
    d = TrajectoryDataModule(tiny_splits, 8, 0, 0)
    d.setup()
    return d


def test_datamodule_batches_pad_capsules_and_normalizer_is_fitted(dm):
    batch = next(iter(dm.train_dataloader()))
    assert batch["trajectory"].shape == (8, 16, 6)
    assert batch["capsules"].shape[0] == 8 and batch["capsules"].shape[2] == 7
    counts = batch["capsule_mask"].sum(1)
    assert set(counts.tolist()) <= {2, 3}
    assert torch.all(batch["capsules"][~batch["capsule_mask"]] == 0)
    x = dm.normalizer.joints(dm.train_ds.traj)
    torch.testing.assert_close(x.reshape(-1, 6).mean(0), torch.zeros(6), atol=1e-4, rtol=0)


@pytest.mark.parametrize("lam,modes,factor", [(0.0, 0, 0.5), (1e-6, 0, 0.5), (1e-5, 4, 0.75)])
def test_diffusion_loss_decreases_when_overfitting(
    tiny_train_params, dm, robot, lam, modes, factor
):
    """The total loss falls when overfitting 4 rows; with the low-mode jerk term (modes 4) it
    falls less (the rows' own low-mode curvature is part of its floor)."""
    torch.manual_seed(0)
    p = copy.deepcopy(tiny_train_params)
    p["jerk"]["modes"] = modes
    module = _module(p, dm, robot, lam)
    batch = collate_scenes([dm.train_ds[i] for i in range(4)])
    opt = torch.optim.Adam(module.net.parameters(), lr=2e-3)
    losses = []
    for _ in range(200):
        loss, info = module.loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(info["loss"])
    first, last = sum(losses[:20]) / 20, sum(losses[-20:]) / 20
    assert last < factor * first
    assert "loss_jerk" in info


def test_guided_sampling_lowers_constraint_cost(tiny_train_params, dm, robot, collision):
    torch.manual_seed(0)
    module = _module(tiny_train_params, dm, robot, 0.0)
    cond = Condition.from_batch(collate_scenes([dm.val_ds[i] for i in range(2)]))
    cost = constraint_cost(collision, cond.repeat(6))
    guide = GuidanceConfig(
        scale=2.0, power=0.0, max_grad_norm=5.0, last_steps=-1, metric="euclidean"
    )
    free = sample(module, cond, 6, generator=torch.Generator().manual_seed(3))
    guided = sample(
        module,
        cond,
        6,
        cost=cost,
        guidance=guide,
        generator=torch.Generator().manual_seed(3),
        return_chain=True,
    )
    assert free.trajectories.shape == (2, 6, 16, 6)
    c_free = cost(free.trajectories.reshape(12, 16, 6)).mean()
    c_guided = cost(guided.trajectories.reshape(12, 16, 6)).mean()
    assert c_guided < c_free
    torch.testing.assert_close(guided.trajectories[:, :, 0], cond.q_start[:, None].expand(2, 6, 6))
    lo, hi = (
        torch.as_tensor(b, dtype=torch.float32) for b in (robot.chain.lower, robot.chain.upper)
    )
    assert bool(((guided.trajectories >= lo - 1e-5) & (guided.trajectories <= hi + 1e-5)).all())
    assert guided.x0_chain.shape == (20, 2, 6, 16, 6) and guided.timesteps[0] == 19


def test_train_stage_fast_dev_run_and_reload(tiny_train_params, tiny_splits, tmp_path):
    p = copy.deepcopy(tiny_train_params)
    ckpt = tmp_path / "models/diffusion-jerk.ckpt"
    rep = train_diffusion(
        check_params(p), "jerk", tiny_splits, ckpt, tmp_path / "work", fast_dev_run=True
    )
    assert ckpt.is_file() and rep["lambda_jerk"] == p["jerk"]["lambda_jerk"]
    assert rep["train_samples"] == 24 and rep["train_samples_per_s"] > 0
    model = DiffusionModel.from_checkpoint(ckpt)
    assert model.lambda_jerk == p["jerk"]["lambda_jerk"] and model.horizon == 16
    assert torch.any(model.normalizer.joint_std != 1)  # fitted stats travel in the checkpoint
    assert lambda_for_variant(check_params(p).jerk, "nojerk") == 0.0
    with pytest.raises(ValueError, match="variant"):
        lambda_for_variant(check_params(p).jerk, "both")


def test_jerk_term_weights_each_sample_by_alpha_bar_to_the_power(tiny_train_params, dm, robot):
    """lambda * mean_b(alpha_bar_k ** p * lossJerk_b): a higher power mutes the noisy steps."""
    from hatraj.learning.ddpm import jerk_term
    from hatraj.learning.losses import jerk_loss

    batch = collate_scenes([dm.train_ds[i] for i in range(4)])
    cond = Condition.from_batch(batch)
    x0 = torch.randn(4, dm.horizon, 6)
    k = torch.tensor([0, 5, 10, 19])
    terms = {}
    for power in (1.0, 4.0):
        p = copy.deepcopy(tiny_train_params)
        p["jerk"]["alpha_bar_power"] = power
        p["jerk"]["modes"] = 0  # the raw estimate's jerk (the paper's term)
        module = _module(p, dm, robot, 1e-6)
        terms[power] = float(jerk_term(module, x0, k, cond, {}))
        q = module.normalizer.decode(x0, cond.q_start, cond.q_goal)
        per_sample = [
            float(jerk_loss(robot.chain, q[i : i + 1], module.jerk_cfg)[0]) for i in range(4)
        ]
        ab = module.sched.alpha_bar[k].double()
        want = 1e-6 * float((ab**power * torch.tensor(per_sample, dtype=torch.float64)).mean())
        assert terms[power] == pytest.approx(want, rel=1e-4)
    assert terms[4.0] < terms[1.0]


def test_jerk_term_on_low_modes_ignores_what_smoothing_removes(tiny_train_params, dm, robot):
    """jerk.modes = M: the term is lossJerk of the estimate's lowest M sine modes, so a high
    mode added to the estimate changes nothing (and gets no gradient); 0 = the raw jerk."""
    from hatraj.learning.ddpm import jerk_term
    from hatraj.learning.losses import jerk_loss
    from hatraj.learning.sine_modes import smoothing_projection

    batch = collate_scenes([dm.train_ds[i] for i in range(3)])
    cond = Condition.from_batch(batch)
    T = dm.horizon
    x0 = torch.randn(3, T, 6)
    k = torch.zeros(3, dtype=torch.long)
    p = copy.deepcopy(tiny_train_params)
    p["jerk"]["modes"] = 4
    module = _module(p, dm, robot, 1e-6)
    q = module.normalizer.decode(x0, cond.q_start, cond.q_goal)
    w = module.sched.alpha_bar[k] ** module.jerk_cfg.alpha_bar_power
    want = 1e-6 * float(jerk_loss(robot.chain, smoothing_projection(q, 4), module.jerk_cfg, w)[0])
    assert float(jerk_term(module, x0, k, cond, {})) == pytest.approx(want, rel=1e-4)
    # a high sine mode (zero at both ends) on the estimate: same term, zero gradient along it
    j = torch.arange(T, dtype=torch.float32)
    high = torch.zeros(3, T, 6)
    high[..., 2] = 0.3 * torch.sin(math.pi * 12 * j / (T - 1))[None]
    x1 = (x0 + high).requires_grad_(True)
    term = jerk_term(module, x1, k, cond, {})
    assert float(term) == pytest.approx(float(jerk_term(module, x0, k, cond, {})), rel=1e-3)
    (grad,) = torch.autograd.grad(term, x1)
    assert abs(float((grad * high).sum())) < 1e-4 * float(grad.norm() * high.norm())
    p["jerk"]["modes"] = 0
    raw = float(jerk_term(_module(p, dm, robot, 1e-6), x0 + high, k, cond, {}))
    assert raw > 10 * float(term)


def test_bf16_sampling_keeps_layout_and_ends_and_rejects_bad_precision(
    tiny_train_params, dm, robot
):
    module = _module(tiny_train_params, dm, robot, 0.0)
    cond = Condition.from_batch(collate_scenes([dm.val_ds[i] for i in range(2)]))
    a = sample(module, cond, 3, generator=torch.Generator().manual_seed(0))
    b = sample(module, cond, 3, generator=torch.Generator().manual_seed(0), precision="bf16-mixed")
    assert b.trajectories.dtype == torch.float32
    assert b.trajectories.shape == a.trajectories.shape
    assert torch.isfinite(b.trajectories).all()
    assert torch.equal(b.trajectories[:, :, 0], a.trajectories[:, :, 0])  # start bit-exact
    assert not torch.equal(a.trajectories, b.trajectories)  # the network ran in bf16
    with pytest.raises(ValueError, match="precision"):
        sample(module, cond, 1, precision="fp16")
