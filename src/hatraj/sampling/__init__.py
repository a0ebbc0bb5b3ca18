"""Sampling layer: one loop (:func:`sample_loop`) with a step object per method (DDPM,
DDIM, consistency), guidance and projections as hooks. Shapes: ``[batch, horizon, dof]``."""

from hatraj.sampling.guidance import (
    ConstraintCost,
    CostFn,
    Guide,
    constraint_cost,
    guidance_eta,
    guide_step,
)
from hatraj.sampling.loop import (
    SampleResult,
    consistency_sample,
    ddim_sample,
    ddpm_sample,
    sample,
    sample_loop,
)
from hatraj.sampling.projections import TrajectorySpace, smoothing_projection
from hatraj.sampling.steps import ConsistencyStep, DDIMStep, DDPMStep, SamplerStep

__all__ = [
    "ConsistencyStep",
    "ConstraintCost",
    "CostFn",
    "DDIMStep",
    "DDPMStep",
    "Guide",
    "SampleResult",
    "SamplerStep",
    "TrajectorySpace",
    "consistency_sample",
    "constraint_cost",
    "ddim_sample",
    "ddpm_sample",
    "guidance_eta",
    "guide_step",
    "sample",
    "sample_loop",
    "smoothing_projection",
]
