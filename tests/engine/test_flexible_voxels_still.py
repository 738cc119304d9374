"""flexible_voxels given recon.noise_sigma: the still pixels read at full resolution are
TV-denoised at the SURE-best weight (engine.systems.flexible_voxels_still); without a level,
or at 0, they keep their reading."""

import numpy as np
import pytest

import engine
from api_schemas import parse_spec
from engine.systems.flexible_voxels_still import sure_risks
from scenes import zoo
from scenes.zoo_captures import added_noise_sigma as _sigma
from scenes.zoo_captures import case, psnr

# zoo seed 11 (the candidates' range was set on the still members of seeds 100, 11, 23 and
# 2027 together; SURE picks per capture): three families, 1 and 2 % noise, one noise-free
SAMPLE = zoo.sample(18, seed=11)
STILL = [m for m in SAMPLE if m.motion == "static"]
OBJECTS = [m for m in SAMPLE if m.motion == "object" and m.noise > 0][:2]


def _run(c, precision: str = "float32", **recon):
    recon = {"quality": "fast", "precision": precision, **recon}
    return engine.reconstruct(parse_spec({"model": c.model, "recon": recon}), c.arrays)


def test_a_known_noise_level_denoises_the_still_captures_of_every_family() -> None:
    gains = {}
    for member in STILL:
        c = case("flexible_voxels", member)
        reading = _run(c)
        assert reading.report.model["still_denoise"]["used"] is False
        denoised = _run(c, noise_sigma=_sigma(c))
        report = denoised.report.model["still_denoise"]
        if member.noise == 0:  # sigma 0: the reading is exact and kept as it is
            assert report["used"] is False
            np.testing.assert_array_equal(denoised.array, reading.array)
            continue
        assert report["used"] is True and report["pinned_fraction"] > 0.9
        assert report["sure_by_weight"][f"{report['weight']:.4g}"] == min(
            report["sure_by_weight"].values()
        )
        gains[member.label()] = psnr(denoised.array, c.truth) - psnr(reading.array, c.truth)
    # measured: natural +0.45 / +3.2, shapes +9.6 / +12.8, smooth +2.4 (default quality alike)
    assert {m.family for m in STILL if m.noise > 0} == {"natural", "shapes", "smooth"}
    assert min(gains.values()) > 0.2, gains
    assert np.median(list(gains.values())) > 2.0, gains


def test_a_crossing_object_keeps_its_motion_and_loses_nothing() -> None:
    for member in OBJECTS:
        c = case("flexible_voxels", member)
        reading, denoised = _run(c), _run(c, noise_sigma=_sigma(c))
        assert psnr(denoised.array, c.truth) >= psnr(reading.array, c.truth) - 0.05
        # where the disc passes, too: nothing the merge read as moving is smoothed away
        moving = np.ptp(c.truth, axis=0) > 0.05 * np.ptp(c.truth)
        on_path = [psnr(x[:, moving], c.truth[:, moving]) for x in (denoised.array, reading.array)]
        assert on_path[0] >= on_path[1] - 0.1, (member.label(), on_path)


def test_the_same_weight_is_chosen_in_either_precision() -> None:
    member = next(m for m in STILL if m.family == "shapes" and m.noise > 0)
    c = case("flexible_voxels", member)
    weights = []
    for precision in ("float32", "float64"):
        report = _run(c, precision, noise_sigma=_sigma(c)).report.model["still_denoise"]
        assert report["used"] is True
        weights.append(report["weight"])
    assert weights[0] == pytest.approx(weights[1])


def test_sure_tracks_the_true_risk_of_tv_on_a_noisy_image() -> None:
    rng = np.random.default_rng(3)
    clean = np.kron(rng.uniform(0.2, 0.8, (6, 6)), np.ones((8, 8)))  # piecewise constant
    sigma = 0.03
    noisy = clean + rng.normal(0.0, sigma, clean.shape)
    where = np.ones(clean.shape, bool)
    risks, _ = sure_risks(noisy, where, sigma)
    from engine.systems.flexible_voxels_still import _tv

    for weight, risk in risks.items():
        if weight == 0:
            true = float(np.sum((noisy - clean) ** 2))
        else:
            true = float(np.sum((np.asarray(_tv(noisy, np.float64(weight))) - clean) ** 2))
        # SURE is unbiased; one image and one probe: within 15 % of the risk of the reading
        assert abs(risk - true) < 0.15 * clean.size * sigma**2, (weight, risk, true)
    assert min(risks, key=risks.get) > 0  # piecewise constant and noisy: TV pays
