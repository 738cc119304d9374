"""The video snapshot-compressive-imaging benchmark scenes (../shared/data/sci), in (T, H, W)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SCENES = {"drop40": 1, "runner40": 1, "traffic48": 6}  # snapshots evaluated by the protocol
PUBLISHED_GAPTV = {
    "drop40": (34.95, 0.966),
    "runner40": (29.81, 0.895),
    "traffic48": (20.67, 0.691),
}


def sci_data_dir() -> Path:
    return Path(os.environ.get("RECON_SCI_DATA", REPO.parent / "shared" / "data" / "sci"))


def load_scene(name: str) -> dict[str, np.ndarray]:
    """orig (F,H,W) uint8, mask (8,H,W), meas (F/8,H,W): the .mat's (H,W,T) moved to (T,H,W)."""
    from scipy.io import loadmat

    raw = loadmat(sci_data_dir() / f"{name}_cacti.mat")
    return {key: np.moveaxis(raw[key], -1, 0) for key in ("orig", "mask", "meas")}


def protocol_metrics(x: np.ndarray, orig: np.ndarray) -> tuple[float, float]:
    """PSNR (peak 1 on the unclipped /255 output) and scikit-image SSIM, per frame, averaged."""
    from engine.metrics import psnr_per_frame, ssim_per_frame

    x = x.astype(np.float64) / 255.0
    truth = orig.astype(np.float64) / 255.0
    return float(psnr_per_frame(x, truth, 1.0).mean()), float(ssim_per_frame(x, truth, 1.0).mean())
