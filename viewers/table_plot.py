"""A static figure of an experiment table (the JSON of
`core.experiments.tabulation.aggregate`): one panel per metric, one bar per row (mean over
seeds; error bar: sample standard deviation, where two or more seeds finished), the real
reference as a dashed line."""

from __future__ import annotations

import math
import os

from core.atomic import atomic_path


def plot_table(table: dict, out: str | os.PathLike) -> None:
    """Write `table_figure(table)` as PNG."""
    fig = table_figure(table)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")


def table_figure(table: dict):
    """The figure (a matplotlib `Figure` on the Agg canvas). Rows without a finished seed get
    no bar ("not measured"), nor rows whose reports lack the score ("not in its reports");
    a row with one seed gets "n = 1" above its bar instead of an error bar."""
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
        summaries = [row["metrics"][key] for row in rows]
        heights = [s["mean"] or 0.0 for s in summaries]
        ax.bar(positions, heights, color="tab:blue", alpha=0.8)
        ax.set_ymargin(0.12)  # room above the tallest bar for its "n = 1"
        spread = [(x, s) for x, s in zip(positions, summaries, strict=True) if s["n"] >= 2]
        if spread:  # a spread needs two seeds: a row with one gets "n = 1", not a flat cap
            ax.errorbar([x for x, _ in spread], [s["mean"] for _, s in spread],
                        yerr=[s["std"] for _, s in spread], fmt="none", ecolor="black",
                        capsize=3, linewidth=1)  # fmt: skip
        for x, summary, row in zip(positions, summaries, rows, strict=True):
            if summary["mean"] is None:  # no finished seed, or reports older than this score
                text = "not in its reports" if row["seeds"] else "not measured"
                ax.text(x, 0, text, rotation=90, ha="center", va="bottom", fontsize=7)
            elif summary["n"] == 1:
                ax.text(x, summary["mean"], "n = 1", ha="center", va="bottom", fontsize=7)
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
    return fig
