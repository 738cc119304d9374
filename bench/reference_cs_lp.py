"""The seed's CS-Both program for one ray as a linear program (scipy.optimize.linprog, HiGHS):
min sum(x) + sum|D x| s.t. A x = b, x >= 0, with t >= |D x| as extra variables. The
benchmark's baseline and the test that our ADMM reaches the same optimum."""

from __future__ import annotations

import numpy as np


def cs_both_lp(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    from scipy.optimize import linprog

    m, d = a.shape
    diff = np.diff(np.eye(d), axis=0)
    result = linprog(
        np.r_[np.ones(d), np.ones(d - 1)],
        A_ub=np.block([[diff, -np.eye(d - 1)], [-diff, -np.eye(d - 1)]]),
        b_ub=np.zeros(2 * (d - 1)),
        A_eq=np.c_[a, np.zeros((m, d - 1))],
        b_eq=b,
        bounds=[(0, None)] * d + [(None, None)] * (d - 1),
        method="highs",
    )
    return result.x[:d]
