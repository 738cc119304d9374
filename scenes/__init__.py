"""Simulated captures with known ground truth, for tests, the demo and benchmarks (numpy; the
CS-LDS texture builds its wavelet basis with the engine's transform)."""

from scenes.coded_exposure import moving_scene, simulate_coded_exposure
from scenes.coded_strobing import simulate_coded_strobing
from scenes.cs_lds import simulate_cs_lds
from scenes.flexible_voxels import simulate_flexible_voxels
from scenes.multi_exposure import simulate_multi_exposure
from scenes.p2c2 import simulate_p2c2
from scenes.single_pixel import simulate_single_pixel, simulate_single_pixel_video
from scenes.structured_light import simulate_smoke_rays, simulate_structured_light
from scenes.textured import textured_moving_scene

__all__ = [
    "moving_scene",
    "simulate_coded_exposure",
    "simulate_coded_strobing",
    "simulate_cs_lds",
    "simulate_flexible_voxels",
    "simulate_multi_exposure",
    "simulate_p2c2",
    "simulate_single_pixel",
    "simulate_single_pixel_video",
    "simulate_smoke_rays",
    "simulate_structured_light",
    "textured_moving_scene",
]
