"""Video export: exact frame counts and sizes in MP4 and GIF, cancelling, side-by-side scenes,
and ``main.py render`` end to end on a tiny model."""

from __future__ import annotations

import imageio_ffmpeg
import numpy as np
import pytest
import pyvista as pv
from motions import walking_motion
from PIL import Image
from toy_data import SMALL_D_WIDTHS, small_generator_config, toy_dataset

from core.training import Trainer, TrainingConfig
from main import main
from viewers.side_by_side import SideBySideScene, centred
from viewers.video import (
    VideoSettings,
    gif_durations,
    parse_size,
    video_format,
    write_video,
)

pytestmark = pytest.mark.gui

SMALL = VideoSettings(160, 120)


def decode_mp4(path) -> tuple[tuple[int, int], float, list[np.ndarray]]:
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = reader.__next__()
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]
    return (w, h), meta["fps"], frames


def gif_frames(path) -> tuple[tuple[int, int], int, list[int]]:
    with Image.open(path) as image:
        durations = []
        for i in range(image.n_frames):
            image.seek(i)
            durations.append(image.info["duration"])
        return image.size, image.n_frames, durations


def leftovers(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_mp4_has_every_frame_at_the_chosen_size_and_rate(tmp_path, walking) -> None:
    out = tmp_path / "walk.mp4"
    calls = []
    settings = VideoSettings(160, 120, fps=24)
    assert write_video(walking, out, settings, progress=lambda *done: calls.append(done))
    size, fps, frames = decode_mp4(out)
    assert size == (160, 120) and fps == pytest.approx(24.0)
    assert len(frames) == walking.num_frames == 30
    assert calls == [(i, 30) for i in range(1, 31)]  # once per frame
    first, later = frames[0].astype(int), frames[15].astype(int)
    assert np.abs(first - later).mean() > 0.05  # the figures moved
    coloured = (first.max(-1) - first.min(-1)) > 40
    assert coloured.mean() > 0.002  # person-coloured pixels were drawn
    assert leftovers(tmp_path) == []


def test_gif_side_by_side_runs_to_the_longest_clip(tmp_path, walking) -> None:
    short = walking_motion(persons=1, frames=12)
    out = tmp_path / "pair.gif"
    assert write_video([walking, short], out, SMALL, titles=["two", "one"])
    size, count, durations = gif_frames(out)
    assert size == (160, 120) and count == walking.num_frames
    assert sum(durations) == pytest.approx(1000 * walking.num_frames / walking.fps, abs=10)


def test_cancel_leaves_no_file_and_keeps_an_old_one(tmp_path, walking) -> None:
    for name in ("c.mp4", "c.gif"):
        out = tmp_path / name
        seen = []

        def progress(done: int, total: int, seen=seen) -> bool:
            seen.append((done, total))
            return done < 3

        assert write_video(walking, out, SMALL, progress=progress) is False
        assert seen == [(1, 30), (2, 30), (3, 30)]
        assert not out.exists() and leftovers(tmp_path) == []
    old = tmp_path / "old.mp4"
    old.write_bytes(b"previous video")
    assert write_video(walking, old, SMALL, progress=lambda done, _total: done < 2) is False
    assert old.read_bytes() == b"previous video" and leftovers(tmp_path) == []


def test_bad_settings_are_refused_before_rendering(tmp_path, walking) -> None:
    with pytest.raises(ValueError, match="even width and height"):
        write_video(walking, tmp_path / "x.mp4", VideoSettings(161, 120))
    write_video(walking_motion(persons=1, frames=2), tmp_path / "odd.gif", VideoSettings(81, 61))
    assert gif_frames(tmp_path / "odd.gif")[0] == (81, 61)  # GIF takes any size
    with pytest.raises(ValueError, match=r"\.mp4 or \.gif"):
        video_format(tmp_path / "x.avi")
    with pytest.raises(ValueError, match="fps"):
        write_video(walking, tmp_path / "x.gif", VideoSettings(80, 60, fps=0))
    with pytest.raises(ValueError, match="unknown camera"):
        write_video(walking, tmp_path / "x.gif", VideoSettings(80, 60, camera="behind"))
    with pytest.raises(ValueError, match="does not exist"):
        write_video(walking, tmp_path / "no" / "x.gif", SMALL)
    with pytest.raises(ValueError, match="640x480"):
        parse_size("640 by 480")
    assert parse_size("1280x720") == (1280, 720)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["odd.gif"]


def test_gif_durations_add_up_to_the_clip_length() -> None:
    assert gif_durations(3, 30) == [30, 40, 30]
    assert sum(gif_durations(90, 30)) == 3000
    assert all(d % 10 == 0 and d > 0 for d in gif_durations(50, 24))


@pytest.fixture
def pair_plotter():
    plotter = pv.Plotter(off_screen=True, window_size=(240, 120), shape=(1, 2))
    yield plotter
    plotter.close()


def test_side_by_side_shares_the_clock_and_the_camera(pair_plotter, walking) -> None:
    short = walking_motion(persons=1, frames=10)
    scene = SideBySideScene(pair_plotter, [walking, short], titles=["a", "b"])
    assert scene.num_frames == 30 and scene.linked and scene.titles == ["a", "b"]
    scene.set_frame(20)
    np.testing.assert_array_equal(scene.scenes[0].persons[1].joints.points, walking.joints[1, 20])
    np.testing.assert_array_equal(scene.scenes[1].persons[0].joints.points, short.joints[0, 9])
    left, right = pair_plotter.renderers[0].camera, pair_plotter.renderers[1].camera
    left.position = (3.0, 2.0, 5.0)
    assert right.position == pytest.approx((3.0, 2.0, 5.0))  # one camera for both
    scene.set_camera("follow")
    assert not scene.linked
    left, right = pair_plotter.renderers[0].camera, pair_plotter.renderers[1].camera
    left.position = (7.0, 2.0, 5.0)
    assert right.position != pytest.approx((7.0, 2.0, 5.0))
    scene.set_camera("front")
    assert scene.linked
    with pytest.raises(IndexError):
        scene.set_frame(30)
    with pytest.raises(ValueError, match=r"shape \(1, 3\)"):
        SideBySideScene(pair_plotter, [walking, walking, walking])


def test_centred_puts_the_mean_root_on_the_origin(walking) -> None:
    moved = walking_motion(persons=2, frames=30)
    moved.joints[..., 0] += 4.0
    moved.joints[..., 2] -= 2.0
    c = centred(moved)
    root = c.joints[:, :, 0].reshape(-1, 3).mean(0)
    assert root[0] == pytest.approx(0, abs=1e-5) and root[2] == pytest.approx(0, abs=1e-5)
    np.testing.assert_allclose(c.joints[..., 1], moved.joints[..., 1])


# --- main.py render --------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    out = tmp_path_factory.mktemp("render-run")
    ds = toy_dataset(persons=2)
    Trainer(ds, out, TrainingConfig(iterations=1, batch_size=4, log_every=1),
            generator_config=small_generator_config(ds),
            discriminator_widths=SMALL_D_WIDTHS).run()  # fmt: skip
    return out / "model.safetensors"


def test_render_command_writes_the_clip(tiny_model, tmp_path, capsys) -> None:
    out = tmp_path / "clip.mp4"
    args = ["render", "--checkpoint", str(tiny_model), "--action", "class1", "--persons", "2",
            "--seed", "3", "--frames", "10", "--size", "96x64", "--camera", "side"]  # fmt: skip
    assert main([*args, "--out", str(out)]) == 0
    size, fps, frames = decode_mp4(out)
    assert size == (96, 64) and len(frames) == 10 and fps == pytest.approx(30.0)
    assert "wrote" in capsys.readouterr().out
    gif = tmp_path / "clip.gif"
    assert main([*args, "--fps", "15", "--out", str(gif)]) == 0
    size, count, durations = gif_frames(gif)
    assert size == (96, 64) and count == 10 and sum(durations) == pytest.approx(667, abs=10)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"--action": "moonwalk"}, "unknown action 'moonwalk'"),
        ({"--size": "97x64"}, "even width and height"),
        ({"--size": "big"}, "size must look like"),
        ({"--camera": "behind"}, "unknown camera"),
        ({"--persons": "3"}, "generates 2 person(s), not 3"),
        ({"--out": "clip.avi"}, ".mp4 or .gif"),
        ({"--frames": "999"}, "frames must be between"),
    ],
)
def test_render_command_bad_input(tiny_model, tmp_path, capsys, change, message) -> None:
    options = {"--checkpoint": str(tiny_model), "--action": "class0", "--persons": "2",
               "--size": "96x64", "--out": "clip.mp4"}  # fmt: skip
    options.update(change)
    options["--out"] = str(tmp_path / options["--out"])
    argv = ["render", *[x for pair in options.items() for x in pair]]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert list(tmp_path.iterdir()) == []
