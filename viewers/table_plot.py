"""A static figure of an experiment table (the JSON of
`core.experiments.tabulation.aggregate`): one panel per metric, one bar per row (mean over
seeds, error bar: sample standard deviation), the real reference as a dashed line."""

from __future__ import annotations

import math
import os

from core.atomic import atomic_path


def plot_table(table: dict, out: str | os.PathLike) -> None:
    """Write the figure as PNG. Rows without a finished seed get no bar ("not measured"), nor
    rows whose reports lack the score ("not in its reports")."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # Agg only, no pyplot state
    from matplotlib.figure import Figure

    metrics = table["metrics"]
    rows = table["rows"]
    columns = min(3, max(1, len(metrics)))
    lines = max(1, math.ceil(len(metrics) / columns))
    width = max(4.0, 0.55 * len(rows) + 1.5)
    fig = Figure(figsize=(width * columns, 3.6 * lines), dpi=110)
    FigureCanvasAgg(fig)
    labels = [row["label"] for row in rows]
    positions = list(range(len(rows)))
    for index, metric in enumerate(metrics):
        ax = fig.add_subplot(lines, columns, index + 1)
        key = metric["key"]
        means = [row["metrics"][key]["mean"] for row in rows]
        spreads = [row["metrics"][key]["std"] or 0.0 for row in rows]
        heights = [0.0 if m is None else m for m in means]
        ax.bar(positions, heights, yerr=spreads, capsize=3, color="tab:blue", alpha=0.8)
        for x, mean, row in zip(positions, means, rows, strict=True):
            if mean is None:  # no finished seed, or reports from before this score existed
                text = "not in its reports" if row["seeds"] else "not measured"
                ax.text(x, 0, text, rotation=90, ha="center", va="bottom", fontsize=7)
        real = table["real"][key]["mean"]
        if real is not None:
            ax.axhline(real, color="tab:green", linestyle="--", linewidth=1, label="real")
            ax.legend(fontsize=7)
        ax.set_title(metric["label"], fontsize=9)
        ax.set_xticks(positions)
        ax.set_xticklabels(labels, rotation=30, ha="right", fontsize=7)
        ax.grid(axis="y", alpha=0.3)
    seeds = ", ".join(map(str, table["seeds"]))
    fig.suptitle(f"{table['title']} ({table['iterations']:,} iterations, seeds {seeds}; "
                 "mean ± sample std)", fontsize=9)  # fmt: skip
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
