"""multi_exposure's headroom on the scene zoo: what the joint deconvolution could gain over the
best single frame if the offsets and the weight were known, beside what the engine gains.

Per member: the engine (its own offsets, weight and regulariser), the engine given the true
offsets, and the oracle joint deconvolutions with the true offsets and noise weights at the
best weight against the ground truth (l2 and TV, unknown boundary, as the engine's final
solve), each as the gain over the zoo's baseline (the best single-frame Tikhonov deconvolution
at its best weight); and the low-frequency bound 10 log10(sum_k w_k / max_k w_k), the gain
that noise averaging alone gives where every box passes the scene (w_k = 1 / sigma_k^2).

`python -m bench multi_exposure_headroom` (zoo seeds 100 and 11, 18 members each, about 6
minutes; --quick: seed 100's first 6) writes bench/results/multi_exposure_headroom.md, .csv.
"""

from __future__ import annotations

import numpy as np

from bench.report import write_table
from scenes import zoo
from scenes.zoo_captures import PEAK, _rng, case, multi_exposure_offsets, psnr

LENGTHS = (5.0, 9.0, 14.0)  # the zoo's (scenes.zoo_captures.multi_exposure)
NOISE_FLOOR = 0.005
L2_WEIGHTS = np.geomspace(1e-4, 10.0, 16)
TV_WEIGHTS = np.geomspace(1e-5, 1e-2, 10)


def _oracle(c, member, offsets, prior: str, weights) -> float:
    """The best PSNR over `weights` of the joint deconvolution with the true offsets."""
    import jax.numpy as jnp

    from engine import deblur
    from engine.operators.multi_exposure import box_otf

    frames = jnp.asarray(c.arrays["measurements"] / PEAK)
    lengths = np.asarray(LENGTHS)
    sigma = max(member.noise, NOISE_FLOOR) * lengths.max() / lengths
    root = jnp.asarray(sigma.min() / sigma, frames.dtype)[:, None, None]
    pad = int(np.ceil(lengths.max() / 2 + np.abs(offsets).max())) + 8
    padded = deblur.pad_frames(frames, pad) * root
    otf = box_otf(
        padded.shape[1:], jnp.asarray(lengths, frames.dtype), member.direction_deg,
        frames.dtype, offsets,
    ) * root  # fmt: skip
    best = -np.inf
    for weight in weights:
        x, _ = deblur.deconvolve_unknown_boundary(padded, otf, float(weight), pad, prior, 200)
        best = max(best, psnr(np.asarray(x[pad:-pad, pad:-pad]) * PEAK, c.truth))
    return best


def rows(seeds: tuple[int, ...], members: int = 18) -> list[dict]:
    import engine
    from api_schemas import parse_spec

    lengths = np.asarray(LENGTHS)
    weights = (lengths / lengths.max()) ** 2  # 1 / sigma_k^2, relative
    bound = 10 * np.log10(weights.sum() / weights.max())
    out = []
    for seed in seeds:
        for member in zoo.sample(18, seed=seed)[:members]:
            c = case("multi_exposure", member)
            offsets = multi_exposure_offsets(member, LENGTHS, _rng(member, 5))
            base = psnr(c.baseline, c.truth)
            ours = engine.reconstruct(parse_spec({"model": c.model}), c.arrays)
            given = {**c.model, "frame_offsets_px": [float(v) for v in offsets]}
            told = engine.reconstruct(parse_spec({"model": given}), c.arrays)
            out.append(
                {
                    "seed": seed,
                    "member": member.label(),
                    "baseline_psnr": base,
                    "ours_gain_db": psnr(ours.array, c.truth) - base,
                    "true_offsets_gain_db": psnr(told.array, c.truth) - base,
                    "oracle_l2_gain_db": _oracle(c, member, offsets, "l2", L2_WEIGHTS) - base,
                    "oracle_tv_gain_db": _oracle(c, member, offsets, "tv", TV_WEIGHTS) - base,
                    "low_frequency_bound_db": bound,
                    "regularizer": ours.report.model["regularizer"],
                }
            )
            print(out[-1], flush=True)
    return out


def main(quick: bool = False) -> None:
    table = rows((100,), 6) if quick else rows((100, 11))
    notes = [
        "Gains over the zoo's baseline (the best single-frame Tikhonov deconvolution, its "
        "weight chosen with the ground truth). ours: the engine as it runs; "
        "true_offsets: the engine given the true frame_offsets_px; oracle_l2 / oracle_tv: the "
        "joint deconvolution with the true offsets and noise weights at the best of "
        f"{len(L2_WEIGHTS)} / {len(TV_WEIGHTS)} weights against the ground truth (no "
        "non-local refinement); low_frequency_bound: noise averaging alone, with the zoo's "
        "noise law (sigma_k proportional to L_max / L_k).",
    ]
    for family in ("natural", "shapes", "smooth"):
        part = [r for r in table if r["member"].startswith(family)]
        if not part:
            continue
        best = [max(r["oracle_l2_gain_db"], r["oracle_tv_gain_db"]) for r in part]
        notes.append(
            f"{family} ({len(part)} members): ours {min(r['ours_gain_db'] for r in part):+.2f} "
            f"to {max(r['ours_gain_db'] for r in part):+.2f}, with the true offsets "
            f"{min(r['true_offsets_gain_db'] for r in part):+.2f} to "
            f"{max(r['true_offsets_gain_db'] for r in part):+.2f}, the better oracle "
            f"{min(best):+.2f} to {max(best):+.2f} dB"
        )
    write_table(
        "multi_exposure_headroom",
        table,
        "multi_exposure: the engine against oracle joint deconvolutions (zoo)",
        notes,
    )
