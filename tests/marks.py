"""`slow`: a larger sample, or the second precision, of a property the default run checks on
a smaller one. `make test` leaves them out to stay near the guide's 15 minutes on 2 cores;
`make test-slow` runs them, and .ci/run runs both."""

from __future__ import annotations

import pytest

slow = pytest.mark.slow

# float32 in the default run, float64 (the same assertions) in the slow one
PRECISIONS_FLOAT64_SLOW = ["float32", pytest.param("float64", marks=slow)]
