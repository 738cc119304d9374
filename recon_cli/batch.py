"""Batch commands over a running service: a progress bar, reprocessing, a report table."""

from __future__ import annotations

import csv
import io
import sys
from typing import Any, TextIO

TERMINAL = {"COMPLETE", "EXECUTOR_ERROR", "SYSTEM_ERROR", "CANCELED"}
BAR = 30


def progress_line(statuses: dict[str, dict[str, Any]]) -> str:
    """One line: a bar of the mean progress, counts by state, and the stage of a single job."""
    values = list(statuses.values())
    fraction = sum(1.0 if s["state"] in TERMINAL else s["progress"] for s in values) / len(values)
    filled = round(fraction * BAR)
    counts: dict[str, int] = {}
    for s in values:
        counts[s["state"]] = counts.get(s["state"], 0) + 1
    states = ", ".join(f"{n} {state}" for state, n in sorted(counts.items()))
    stage = f" {values[0].get('stage') or values[0]['state']}" if len(values) == 1 else ""
    return f"[{'#' * filled}{'.' * (BAR - filled)}] {100 * fraction:5.1f}%{stage} ({states})"


def printer(stream: TextIO = sys.stderr):
    """on_status for Client.wait_all: rewrites one line on a terminal, else a line per change."""
    last = [""]

    def show(statuses: dict[str, dict[str, Any]]) -> None:
        line = progress_line(statuses)
        if stream.isatty():
            stream.write("\r" + line)
        elif line != last[0]:
            stream.write(line + "\n")
        last[0] = line
        stream.flush()

    return show


REPORT_COLUMNS = [
    "id",
    "system",
    "state",
    "tags",
    "total_s",
    "solve_s",
    "iterations",
    "residual",
    "psnr",
    "ssim",
    "nrmse",
]
PROVENANCE_COLUMNS = ["git_commit", "recon", "jax", "jaxlib", "device", "host", "inputs_sha256"]


def _provenance_cells(report: dict[str, Any]) -> dict[str, Any]:
    found = report.get("provenance") or {}
    versions = found.get("versions") or {}
    digests = found.get("inputs_sha256") or {}
    return {
        "git_commit": (found.get("git_commit") or "")[:12],
        **{name: versions.get(name) or "" for name in ("recon", "jax", "jaxlib")},
        "device": found.get("device", ""),
        "host": found.get("host", ""),
        "inputs_sha256": " ".join(f"{role}={d[:12]}" for role, d in digests.items()),
    }


def report_rows(
    client, jobs: list[dict[str, Any]], provenance: bool = False
) -> list[dict[str, Any]]:
    """provenance: also where each result came from (PROVENANCE_COLUMNS)."""
    columns = REPORT_COLUMNS + (PROVENANCE_COLUMNS if provenance else [])
    rows = []
    for job in jobs:
        row = {c: "" for c in columns}
        row.update(
            id=job["id"], system=job["system"], state=job["state"], tags=" ".join(job["tags"])
        )
        if job["state"] == "COMPLETE":
            report = client.report(job["id"])
            metrics = report.get("metrics") or {}
            row.update(
                total_s=report["timings_s"].get("total", ""),
                solve_s=report["timings_s"].get("solve", ""),
                iterations=report["solver"]["iterations"],
                residual=report["residual"],
                psnr=metrics.get("psnr", ""),
                ssim=metrics.get("ssim", ""),
                nrmse=metrics.get("nrmse", ""),
            )
            if provenance:
                row.update(_provenance_cells(report))
        rows.append(row)
    return rows


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def format_rows(rows: list[dict[str, Any]], fmt: str) -> str:
    columns = list(rows[0]) if rows else REPORT_COLUMNS
    if fmt == "csv":
        out = io.StringIO()
        writer = csv.DictWriter(out, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
        return out.getvalue()
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_cell(r[c]) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"
