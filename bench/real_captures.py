"""Issue 16's real-sensor models, time against PSNR on zoo and colour scenes:

- noise: at 1 % and 3 % noise, the quality mode blind to it, the quality mode given the level
  (the MAP step against the denoiser's level) and with it estimated, and PDHG-TV with the
  discrepancy-principle weight (what `auto` ran before);
- colour: full-resolution colour-coupled GAP (alone, and with the panning candidate that auto
  tries) against per-plane GAP-TV + bilinear demosaicking,
  and colour p2c2 against per-plane p2c2 + block demosaicking.

`python -m bench real_captures` writes bench/results/real_captures.md (--quick: fewer members).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).parent / "results"


def _timed(run) -> tuple[np.ndarray, float]:
    t0 = time.perf_counter()
    out = run()
    return out, time.perf_counter() - t0


def noise_rows(members: int, size: int = 64) -> list[dict]:
    import engine
    from api_schemas import parse_spec
    from scenes import zoo
    from scenes.zoo_captures import psnr

    rows = []
    for noise in (0.01, 0.03):
        for member in zoo.sample(members, seed=61, noises=(noise,)):
            rng = np.random.default_rng(member.seed)
            truth = zoo.video(member, 8, size, size) * 255
            mask = (rng.random(truth.shape) < 0.5).astype(np.float32)
            clean = (truth * mask).sum(0)[None]
            meas = zoo.add_noise(clean, noise, rng).astype(np.float32)
            sigma = noise * float(np.sqrt(np.mean(clean**2)))
            arrays = {"measurements": meas, "mask": mask}
            row = {"noise": noise, "member": member.label()}
            for name, recon in [
                ("blind quality", {}),
                ("quality, level given", {"noise_sigma": sigma}),
                ("quality, level estimated", {"noise_sigma": "estimate"}),
                ("PDHG-TV, level given", {"noise_sigma": sigma, "solver": "pdhg"}),
            ]:
                spec = parse_spec({"model": {"system": "coded_exposure"}, "recon": recon})
                result, seconds = _timed(lambda s=spec, a=arrays: engine.reconstruct(s, a))
                row[name] = (psnr(result.array, truth), seconds)
            print(row, flush=True)
            rows.append(row)
    return rows


def colour_rows(members: int, size: int = 64, factor: int = 1) -> list[dict]:
    """factor 1: Bayer coded exposure; factor s > 1: a colour p2c2 (the coarse sensor's
    filters over s x s patches) against per-plane p2c2 + block demosaicking."""
    import engine
    from api_schemas import parse_spec
    from scenes.colour import (
        colour_video,
        mosaic_capture,
        per_plane_baseline,
        per_plane_p2c2_baseline,
    )
    from scenes.zoo_captures import psnr

    if factor == 1:
        model, baseline_name = {"system": "coded_exposure"}, "per-plane GAP-TV + demosaic"
    else:
        model = {"system": "p2c2", "spatial_factor": factor}
        baseline_name = "per-plane p2c2 + block demosaic"
    rows = []
    for seed in range(10, 10 + members):
        pattern = ["RGGB", "GRBG", "GBRG", "BGGR"][seed % 4]
        video = colour_video(seed, 8, size, speed=[0.5, 1, 2][seed % 3], direction_deg=40 * seed)
        noise = [0.0, 0.01][seed % 2]
        capture = mosaic_capture(video * 255, pattern, seed, noise=noise, factor=factor)
        truth = capture["ground_truth"]
        if factor == 1:
            base, base_s = _timed(lambda c=capture, p=pattern: per_plane_baseline(c, p))
        else:
            base, base_s = _timed(
                lambda c=capture, p=pattern: per_plane_p2c2_baseline(c, p, factor)
            )
        row = {"seed": seed, "pattern": pattern, baseline_name: (psnr(base, truth), base_s)}
        # coded_exposure: the colour GAP alone (recon.quality fast), then auto (its panning
        # candidate tried on one moving snapshot)
        levels = {"fast": "colour GAP (fast)", "auto": "auto: panning candidate"}
        if factor > 1:
            levels = {"auto": "full-resolution colour"}
        for quality, name in levels.items():
            recon = {"quality": quality} if factor == 1 else {}
            spec = parse_spec({"model": {**model, "bayer": pattern}, "recon": recon})
            ours, ours_s = _timed(lambda s=spec, c=capture: engine.reconstruct(s, c).array)
            row[name] = (psnr(ours, truth), ours_s)
        print(row, flush=True)
        rows.append(row)
    return rows


def _table(rows: list[dict], keys: list[str], methods: list[str]) -> list[str]:
    head = "| " + " | ".join(keys + [f"{m} dB / s" for m in methods]) + " |"
    lines = [head, "|" + "---|" * (len(keys) + len(methods))]
    for row in rows:
        cells = [str(row[k]) for k in keys]
        cells += [f"{row[m][0]:.2f} / {row[m][1]:.2f}" for m in methods]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def main(quick: bool = False) -> None:
    noise = noise_rows(2 if quick else 6)
    colour = colour_rows(2 if quick else 6)
    colour_p2c2 = colour_rows(2 if quick else 6, size=48, factor=2)
    noise_methods = [k for k in noise[0] if k not in ("noise", "member")]
    colour_methods = [k for k in colour[0] if k not in ("seed", "pattern")]
    lines = [
        "# Real-sensor models (issue 16): time against PSNR, this machine (2 cores)",
        "",
        "## Noise: coded_exposure, 64 x 64, T = 8, zoo seed 61",
        "",
        *_table(noise, ["noise", "member"], noise_methods),
        "",
        "## Colour: Bayer coded exposure, 64 x 64, T = 8, colour seeds 10-15",
        "",
        *_table(colour, ["seed", "pattern"], colour_methods),
        "",
        "## Colour p2c2: s = 2, 48 x 48, T = 8, colour seeds 10-15",
        "",
        *_table(
            colour_p2c2,
            ["seed", "pattern"],
            [k for k in colour_p2c2[0] if k not in ("seed", "pattern")],
        ),
        "",
        "First row of each table includes compilation.",
    ]
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "real_captures.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
