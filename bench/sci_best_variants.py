"""The best level with some of its constants changed, on the SCI selection set (the first
snapshots of Drop, Runner and Traffic under the first mask, where best's constants were chosen).

    .venv/bin/python -m bench.sci_best_variants '{"groups of 20": {"config": {"group": 20}},
        "6 x 9": {"plan": {"iterations_per_round": 9}}}'

Prints, per variant, the three PSNRs, their mean and the seconds per snapshot; "as landed"
runs first. A variant changes NonlocalPlan fields ("plan") and NonlocalConfig fields ("config").
"""

from __future__ import annotations

import json
import sys

import numpy as np

from bench.sci_data import load_scene, protocol_metrics


def main(argv: list[str]) -> int:
    import engine
    from engine.systems import coded_exposure_quality as quality

    variants = {"as landed": {}, **json.loads(argv[0] if argv else "{}")}
    scenes = {name: load_scene(name) for name in ("drop40", "runner40", "traffic48")}
    landed = quality.BEST
    spec = {
        "model": {"system": "coded_exposure"},
        "recon": {"data_scale": 255.0, "quality": "best"},
    }
    try:
        for name, change in variants.items():
            plan = landed._replace(
                config=landed.config._replace(**change.get("config", {})), **change.get("plan", {})
            )
            quality.PLANS["best"] = quality.BEST = plan
            psnrs, seconds = [], []
            for scene in scenes.values():
                inputs = {"measurements": scene["meas"][0], "mask": scene["mask"]}
                result = engine.reconstruct(spec, inputs)
                psnrs.append(protocol_metrics(result.array, scene["orig"][:8])[0])
                seconds.append(result.report.timings_s["solve"])
            print(
                f"{name}: "
                + ", ".join(f"{p:.2f}" for p in psnrs)
                + f" dB, mean {np.mean(psnrs):.3f}; s per snapshot "
                + ", ".join(f"{s:.1f}" for s in seconds),
                flush=True,
            )
    finally:
        quality.PLANS["best"] = quality.BEST = landed
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
