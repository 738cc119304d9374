"""Pixels with no measurement filled from the ones around them: the harmonic interpolant (each
unknown pixel the mean of its four neighbours, the known pixels held), by one sparse solve
over the unknown pixels only."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.linalg import spsolve


def harmonic_fill(image: np.ndarray, known: np.ndarray) -> np.ndarray:
    """image (H, W) with its pixels where `known` is False replaced by the harmonic interpolant
    of the known ones (4-neighbours inside the frame). With no known pixel: zeros there."""
    out = np.array(image, dtype=np.float64, copy=True)
    unknown = ~known
    if not unknown.any():
        return out.astype(image.dtype)
    if not known.any():
        return np.zeros_like(image)
    h, w = image.shape
    index = np.full((h, w), -1, dtype=np.int64)
    rows_u, cols_u = np.nonzero(unknown)
    n = rows_u.size
    index[rows_u, cols_u] = np.arange(n)
    degree = np.zeros(n)
    rhs = np.zeros(n)
    rows, cols = [], []
    for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        ry, rx = rows_u + dy, cols_u + dx
        inside = (ry >= 0) & (ry < h) & (rx >= 0) & (rx < w)
        degree += inside
        me, ry, rx = np.nonzero(inside)[0], ry[inside], rx[inside]
        neighbour = index[ry, rx]
        free = neighbour >= 0
        rows.append(me[free])
        cols.append(neighbour[free])
        np.add.at(rhs, me[~free], out[ry[~free], rx[~free]])
    rows_all = np.concatenate([np.arange(n), *rows])
    cols_all = np.concatenate([np.arange(n), *cols])
    values = np.concatenate([degree, -np.ones(sum(r.size for r in rows))])
    # non-singular: the grid is connected, so every unknown region touches a known pixel
    system = coo_matrix((values, (rows_all, cols_all)), shape=(n, n)).tocsc()
    out[rows_u, cols_u] = spsolve(system, rhs)
    return out.astype(image.dtype)
