"""coded_exposure's panning candidate and its second verdict (engine.systems.
coded_exposure_panning.against_quality): on every moving member of seven zoo samples, whether the
pan was used, its z against the chosen start and against the quality mode, and its misfit on
the measurements it was fitted to; where the pan came in by that misfit (EXPLAINS_MISFIT), the
gain without that way in (the held-out rule alone). Then the same report on every SCI snapshot
of the bench's protocol under both masks (the reference scenes that a wrong pan would cost).

`python -m bench pan_verdict` (seeds 31, 100, 11, 23, 77, 200, 400, 18 members each, and the
SCI snapshots: about 15 minutes; --quick: seed 31 alone, no SCI) writes
bench/results/pan_verdict.md and .csv.
"""

from __future__ import annotations

from unittest import mock

import numpy as np

from bench.report import write_table
from scenes import zoo
from scenes.zoo_captures import case, psnr

SEEDS = (31, 100, 11, 23, 77, 200, 400)  # the first three are those EXPLAINS_MISFIT was read on
CAME_IN_BY_MISFIT = "so the pan is used"


def _pan_fields(report: dict) -> dict:
    pan = report.get("global_translation", {})
    return {
        "pan_used": pan.get("used"),
        "z_start": pan.get("z", np.nan),
        "z_quality": pan.get("z_against_quality", np.nan),
        "fitted_misfit": pan.get("fitted_misfit", np.nan),
        "by_misfit": CAME_IN_BY_MISFIT in pan.get("reason", ""),
    }


def zoo_rows(seeds: tuple[int, ...]) -> list[dict]:
    import engine
    from api_schemas import parse_spec
    from engine.systems import coded_exposure_panning

    out = []
    for seed in seeds:
        for member in zoo.sample(18, seed=seed):
            if member.motion == "static":
                continue
            c = case("coded_exposure", member)
            spec = parse_spec({"model": c.model, "recon": c.recon})
            baseline = psnr(c.baseline, c.truth)
            result = engine.reconstruct(spec, c.arrays)
            fields = _pan_fields(result.report.model)
            ours = psnr(result.array, c.truth)
            gain = ours - baseline
            without = gain
            if fields["by_misfit"]:
                with mock.patch.object(coded_exposure_panning, "EXPLAINS_MISFIT", -np.inf):
                    held_out_only = engine.reconstruct(spec, c.arrays)
                without = psnr(held_out_only.array, c.truth) - baseline
            out.append(
                {
                    "capture": f"zoo seed {seed}",
                    "member": member.label(),
                    **fields,
                    "psnr": ours,
                    "gain_db": gain,
                    "gain_held_out_rule_only_db": without,
                }
            )
            print(out[-1], flush=True)
    return out


def sci_rows() -> list[dict]:
    import engine
    from bench.sci_data import SCENES, load_scene, protocol_metrics
    from bench.sci_priors import load_second_mask, second_mask_scene

    second = load_second_mask()
    out = []
    for mask_name in ("first", "second (cacti_mask.mat)"):
        for name in SCENES:
            scene = load_scene(name)
            if mask_name != "first":
                scene = second_mask_scene(scene, second)
            for k in range(SCENES[name]):
                spec = {"model": {"system": "coded_exposure"}, "recon": {"data_scale": 255.0}}
                result = engine.reconstruct(
                    spec, {"measurements": scene["meas"][k], "mask": scene["mask"]}
                )
                truth = scene["orig"][8 * k : 8 * (k + 1)]
                out.append(
                    {
                        "capture": f"SCI {name} snapshot {k}, {mask_name} mask",
                        "member": "",
                        **_pan_fields(result.report.model),
                        "psnr": protocol_metrics(result.array, truth)[0],
                        "gain_db": np.nan,  # the SCI protocol has no naive baseline here
                        "gain_held_out_rule_only_db": np.nan,
                    }
                )
                print(out[-1], flush=True)
    return out


def main(quick: bool = False) -> None:
    zoo_part = zoo_rows(SEEDS[:1] if quick else SEEDS)
    sci_part = [] if quick else sci_rows()
    came_in = [r for r in zoo_part if r["by_misfit"]]
    gains = [r["gain_db"] - r["gain_held_out_rule_only_db"] for r in came_in]
    notes = [
        f"zoo: {len(came_in)} of {len(zoo_part)} moving members came in by their misfit; what "
        "that added over the held-out rule alone: "
        + (f"min {min(gains):+.2f} / max {max(gains):+.2f} dB" if gains else "nothing"),
        f"SCI: {sum(r['by_misfit'] for r in sci_part)} of {len(sci_part)} snapshots came in by "
        "their misfit",
        "Zoo captures are scenes.zoo_captures.case's (48 x 48, T = 8); the SCI snapshots the "
        "sci_priors protocol's. fitted_misfit is ||A x - y|| / ||y|| of the pan's fit on the "
        "verdict's window.",
    ]
    write_table(
        "pan_verdict",
        zoo_part + sci_part,
        "coded_exposure: the panning candidate's second verdict",
        notes,
    )


if __name__ == "__main__":
    main()
