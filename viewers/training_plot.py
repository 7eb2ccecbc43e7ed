"""A static figure of a run's training curves (``metrics.jsonl``), for the docs."""

from __future__ import annotations

import json
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from core.atomic import atomic_path  # noqa: E402


def read_metrics(path: str | os.PathLike) -> list[dict]:
    """The log lines of a run folder (or of a ``metrics.jsonl`` file)."""
    path = Path(path)
    if path.is_dir():
        path = path / "metrics.jsonl"
    rows = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise ValueError(f"{path}:{number}: not a JSON line ({exc})") from None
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
    """Two panels (losses; D(real) and D(fake)) with one line per run and quantity."""
    fig, (losses, scores) = plt.subplots(1, 2, figsize=(11, 4), dpi=110)
    for name, rows in runs.items():
        it = [r["iteration"] for r in rows]
        for key, style in (("d_loss", "-"), ("g_loss", "--")):
            losses.plot(it, smooth([r[key] for r in rows], window), style, label=f"{name} {key}")
        for key, style in (("d_real", "-"), ("d_fake", "--")):
            scores.plot(it, smooth([r[key] for r in rows], window), style, label=f"{name} {key}")
    losses.set(title="losses", xlabel="iteration")
    scores.set(title="discriminator scores", xlabel="iteration")
    for ax in (losses, scores):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
