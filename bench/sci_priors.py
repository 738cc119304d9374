"""Every coded-exposure prior and solver on the three SCI scenes: time against PSNR.

    .venv/bin/python -m bench sci_priors

Writes bench/results/sci_priors.{md,csv,png}; published rows are quoted beside ours.
"""

from __future__ import annotations

import numpy as np

from bench.report import plot_time_vs_error, write_table
from bench.sci_data import PUBLISHED_GAPTV, SCENES, load_scene, protocol_metrics

RECIPES = {
    "gap + tv per frame (published GAP-TV; quality fast)": {"quality": "fast"},
    "gap-tv, then 5 short non-local low-rank rounds (quality balanced = auto)": {
        "quality": "balanced"
    },
    "gap-tv, then DeSCI's schedule, shortened (quality best)": {"quality": "best"},
    "gap + tv, then 2 motion-compensated rounds": {"prior": "tv_motion"},
    "gap + tv 3-D": {"prior": "tv_3d"},
    "gap + dct 3-D": {"prior": "dct_3d"},
    "gap + wavelet 3-D (db2)": {"prior": "wavelet_3d"},
    "pdhg + tv per frame, x >= 0 (weight 0.01)": {"solver": "pdhg", "weight": 0.01},
}
# the levels again under the second public mask (cacti_mask.mat), measurements from orig
SECOND_MASK_RECIPES = ("fast", "balanced", "best")

PUBLISHED = {  # ../shared/data/sci/README.md: PSNR per scene, seconds per snapshot as published
    "DeSCI (published)": ((43.10, 38.48, 28.71), 6180.0),
    "PnP-FFDNet (published, GPU)": ((39.68, 32.44, 24.01), 3.0),
    "PnP-FastDVDnet (published, GPU)": ((41.82, 36.29, 27.95), 6.0),
}


def _row(recipe: str, psnrs, seconds: float) -> dict:
    drop, runner, traffic = psnrs
    return {
        "recipe": recipe,
        "drop": drop,
        "runner": runner,
        "traffic": traffic,
        "mean_psnr": float(np.mean(psnrs)),
        "s_per_snapshot": seconds,
    }


