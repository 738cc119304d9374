"""Simulated captures with known ground truth, for tests, the demo and benchmarks (numpy only)."""

from scenes.coded_exposure import moving_scene, simulate_coded_exposure
from scenes.flexible_voxels import simulate_flexible_voxels

__all__ = ["moving_scene", "simulate_coded_exposure", "simulate_flexible_voxels"]
