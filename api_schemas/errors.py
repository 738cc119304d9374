"""The one error type for input a caller must fix.

Raised by the readers, the contract checks and the engine alike, so the service, the CLI and a
worker all tell the caller the same sentence.
"""


class InputProblem(ValueError):
    """Input that cannot be reconstructed as given; `detail` says what is wrong and what to do."""

    def __init__(self, detail: str, role: str | None = None) -> None:
        super().__init__(detail)
        self.detail = detail
        self.role = role
