"""A static figure of a run's training curves (``metrics.jsonl``), for the docs."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from core import checkpoint  # noqa: E402
from core.atomic import atomic_path  # noqa: E402

# the ratios of the fifth panel: key → (label, line style)
_RATIOS = {
    "val_diversity_ratio": ("Diversity", "o-"),
    "val_closest_pair_ratio": ("closest pair", "s:"),
}


def read_metrics(path: str | os.PathLike) -> list[dict]:
    """The log lines of a run folder (or of a ``metrics.jsonl`` file), a torn last line
    dropped; `CheckpointError` (a ValueError) names the file and line of a damaged one."""
    rows, _ = checkpoint.read_metrics(path)
    return rows


def smooth(values: list[float], window: int) -> list[float]:
    out, acc = [], 0.0
    for i, v in enumerate(values):
        acc += v
        if i >= window:
            acc -= values[i - window]
        out.append(acc / min(i + 1, window))
    return out


def plot_runs(runs: dict[str, list[dict]], out: str | os.PathLike, window: int = 10) -> None:
    """Losses and D(real) / D(fake), one line per run and quantity; with a third and fourth
    panel (validation Accuracy and FID_w, the raw weights dashed where they were scored too,
    the worst class's Accuracy and, for several persons, FID^a dotted) when a run logged validation scores, and a fifth
    (generated over real: the Diversity and, for several persons, the closest pair) when a
    run logged either."""
    steps = {name: [r for r in rows if "d_loss" in r] for name, rows in runs.items()}
    scored = {name: [r for r in rows if "val_fid_w" in r] for name, rows in runs.items()}
    with_ratios = any(_RATIOS.keys() & row.keys() for rows in runs.values() for row in rows)
    panels = (4 + with_ratios) if any(scored.values()) else 2
    fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 4), dpi=110)
    losses, scores = axes[0], axes[1]
    for name, rows in steps.items():
        it = [r["iteration"] for r in rows]
        for key, style in (("d_loss", "-"), ("g_loss", "--")):
            losses.plot(it, smooth([r[key] for r in rows], window), style, label=f"{name} {key}")
        for key, style in (("d_real", "-"), ("d_fake", "--")):
            scores.plot(it, smooth([r[key] for r in rows], window), style, label=f"{name} {key}")
    losses.set(title="losses", xlabel="iteration")
    scores.set(title="discriminator scores", xlabel="iteration")
    if panels >= 4:
        accuracy, fid = axes[2], axes[3]
        for name, rows in scored.items():
            it = [r["iteration"] for r in rows]
            accuracy.plot(it, [100 * r["val_accuracy"] for r in rows], "o-", ms=3, label=name)
            worst = [r for r in rows if "val_worst_class_accuracy" in r]  # since session 28
            if worst:
                accuracy.plot([r["iteration"] for r in worst],
                              [100 * r["val_worst_class_accuracy"] for r in worst], "v:", ms=3,
                              label=f"{name} worst class")  # fmt: skip
            fid.plot(it, [r["val_fid_w"] for r in rows], "o-", ms=3, label=name)
            raw = [r for r in rows if "raw_val_fid_w" in r]  # the raw weights, when scored
            if raw:
                it = [r["iteration"] for r in raw]
                accuracy.plot(it, [100 * r["raw_val_accuracy"] for r in raw], "x--", ms=4,
                              label=f"{name} raw")  # fmt: skip
                fid.plot(it, [r["raw_val_fid_w"] for r in raw], "x--", ms=4, label=f"{name} raw")
            aggregated = [r for r in rows if "val_fid_a" in r]  # several persons
            if aggregated:
                it = [r["iteration"] for r in aggregated]
                fid.plot(it, [r["val_fid_a"] for r in aggregated], "s:", ms=3,
                         label=f"{name} FID^a")  # fmt: skip
        accuracy.set(title="validation Accuracy (%)", xlabel="iteration", ylim=(0, 100))
        fid.set(title="validation FID", xlabel="iteration", yscale="log")
    if panels == 5:
        ratio = axes[4]
        for name, rows in runs.items():
            for key, (what, style) in _RATIOS.items():
                logged = [r for r in rows if key in r]
                if logged:
                    ratio.plot([r["iteration"] for r in logged], [r[key] for r in logged],
                               style, ms=3, label=f"{name} {what}")  # fmt: skip
        ratio.axhline(1.0, color="grey", lw=0.8)  # as varied / as far apart as real
        ratio.set(title="generated / real", xlabel="iteration", ylim=(0, None))
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
