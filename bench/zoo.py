"""Every system over a sample of the scene zoo: the gain in PSNR over its naive baseline
(scenes.zoo_captures) on each member, min / median / max, and the time.

`python -m bench zoo` (18 members a system; --quick: 6) writes bench/results/zoo.md, .csv,
.png; `python -m bench.zoo --members N --systems a,b` runs a chosen part, written to
zoo_a_b.md / .csv / .png so that it never replaces the whole zoo's table.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from scenes import zoo
from scenes.zoo_captures import MAKERS, case, psnr

RESULTS = Path(__file__).parent / "results"


def run_case(system: str, member: zoo.Member, **recon) -> dict:
    import engine
    from api_schemas import parse_spec

    c = case(system, member)
    spec = parse_spec({"model": c.model, "recon": {**c.recon, **recon}})
    t0 = time.perf_counter()
    result = engine.reconstruct(spec, c.arrays)
    seconds = time.perf_counter() - t0
    ours, base = psnr(result.array, c.truth), psnr(c.baseline, c.truth)
    return {
        "system": system,
        "member": member.label(),
        "baseline": c.baseline_name,
        "baseline_psnr": base,
        "ours_psnr": ours,
        "gain_db": ours - base,
        "seconds": seconds,
    }


RECORDED_SYSTEMS = ["coded_exposure", "p2c2", "flexible_voxels"]  # video in, video out


def main(quick: bool = False) -> None:
    run(members=6 if quick else 18, seed=100, systems=list(MAKERS))
    if zoo.recorded_available():
        run(3 if quick else 9, 100, RECORDED_SYSTEMS, families=("recorded",))


def cli(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.zoo")
    parser.add_argument("--members", type=int, default=18)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--systems", default=",".join(MAKERS))
    parser.add_argument(
        "--recorded", action="store_true", help="the recorded SCI videos instead of the zoo"
    )
    parser.add_argument(
        "--into-whole",
        action="store_true",
        help="replace these systems' rows in the whole table (zoo or zoo_recorded) instead of "
        "writing a table of their own; the sample must be the whole table's",
    )
    args = parser.parse_args(argv)
    families = ("recorded",) if args.recorded else zoo.FAMILIES
    run(args.members, args.seed, args.systems.split(","), families, args.into_whole)


def run(
    members: int,
    seed: int,
    systems: list[str],
    families: tuple[str, ...] = zoo.FAMILIES,
    into_whole: bool = False,
) -> None:
    rows = []
    for system in systems:
        for member in zoo.sample(members, seed=seed, families=families):
            row = run_case(system, member)
            rows.append(row)
            print(
                f"{system:18s} {row['member']:42s} base {row['baseline_psnr']:6.2f} "
                f"ours {row['ours_psnr']:6.2f} gain {row['gain_db']:+6.2f} "
                f"{row['seconds']:6.2f}s",
                flush=True,
            )
    # a part of the systems goes to its own files: it must not replace the whole zoo's table
    recorded = families == ("recorded",)
    whole = set(systems) == set(RECORDED_SYSTEMS if recorded else MAKERS)
    base = "zoo_recorded" if recorded else "zoo"
    if into_whole and not whole:
        rows, note = _into_whole(base, rows, members, seed, systems)
        write(rows, members, seed, base, note)
        return
    write(rows, members, seed, base + ("" if whole else "_" + "_".join(systems)))


def _into_whole(
    base: str, rows: list[dict], members: int, seed: int, systems: list[str]
) -> tuple[list[dict], str]:
    """The whole table's rows with these systems' replaced by the new run's, in its order."""
    import csv
    import datetime

    with (RESULTS / f"{base}.csv").open() as f:
        kept = list(csv.DictReader(f))
    header = (RESULTS / f"{base}.md").read_text().splitlines()[0]
    if f"({members} members each, sample seed {seed};" not in header:
        raise SystemExit(
            f"{base}.md is not a table of {members} members of sample seed {seed}: rerun "
            "the whole zoo instead"
        )
    for row in kept:
        for key in ("baseline_psnr", "ours_psnr", "gain_db", "seconds"):
            row[key] = float(row[key])
    merged: list[dict] = []
    for row in kept:
        if row["system"] in systems:
            if not any(r["system"] == row["system"] for r in merged):
                merged += [r for r in rows if r["system"] == row["system"]]
        else:
            merged.append(row)
    merged += [r for r in rows if r["system"] not in {m["system"] for m in merged}]
    return merged, _rerun_note((RESULTS / f"{base}.md").read_text(), systems, datetime.date.today())


