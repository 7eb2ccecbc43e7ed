"""A static figure of an experiment table (the JSON of
`core.experiments.tabulation.aggregate`): one panel per metric, one bar per row (mean over
seeds; error bar: sample standard deviation, where two or more seeds finished), the real
reference as a dashed line (one segment per bar where rows have different references); an
FID panel whose values span more than two orders of magnitude on a log axis."""

from __future__ import annotations

import math
import os

from core.atomic import atomic_path
from core.experiments.tabulation import reference_of


def plot_table(table: dict, out: str | os.PathLike) -> None:
    """Write `table_figure(table)` as PNG."""
    fig = table_figure(table)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")


LOG_SCALE_RATIO = 100.0  # an FID panel whose values span more than this gets a log axis


def _spans_orders(key: str, table: dict, summaries: list[dict]) -> bool:
    """Whether the FID panel ``key`` is drawn on a log axis: its means and real references,
    all positive, span more than `LOG_SCALE_RATIO` (a floor of 0.5 beside a run at 900
    would otherwise show the small bars as nothing)."""
    if not key.startswith("fid"):
        return False
    values = [s["mean"] for s in summaries if s["mean"] is not None]
    values += [r["metrics"][key]["mean"] for r in table["references"]
               if r["metrics"][key]["mean"] is not None]  # fmt: skip
    if not values or min(values) <= 0:
        return False
    return max(values) / min(values) > LOG_SCALE_RATIO


def _draw_references(ax, table: dict, key: str) -> None:
    """The real reference as a dashed line across the panel, or, where rows are read against
    different references (other numbers of persons), a dashed segment over each row's bar."""
    references = [r for r in table["references"] if r["metrics"][key]["mean"] is not None]
    if not references:
        return
    if len(table["references"]) == 1:
        ax.axhline(references[0]["metrics"][key]["mean"], color="tab:green", linestyle="--",
                   linewidth=1, label="real")  # fmt: skip
    else:
        label = "real (per persons)"
        for index, row in enumerate(table["rows"]):
            real = reference_of(table, row["name"])["metrics"][key]["mean"]
            if real is not None:
                ax.hlines(real, index - 0.45, index + 0.45, color="tab:green", linestyle="--",
                          linewidth=1.2, label=label)  # fmt: skip
                label = None  # one legend entry
    ax.legend(fontsize=7)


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
        log = _spans_orders(key, table, summaries)
        if log:
            ax.set_yscale("log")
        ax.bar(positions, heights, color="tab:blue", alpha=0.8)
        ax.set_ymargin(0.12)  # room above the tallest bar for its "n = 1"
        spread = [(x, s) for x, s in zip(positions, summaries, strict=True) if s["n"] >= 2]
        if spread:  # a spread needs two seeds: a row with one gets "n = 1", not a flat cap
            upper = [s["std"] for _, s in spread]  # on a log axis, the bar's lower end > 0
            lower = [min(s["std"], 0.9 * s["mean"]) if log else s["std"] for _, s in spread]
            ax.errorbar([x for x, _ in spread], [s["mean"] for _, s in spread],
                        yerr=[lower, upper], fmt="none", ecolor="black", capsize=3,
                        linewidth=1)  # fmt: skip
        for x, summary, row in zip(positions, summaries, rows, strict=True):
            if summary["mean"] is None:  # no finished seed, or reports older than this score
                text = "not in its reports" if row["seeds"] else "not measured"
                ax.text(x, 0.02, text, rotation=90, ha="center", va="bottom", fontsize=7,
                        transform=ax.get_xaxis_transform())  # fmt: skip
            elif summary["n"] == 1:
                ax.text(x, summary["mean"], "n = 1", ha="center", va="bottom", fontsize=7)
        _draw_references(ax, table, key)
        ax.set_title(metric["label"] + (" (log scale)" if log else ""), fontsize=9)
        ax.set_xticks(positions)
        ax.set_xticklabels(labels, rotation=30, ha="right", fontsize=7)
        ax.grid(axis="y", alpha=0.3)
    seeds = ", ".join(map(str, table["seeds"]))
    fig.suptitle(f"{table['title']} ({table['iterations']:,} iterations, seeds {seeds}; "
                 "mean ± sample std)", fontsize=9)  # fmt: skip
    fig.tight_layout()
    return fig
