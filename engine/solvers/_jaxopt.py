"""The one place jaxopt is imported. It is archived upstream (still works with current JAX);
keeping it behind engine.solvers lets it be replaced without touching a system."""

import warnings

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message=".*JAXopt is no longer maintained.*")
    from jaxopt import ProximalGradient

__all__ = ["ProximalGradient"]