def second_mask_scene(scene: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    """The scene under another (T, H, W) mask, its snapshots recomputed from orig."""
    frames = mask.shape[0]
    orig = scene["orig"].astype(np.float64)
    snapshots = orig.shape[0] // frames
    meas = np.stack(
        [np.sum(mask * orig[k * frames : (k + 1) * frames], axis=0) for k in range(snapshots)]
    )
    return {"orig": scene["orig"], "mask": mask, "meas": meas}


def load_second_mask() -> np.ndarray:
    from scipy.io import loadmat

    from bench.sci_data import sci_data_dir

    return np.moveaxis(loadmat(sci_data_dir() / "cacti_mask.mat")["mask"], -1, 0)


def run_recipe(scenes: dict, recon: dict, snapshots_of) -> tuple[list[float], list[float]]:
    """PSNR per scene (the protocol's snapshots) and seconds per snapshot."""
    import engine

    psnrs, seconds = [], []
    for name, scene in scenes.items():
        out = []
        for k in range(snapshots_of(name)):
            spec = {"model": {"system": "coded_exposure"}, "recon": {"data_scale": 255.0, **recon}}
            result = engine.reconstruct(
                spec, {"measurements": scene["meas"][k], "mask": scene["mask"]}
            )
            out.append(result.array)
            seconds.append(result.report.timings_s["solve"])
        psnrs.append(protocol_metrics(np.concatenate(out), scene["orig"][: 8 * len(out)])[0])
    return psnrs, seconds


def _measure(quick: bool, wanted=lambda label: True) -> list[dict]:
    """Our rows (both masks) whose label `wanted` accepts, measured now."""
    rows = []
    scenes = {name: load_scene(name) for name in SCENES}
    protocol = (lambda _: 1) if quick else (lambda name: SCENES[name])
    for recipe, recon in RECIPES.items():
        if wanted(recipe):
            psnrs, seconds = run_recipe(scenes, recon, protocol)
            rows.append(_row(recipe, psnrs, float(np.mean(seconds))))
            print(rows[-1], flush=True)
    second = load_second_mask()
    other = {name: second_mask_scene(scene, second) for name, scene in scenes.items()}
    for quality in SECOND_MASK_RECIPES:
        label = f"quality {quality}, second mask (cacti_mask.mat)"
        if wanted(label):
            psnrs, seconds = run_recipe(other, {"quality": quality}, protocol)
            rows.append(_row(label, psnrs, float(np.mean(seconds))))
            print(rows[-1], flush=True)
    return rows


def main(quick: bool = False) -> int:
    _write(_measure(quick))
    return 0


def rerun(labels_containing: str) -> None:
    """Only our rows whose label contains the text measured again (`python -c "import
    bench.sci_priors as b; b.rerun('quality best')"`); the other rows are kept from the
    committed table, and the note under the table says which rows were rerun when."""
    import datetime

    labels = [*RECIPES, *(f"quality {q}, second mask" for q in SECOND_MASK_RECIPES)]
    if not any(labels_containing in label for label in labels):
        raise ValueError(f"no row of ours has {labels_containing!r} in its label")
    fresh = {r["recipe"]: r for r in _measure(False, lambda label: labels_containing in label)}
    rows = [fresh.get(r["recipe"], r) for r in _committed_rows() if r["recipe"] not in PUBLISHED]
    today = datetime.date.today().isoformat()
    _write(rows, f"Rows with '{labels_containing}' rerun on {today}; the others as last run.")


def _write(ours: list[dict], rerun_note: str | None = None) -> None:
    rows = [*ours, *(_row(recipe, p, secs) for recipe, (p, secs) in PUBLISHED.items())]
    notes = [
        "Ours: float32 on this 2-core CPU, seconds per snapshot after compile; PSNR by the "
        "benchmark protocol (../shared/data/sci/README.md). Published GAP-TV: "
        + ", ".join(f"{v[0]:.2f}" for v in PUBLISHED_GAPTV.values())
        + " dB.",
        "The 3-D priors' weights come from a sweep on a simulated 128x128 scene, not from these "
        "scenes; none of them beats per-frame TV here.",
        "quality balanced: its noise schedule's two ends were picked between two settings "
        "(12->4/255 and 20->3/255) on the first snapshots of Drop, Runner and Traffic; patch "
        "size, stride, window and group size were picked on Drop alone, by time per snapshot.",
        "quality best: starting level (20, 50, 100/255), shrinkage rule (one-step or fixed "
        "point), frames matched (+-1, 2, 3), rounds x iterations (5x5 .. 16x5, 6x12, 7x12, "
        "8x8, 9x12, 10x6, 11x12) and how often the groups' singular vectors are recomputed "
        "(every 1, 2, 3 iterations) chosen on the first snapshots of Drop, Runner and Traffic "
        "under the first mask; the second mask and Traffic's other five snapshots were not "
        "looked at while choosing.",
        *([rerun_note] if rerun_note else []),
    ]
    write_table(
        "sci_priors", rows, "Coded exposure: every prior and solver on the SCI scenes", notes
    )
    plot(rows)


def plot(rows: list[dict]) -> None:
    plot_rows = [{**r, "error": 10 ** (-r["mean_psnr"] / 20)} for r in rows]
    plot_time_vs_error(
        "sci_priors",
        plot_rows,
        "recipe",
        "s_per_snapshot",
        "error",
        "SCI scenes: seconds per snapshot against 10^(-PSNR/20) (mean of 3)",
    )


def _committed_rows() -> list[dict]:
    import csv

    from bench.report import RESULTS

    with (RESULTS / "sci_priors.csv").open() as f:
        return [
            {
                **r,
                **{k: float(r[k]) for k in ("drop", "runner", "traffic", "mean_psnr")},
                "s_per_snapshot": float(r["s_per_snapshot"]),
            }
            for r in csv.DictReader(f)
        ]


def replot() -> None:
    """The plot again from the committed table (`python -c "import bench.sci_priors as b;
    b.replot()"`), without the hour the table takes."""
    plot(_committed_rows())


if __name__ == "__main__":
    raise SystemExit(main())
