"""Runs inside SCICO's own environment (bench/scico_peer.py builds it; SCICO pins an older
JAX than ours): TV-regularised ADMM on coded-exposure snapshots handed over as files.

    python scico_runner.py IN.npz OUT.npz

IN holds `meas` (K, H, W) on a [0, 1] scale, `mask` (T, H, W) and the settings `lam`, `rho`,
`maxiter`, `cg_maxiter`; OUT gets `x` (K*T, H, W) and `seconds` per snapshot after
compilation (a two-iteration solve on the same shapes compiles first).
"""

import sys
import time

import numpy as np
from scico import functional, linop, loss
from scico.optimize.admm import ADMM, LinearSubproblemSolver


def solve(meas, mask, lam: float, rho: float, maxiter: int, cg_maxiter: int):
    """argmin_x 1/2 ||sum_t mask_t x_t - y||^2 + lam TV_iso(x) (per frame), x >= 0, by ADMM
    with a CG x-step: SCICO's own total-variation recipe (its deconvolution examples)."""
    shape = mask.shape
    forward = linop.Sum(input_shape=shape, axis=0) @ linop.Diagonal(mask)
    data = loss.SquaredL2Loss(y=meas, A=forward)
    gradient = linop.FiniteDifference(input_shape=shape, axes=(1, 2), append=0)
    code_sum = np.where(mask.sum(0) > 0, mask.sum(0), 1.0)
    solver = ADMM(
        f=data,
        g_list=[lam * functional.L21Norm(), functional.NonNegativeIndicator()],
        C_list=[gradient, linop.Identity(shape)],
        rho_list=[rho, rho],
        x0=forward.T @ (meas / code_sum),
        maxiter=maxiter,
        subproblem_solver=LinearSubproblemSolver(cg_kwargs={"tol": 1e-4, "maxiter": cg_maxiter}),
    )
    return solver.solve()


def main(source: str, target: str) -> None:
    given = np.load(source)
    meas, mask = given["meas"].astype(np.float32), given["mask"].astype(np.float32)
    settings = {k: given[k].item() for k in ("lam", "rho", "maxiter", "cg_maxiter")}
    solve(meas[0], mask, **{**settings, "maxiter": 2}).block_until_ready()  # compile
    frames, seconds = [], []
    for y in meas:
        t0 = time.perf_counter()
        x = np.asarray(solve(y, mask, **settings).block_until_ready())
        seconds.append(time.perf_counter() - t0)
        frames.append(x)
    np.savez(target, x=np.concatenate(frames), seconds=np.asarray(seconds))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
