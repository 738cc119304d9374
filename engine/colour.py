"""Colour coded exposure: a Bayer sensor behind the per-pixel shutter.

The raw mosaic y(p) = sum_t mask_t(p) x_t(p, c(p)), c(p) the colour of pixel p's filter, is a
coded exposure of 3T sub-frames whose mask for colour c is mask_t * [c(p) == c]: A A^T stays
diagonal, so GAP applies at full resolution. Each pixel measures one colour; the other two come
from the prior, which couples the colours: 3-D TV on an orthonormal opponent basis (a
luminance and two chroma channels, the chroma weighted more, since colour varies more slowly
than brightness), so an edge seen in one colour shapes all three.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

# row by row from pixel (0, 0): the 2 x 2 pattern's colours (0 R, 1 G, 2 B)
PATTERNS = {
    "RGGB": ((0, 1), (1, 2)),
    "GRBG": ((1, 0), (2, 1)),
    "GBRG": ((1, 2), (0, 1)),
    "BGGR": ((2, 1), (1, 0)),
}
# orthonormal opponent basis: rows luminance, red-blue, green-magenta
OPPONENT = np.array(
    [
        [1 / np.sqrt(3), 1 / np.sqrt(3), 1 / np.sqrt(3)],
        [1 / np.sqrt(2), 0.0, -1 / np.sqrt(2)],
        [1 / np.sqrt(6), -2 / np.sqrt(6), 1 / np.sqrt(6)],
    ]
)
CHROMA_WEIGHT_FACTOR = 2.0  # chroma TV weight / luminance TV weight (see coded_exposure_colour)


def scaled_opponent(chroma_factor: float = CHROMA_WEIGHT_FACTOR) -> np.ndarray:
    """The basis (rows the coordinates, RGB = basis^T u) whose coordinates are luminance and
    chroma_factor times each chroma: one weight on each coordinate alone is then the opponent
    penalty with the chroma weighted chroma_factor times (as tv_colour_3d weighs it)."""
    return np.diag([1.0, 1.0 / chroma_factor, 1.0 / chroma_factor]) @ OPPONENT


def colour_of_pixels(pattern: str, height: int, width: int, block: int = 1) -> np.ndarray:
    """(H, W) int: the filter colour each pixel is seen through. block > 1: a coarse sensor
    (p2c2) whose every pixel sums a block x block patch, so its filter colours the whole patch."""
    tile = np.asarray(PATTERNS[pattern])
    if block > 1:
        tile = np.repeat(np.repeat(tile, block, axis=0), block, axis=1)
    return np.tile(tile, (height // tile.shape[0], width // tile.shape[1]))


def colour_mask(mask: np.ndarray, pattern: str, block: int = 1) -> np.ndarray:
    """(T, H, W) shutter code -> (3T, H, W): sub-frame t, colour c at index 3t + c."""
    t, h, w = mask.shape
    colours = colour_of_pixels(pattern, h, w, block)
    planes = np.stack([(colours == c) for c in range(3)], axis=0).astype(mask.dtype)
    return (mask[:, None] * planes[None]).reshape(3 * t, h, w)


def tv_colour_3d(x: jax.Array, weight: jax.Array, inner: int, frames: int) -> jax.Array:
    """x (..., 3T, H, W) laid out as (sub-frame, colour): 3-D TV over each snapshot's (T, H, W)
    block per opponent channel, the chroma with CHROMA_WEIGHT_FACTOR times the weight; a pixel's
    missing colours are drawn from its neighbours in space and in the sub-frames around it."""
    from engine.priors.total_variation import TotalVariation

    shape = x.shape
    rgb = x.reshape(-1, frames, 3, *shape[-2:])
    basis = jnp.asarray(OPPONENT, x.dtype)
    opp = jnp.einsum("oc,ktchw->kothw", basis, rgb)
    lum = TotalVariation(weight, ndim=3, iterations=inner).prox(opp[:, :1], 1.0)
    chroma = TotalVariation(weight * CHROMA_WEIGHT_FACTOR, ndim=3, iterations=inner).prox(
        opp[:, 1:], 1.0
    )
    opp = jnp.concatenate([lum, chroma], axis=1)
    return jnp.einsum("oc,kothw->ktchw", basis, opp).reshape(shape)


def bilinear_demosaic(mosaic: np.ndarray, pattern: str) -> np.ndarray:
    """(..., H, W) raw frames -> (..., H, W, 3) by bilinear interpolation of each colour's
    samples (the classic kernels; borders mirrored)."""
    from scipy.ndimage import convolve

    h, w = mosaic.shape[-2:]
    colours = colour_of_pixels(pattern, h, w)
    green = np.array([[0, 1, 0], [1, 4, 1], [0, 1, 0]]) / 4.0
    red_blue = np.array([[1, 2, 1], [2, 4, 2], [1, 2, 1]]) / 4.0
    frames = mosaic.reshape(-1, h, w)
    out = np.empty((*frames.shape, 3))
    for c in range(3):
        kernel = green if c == 1 else red_blue
        sampled = np.where(colours == c, frames, 0.0)
        for i, frame in enumerate(sampled):
            out[i, ..., c] = convolve(frame, kernel, mode="mirror")
    return out.reshape(*mosaic.shape, 3)


def block_demosaic(mosaic: np.ndarray, pattern: str, block: int) -> np.ndarray:
    """(T, H, W) frames whose every block x block patch holds its coarse pixel's colour ->
    (T, H, W, 3): each colour's missing patches filled by normalised convolution with a tent
    two patches wide (at block 1, bilinear demosaicking)."""
    from scipy.ndimage import convolve1d

    h, w = mosaic.shape[-2:]
    colours = colour_of_pixels(pattern, h, w, block)
    reach = 2 * block
    tent = 1.0 - np.abs(np.arange(-reach + 1, reach)) / reach

    def smooth(a: np.ndarray) -> np.ndarray:
        return convolve1d(convolve1d(a, tent, axis=-1, mode="mirror"), tent, axis=-2, mode="mirror")

    out = np.empty((*mosaic.shape, 3))
    for c in range(3):
        known = colours == c
        filled = smooth(np.where(known, mosaic, 0.0)) / smooth(known.astype(np.float64))
        out[..., c] = np.where(known, mosaic, filled)
    return out
