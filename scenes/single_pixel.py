"""A still image (or moving frames) measured by a single-pixel camera's patterns."""

from __future__ import annotations

import numpy as np

from scenes.multi_exposure import sharp_scene


def _generated_operator(gen, shape, frames: int, m: int):
    """The engine's own float64 operator for generated patterns (what a job would build)."""
    from types import SimpleNamespace

    from engine.systems.single_pixel import operator_for

    model = SimpleNamespace(image_shape=shape, frames=frames, patterns_generator=gen)
    return operator_for(model, {}, m, np.float64)[0]


def simulate_single_pixel(
    height: int = 64,
    width: int = 64,
    ratio: float = 0.1,
    generator: str = "hadamard_scrambled",
    seed: int = 0,
    noise_rms: float = 0.0,
    peak: float = 255.0,
) -> dict:
    """measurements (M,), ground_truth (H, W) in units of peak, and the model's
    patterns_generator (a dict); M = round(ratio * H * W)."""
    import jax.numpy as jnp

    from api_schemas.systems.single_pixel import PatternsGenerator
    from engine import runtime

    runtime.configure()
    rng = np.random.default_rng(seed)
    image = sharp_scene(height, width, rng) * peak
    m = max(1, round(ratio * height * width))
    gen = PatternsGenerator(type=generator, seed=seed + 1)

    op = _generated_operator(gen, (height, width), 1, m)
    y = np.asarray(op.forward(jnp.asarray(image))) / op.scale  # the raw sums <pattern, x>
    if noise_rms > 0:
        y = y + rng.normal(0.0, noise_rms * np.sqrt(np.mean(y**2)), y.shape)
    return {
        "measurements": y.astype(np.float32),
        "ground_truth": image.astype(np.float32),
        "patterns_generator": gen.model_dump(),
    }


def simulate_single_pixel_video(
    height: int = 64,
    width: int = 64,
    frames: int = 16,
    per_frame: int = 256,
    block: int = 4,
    seed: int = 0,
    noise_rms: float = 0.0,
    peak: float = 255.0,
    blur: float = 2.0,
    contrast: float = 0.5,
) -> dict:
    """A textured disc crossing a textured background (scenes.textured_moving_scene, 1.5 px
    per frame; the disc brighter by `contrast`) seen through dual-scale patterns: M = frames *
    per_frame measurements, each of its window's frame. measurements (M,), ground_truth
    (F, H, W), patterns_generator (dict)."""
    import jax.numpy as jnp

    from api_schemas.systems.single_pixel import DualScaleGenerator
    from engine import runtime
    from scenes.textured import textured_moving_scene

    runtime.configure()
    rng = np.random.default_rng(seed)
    video = textured_moving_scene(frames, height, width, rng, blur, contrast) * peak
    gen = DualScaleGenerator(type="dual_scale", seed=seed + 1, block=block)

    op = _generated_operator(gen, (height, width), frames, frames * per_frame)
    y = np.asarray(op.forward(jnp.asarray(video))) / op.scale
    if noise_rms > 0:
        y = y + rng.normal(0.0, noise_rms * np.sqrt(np.mean(y**2)), y.shape)
    return {
        "measurements": y.astype(np.float32),
        "ground_truth": video.astype(np.float32),
        "patterns_generator": gen.model_dump(),
    }
