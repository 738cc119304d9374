"""Harmonic models of periodic signals seen through a coded shutter (coded strobing).

A pixel's slot series x_j, at slot centres t_j = (j + 1/2) dt, is a real sum of harmonics of
one fundamental f0: x_j = a_0 + sum_h a_h cos(2 pi h f0 t_j) + b_h sin(2 pi h f0 t_j). The
dictionary is built for any f0, not only DFT-grid frequencies. Frame i sees
y_i = sum over its L slots of code_j x_j, so the measurement matrix is (code-weighted frame
sums) x (dictionary), M x (2Q + 1), the same for every pixel: all pixels are fitted at once.

All in numpy: the arrays are small, and their shapes follow what each capture holds (the
harmonics kept, the period's length in slots), so eager JAX compiled 30-44 small ops for every
capture, most of a coded-strobing job's time in a warm worker.
"""

from __future__ import annotations

import numpy as np


def dictionary(f0, harmonics: int, slots: int, slot_seconds: float, dtype):
    """(slots, 1 + 2*harmonics): DC, then cos and sin of each harmonic, in that order, in dtype.

    The phases alone are computed in float64 and reduced to one cycle before the cos and sin:
    a harmonic near the slots' Nyquist rate runs through slots / 2 cycles, and float32 would
    lose 2 pi (slots / 2) 2^-24 rad of phase (0.01 rad at 16 000 slots, growing with the
    capture); everything after (frame sums, least squares, the period search) is in dtype."""
    f = np.float64(f0) * slot_seconds  # cycles per slot
    n = np.arange(slots, dtype=np.float64) + 0.5
    h = np.arange(1, harmonics + 1, dtype=np.float64)
    cycles = f * n[:, None] * h[None, :]
    phase = 2 * np.pi * (cycles - np.floor(cycles))
    waves = np.concatenate([np.cos(phase), np.sin(phase)], axis=1).astype(dtype)
    return np.concatenate([np.ones((slots, 1), dtype), waves], axis=1)


def frame_sums(code: np.ndarray, columns: np.ndarray, slots_per_frame: int) -> np.ndarray:
    """Each frame's code-weighted sum of the rows of `columns` (N, p) -> (M, p)."""
    n, p = columns.shape
    weighted = columns * code[:, None]
    return weighted.reshape(n // slots_per_frame, slots_per_frame, p).sum(axis=1)


def columns_of(harmonic_set: np.ndarray, harmonics: int) -> np.ndarray:
    """Dictionary columns of the kept harmonics (0 = DC, h = the pair cos h, sin h)."""
    cols = []
    for h in harmonic_set:
        cols += [0] if h == 0 else [h, harmonics + h]
    return np.asarray(cols, int)


RESIDUAL_CHUNK = 128


def residuals(
    frequencies: np.ndarray,
    code: np.ndarray,
    y_basis: np.ndarray,
    harmonics: int,
    slots_per_frame: int,
    slot_seconds: float,
) -> np.ndarray:
    """Sum over pixels of the least-squares residual of the harmonic model, per candidate f0.

    y_basis (M, r) spans the measurements with their energy (U S of Y's SVD), so
    ||Y - P Y||^2 = ||Y||^2 - ||Q^T y_basis||^2 without touching every pixel. In float64
    numpy: its batched QR of thousands of small matrices is 30x faster here than XLA's CPU one,
    and this is the whole cost of the search."""
    code = np.asarray(code, np.float64)
    y_basis = np.asarray(y_basis, np.float64)
    slots = code.shape[0]
    frames = slots // slots_per_frame
    t = (np.arange(slots) + 0.5) * slot_seconds
    h = np.arange(1, harmonics + 1)
    weights = code.reshape(frames, slots_per_frame)
    total = float(np.sum(y_basis**2))
    out = np.empty(len(frequencies))
    for start in range(0, len(frequencies), RESIDUAL_CHUNK):
        f = np.asarray(frequencies[start : start + RESIDUAL_CHUNK], np.float64)
        phase = (2 * np.pi * f[:, None, None] * t[None, :, None] * h[None, None, :]).reshape(
            len(f), frames, slots_per_frame, harmonics
        )
        cos = np.einsum("cmlh,ml->cmh", np.cos(phase), weights)
        sin = np.einsum("cmlh,ml->cmh", np.sin(phase), weights)
        dc = np.broadcast_to(weights.sum(axis=1)[None, :, None], (len(f), frames, 1))
        q, _ = np.linalg.qr(np.concatenate([dc, cos, sin], axis=2))
        out[start : start + len(f)] = total - np.sum((np.swapaxes(q, 1, 2) @ y_basis) ** 2, (1, 2))
    return out


def fit(
    f0: float,
    code: np.ndarray,
    y: np.ndarray,
    harmonics: int,
    slots_per_frame: int,
    slot_seconds: float,
    keep: np.ndarray | None = None,
):
    """Least-squares coefficients (p, P) of the kept harmonics (all when keep is None) for
    measurements y (M, P), and the dictionary columns they belong to."""
    dtype = y.dtype
    d = dictionary(f0, harmonics, code.shape[0], slot_seconds, dtype)
    cols = np.arange(1 + 2 * harmonics) if keep is None else columns_of(np.asarray(keep), harmonics)
    a = frame_sums(code, d[:, cols], slots_per_frame)
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    return coef, cols, a
