"""Coded exposure along its time curve: quality auto under a time budget, on the SCI scenes.

    .venv/bin/python -m bench sci_curve   (after `bench sci_priors`, whose rows it plots too)

Each budget runs every scene's first snapshot. A worker plans rounds from what a round took
when it last ran a capture of the same shape, so the curve starts from a warm one: balanced
and best run once on Drop first (untimed). Writes bench/results/sci_curve.{md,csv,png}; the
plot puts the published rows and the table's fixed levels (bench/results/sci_priors.csv,
the protocol's snapshots) beside the curve.
"""

from __future__ import annotations

import csv

import numpy as np

from bench.report import RESULTS, plot_quality_curve, write_table
from bench.sci_data import SCENES, load_scene
from bench.sci_priors import _row, run_recipe

BUDGETS_S = (0.5, 2.0, 5.0, 10.0, 20.0, 40.0, 60.0)


def _table_points() -> list[dict]:
    """The published rows and our fixed levels (sci_priors.csv), SCICO and the numpy recipe
    (sci_scico.csv), where those benchmarks have been run."""
    keep = []
    for name, wanted in (
        ("sci_priors", lambda r: "published" in r or "(quality" in r),
        ("sci_scico", lambda r: r.startswith(("SCICO", "numpy"))),
    ):
        path = RESULTS / f"{name}.csv"
        if path.is_file():
            with path.open() as f:
                keep += [r for r in csv.DictReader(f) if wanted(r["recipe"])]
    return [
        {**r, "mean_psnr": float(r["mean_psnr"]), "s_per_snapshot": float(r["s_per_snapshot"])}
        for r in keep
    ]


def main(quick: bool = False) -> int:
    scenes = {name: load_scene(name) for name in SCENES}
    warm = {"drop40": scenes["drop40"]}
    for quality in ("balanced", "best"):
        run_recipe(warm, {"quality": quality}, lambda _: 1)
    rows = []
    for budget in BUDGETS_S[:3] if quick else BUDGETS_S:
        psnrs, seconds = run_recipe(scenes, {"time_budget_s": budget}, lambda _: 1)
        rows.append({"budget_s": budget, **_row("auto", psnrs, float(np.mean(seconds)))})
        print(rows[-1], flush=True)
    write_table(
        "sci_curve",
        rows,
        "Coded exposure: quality auto under a time budget, first snapshot of each scene",
        [
            "Mean PSNR of the three scenes' first snapshots (Traffic's first only, unlike the "
            "protocol's six), seconds per snapshot after compile, this 2-core CPU, a warm "
            "worker (balanced and best run once before).",
        ],
    )
    plot_quality_curve(
        "sci_curve", rows, _table_points(), "SCI scenes: PSNR against seconds per snapshot"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
