"""One module per sensing system: descriptor + arrays -> plan -> solve."""

from engine.systems import coded_exposure, flexible_voxels
from engine.systems.common import SystemOutcome

SOLVE = {
    "coded_exposure": coded_exposure.solve,
    "flexible_voxels": flexible_voxels.solve,
}

__all__ = ["SOLVE", "SystemOutcome"]
