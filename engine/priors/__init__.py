from engine.priors.base import (
    L1,
    Box,
    NonNegative,
    Prior,
    SumOfPriors,
    Support,
    soft_threshold,
)
from engine.priors.chambolle_tv import tv_denoise_per_frame
from engine.priors.total_variation import TotalVariation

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
