"""One module per sensing system: descriptor + arrays -> plan -> solve."""

from engine.systems import coded_exposure
from engine.systems.common import SystemOutcome

SOLVE = {"coded_exposure": coded_exposure.solve}

__all__ = ["SOLVE", "SystemOutcome"]
