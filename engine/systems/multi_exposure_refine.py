"""multi_exposure: the TV result refined with the non-local low-rank prior, where leaving each
frame out says that it predicts better.

TV is the right prior for piecewise-constant scenes, not for photographs, whose texture it
flattens. The refinement is half-quadratic splitting from the TV result: the data step exact
in Fourier (x = (H^T y + mu z) / (G + mu), mu = sigma^2 / s^2), the prior step one pass of
the non-local low-rank shrinkage (engine.priors.nonlocal_lowrank, patches grouped within the
image) at level s, s falling from START to END times the frames' noise over ROUNDS rounds of
ITERATIONS, the groups matched again every round. It gains on photographs and loses on shapes
and smooth fields (zoo seed 100: +0.4 to +1.3 dB on five photographs, -0.1 to -1.5 on five
shapes and a smooth member, +0.5 on one shape), so it is a candidate: each frame is left out
in turn, the TV fit to the others (at the chosen weight) and its refinement predict the frame
left out, and the refinement stands only if its squared misses are lower beyond the paired
differences' noise (engine.auto.holdout.SIGNIFICANCE_SE standard errors).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from engine import deblur
from engine.auto.holdout import SIGNIFICANCE_SE, paired_z
from engine.operators.multi_exposure import blur
from engine.priors.nonlocal_lowrank import NonlocalConfig, block_match, coverage, lowrank_denoise
from engine.systems.multi_exposure_folds import left_out_fits, left_out_misses

# patches of 6 within +-8 px, every 3 px, 16 a group: a single image's groups (not tuned)
CONFIG = NonlocalConfig(patch=6, stride=3, radius=8, frames_apart=0, group=16)
# the schedule in units of the frames' noise: from {3 -> 0.7, 1.5 -> 0.5} x sigma and an
# absolute 0.06 -> 0.01, on four members of zoo seed 100 (three photographs, one shape)
START, END, ROUNDS, ITERATIONS = 3.0, 0.7, 4, 3

_denoise = jax.jit(lowrank_denoise, static_argnames="config")


def refine(frames, otf, x, sigma: float, inside: int = 0) -> jax.Array:
    """Half-quadratic splitting with the non-local prior from x (all padded, weighted). With
    `inside`, the outer `inside` px of the padded frames are not data: each data step takes
    them from the current x blurred (the recorded pixels alone are fitted)."""
    gram = deblur.gram(otf)
    recorded = None if not inside else deblur.inside_mask(frames.shape[1:], inside, frames.dtype)
    back = deblur.back_projection(frames, otf) if recorded is None else None  # else every step
    for level in np.geomspace(START * sigma, END * sigma, ROUNDS):
        groups = block_match(x[None], CONFIG)
        count = coverage(x[None], groups, CONFIG.patch)
        mu = sigma**2 / level**2
        for _ in range(ITERATIONS):
            z = _denoise(x[None], groups, count, jnp.asarray(level, x.dtype), CONFIG)[0]
            if recorded is not None:
                filled = recorded * frames + (1 - recorded) * blur(x.astype(frames.dtype), otf)
                back = deblur.back_projection(filled, otf)
            x = jnp.real(jnp.fft.ifft2((back + mu * jnp.fft.fft2(z)) / (gram + mu)))
    return x.astype(frames.dtype)


def refinement_helps(frames, otf, border: int, fit, weight: float, sigma: float):
    """(refine?, z of the paired difference, why): each frame left out in turn, the TV fit to
    the others and its refinement predict it, `border` px inside the padded frames' edge."""
    if frames.shape[0] < 2:
        return False, None, "one frame leaves none out to compare by: TV as it is"
    plain_sq, refined_sq = [], []
    for j, data, transfer, plain in left_out_fits(frames, otf, fit, weight):
        refined = refine(data, transfer, plain, sigma)
        plain_sq.append(left_out_misses(plain, frames, otf, j, border).ravel())
        refined_sq.append(left_out_misses(refined, frames, otf, j, border).ravel())
    plain_sq, refined_sq = np.concatenate(plain_sq), np.concatenate(refined_sq)
    if not (np.isfinite(plain_sq).all() and np.isfinite(refined_sq).all()):
        return False, None, "a left-out refinement was not finite: TV as it is"
    z = paired_z(refined_sq, plain_sq)
    helps = z < -SIGNIFICANCE_SE
    verdict = "refined" if helps else "TV as it is"
    return (
        helps,
        z,
        (
            "each frame left out: the refinement's squared misses minus TV's, paired pixel by "
            f"pixel, z = {z:+.2f} (refined below -{SIGNIFICANCE_SE:g}): {verdict}"
        ),
    )
