from engine.operators import flexible_voxels, p2c2, single_pixel, transforms
from engine.operators.base import (
    OPERATOR_REGISTRY,
    Composed,
    Diagonal,
    Identity,
    LinearOperator,
    Matrix,
    Scaled,
    Stacked,
    Summed,
    power_iteration,
    register_operator,
    stack,
)
from engine.operators.coded_exposure import CodedExposure
from engine.operators.transforms import DCT, FiniteDifference, Wavelet, daubechies_lowpass

__all__ = [
    "DCT",
    "OPERATOR_REGISTRY",
    "CodedExposure",
    "Composed",
    "Diagonal",
    "FiniteDifference",
    "Identity",
    "LinearOperator",
    "Matrix",
    "Scaled",
    "Stacked",
    "Summed",
    "Wavelet",
    "daubechies_lowpass",
    "flexible_voxels",
    "p2c2",
    "power_iteration",
    "register_operator",
    "single_pixel",
    "stack",
    "transforms",
]
