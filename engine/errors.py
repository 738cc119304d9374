"""Failures the engine reports instead of returning a bad array."""


class SolverDiverged(RuntimeError):
    """A non-finite value appeared; the engine stopped rather than return it."""

    def __init__(self, stage: str, iteration: int) -> None:
        super().__init__(
            f"the {stage} stage produced NaN or Inf at iteration {iteration}; the engine stopped "
            "and returned nothing. Lower the regularisation weight or check the codes for "
            "extreme values."
        )
        self.stage = stage
        self.iteration = iteration
