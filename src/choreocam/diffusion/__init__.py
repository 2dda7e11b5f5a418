"""Generic diffusion maths: noise schedules, parameterizations, samplers, guidance and the sampling loop.

It knows nothing of dance, cameras or files (ARCHITECTURE.md 5.2): tensors in, tensors out. The denoiser
protocol that models implement is documented in :mod:`choreocam.diffusion.loop`.
"""

from choreocam.diffusion.guidance import (
    Branch,
    ClassifierFreeGuidance,
    KnownSamples,
    SeparatedGuidance,
    WindowOverlap,
    classifier_free_guidance,
    condition_keep_masks,
    guidance_weight,
    separated_guidance,
    tile_batch,
)
from choreocam.diffusion.loop import Denoiser, FunctionDenoiser, StepInfo, sample
from choreocam.diffusion.parameterization import split_prediction, training_target
from choreocam.diffusion.samplers import DDIMSampler, DDPMSampler, DiffusersSampler, StepOutput, timestep_grid
from choreocam.diffusion.schedules import NoiseSchedule

__all__ = [
    "Branch",
    "ClassifierFreeGuidance",
    "DDIMSampler",
    "DDPMSampler",
    "Denoiser",
    "DiffusersSampler",
    "FunctionDenoiser",
    "KnownSamples",
    "NoiseSchedule",
    "SeparatedGuidance",
    "StepInfo",
    "StepOutput",
    "WindowOverlap",
    "classifier_free_guidance",
    "condition_keep_masks",
    "guidance_weight",
    "sample",
    "separated_guidance",
    "split_prediction",
    "tile_batch",
    "timestep_grid",
    "training_target",
]
