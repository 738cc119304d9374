"""Solvers: each takes an operator, data and a prior and returns (x, trace)."""

from engine.solvers.driver import Trace, run_iterations
from engine.solvers.gap import gap_denoise, gap_tv
from engine.solvers.greedy import cosamp, iht, omp
from engine.solvers.least_squares import cg_normal, debias, lsqr
from engine.solvers.nnls import nnls
from engine.solvers.proximal_gradient import fista
from engine.solvers.sparse import l1_continuation
from engine.solvers.splitting import admm, admm_tv_l1, pdhg, pdhg_sweep

__all__ = [
    "Trace",
    "admm",
    "admm_tv_l1",
    "cg_normal",
    "cosamp",
    "debias",
    "fista",
    "gap_denoise",
    "gap_tv",
    "iht",
    "l1_continuation",
    "lsqr",
    "nnls",
    "omp",
    "pdhg",
    "pdhg_sweep",
    "run_iterations",
]
