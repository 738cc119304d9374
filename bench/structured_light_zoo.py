"""Structured light over the media zoo (scenes.structured_light_zoo): per-ray methods against
cs_3d, time and NRMSE, at compressions 1/16 .. 1/2, and the temporal coupling on a drifting
plume.

    .venv/bin/python -m bench structured_light_zoo [--quick]
    .venv/bin/python -m bench.structured_light_zoo rows    (part 4 alone)

1. Every still kind x seeds x m = D/16 .. D/2, D = 32 on a 24 x 24 grid of rays (quick: 2
   seeds, 1/8 and 1/4): NRMSE and engine seconds for ls, cs_gradient, cs_both, cs_3d, auto.
2. The weight across rays: cs_3d's rule at several shares (engine.systems.structured_light.
   ACROSS_SHARE) on the same members, so the constant's choice can be checked off its
   fitting set.
3. The drifting plume (6 steps, 0.5 voxel per step): independent and smooth, per ray and cs_3d.
4. Per-row codes (patterns (m, D, H), one code per camera row), the still kinds at 1/8 and
   1/4: cs_3d and the per-ray programs on that capture, and per-ray cs_both on the same medium
   under stripes (the capture Gu et al. make).
Writes bench/results/structured_light_zoo*.{md,csv} and structured_light_zoo.png.
"""

from __future__ import annotations

import time

import numpy as np

from bench.report import plot_error_against, write_table

METHODS = ("ls", "cs_gradient", "cs_both", "cs_3d", "auto")
DEPTH, SIZE = 32, 24


def _run(capture: dict, **model) -> tuple[float, float, str]:
    import engine

    t0 = time.perf_counter()
    result = engine.reconstruct({"model": {"system": "structured_light", **model}}, capture)
    seconds = time.perf_counter() - t0
    return result.report.metrics.nrmse, seconds, result.report.model["method"]


