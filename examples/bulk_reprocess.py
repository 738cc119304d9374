"""Bulk reprocessing, as a lab scripts it: submit a batch of captures under a tag, reprocess
every one of them with a new spec (on the stored inputs, nothing uploaded again), and gather
both runs' reports into one CSV.

    python examples/bulk_reprocess.py --url http://127.0.0.1:8000 --tag run-7 --out run-7.csv

The captures here are simulated coded-exposure snapshots (with their ground truth, so the CSV
has PSNR); point `captures()` at your own files to use it on real data. RECON_API_KEY is sent
as the bearer key when it is set.
"""

from __future__ import annotations

import argparse
import csv
import os
import tempfile
from pathlib import Path

import numpy as np

from recon_cli.client import Client
from scenes import simulate_coded_exposure

FIRST = {"model": {"system": "coded_exposure"}, "recon": {"data_scale": 255.0, "prior": "tv"}}
SECOND = {
    "model": {"system": "coded_exposure"},
    "recon": {"data_scale": 255.0, "quality": "balanced"},
}
COLUMNS = ["capture", "job", "parent", "tag", "state", "iterations", "solve_s", "psnr", "ssim"]


def captures(folder: Path, count: int, size: int) -> list[dict[str, Path]]:
    """One {role: file} per capture."""
    found = []
    for seed in range(count):
        capture = simulate_coded_exposure(
            snapshots=1, frames_per_snapshot=8, height=size, width=size, seed=seed
        )
        paths = {}
        for role, array in capture.items():
            paths[role] = folder / f"capture{seed}-{role}.npy"
            np.save(paths[role], array)
        found.append(paths)
    return found


def row(client: Client, capture: int, status: dict, tag: str) -> dict:
    out = {c: "" for c in COLUMNS}
    out.update(capture=capture, job=status["id"], parent=status["parent"] or "", tag=tag)
    out["state"] = status["state"]
    if status["state"] == "COMPLETE":
        report = client.report(status["id"])
        metrics = report.get("metrics") or {}
        out.update(
            iterations=report["solver"]["iterations"],
            solve_s=f"{report['timings_s']['solve']:.3f}",
            psnr="" if metrics.get("psnr") is None else f"{metrics['psnr']:.2f}",
            ssim="" if metrics.get("ssim") is None else f"{metrics['ssim']:.4f}",
        )
    return out


def _complete(statuses: dict[str, dict]) -> int:
    return sum(s["state"] == "COMPLETE" for s in statuses.values())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", default=os.environ.get("RECON_URL", "http://127.0.0.1:8000"))
    parser.add_argument("--tag", default="bulk")
    parser.add_argument("--count", type=int, default=4)
    parser.add_argument("--size", type=int, default=48, help="frame side of the captures")
    parser.add_argument("--out", default="bulk.csv")
    args = parser.parse_args()
    client = Client(args.url, api_key=os.environ.get("RECON_API_KEY"))
    new_tag = f"{args.tag}-v2"

    with tempfile.TemporaryDirectory() as tmp:
        batch = [
            client.submit(FIRST, paths, tags=[args.tag])
            for paths in captures(Path(tmp), args.count, args.size)
        ]
    first = client.wait_all([job["id"] for job in batch])
    print(f"{args.tag}: {_complete(first)} of {len(batch)} complete")

    # the batch's jobs, found by their tag, reprocessed with the new spec under a new tag
    order = {job["id"]: n for n, job in enumerate(batch)}
    again = {
        job["id"]: client.reprocess(job["id"], SECOND, tags=[new_tag])
        for job in client.jobs(tag=args.tag)
        if job["id"] in order  # the tag may hold earlier batches too
    }
    second = client.wait_all([job["id"] for job in again.values()])
    print(f"{new_tag}: {_complete(second)} of {len(again)} complete")

    rows = [row(client, order[i], first[i], args.tag) for i in order]
    rows += [
        row(client, order[parent], second[job["id"]], new_tag) for parent, job in again.items()
    ]
    rows.sort(key=lambda r: (r["capture"], r["tag"]))
    with Path(args.out).open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {len(rows)} rows to {args.out}")
    return 0 if all(r["state"] == "COMPLETE" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