RERUN_HEADING = (
    "Rows rerun alone (`python -m bench.zoo --into-whole`); the others are from the last whole run:"
)


def _rerun_note(old_md: str, systems: list[str], day) -> str:
    """The table's footnote with these systems' rerun dated today: the earlier systems' lines and
    any remarks written under the table are kept (a rerun must not erase when the others ran)."""
    after_table = old_md.split("\n")
    while after_table and not after_table[0].startswith("|"):
        after_table.pop(0)
    while after_table and after_table[0].startswith("|"):
        after_table.pop(0)
    dated = {}
    remarks = []
    for line in after_table:
        if line.startswith("- `") and "`: rerun" in line:
            dated[line[3 : line.index("`:", 3)]] = line
        elif line.strip() and line != RERUN_HEADING:
            remarks.append(line)
    for system in systems:
        dated[system] = f"- `{system}`: rerun alone on {day}"
    return "\n".join([RERUN_HEADING, *dated.values(), *(["", *remarks] if remarks else [])])


def write(rows: list[dict], members: int, seed: int, name: str = "zoo", note: str = "") -> None:
    import csv

    RESULTS.mkdir(exist_ok=True)
    with (RESULTS / f"{name}.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    systems = list(dict.fromkeys(r["system"] for r in rows))
    what = (
        "The video systems over the recorded SCI videos (crops in their own motion, 0-2 % noise)"
        if name.startswith("zoo_recorded")
        else "Every system over the scene zoo"
    )
    lines = [
        f"# {what} ({members} members each, sample seed {seed}; `python -m bench zoo`)",
        "",
        "Gain = PSNR(ours) - PSNR(naive baseline) on each member; time per capture on this "
        "machine (first member includes compilation).",
        "",
        "| system | naive baseline | baseline PSNR median | ours median | gain min | gain "
        "median | gain max | time median (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for system in systems:
        sel = [r for r in rows if r["system"] == system]
        gains = np.array([r["gain_db"] for r in sel])
        lines.append(
            f"| {system} | {sel[0]['baseline']} | "
            f"{np.median([r['baseline_psnr'] for r in sel]):.2f} | "
            f"{np.median([r['ours_psnr'] for r in sel]):.2f} | {gains.min():+.2f} | "
            f"{np.median(gains):+.2f} | {gains.max():+.2f} | "
            f"{np.median([r['seconds'] for r in sel]):.2f} |"
        )
    if note:
        lines += ["", note]
    (RESULTS / f"{name}.md").write_text("\n".join(lines) + "\n")
    _plot(
        rows,
        systems,
        name,
        "The video systems over the recorded SCI videos"
        if name.startswith("zoo_recorded")
        else "Every system over the scene zoo",
    )


def _plot(rows: list[dict], systems: list[str], name: str, what: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    data = [[r["gain_db"] for r in rows if r["system"] == s] for s in systems]
    ax.boxplot(data, whis=(0, 100))
    for i, gains in enumerate(data, start=1):
        ax.scatter(np.full(len(gains), i) + np.linspace(-0.15, 0.15, len(gains)), gains, s=8)
    ax.set_xticks(range(1, len(systems) + 1), systems, rotation=20)
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set_ylabel("gain over the naive baseline (dB)")
    ax.set_title(f"{what}: min / median / max and each member")
    fig.tight_layout()
    fig.savefig(RESULTS / f"{name}.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    cli()