def still_rows(seeds: tuple[int, ...], divisors: tuple[int, ...]) -> list[dict]:
    from scenes.structured_light_zoo import STILL_KINDS, capture

    rows = []
    for kind in STILL_KINDS:
        for seed in seeds:
            for k in divisors:
                member = capture(kind, DEPTH, SIZE, DEPTH // k, seed)
                for method in METHODS:
                    nrmse, seconds, chosen = _run(member, method=method)
                    rows.append(
                        {
                            "kind": kind,
                            "seed": seed,
                            "compression": 1 / k,
                            "method": method,
                            "chosen": chosen,
                            "nrmse": nrmse,
                            "seconds": seconds,
                        }
                    )
                    print(rows[-1], flush=True)
    return rows


def summary(rows: list[dict]) -> list[dict]:
    """Per kind and compression: each method's median NRMSE and seconds, and on how many
    members cs_3d beat per-ray cs_both."""
    out = []
    keys = dict.fromkeys((r["kind"], r["compression"]) for r in rows)
    for kind, compression in keys:
        mine = [r for r in rows if r["kind"] == kind and r["compression"] == compression]
        row = {"kind": kind, "compression": compression}
        for method in METHODS:
            these = [r for r in mine if r["method"] == method]
            row[f"{method}_nrmse"] = float(np.median([r["nrmse"] for r in these]))
        per_ray = {}  # the better of the two per-ray L1 programs on each member
        for r in mine:
            if r["method"] in ("cs_gradient", "cs_both"):
                per_ray[r["seed"]] = min(per_ray.get(r["seed"], np.inf), r["nrmse"])
        coupled = {r["seed"]: r["nrmse"] for r in mine if r["method"] == "cs_3d"}
        row["cs_3d_better"] = f"{sum(coupled[s] < per_ray[s] for s in per_ray)}/{len(per_ray)}"
        row["cs_3d_over_best_per_ray"] = float(
            np.median([coupled[s] / per_ray[s] for s in per_ray])
        )
        row["cs_3d_seconds"] = float(
            np.median([r["seconds"] for r in mine if r["method"] == "cs_3d"])
        )
        row["cs_both_seconds"] = float(
            np.median([r["seconds"] for r in mine if r["method"] == "cs_both"])
        )
        out.append(row)
    return out


def share_rows(seeds: tuple[int, ...], divisors: tuple[int, ...], shares) -> list[dict]:
    from engine.systems import structured_light as system
    from scenes.structured_light_zoo import STILL_KINDS, capture

    kept = system.ACROSS_SHARE
    rows = []
    try:
        for share in shares:
            system.ACROSS_SHARE = share
            ratios = []
            for kind in STILL_KINDS:
                for seed in seeds:
                    for k in divisors:
                        member = capture(kind, DEPTH, SIZE, DEPTH // k, seed)
                        coupled = _run(member, method="cs_3d")[0]
                        per_ray = min(_run(member, method=m)[0] for m in ("cs_gradient", "cs_both"))
                        ratios.append(coupled / per_ray)
            rows.append(
                {
                    "across_share": share,
                    "members": len(ratios),
                    "median_cs_3d_over_best_per_ray": float(np.median(ratios)),
                    "worst": float(np.max(ratios)),
                    "best": float(np.min(ratios)),
                    "better_than_best_per_ray": f"{sum(r < 1 for r in ratios)}/{len(ratios)}",
                }
            )
            print(rows[-1], flush=True)
    finally:
        system.ACROSS_SHARE = kept
    return rows


def plume_rows(seeds: tuple[int, ...]) -> list[dict]:
    from scenes.structured_light_zoo import capture

    rows = []
    for seed in seeds:
        member = capture("drifting_plume", DEPTH, SIZE, DEPTH // 4, seed, frames=6)
        for method in ("cs_both", "cs_3d"):
            for temporal in ("independent", "smooth"):
                nrmse, seconds, _ = _run(member, method=method, temporal=temporal)
                rows.append(
                    {
                        "seed": seed,
                        "method": method,
                        "temporal": temporal,
                        "nrmse": nrmse,
                        "seconds": seconds,
                    }
                )
                print(rows[-1], flush=True)
    return rows


def main(quick: bool = False) -> int:
    seeds = (0, 1) if quick else (0, 1, 2, 3)
    divisors = (8, 4) if quick else (16, 8, 4, 2)
    rows = still_rows(seeds, divisors)
    write_table(
        "structured_light_zoo_members",
        rows,
        f"Structured light zoo: every member, D = {DEPTH}, {SIZE} x {SIZE} rays, noise-free",
        ["seconds: the whole engine call (2-core CPU); chosen: what auto picked."],
    )
    write_table(
        "structured_light_zoo",
        summary(rows),
        "Structured light zoo: median NRMSE per kind and compression, cs_3d against per ray",
        [
            f"D = {DEPTH}, {SIZE} x {SIZE} rays, random binary stripes, noise-free; seeds "
            f"{', '.join(map(str, seeds))}; cs_3d_better: members where cs_3d's NRMSE is below "
            "the better of per-ray cs_gradient and cs_both's."
        ],
    )
    plot_error_against(
        "structured_light_zoo",
        [
            {"method": r["method"], "compression": r["compression"], "nrmse": r["nrmse"]}
            for r in summary_rows_for_plot(rows)
        ],
        "method",
        "compression",
        "nrmse",
        "Structured light zoo: median NRMSE, still media",
    )
    write_table(
        "structured_light_zoo_share",
        share_rows(seeds[:2], divisors, (0.25, 0.5, 1.0)),
        "Structured light zoo: cs_3d's weight across rays, the share of the gradient rule",
        [
            "Seeds 0-1 of the zoo, all still kinds and compressions; the ratio is against the "
            "better of per-ray cs_gradient and cs_both on each member."
        ],
    )
    write_table(
        "structured_light_zoo_plume",
        plume_rows(seeds[:2]),
        "Structured light zoo: a drifting plume, 6 steps, 0.5 voxel a step, m = D/4",
        ["temporal smooth: the L1 of each voxel's change between steps, weight 1."],
    )
    write_row_codes(seeds[:2] if quick else seeds)
    return 0


def row_code_rows(seeds: tuple[int, ...], divisors: tuple[int, ...]) -> list[dict]:
    """Per member: NRMSE and seconds of cs_3d and the per-ray programs under per-row codes,
    and of per-ray cs_both under stripes; cs_3d's ratios to both."""
    from scenes.structured_light_zoo import STILL_KINDS, capture

    rows = []
    for kind in STILL_KINDS:
        for seed in seeds:
            for k in divisors:
                m = DEPTH // k
                stripes = _run(capture(kind, DEPTH, SIZE, m, seed), method="cs_both")[0]
                member = capture(kind, DEPTH, SIZE, m, seed, codes="rows")
                per_ray = min(_run(member, method=p)[0] for p in ("cs_gradient", "cs_both"))
                coupled, seconds, _ = _run(member, method="cs_3d")
                rows.append(
                    {
                        "kind": kind,
                        "seed": seed,
                        "compression": 1 / k,
                        "stripes_cs_both": stripes,
                        "rows_best_per_ray": per_ray,
                        "rows_cs_3d": coupled,
                        "cs_3d_seconds": seconds,
                        "over_stripes_cs_both": coupled / stripes,
                        "over_rows_best_per_ray": coupled / per_ray,
                    }
                )
                print(rows[-1], flush=True)
    return rows


def write_row_codes(seeds: tuple[int, ...]) -> None:
    rows = row_code_rows(seeds, (8, 4))
    summary = []
    for compression in sorted({r["compression"] for r in rows}):
        for kind in dict.fromkeys(r["kind"] for r in rows):
            these = [r for r in rows if r["kind"] == kind and r["compression"] == compression]
            summary.append(
                {
                    "kind": kind,
                    "compression": compression,
                    **{
                        key: float(np.median([r[key] for r in these]))
                        for key in (
                            "stripes_cs_both",
                            "rows_best_per_ray",
                            "rows_cs_3d",
                            "over_stripes_cs_both",
                            "over_rows_best_per_ray",
                            "cs_3d_seconds",
                        )
                    },
                }
            )
    notes = [
        f"D = {DEPTH}, {SIZE} x {SIZE} rays, noise-free, seeds {', '.join(map(str, seeds))} "
        "(medians). stripes_cs_both: per-ray cs_both on the medium under random stripes (m, D); "
        "rows_*: the same medium under random per-row codes (m, D, H); rows_best_per_ray: the "
        "better of per-ray cs_gradient and cs_both there; the ratios are per member, then the "
        "median; seconds: the whole engine call of cs_3d (with the held-out share at m >= 8)."
    ]
    write_table("structured_light_zoo_rows", summary, "Structured light zoo: per-row codes", notes)
    write_table(
        "structured_light_zoo_rows_members", rows, "Structured light zoo: per-row codes", notes
    )


def summary_rows_for_plot(rows: list[dict]) -> list[dict]:
    out = []
    for method in METHODS:
        for compression in sorted({r["compression"] for r in rows}):
            these = [
                r["nrmse"]
                for r in rows
                if r["method"] == method and r["compression"] == compression
            ]
            out.append(
                {"method": method, "compression": compression, "nrmse": float(np.median(these))}
            )
    return out


if __name__ == "__main__":
    import sys

    if sys.argv[1:] == ["rows"]:
        write_row_codes((0, 1, 2, 3))
        raise SystemExit(0)
    raise SystemExit(main(quick="--quick" in sys.argv[1:]))
