"""A calibrated CACTI mask (transmissions measured through the optics, 0 to about 2) is used
exactly as given: the reconstruction matches that of an ideal 0/1 mask of the same pattern, and
reading it as binary (what a 0/1 assumption would do) loses badly. Negative values are refused."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from api_schemas import InputProblem, parse_spec
from scenes import zoo
from scenes.zoo_captures import psnr

SPEC = parse_spec({"model": {"system": "coded_exposure"}, "recon": {"prior": "tv"}})
MEMBERS = zoo.sample(3, seed=21, motions=("translate",))  # natural, shapes, smooth


def _calibrated(rng: np.random.Generator, shape: tuple[int, int, int]) -> np.ndarray:
    """Open pixels transmit 0.3-2.0 (a smooth vignetting times a per-pixel gain), closed ones
    leak up to 5 %."""
    _, h, w = shape
    yy, xx = np.mgrid[0:h, 0:w] / max(h, w)
    vignette = 1.4 - 0.8 * ((yy - 0.5) ** 2 + (xx - 0.5) ** 2)
    gain = np.clip(vignette * rng.lognormal(0.0, 0.3, shape), 0.3, 2.0)
    open_ = rng.random(shape) < 0.5
    return np.where(open_, gain, rng.uniform(0, 0.05, shape))


@pytest.mark.parametrize("member", MEMBERS, ids=lambda m: m.label())
def test_a_calibrated_mask_is_used_as_given(member: zoo.Member) -> None:
    rng = np.random.default_rng(member.seed)
    truth = zoo.video(member, 8, 48, 48) * 255
    mask = _calibrated(rng, truth.shape)
    binary = (mask > 0.1).astype(np.float64)
    ours = {}
    for name, used, made_with in [
        ("calibrated", mask, mask),
        ("read as 0/1", binary, mask),
        ("ideal 0/1 capture", binary, binary),
    ]:
        meas = (truth * made_with).sum(0)[None]
        arrays = {"measurements": meas.astype(np.float32), "mask": used.astype(np.float32)}
        ours[name] = psnr(engine.reconstruct(SPEC, arrays).array, truth)
    assert ours["calibrated"] >= ours["ideal 0/1 capture"] - 1.5, ours
    assert ours["calibrated"] >= ours["read as 0/1"] + 3.0, ours


def test_a_negative_mask_value_is_refused() -> None:
    mask = np.ones((4, 8, 8), np.float32)
    mask[1, 2, 3] = -0.25
    with pytest.raises(InputProblem, match=r"mask has -0.25 at index \[1, 2, 3\]"):
        engine.reconstruct(SPEC, {"measurements": np.ones((1, 8, 8), np.float32), "mask": mask})
