"""One module per sensing system: descriptor + arrays -> plan -> solve."""

from engine.systems import (
    coded_exposure,
    coded_strobing,
    cs_lds,
    flexible_voxels,
    multi_exposure,
    p2c2,
    single_pixel,
    structured_light,
)
from engine.systems.common import SystemOutcome

SOLVE = {
    "coded_exposure": coded_exposure.solve,
    "flexible_voxels": flexible_voxels.solve,
    "p2c2": p2c2.solve,
    "coded_strobing": coded_strobing.solve,
    "multi_exposure": multi_exposure.solve,
    "cs_lds": cs_lds.solve,
    "single_pixel": single_pixel.solve,
    "structured_light": structured_light.solve,
}

__all__ = ["SOLVE", "SystemOutcome"]
