from engine.solvers.driver import Trace, run_iterations
from engine.solvers.gap import gap_tv

__all__ = ["Trace", "gap_tv", "run_iterations"]
