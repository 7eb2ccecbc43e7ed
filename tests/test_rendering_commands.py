"""`montage` and `plot-training`: the figures the docs are made of."""

import numpy as np
import pytest
from PIL import Image
from toy_data import SMALL_D_WIDTHS, small_generator_config, toy_dataset

from core.training import Trainer, TrainingConfig
from main import main
from viewers.montage import HEADER_HEIGHT, LABEL_WIDTH, montage, render_frames
from viewers.training_plot import read_metrics


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    ds = toy_dataset(persons=2)
    Trainer(ds, out, TrainingConfig(iterations=3, batch_size=4, log_every=1),
            generator_config=small_generator_config(ds),
            discriminator_widths=SMALL_D_WIDTHS).run()  # fmt: skip
    return out


def test_render_frames_differ_over_time(walking):
    frames = render_frames(walking, frames=3, size=(120, 100))
    assert [f.shape for f in frames] == [(100, 120, 3)] * 3
    assert np.abs(frames[0].astype(int) - frames[2].astype(int)).sum() > 0
    assert (frames[0] < 200).any()  # something darker than the white background is drawn


def test_montage_layout(walking):
    sheet = montage([("a", [walking]), ("b", [walking, walking])], frames=2, tile=50, gap=10)
    # A header row names the columns (generated | real) and holds the legend of persons.
    assert sheet.size == (LABEL_WIDTH + 2 * (2 * 50 + 10), HEADER_HEIGHT + 2 * 50)


def test_montage_command(run, tmp_path, capsys):
    out = tmp_path / "m.png"
    assert main(["montage", "--checkpoint", str(run / "model.safetensors"), "--persons", "2",
                 "--frames", "2", "--out", str(out)]) == 0  # fmt: skip
    with Image.open(out) as image:
        assert image.height == HEADER_HEIGHT + 3 * 200  # the header, one row per class


def test_plot_training_command(run, tmp_path):
    out = tmp_path / "curves.png"
    assert main(["plot-training", f"toy={run}", "--out", str(out)]) == 0
    with Image.open(out) as image:
        assert image.width > 500
    assert [r["iteration"] for r in read_metrics(run)] == [1, 2, 3]


def test_plot_training_names_bad_line(tmp_path):
    log = tmp_path / "metrics.jsonl"
    log.write_text('{"iteration": 1}\nnot json\n')
    with pytest.raises(ValueError, match=r"metrics.jsonl:2: not valid JSON"):
        read_metrics(log)


def test_montage_with_real_clips_from_a_cache(run, tmp_path, capsys):
    from toy_data import write_toy_cache

    write_toy_cache(tmp_path / "cache", persons=2, clips=6, classes=3)
    out = tmp_path / "m.png"
    assert main(["montage", "--checkpoint", str(run / "model.safetensors"), "--persons", "2",
                 "--frames", "2", "--real", "--data", str(tmp_path / "cache"),
                 "--out", str(out)]) == 0  # fmt: skip
    assert f"real ({tmp_path / 'cache'})" in capsys.readouterr().out
    plain = tmp_path / "plain.png"
    assert main(["montage", "--checkpoint", str(run / "model.safetensors"), "--persons", "2",
                 "--frames", "2", "--out", str(plain)]) == 0  # fmt: skip
    with Image.open(out) as image, Image.open(plain) as one:
        assert image.height == one.height == HEADER_HEIGHT + 3 * 200
        assert image.width - LABEL_WIDTH == 2 * (one.width - LABEL_WIDTH)  # two clips a row
    write_toy_cache(tmp_path / "two", persons=2, clips=4, classes=2)
    assert main(["montage", "--checkpoint", str(run / "model.safetensors"), "--persons", "2",
                 "--real", "--data", str(tmp_path / "two"), "--out", str(out)]) == 2  # fmt: skip
    assert "no clip of class2 in the cache" in capsys.readouterr().err
