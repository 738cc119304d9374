"""Every solver on compressed sensing of a k-sparse vector: Gaussian A (m x n), n = 1024,
m/n from 1/8 to 1/2, k from 1% to 10% of n, noiseless. Time (after compile) and relative error.

    .venv/bin/python -m bench cs_sparse [--quick]
"""

from __future__ import annotations

import math
import time

import jax
import numpy as np

from bench.report import plot_time_vs_error, write_table

N = 1024
M_FRACTIONS = (1 / 8, 1 / 4, 3 / 8, 1 / 2)
K_FRACTIONS = (0.01, 0.025, 0.05, 0.10)


def problem(m: int, k: int, seed: int, nonnegative: bool = False):
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((m, N)) / np.sqrt(m)
    x = np.zeros(N)
    idx = rng.choice(N, k, replace=False)
    signs = np.ones(k) if nonnegative else rng.choice([-1.0, 1.0], k)
    x[idx] = signs * (1.0 + rng.random(k))
    return a, x, a @ x


def _timed(fn):
    """Run twice; the second call is timed (jit caches warm) unless the solver reports its own
    post-compile solve time in a trace."""
    fn()
    t0 = time.perf_counter()
    x, trace = fn()
    jax.block_until_ready(x)
    wall = time.perf_counter() - t0
    seconds = trace.solve_s if hasattr(trace, "solve_s") else wall
    iterations = trace.iterations if hasattr(trace, "iterations") else int(trace)
    return np.asarray(x), seconds, iterations


def solvers(a, y, k):
    from engine.operators import Matrix
    from engine.solvers import cosamp, iht, l1_continuation, lsqr, omp

    op = Matrix(a)

    return {
        "omp": lambda: omp(a, y, sparsity=k),
        "cosamp": lambda: cosamp(a, y, sparsity=k),
        "iht": lambda: iht(a, y, sparsity=k),
        "fista (L1 continuation + debias)": lambda: l1_continuation(op, y),
        "admm (L1 continuation + debias)": lambda: l1_continuation(op, y, solver="admm"),
        "pdhg (L1 continuation + debias)": lambda: l1_continuation(
            op, y, solver="pdhg", iterations_per_stage=600
        ),
        "lsqr (min-norm LS, no prior)": lambda: lsqr(op, y, max_iter=500, tol=1e-12),
    }


def main(quick: bool = False) -> int:
    from engine import runtime
    from engine.operators import Matrix
    from engine.solvers import nnls

    runtime.configure()
    rows = []
    m_fracs = M_FRACTIONS[1::2] if quick else M_FRACTIONS
    k_fracs = K_FRACTIONS[:2] if quick else K_FRACTIONS
    for mf in m_fracs:
        for kf in k_fracs:
            m, k = int(N * mf), max(1, round(N * kf))
            enough = m >= 4 * k * math.log(N / k)
            a, x, y = problem(m, k, seed=m * 1000 + k)
            runs = solvers(a, y, k)
            a_pos, x_pos, y_pos = problem(m, k, seed=m * 1000 + k + 1, nonnegative=True)
            runs["nnls (nonnegative x)"] = lambda a_pos=a_pos, y_pos=y_pos: nnls(
                Matrix(a_pos), y_pos, max_iter=3000, tol=1e-12
            )
            for name, fn in runs.items():
                truth = x_pos if name.startswith("nnls") else x
                found, seconds, iterations = _timed(fn)
                err = float(np.linalg.norm(found - truth) / np.linalg.norm(truth))
                rows.append(
                    {
                        "solver": name,
                        "m": m,
                        "k": k,
                        "m>=4k log(n/k)": enough,
                        "iterations": iterations,
                        "seconds": seconds,
                        "rel_error": err,
                    }
                )
                print(rows[-1], flush=True)
    must = [
        r
        for r in rows
        if r["m>=4k log(n/k)"] and r["solver"].split()[0] in ("omp", "cosamp", "fista")
    ]
    failures = [r for r in must if r["rel_error"] >= 1e-3]
    notes = [
        f"n = {N}, Gaussian A / sqrt(m), noiseless, entries of x in +-[1, 2]; float64; one problem "
        "per cell; seconds are after compile (second run of a jit function, or the solver's own "
        "post-compile solve time).",
        f"Requirement (noiseless, m >= 4 k log(n/k)): OMP, CoSaMP, FISTA below 1e-3 relative "
        f"error: {len(must) - len(failures)} of {len(must)} cells pass"
        + (
            ""
            if not failures
            else f"; failing: {[(r['solver'], r['m'], r['k']) for r in failures]}"
        ),
        "IHT, OMP and CoSaMP are given the true k; the L1 solvers are not.",
        "GAP is not in this table: it needs A A^T inverted each iteration, which the engine does "
        "only where A A^T is diagonal (coded exposure).",
    ]
    write_table("cs_sparse", rows, "Compressed sensing of a k-sparse vector: every solver", notes)
    plot_time_vs_error(
        "cs_sparse",
        rows,
        "solver",
        "seconds",
        "rel_error",
        "k-sparse recovery, n = 1024: time against relative error",
    )
    print("\n".join(notes))
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
