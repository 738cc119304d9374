"""`python -m bench NAME` (or `all`): speed-against-error benchmarks, written to bench/results/."""

from __future__ import annotations

import argparse
import importlib
import sys

BENCHMARKS = {
    "cs_sparse": "bench.cs_sparse",
    "sci_gaptv": "bench.sci_gaptv",
    "sci_priors": "bench.sci_priors",
    "sci_curve": "bench.sci_curve",
    "sci_noise": "bench.sci_noise",
    "sci_scico": "bench.scico_peer",
    "model_based": "bench.model_based",
    "single_pixel": "bench.single_pixel",
    "single_pixel_video": "bench.single_pixel_video",
    "structured_light": "bench.structured_light",
    "structured_light_zoo": "bench.structured_light_zoo",
    "service_load": "bench.service_load",
    "listing": "bench.listing",
    "zoo": "bench.zoo",
    "real_captures": "bench.real_captures",
    "flexible_still": "bench.flexible_still",
    "p2c2_noise": "bench.p2c2_noise",
    "coded_exposure_still": "bench.coded_exposure_still",
    "colour_still": "bench.colour_still",
    "colour_pan": "bench.colour_pan",
    "multi_exposure_headroom": "bench.multi_exposure_headroom",
    "multi_exposure_estimate": "bench.multi_exposure_estimate",
    "pan_verdict": "bench.pan_verdict",
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__)
    parser.add_argument("name", choices=[*BENCHMARKS, "all"])
    parser.add_argument("--quick", action="store_true", help="a smaller grid, for a smoke run")
    args = parser.parse_args(argv)
    names = list(BENCHMARKS) if args.name == "all" else [args.name]
    for name in names:
        module = importlib.import_module(BENCHMARKS[name])
        status = (
            module.main(quick=args.quick)
            if "quick" in module.main.__code__.co_varnames
            else module.main()
        )
        if status:
            return status
    return 0


if __name__ == "__main__":
    sys.exit(main())
