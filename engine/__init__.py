"""The reconstruction engine: arrays + descriptor in, arrays + report out. Pure JAX, no I/O."""

from engine.errors import SolverDiverged
from engine.reconstruct import Result, reconstruct

__all__ = ["Result", "SolverDiverged", "reconstruct"]
