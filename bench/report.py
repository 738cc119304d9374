"""Write a benchmark's rows as Markdown, CSV and a time-against-error plot."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def write_table(name: str, rows: Sequence[dict], title: str, notes: Sequence[str] = ()) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    columns = list(rows[0])
    with (RESULTS / f"{name}.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    lines = [f"# {title}", "", "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        lines.append("| " + " | ".join(_fmt(row[c]) for c in columns) + " |")
    lines += ["", *notes]
    path = RESULTS / f"{name}.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.2f}" if 1 <= abs(value) < 1e4 else f"{value:.3g}"
    return str(value)


def _axes():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(11, 5), dpi=120)  # room for the legend beside the axes


def _finish(fig, ax, name: str, x_label: str, y_label: str, title: str) -> Path:
    import matplotlib.pyplot as plt

    ax.set_yscale("log")
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    # outside the axes, so that it covers no point (inside, it hid three of sci_priors')
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    path = RESULTS / f"{name}.png"
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_time_vs_error(
    name: str, rows: Sequence[dict], group: str, time_key: str, error_key: str, title: str
) -> Path:
    fig, ax = _axes()
    for index, label in enumerate(sorted({r[group] for r in rows})):
        pts = [(r[time_key], max(r[error_key], 1e-16)) for r in rows if r[group] == label]
        # the colour cycle has ten colours: past ten, the marker tells two groups apart
        marker = "o^sD"[index // 10 % 4]
        ax.scatter(*zip(*pts, strict=True), label=label, s=22, marker=marker)
    ax.set_xscale("log")
    return _finish(fig, ax, name, "seconds (after compile)", error_key, title)


def plot_error_against(
    name: str, rows: Sequence[dict], group: str, x_key: str, error_key: str, title: str
) -> Path:
    """One line per group: error (log) against x (log), e.g. NRMSE against compression."""
    fig, ax = _axes()
    for label in dict.fromkeys(r[group] for r in rows):
        pts = sorted((r[x_key], max(r[error_key], 1e-16)) for r in rows if r[group] == label)
        ax.plot(*zip(*pts, strict=True), marker="o", label=label)
    ax.set_xscale("log", base=2)
    return _finish(fig, ax, name, x_key, error_key, title)


def plot_quality_curve(
    name: str, curve: Sequence[dict], points: Sequence[dict], title: str
) -> Path:
    """PSNR (linear) against seconds (log): one line through `curve` (in order), each of
    `points` a labelled marker; the legend sits outside the axes, so it covers no point."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 5), dpi=120)
    xs = [r["s_per_snapshot"] for r in curve]
    ax.plot(xs, [r["mean_psnr"] for r in curve], marker="o", label="ours, quality auto + budget")
    labels: dict[float, list] = {}  # budgets that gave the same result share one label
    for r in curve:
        labels.setdefault(round(r["mean_psnr"], 2), [r, []])[1].append(f"{r['budget_s']:g}")
    for r, budgets in labels.values():
        ax.annotate(f"{', '.join(budgets)} s", (r["s_per_snapshot"], r["mean_psnr"]), fontsize=7,
                    textcoords="offset points", xytext=(4, -10))  # fmt: skip
    markers = "sD^vP*X<>"
    for i, r in enumerate(points):
        ax.scatter(r["s_per_snapshot"], r["mean_psnr"], marker=markers[i % len(markers)], s=40,
                   label=r["recipe"])  # fmt: skip
    ax.set_xscale("log")
    ax.set_xlabel("seconds per snapshot (after compile)")
    ax.set_ylabel("mean PSNR (dB)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    path = RESULTS / f"{name}.png"
    fig.tight_layout()
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path
