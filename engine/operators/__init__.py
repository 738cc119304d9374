"""Forward models as linear operators, one module per sensing family. Every module here is
imported with the package, so every operator it registers is in OPERATOR_REGISTRY (and in the
adjointness tests) without a list to keep."""

import importlib
import pkgutil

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
from engine.operators.differences import FiniteDifference
from engine.operators.transforms import DCT, Wavelet, daubechies_lowpass

for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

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
