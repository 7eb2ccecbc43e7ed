"""The training figure: validation panels appear only when a run logged validation scores."""

import json

import pytest
from PIL import Image

from viewers.training_plot import plot_runs, read_metrics


def _log(folder, with_scores: bool):
    rows = [
        {"iteration": i, "d_loss": 1.0 / i, "g_loss": 0.5, "d_real": 0.2, "d_fake": -0.2}
        for i in range(1, 6)
    ]
    if with_scores:
        rows.insert(3, {"iteration": 3, "val_accuracy": 0.4, "val_fid_w": 9.0, "val_fid_m": 12.0})
        rows.append({"iteration": 5, "val_accuracy": 0.7, "val_fid_w": 3.0, "val_fid_m": 5.0})
    folder.mkdir()
    (folder / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return read_metrics(folder)


def test_validation_scores_add_two_panels(tmp_path):
    plain, scored = _log(tmp_path / "a", False), _log(tmp_path / "b", True)
    plot_runs({"a": plain}, tmp_path / "plain.png", window=2)
    plot_runs({"a": plain, "b": scored}, tmp_path / "scored.png", window=2)
    with Image.open(tmp_path / "plain.png") as a, Image.open(tmp_path / "scored.png") as b:
        assert b.width > 1.8 * a.width and a.height == b.height


@pytest.fixture
def drawn(monkeypatch) -> dict:
    """The y values of every line plotted from now on, by label."""
    from matplotlib.axes import Axes

    lines = {}
    plot = Axes.plot

    def recording(ax, *args, label=None, **kwargs):
        lines[label] = list(args[1]) if len(args) > 1 else None
        return plot(ax, *args, label=label, **kwargs)

    monkeypatch.setattr(Axes, "plot", recording)
    return lines


def test_a_several_person_run_draws_fid_a_beside_fid_w(tmp_path, drawn):
    scored = _log(tmp_path / "b", True)
    for row in scored:
        if "val_fid_w" in row:
            row["val_fid_a"] = 2 * row["val_fid_w"]
    plot_runs({"b": scored}, tmp_path / "scored.png", window=2)
    assert drawn["b FID^a"] == [18.0, 6.0]
    assert drawn["b"] == [9.0, 3.0]  # FID_w, drawn after Accuracy under the same label


def test_the_diversity_and_closest_pair_ratios_are_drawn_in_a_fifth_panel(tmp_path, drawn):
    scored = _log(tmp_path / "b", True)
    for row in scored:
        if "val_fid_w" in row:
            row["val_closest_pair_ratio"] = row["val_accuracy"] / 2
            row["val_diversity_ratio"] = row["val_accuracy"] * 2
            row["val_worst_class_accuracy"] = row["val_accuracy"] / 4
    plot_runs({"b": _log(tmp_path / "c", True)}, tmp_path / "four.png", window=2)
    drawn.clear()  # only the five-panel figure's lines
    plot_runs({"b": scored}, tmp_path / "five.png", window=2)
    assert drawn["b closest pair"] == [0.2, 0.35]
    assert drawn["b Diversity"] == [0.8, 1.4]
    assert drawn["b worst class"] == [10.0, 17.5]  # per cent, in the Accuracy panel
    with Image.open(tmp_path / "four.png") as a, Image.open(tmp_path / "five.png") as b:
        assert b.width > 1.15 * a.width and a.height == b.height
