"""A synthetic dynamic texture: a stable linear dynamical system y_t = C x_t whose d columns of
C share one support in a wavelet basis, seen through common + innovation +-1 matrices."""

from __future__ import annotations

import numpy as np

from api_schemas.systems.cs_lds import MatricesGenerator, generate_matrices


def _observation_columns(kind, state_dim, height, width, support, rng, wavelet) -> np.ndarray:
    """(N, d): C's columns. `wavelet`: `support` shared nonzero rows of Theta in a 2-level
    wavelet basis (coarse scales more likely; a smooth C); `dct`: the same in the 2-D DCT;
    `blocks`: piecewise constant on one shared layout of random rectangles, each column its
    own values."""
    import jax.numpy as jnp

    from engine import runtime
    from engine.operators.transforms import DCT, Wavelet

    runtime.configure()  # the basis is built in float64
    n = height * width
    if kind == "blocks":
        yy, xx = np.mgrid[0:height, 0:width]
        layout = np.zeros((height, width), int)
        for label in range(1, max(2, support // 10) + 1):
            y0, x0 = rng.integers(0, height - 4), rng.integers(0, width - 4)
            hh, ww = rng.integers(4, height // 2), rng.integers(4, width // 2)
            layout[(yy >= y0) & (yy < y0 + hh) & (xx >= x0) & (xx < x0 + ww)] = label
        values = rng.standard_normal((layout.max() + 1, state_dim))
        return values[layout.ravel()]
    yy, xx = np.mgrid[0:height, 0:width]
    coarseness = 1.0 / (1.0 + np.maximum(yy / height, xx / width) * 8)  # pyramid corner first
    prob = coarseness.ravel() / coarseness.sum()
    rows = rng.choice(n, size=support, replace=False, p=prob)
    theta = np.zeros((n, state_dim))
    weights = coarseness.ravel()[rows, None] if kind == "wavelet" else 1.0
    theta[rows] = rng.standard_normal((support, state_dim)) * weights
    if kind == "wavelet":
        basis = Wavelet((state_dim, height, width), 2, wavelet, dtype=np.float64)
    elif kind == "dct":
        basis = DCT((state_dim, height, width), 2, dtype=np.float64)
    else:
        raise ValueError(f"unknown observation kind {kind!r}: wavelet, dct or blocks")
    c_images = np.asarray(basis.adjoint(jnp.asarray(theta.T.reshape(state_dim, height, width))))
    return c_images.reshape(state_dim, n).T


def dynamic_texture(
    frames: int,
    height: int,
    width: int,
    state_dim: int,
    support: int,
    rng,
    wavelet="db2",
    kind: str = "wavelet",
) -> np.ndarray:
    """(frames, H, W): y_t = C x_t, C from `kind` (_observation_columns), x_{t+1} = A x_t,
    A a damped random rotation (all modes persist)."""
    c = _observation_columns(kind, state_dim, height, width, support, rng, wavelet)
    q, _ = np.linalg.qr(rng.standard_normal((state_dim, state_dim)))
    a = 0.98 * q
    x = np.empty((state_dim, frames))
    x[:, 0] = rng.standard_normal(state_dim)
    for t in range(1, frames):
        x[:, t] = a @ x[:, t - 1] + 0.05 * rng.standard_normal(state_dim)
    video = (c @ x).T.reshape(frames, height, width)
    return 0.5 + 0.4 * video / np.max(np.abs(video))


def simulate_cs_lds(
    frames: int = 60,
    height: int = 64,
    width: int = 64,
    state_dim: int = 10,
    compression: float = 20.0,
    support: int = 150,
    common_fraction: float = 1 / 3,
    noise_rms: float = 0.0,
    seed: int = 0,
    peak: float = 255.0,
    kind: str = "wavelet",
) -> dict:
    """measurements (T, M), ground_truth (T, H, W) in units of peak, and the generator (a
    MatricesGenerator) that made the matrices; M = N / compression per frame."""
    rng = np.random.default_rng(seed)
    video = dynamic_texture(frames, height, width, state_dim, support, rng, kind=kind) * peak
    n = height * width
    m = max(2, round(n / compression))
    gen = MatricesGenerator(seed=seed + 1, common=max(1, round(m * common_fraction)))
    phi_c, phi_i = generate_matrices(gen, frames, m, (height, width))
    flat = video.reshape(frames, n)
    z = np.concatenate([flat @ phi_c.T, np.einsum("tmn,tn->tm", phi_i, flat)], axis=1)
    if noise_rms > 0:
        z = z + rng.normal(0.0, noise_rms * np.sqrt(np.mean(z**2)), z.shape)
    return {
        "measurements": z.astype(np.float32),
        "ground_truth": video.astype(np.float32),
        "generator": gen,
    }
