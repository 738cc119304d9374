from engine.solvers.driver import Trace, run_iterations
from engine.solvers.gap import gap_denoise

__all__ = ["Trace", "gap_denoise", "run_iterations"]
