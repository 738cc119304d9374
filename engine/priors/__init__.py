from engine.priors.base import (
    L1,
    Box,
    NonNegative,
    Prior,
    SumOfPriors,
    Support,
    soft_threshold,
)
from engine.priors.total_variation import TotalVariation
from engine.priors.tv import tv_denoise_per_frame

__all__ = [
    "L1",
    "Box",
    "NonNegative",
    "Prior",
    "SumOfPriors",
    "Support",
    "TotalVariation",
    "soft_threshold",
    "tv_denoise_per_frame",
]
