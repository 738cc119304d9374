"""The measurement noise of a coded snapshot, from the capture alone (`noise_sigma: estimate`).

A coded image is all texture (the code's), so the usual wavelet-MAD estimate reads the code as
noise. Instead each small window of pixels is fitted by the one model the code allows there,
y(p) = sum_t mask_t(p) (a_t + q(p)), one value a_t per sub-frame for the whole window and a
quadratic trend q common to the sub-frames (the scene smooth there): the least-squares residual
per degree of freedom is the noise variance plus what the scene's own texture and motion leave.
A low quantile over windows keeps those where the scene is smooth; the chi-square quantile
makes it unbiased there, and anywhere else it can only be too high.
"""

from __future__ import annotations

import numpy as np

# of the windows' residual variances: the smoothest tenth (from 0.5, 0.25, 0.1 on zoo seed 51;
# checked on seed 61)
WINDOW_QUANTILE = 0.1
WINDOWS_PER_SIDE_MAX = 64  # at most 64 x 64 windows are fitted (a fixed cost on large frames)


SPATIAL_TERMS = 5  # a common quadratic trend (y, x, y^2, x^2, xy) shared by the sub-frames


def window_side(frames: int) -> int:
    """Enough pixels per window for the fit, with 3 equations per unknown."""
    return max(5, int(np.ceil(np.sqrt(3 * (frames + SPATIAL_TERMS)))))


def _spatial_terms(code_sum: np.ndarray, side: int) -> np.ndarray:
    """(windows, pixels, 5): the scene's common quadratic trend in a window, as seen through
    each pixel's code sum (x_t(p) = a_t + trend(p) gives y(p) = sum_t m_t a_t + c(p) trend(p))."""
    yy, xx = np.mgrid[0:side, 0:side].reshape(2, -1) / side - 0.5
    basis = np.stack([yy, xx, yy**2, xx**2, yy * xx], axis=1)  # (pixels, 5)
    return code_sum[..., None] * basis[None]


def estimate_coded_noise(
    meas: np.ndarray, mask: np.ndarray, linear: np.ndarray
) -> tuple[float, str]:
    """sigma of the noise in meas (K, H, W) under mask (T, H, W), in meas's units; only the
    linear (not clipped, not bad) measurements are used. Returns (sigma, how)."""
    frames, h, w = mask.shape
    side = window_side(frames)
    rows, cols = h // side, w // side
    if rows * cols < 4:
        raise ValueError("frame too small to estimate the noise")
    step_r = max(1, rows // WINDOWS_PER_SIDE_MAX)
    step_c = max(1, cols // WINDOWS_PER_SIDE_MAX)
    variances = []
    for k in range(meas.shape[0]):
        y = meas[k, : rows * side, : cols * side].astype(np.float64)
        m = mask[:, : rows * side, : cols * side].astype(np.float64)
        ok = linear[k, : rows * side, : cols * side]
        # (windows, pixels) and (windows, pixels, frames)
        yw = y.reshape(rows, side, cols, side).transpose(0, 2, 1, 3)[::step_r, ::step_c]
        mw = m.reshape(frames, rows, side, cols, side).transpose(1, 3, 2, 4, 0)[::step_r, ::step_c]
        okw = ok.reshape(rows, side, cols, side).transpose(0, 2, 1, 3)[::step_r, ::step_c]
        yw = yw.reshape(-1, side * side)
        mw = mw.reshape(-1, side * side, frames)
        mw = np.concatenate([mw, _spatial_terms(mw.sum(axis=2), side)], axis=2)
        okw = okw.reshape(-1, side * side)
        full = okw.all(axis=1)
        yw, mw = yw[full], mw[full]
        if len(yw) == 0:
            continue
        # least squares per window through the normal equations (T x T, tiny ridge for a code
        # that leaves a sub-frame unseen in a window)
        gram = np.einsum("npt,nps->nts", mw, mw) + 1e-9 * np.eye(mw.shape[2])
        rhs = np.einsum("npt,np->nt", mw, yw)
        coef = np.linalg.solve(gram, rhs[..., None])[..., 0]
        resid = yw - np.einsum("npt,nt->np", mw, coef)
        rank = np.linalg.matrix_rank(mw)
        dof = side * side - rank
        good = dof > 0
        variances.append((resid[good] ** 2).sum(axis=1) / dof[good])
    if not variances or sum(len(v) for v in variances) < 4:
        raise ValueError("too few usable windows to estimate the noise")
    v = np.concatenate(variances)
    dof = side * side - frames - SPATIAL_TERMS
    from scipy.stats import chi2

    chi_quantile = float(chi2.ppf(WINDOW_QUANTILE, dof) / dof)  # that quantile of chi^2_dof / dof
    sigma = float(np.sqrt(np.quantile(v, WINDOW_QUANTILE) / chi_quantile))
    how = (
        f"estimate: in each {side}x{side} window the measurements fitted as sum_t mask_t a_t "
        "(one value per sub-frame) plus a quadratic trend common to the sub-frames; sigma = "
        f"sqrt(lowest-tenth residual variance / {chi_quantile:.3f}) over {len(v)} windows (the "
        "smoother windows; texture and motion can only raise it)"
    )
    return sigma, how
