"""structured_light over the media zoo (scenes.structured_light_zoo), on seeds the bench
(bench.structured_light_zoo, seeds 0-3) and the constants' fitting (48^3 smoke) did not use:
cs_3d against the best per-ray L1 program, auto against the naive reading (least squares)."""

from __future__ import annotations

import numpy as np

import engine
from scenes.structured_light_zoo import STILL_KINDS, capture

SEEDS = (10, 11)


def _nrmse(member: dict, method: str) -> tuple[float, str]:
    spec = {"model": {"system": "structured_light", "method": method}}
    report = engine.reconstruct(spec, member).report
    return report.metrics.nrmse, report.model["method"]


def test_cs_3d_and_auto_over_the_zoo_at_compression_one_quarter() -> None:
    # measured cs_3d / best per-ray (16 x 16 rays, D = 32, m = 8): small puffs 0.996 / 0.984,
    # large 0.968 / 1.028, mixed 0.955 / 0.948, thin sheets 0.916 / 0.875, sphere 0.818 / 0.243
    # (median 0.95); auto / least squares 0.24 .. 0.75 (thin sheets the worst)
    ratios, sphere, auto_gain = [], [], []
    for kind in STILL_KINDS:
        for seed in SEEDS:
            member = capture(kind, 32, 16, 8, seed)
            per_ray = min(_nrmse(member, m)[0] for m in ("cs_gradient", "cs_both"))
            coupled = _nrmse(member, "cs_3d")[0]
            auto, chosen = _nrmse(member, "auto")
            naive = _nrmse(member, "ls")[0]
            ratios.append(coupled / per_ray)
            if kind == "sphere":
                sphere.append(coupled / per_ray)
            auto_gain.append(auto / naive)
            assert chosen in ("cs_gradient", "cs_both", "cs_3d"), (kind, seed, chosen)
    assert max(ratios) < 1.05
    assert float(np.median(ratios)) < 0.97
    assert max(sphere) < 0.9  # a body of one density: what 3-D TV is for
    assert max(auto_gain) < 0.8


def test_per_row_codes_let_cs_3d_pool_neighbouring_rows() -> None:
    # With stripes every ray has the same null space and the coupling gains little (above);
    # with one code per camera row, neighbouring rows see the medium through different codes.
    # Measured cs_3d / best per-ray L1 program on the same per-row capture (16 x 16 rays,
    # D = 32, m = 8, seeds 10 / 11): small puffs 1.10 / 1.06 (about one ray across: nothing to
    # pool), large 0.87 / 0.68, mixed 0.64 / 0.58, thin sheets 0.31 / 0.17, sphere 0.02 / 0.10
    # (median 0.61); held-out share chosen (report across_share)
    ratios = {}
    for kind in STILL_KINDS:
        for seed in SEEDS:
            member = capture(kind, 32, 16, 8, seed, codes="rows")
            assert member["patterns"].shape == (8, 32, 16)
            per_ray = min(_nrmse(member, m)[0] for m in ("cs_gradient", "cs_both"))
            spec = {"model": {"system": "structured_light", "method": "cs_3d"}}
            report = engine.reconstruct(spec, member).report
            assert report.model["across_share"] in (1.0, 2.0, 4.0)
            assert set(report.model["across_share_scores"]) == {"1", "2", "4"}
            ratios[kind, seed] = report.metrics.nrmse / per_ray
    pooled = [r for (kind, _), r in ratios.items() if kind != "small_puffs"]
    assert max(pooled) < 0.95, ratios
    assert max(ratios.values()) < 1.2, ratios
    assert float(np.median(list(ratios.values()))) < 0.75, ratios
