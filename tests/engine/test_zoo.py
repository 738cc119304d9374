"""Every system on a sample of the scene zoo (scenes.zoo: natural, piecewise-constant and
smooth scenes; panning, a crossing object, still; 0-2 % noise; codes drawn per member): its
gain in PSNR over its naive baseline (scenes.zoo_captures) on EVERY member, not on the mean.

The sample (seed 11) is not the one any constant was fitted on (seeds 0, 1, 100). The floors
are the measured minimum less 0.5 dB; where a floor is negative the system still loses to its
naive reading on some member, which the bench (python -m bench zoo) shows in full and the
closing note of issue 15 states. The default run takes three of its nine members, one of each
family, motion and noise level, against the floor on every member; the whole sample with the
median floors is marked slow (make test-slow). The larger sample lives in the bench.
"""

from __future__ import annotations

import numpy as np
import pytest

import engine
from api_schemas import parse_spec
from scenes import zoo
from scenes.zoo_captures import case, psnr
from tests.marks import slow

SAMPLE = zoo.sample(9, seed=11)  # every family panning, with a crossing object, and still
# system: (floor on every member, floor on the median), dB over the naive baseline;
# measured on this sample (min / median): coded_exposure +1.20 / +5.92 (+1.20 / +3.66 before a
# still snapshot was read as its reading, denoised at its own noise level; -1.51 / +3.68 before
# its hold-out also tried spatial TV with sparse changes in time; -6.70 / +2.37 before it
# chose between a per-frame and a 3-D TV start by hold-out), p2c2
# -0.70 / +1.23 (-2.16 / +0.53 before the non-local candidate of its hold-out),
# flexible_voxels 0.00 / +3.79 (-0.91 / +1.30 before every capture was searched for a pan:
# its slow noisy pan, read 98 % still by the merge, -0.91 -> +4.47;
# -0.80 / +1.32 before a region read faster but smaller than
# a block was read at r = 1, its slow noisy pan -0.80 -> -0.91; its shapes pan +7.14, +1.94
# before the panning image candidate; -0.80 / +0.03 before a frame with the firing order's motion
# signature took the smaller left-out bias; -1.42 / 0.00 with the merge alone, before GAP with
# the non-local prior refined it),
# single_pixel +2.52 / +6.38 (+1.23 / +3.66 with the fixed weight), multi_exposure
# +1.18 / +3.25 (+1.31 / +3.05 before the offsets were found by the pairs' cross-blur
# disagreement) against a single frame whose padding is unknown too (-0.13 / +2.79 before l2's
# left-out weight was doubled, the smooth members under-regularised; +3.71 / +9.51 against
# the periodic single frame the baseline was before; +3.66 / +4.78 against that while the
# final solve fitted the reflected padding as data; frames registered, starting at their
# exposures, and moved between them, of a scene that goes on past the border; -1.91 / +2.83
# with TV at the noise rule's weight, before
# the regulariser and weight were chosen by leaving each frame out; +2.83 / +3.85 while the
# left-out misses were scored up to the border; +3.47 / +4.78 before the non-local refinement),
# structured_light +4.33 / +7.87, coded_strobing +6.79 / +11.48, cs_lds +10.70 / +12.29 (at
# the smaller SIZES below; the bench's 60 frames of 64 x 64 take 20 s a capture)
FLOORS = {
    "coded_exposure": (0.7, 5.4),
    "p2c2": (-1.2, 0.7),
    "flexible_voxels": (-0.5, 3.2),
    "single_pixel": (2.0, 5.5),
    "multi_exposure": (0.8, 2.6),
    "structured_light": (3.8, 7.0),
    "coded_strobing": (6.3, 10.5),
    "cs_lds": (10.2, 11.8),
}
SIZES = {"cs_lds": {"frames": 40, "size": 32}}  # 2-7 s a capture


# the default run's share of SAMPLE: each family, each motion and each noise level once
# (shapes/translate n0.02, smooth/object n0, natural/static n0.01); the whole of it is slow
LATIN = [SAMPLE[1], SAMPLE[5], SAMPLE[6]]


def _gains(system: str, members: list[zoo.Member]) -> dict[str, float]:
    gains = {}
    for member in members:
        c = case(system, member, **SIZES.get(system, {}))
        result = engine.reconstruct(parse_spec({"model": c.model, "recon": c.recon}), c.arrays)
        assert np.all(np.isfinite(result.array))
        gains[member.label()] = psnr(result.array, c.truth) - psnr(c.baseline, c.truth)
    return gains


@pytest.mark.parametrize("system", sorted(FLOORS))
def test_every_member_of_a_latin_square_of_the_sample_gains_over_the_naive_baseline(
    system: str,
) -> None:
    gains = _gains(system, LATIN)
    worst = min(gains, key=gains.get)
    assert gains[worst] >= FLOORS[system][0], (worst, gains)


@slow
@pytest.mark.parametrize("system", sorted(FLOORS))
def test_every_member_gains_over_the_naive_baseline(system: str) -> None:
    gains = _gains(system, SAMPLE)
    every, median = FLOORS[system]
    worst = min(gains, key=gains.get)
    assert gains[worst] >= every, (worst, gains)
    assert np.median(list(gains.values())) >= median, gains


def test_a_partial_rerun_keeps_when_the_other_rows_ran() -> None:
    """bench.zoo --into-whole dates the rerun systems and keeps the earlier lines and remarks."""
    import datetime

    from bench.zoo import RERUN_HEADING, _rerun_note

    old = "\n".join(
        [
            "# title",
            "",
            "| system | gain |",
            "|---|---|",
            "| p2c2 | +1 |",
            "",
            RERUN_HEADING,
            "- `p2c2`: rerun alone on 2026-12-20",
            "- `cs_lds`: rerun alone on 2026-12-19 (its states padded)",
            "",
            "A remark on the times.",
        ]
    )
    note = _rerun_note(old, ["p2c2", "single_pixel"], datetime.date(2026, 12, 22)).splitlines()
    assert note[0] == RERUN_HEADING
    assert "- `p2c2`: rerun alone on 2026-12-22" in note
    assert "- `cs_lds`: rerun alone on 2026-12-19 (its states padded)" in note
    assert "- `single_pixel`: rerun alone on 2026-12-22" in note
    assert "- `p2c2`: rerun alone on 2026-12-20" not in note
    assert note[-1] == "A remark on the times."
