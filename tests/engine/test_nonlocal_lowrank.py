"""The non-local low-rank patch prior: block matching and group shrinkage."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from engine import runtime
from engine.priors.nonlocal_lowrank import (
    NonlocalConfig,
    block_match,
    coverage,
    lowrank_denoise,
    patch_grid,
    shrink_groups,
)

runtime.configure()

CONFIG = NonlocalConfig(patch=8, stride=6, radius=6, frames_apart=1, group=16)


def _texture(shape, seed=0) -> np.ndarray:
    from scipy.ndimage import gaussian_filter

    return gaussian_filter(np.random.default_rng(seed).random(shape), 1.5)


def test_patch_grid_covers_the_frame() -> None:
    grid = patch_grid(50, 8, 6)
    assert grid[0] == 0 and grid[-1] == 42
    assert np.all(np.diff(grid) <= 6)
    with pytest.raises(ValueError, match="smaller than"):
        patch_grid(5, 8, 6)


def test_block_match_finds_the_reference_and_the_motion() -> None:
    # frame 1 is frame 0 moved by (+2, -3) px: a patch's best match one frame on is there
    base = _texture((80, 80))
    video = np.stack([base[10:58, 10:58], base[8:56, 13:61]])
    groups = np.asarray(block_match(jnp.asarray(video, jnp.float32), CONFIG))
    grid = patch_grid(48, 8, 6)
    assert groups.shape == (2 * len(grid) ** 2, 16, 3)
    ref = np.stack(np.meshgrid([0, 1], grid, grid, indexing="ij"), -1).reshape(-1, 3)
    np.testing.assert_array_equal(groups[:, 0], ref)  # itself first, at distance 0
    assert groups[..., 0].min() >= 0 and groups[..., 0].max() <= 1
    assert groups[..., 1:].min() >= 0 and groups[..., 1:].max() <= 40
    # interior references of frame 0: their nearest patch in frame 1 sits 2 down, 3 left
    first = groups[: len(grid) ** 2]
    interior = (first[:, 0, 1] >= 6) & (first[:, 0, 1] <= 34) & (first[:, 0, 2] >= 6)
    interior &= first[:, 0, 2] <= 34
    in_next = first[interior][:, 1:]
    hits = in_next[in_next[..., 0] == 1]
    assert len(hits) >= interior.sum()
    moves = [
        tuple(g[g[:, 0] == 1][0, 1:] - g[0, 1:]) for g in first[interior] if (g[:, 0] == 1).any()
    ]
    assert moves.count((2, -3)) == len(moves)


def test_every_pixel_is_covered() -> None:
    video = jnp.asarray(_texture((3, 40, 44)), jnp.float32)
    groups = block_match(video, CONFIG)
    assert float(coverage(video, groups, 8).min()) >= 1.0


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_zero_noise_level_leaves_the_video_unchanged(dtype) -> None:
    video = jnp.asarray(_texture((2, 32, 32)), dtype)
    groups = block_match(video, CONFIG)
    out = lowrank_denoise(
        video, groups, coverage(video, groups, 8), jnp.asarray(0.0, dtype), CONFIG
    )
    assert out.dtype == dtype
    np.testing.assert_allclose(np.asarray(out), np.asarray(video), atol=1e-5)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_group_shrinkage_removes_noise_from_a_repetitive_video(dtype) -> None:
    # a scene moving 1 px per frame: every patch has near-copies, the groups are low rank
    base = _texture((60, 60), seed=1)
    clean = np.stack([base[4 + t : 52 + t, 4:52] for t in range(4)])
    noisy = clean + 0.05 * np.random.default_rng(2).standard_normal(clean.shape)
    video = jnp.asarray(noisy, dtype)
    groups = block_match(video, CONFIG)
    out = lowrank_denoise(
        video, groups, coverage(video, groups, 8), jnp.asarray(0.05, dtype), CONFIG
    )
    before = np.sqrt(np.mean((noisy - clean) ** 2))
    after = np.sqrt(np.mean((np.asarray(out) - clean) ** 2))
    assert np.all(np.isfinite(np.asarray(out)))
    assert after < 0.8 * before  # measured: 0.050 -> 0.035 in one pass


def test_the_fixed_point_rule_solves_the_weighted_problem() -> None:
    """Each kept singular value x of the fixed-point rule satisfies x = s - C0 / x (the
    weighted nuclear norm's stationary point with weights C0 / x), C0 = 2 c sqrt(K) sigma^2;
    a value too small for a real root is zeroed. Checked against numpy's SVD of each group."""
    from engine.priors.nonlocal_lowrank import _gain

    rng = np.random.default_rng(3)
    m = rng.standard_normal((5, 16, 64))
    s = np.linalg.svd(m - m.mean(axis=1, keepdims=True), compute_uv=False)
    config = NonlocalConfig(group=16, shrink=2**0.5, rule="fixed_point")
    sigma = 0.3
    x = np.asarray(_gain(jnp.asarray(s), sigma, 16, 8, config, jnp.float64)) * s
    c0 = 2 * 2**0.5 * 4.0 * sigma**2
    kept = x > 0
    assert kept.any() and (~kept).any()
    np.testing.assert_allclose(x[kept], s[kept] - c0 / x[kept], rtol=1e-9)
    assert np.all(s[~kept] ** 2 < 4 * c0 + 1e-9)


@pytest.mark.parametrize("rule", ["one_step", "fixed_point"])
def test_groups_wider_than_a_patch_use_the_smaller_gram_alike(rule: str) -> None:
    """K > p^2 takes the p^2 x p^2 Gram matrix: the same shrinkage as from the K x K one."""
    video = jnp.asarray(_texture((4, 24, 24), seed=4), jnp.float64)
    wide = NonlocalConfig(patch=3, stride=2, radius=3, frames_apart=1, group=12, rule=rule)
    groups = block_match(video, wide)
    count = coverage(video, groups, 3)
    sigma = jnp.asarray(0.02, jnp.float64)
    got = lowrank_denoise(video, groups, count, sigma, wide)
    # the same groups, shrunk through numpy's SVD
    from engine.priors.nonlocal_lowrank import _gain, _pixel_index

    index = _pixel_index(groups, 3)
    m = np.asarray(video[index]).reshape(len(groups), 12, 9)
    mean = m.mean(axis=1, keepdims=True)
    u, s, vt = np.linalg.svd(m - mean, full_matrices=False)
    gain = np.asarray(_gain(jnp.asarray(s), sigma, 12, 3, wide, jnp.float64))
    shrunk = (u * (gain * s)[:, None, :]) @ vt + mean
    total = np.zeros(video.shape)
    np.add.at(total, tuple(np.asarray(i) for i in index), shrunk.reshape(len(groups), 12, 3, 3))
    want = np.where(np.asarray(count) > 0, total / np.maximum(np.asarray(count), 1), video)
    np.testing.assert_allclose(np.asarray(got), want, atol=1e-9)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_kept_singular_vectors_give_the_same_pass_when_they_are_exact(dtype) -> None:
    """shrink_groups with the vectors it just computed, and no eigendecomposition, is the
    same pass: the Rayleigh quotients of exact eigenvectors are the eigenvalues."""
    video = jnp.asarray(_texture((3, 32, 32), seed=5), dtype)
    groups = block_match(video, CONFIG)
    count, sigma = coverage(video, groups, 8), jnp.asarray(0.03, dtype)
    fresh, basis = shrink_groups(video, groups, count, sigma, CONFIG)
    assert basis.shape == (len(groups), 16, 16)
    kept, same = shrink_groups(video, groups, count, sigma, CONFIG, basis)
    assert kept.dtype == dtype
    np.testing.assert_array_equal(np.asarray(same), np.asarray(basis))
    np.testing.assert_allclose(np.asarray(kept), np.asarray(fresh), atol=1e-5)


def test_kept_singular_vectors_follow_a_small_change_of_the_patches() -> None:
    """Between two GAP iterations the patches move a little; the pass with the earlier
    vectors denoises as well as the pass that decomposes anew, and lies nearer to it than
    that pass lies to the one before (measured: 0.0013 against 0.0038; errors 0.0353 and
    0.0353)."""
    base = _texture((60, 60), seed=1)
    clean = np.stack([base[4 + t : 52 + t, 4:52] for t in range(4)])
    rng = np.random.default_rng(6)
    before = jnp.asarray(clean + 0.05 * rng.standard_normal(clean.shape), jnp.float64)
    after = before + 0.005 * jnp.asarray(rng.standard_normal(clean.shape))
    groups = block_match(before, CONFIG)
    count, sigma = coverage(before, groups, 8), jnp.asarray(0.05, jnp.float64)
    first, basis = shrink_groups(before, groups, count, sigma, CONFIG)
    fresh, _ = shrink_groups(after, groups, count, sigma, CONFIG)
    kept, _ = shrink_groups(after, groups, count, sigma, CONFIG, basis)

    def rms(a) -> float:
        return float(jnp.sqrt(jnp.mean(a**2)))

    assert rms(kept - fresh) < 0.5 * rms(fresh - first)
    assert rms(kept - clean) < 1.02 * rms(fresh - clean)
