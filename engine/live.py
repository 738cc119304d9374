"""What a running reconstruction lets its caller see and steer between solver chunks: the
current iterate (a live preview) and a request to finish now.

A worker installs hooks around `engine.reconstruct`; the solver driver calls `observe` after
every chunk and stops at the next chunk boundary once `finish_requested()` is true, keeping
the iterate it has. A finish is sticky for the rest of the reconstruction: later stages run
at most one chunk each, so the outputs are written from the iterate reached, within seconds.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass

import numpy as np

Observer = Callable[[Callable[[], np.ndarray], list[float]], None]


@dataclass
class LiveHooks:
    observe: Observer | None = None
    finish_requested: Callable[[], bool] | None = None
    finished: bool = False


_HOOKS: ContextVar[LiveHooks | None] = ContextVar("recon_live_hooks", default=None)


@contextmanager
def live(
    observe: Observer | None = None, finish_requested: Callable[[], bool] | None = None
) -> Iterator[LiveHooks]:
    """observe(iterate, residuals): `iterate()` gives the current iterate as numpy (call it
    only when it will be used: it copies from the device); residuals is the current solve's
    residual history so far."""
    hooks = LiveHooks(observe, finish_requested)
    token = _HOOKS.set(hooks)
    try:
        yield hooks
    finally:
        _HOOKS.reset(token)


def observe(iterate: Callable[[], np.ndarray], residuals: list[float]) -> None:
    hooks = _HOOKS.get()
    if hooks is not None and hooks.observe is not None:
        hooks.observe(iterate, residuals)


def finishing() -> bool:
    """True once a finish was asked for (and from then on, for this reconstruction)."""
    hooks = _HOOKS.get()
    if hooks is None:
        return False
    if not hooks.finished and hooks.finish_requested is not None and hooks.finish_requested():
        hooks.finished = True
    return hooks.finished


def finished_early() -> bool:
    """Whether a solver of this reconstruction stopped on a finish request (asks nothing)."""
    hooks = _HOOKS.get()
    return hooks is not None and hooks.finished
