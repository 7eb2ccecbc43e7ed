"""The lab's model side: `AppState` events, the playback clock, sampling requests, export.

No window is opened here: the clock is driven with `PlaybackClock.advance`, sampling runs
through `app.generation.generate` (a `core.sampling.SampleRequest`, as `AppState.sample_request`
makes it) or a `ClipGenerator` on its worker thread. The request itself is tested in
``tests/test_sampling.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from motions import walking_motion

from app.export import export_motions, sample_paths
from app.generation import ClipGenerator, generate, lay_out_side_by_side
from app.models import ModelLoadError, default_source, load_model
from app.playback import PlaybackClock
from app.settings import MAX_RECENT, LabSettings, ini_settings
from app.state import AppState, Clip, LoopMode
from core.motion import Motion
from core.prior import LengthScaleSpectrum
from core.sampling import Interpolation, SampleRequest

pytestmark = [pytest.mark.gui, pytest.mark.usefixtures("one_torch_thread")]


@pytest.fixture(scope="module")
def sampler2():
    return load_model(default_source(2))


@pytest.fixture(scope="module")
def sampler1():
    return load_model(default_source(1))


def _record(signal) -> list:
    seen = []
    signal.connect(seen.append)
    return seen


# --- AppState ---------------------------------------------------------------------------


def test_setters_emit_once_per_change_and_validate(qapp) -> None:
    state = AppState()
    seeds = _record(state.seed_changed)
    state.set_seed(4)
    state.set_seed(4)
    assert seeds == [4]
    spectra = _record(state.spectrum_changed)
    state.set_spectrum(LengthScaleSpectrum(2.0, 50.0, 1.5))
    with pytest.raises(ValueError, match="below the minimum"):
        state.set_spectrum(LengthScaleSpectrum(60.0, 50.0))
    with pytest.raises(ValueError, match="positive"):
        state.set_spectrum(LengthScaleSpectrum(1.0, 50.0, 0.0))
    assert state.spectrum == LengthScaleSpectrum(2.0, 50.0, 1.5) and len(spectra) == 1
    for bad in (lambda: state.set_speed(8.0), lambda: state.set_blend(1.5)):
        with pytest.raises(ValueError):
            bad()
    state.set_loop_mode("ping-pong")
    assert state.loop_mode is LoopMode.PING_PONG


def test_set_model_settles_dependent_fields_before_announcing(qapp, sampler1, sampler2) -> None:
    state = AppState()
    seen = []
    state.model_changed.connect(lambda s: seen.append((s.persons, state.action, state.frames)))
    state.set_model(sampler2, default_source(2))
    assert seen == [(2, sampler2.class_names[0], sampler2.config.frames)]
    assert state.spectrum == LengthScaleSpectrum.default(sampler2.config.latent_channels)
    state.set_action(sampler2.class_names[3])
    state.set_frames(20)
    with pytest.raises(ValueError, match="unknown action"):
        state.set_action("moonwalk")
    state.set_model(sampler1, default_source(1))  # no shared action: the first class
    assert state.persons == 1 and state.action == sampler1.class_names[0] and state.frames == 20


# --- playback clock ---------------------------------------------------------------------


@pytest.fixture
def playing(qapp):
    """A state playing a 30-frame clip at 20 fps, with a manual clock."""
    state = AppState()
    state.set_clip(Clip.from_motion(walking_motion(persons=1, frames=30, fps=20.0)))
    clock = PlaybackClock(state, manual=True)
    state.set_playing(True)
    return state, clock


def test_clock_advances_by_wall_time_times_speed(playing) -> None:
    state, clock = playing
    clock.advance(150)  # 3 frames at 20 fps
    assert state.frame == 3
    clock.advance(20)  # 0.4 frame: not yet the next one
    assert state.frame == 3
    clock.advance(30)
    assert state.frame == 4
    state.set_speed(2.0)
    clock.advance(100)  # 2 frames × 2
    assert state.frame == 8
    state.set_speed(0.25)
    clock.advance(200)  # 4 frames × 0.25
    assert state.frame == 9
    state.set_playing(False)
    clock.advance(1000)
    assert state.frame == 9


def test_loop_wraps_and_a_scrub_moves_the_play_position(playing) -> None:
    state, clock = playing
    state.set_frame(28)
    clock.advance(150)
    assert state.frame == 1  # 28 + 3 wraps past frame 29
    state.set_frame(10)
    clock.advance(50)
    assert state.frame == 11


def test_once_stops_on_the_last_frame_and_restarts_on_play(playing) -> None:
    state, clock = playing
    state.set_loop_mode(LoopMode.ONCE)
    state.set_frame(27)
    clock.advance(500)
    assert state.frame == 29 and not state.playing
    state.set_playing(True)
    assert state.frame == 0


def test_ping_pong_bounces_between_first_and_last_frames(qapp) -> None:
    state = AppState()
    state.set_clip(Clip.from_motion(walking_motion(persons=1, frames=4, fps=20.0)))
    clock = PlaybackClock(state, manual=True)
    state.set_loop_mode(LoopMode.PING_PONG)
    state.set_playing(True)
    frames = []
    for _ in range(8):
        clock.advance(50)
        frames.append(state.frame)
    assert frames == [1, 2, 3, 2, 1, 0, 1, 2]


def test_steps_pause_and_stop_at_the_ends(playing) -> None:
    state, _ = playing
    state.step(1)
    assert not state.playing and state.frame == 1
    state.last_frame()
    state.step(1)
    assert state.frame == 29
    state.first_frame()
    state.step(-1)
    assert state.frame == 0


def test_the_timer_runs_faster_at_higher_speed(qtbot, qapp) -> None:
    state = AppState()
    state.set_clip(Clip.from_motion(walking_motion(persons=1, frames=30)))
    clock = PlaybackClock(state)
    slow = clock.interval_ms
    state.set_speed(4.0)
    assert clock.interval_ms < slow
    state.set_playing(True)
    assert clock.running
    qtbot.waitUntil(lambda: state.frame >= 3, timeout=5000)
    state.set_playing(False)
    assert not clock.running


# --- sampling ---------------------------------------------------------------------------


def _request(sampler, seeds=(0,), frames=60, **fields) -> SampleRequest:
    return SampleRequest(sampler.class_names[0], seeds, frames=frames, **fields)


def test_same_request_same_joints_other_seed_other_joints(sampler2) -> None:
    a = generate(sampler2, _request(sampler2))
    again = generate(sampler2, _request(sampler2))
    other = generate(sampler2, _request(sampler2, seeds=(1,)))
    np.testing.assert_array_equal(a.motion.joints, again.motion.joints)
    assert not np.allclose(a.motion.joints, other.motion.joints)
    assert a.generation_ms is not None and a.generation_ms > 0


def test_interpolation_ends_are_the_two_seeds(sampler2) -> None:
    seed_a = generate(sampler2, _request(sampler2, seeds=(3,)))
    seed_b = generate(sampler2, _request(sampler2, seeds=(9,)))
    at_0 = generate(sampler2, _request(sampler2, seeds=(3,), interpolation=Interpolation(9, 0.0)))
    at_1 = generate(sampler2, _request(sampler2, seeds=(3,), interpolation=Interpolation(9, 1.0)))
    half = generate(sampler2, _request(sampler2, seeds=(3,), interpolation=Interpolation(9, 0.5)))
    np.testing.assert_allclose(at_0.motion.joints, seed_a.motion.joints, atol=1e-5)
    np.testing.assert_allclose(at_1.motion.joints, seed_b.motion.joints, atol=1e-5)
    assert not np.allclose(half.motion.joints, seed_a.motion.joints, atol=1e-3)
    assert half.samples[0].metadata == {"seed_b": 9, "blend": 0.5}


def test_the_state_makes_one_request(qapp, sampler2) -> None:
    state = AppState()
    assert state.sample_request() is None
    state.set_model(sampler2, default_source(2))
    state.set_action(sampler2.class_names[2])
    state.set_seed(5)
    state.set_grid_count(3)
    state.set_frames(12)
    state.set_interpolate(True)
    state.set_seed_b(40)
    state.set_blend(0.25)
    assert state.sample_request() == SampleRequest(
        sampler2.class_names[2],
        (5, 6, 7),
        sampler2.default_length_scales,
        frames=12,
        persons=2,
        interpolation=Interpolation(40, 0.25),
    )


def test_grid_puts_k_samples_side_by_side(sampler2) -> None:
    clip = generate(sampler2, _request(sampler2, seeds=(5, 6, 7), frames=12))
    assert clip.motion.joints.shape[:2] == (6, 12) and len(clip.samples) == 3
    singles = [
        generate(sampler2, _request(sampler2, seeds=(s,), frames=12)).motion for s in (5, 6, 7)
    ]
    for sample, single in zip(clip.samples, singles, strict=True):
        np.testing.assert_allclose(sample.joints, single.joints, atol=1e-5)
    spacing = clip.motion.metadata["spacing"]
    for i in range(3):
        shift = clip.motion.joints[2 * i : 2 * i + 2] - clip.samples[i].joints
        np.testing.assert_allclose(shift[..., 0], (i - 1) * spacing, atol=1e-5)
        np.testing.assert_allclose(shift[..., 1:], 0.0)


def test_layout_of_one_sample_is_the_sample(walking) -> None:
    assert lay_out_side_by_side([walking]) is walking


def test_threaded_generator_delivers_in_order_and_drops_stale_results(qtbot, sampler2) -> None:
    state = AppState()
    state.set_model(sampler2, default_source(2))
    generator = ClipGenerator(state, threaded=True)
    try:
        delivered = _record(generator.generated)
        for seed in (1, 2, 3, 4, 5):  # faster than the worker: 1 runs, 5 replaces 2-4
            state.set_seed(seed)
            generator.generate_now()
        assert generator.flush()
        assert [c.samples[0].seed for c in delivered] == [5]
        assert generator.dropped == 1 and state.clip is delivered[0]
        failures = _record(generator.failed)
        state.frames = 999  # bypasses the setter's check: the sampler refuses it
        generator.generate_now()
        assert generator.flush()
        assert "frames must be between 1 and 60" in failures[0] and state.clip is delivered[0]
    finally:
        generator.close()
    assert not generator.busy


def test_a_bad_model_file_is_a_load_error(tmp_path) -> None:
    bad = tmp_path / "broken.safetensors"
    bad.write_bytes(b"not a model")
    with pytest.raises(ModelLoadError, match="broken"):
        load_model(str(bad))
    with pytest.raises(ModelLoadError, match="no default model for 9"):
        load_model(default_source(9))


# --- export and settings ----------------------------------------------------------------


def test_export_writes_one_npz_per_sample(tmp_path, sampler1) -> None:
    clip = generate(sampler1, _request(sampler1, seeds=(2, 3), frames=10))
    paths = export_motions(clip.samples, tmp_path / "walk.npz")
    assert [p.name for p in paths] == ["walk-seed2.npz", "walk-seed3.npz"]
    for path, sample in zip(paths, clip.samples, strict=True):
        back = Motion.load_npz(path)
        np.testing.assert_array_equal(back.joints, sample.joints)
        assert back.seed == sample.seed and back.action == sample.action
    assert sample_paths(tmp_path / "one.npz", clip.samples[:1]) == [tmp_path / "one.npz"]


def test_settings_round_trip_through_an_ini_file(tmp_path, qapp) -> None:
    path = tmp_path / "lab.ini"
    settings = LabSettings(ini_settings(path))
    settings.add_recent_model("/models/a.safetensors")
    settings.persons, settings.action = 2, "hug"
    settings.sync()
    again = LabSettings(ini_settings(path))
    assert again.recent_models == ["/models/a.safetensors"]  # a one-item list stays a list
    assert (again.persons, again.action) == (2, "hug")
    for i in range(MAX_RECENT + 3):
        again.add_recent_model(f"/models/m{i}.safetensors")
    again.add_recent_model("/models/m5.safetensors")
    recent = again.recent_models
    assert len(recent) == MAX_RECENT and recent[0] == "/models/m5.safetensors"
    assert len(set(recent)) == MAX_RECENT
    memory = LabSettings()
    memory.export_folder = "/tmp/x"
    assert memory.export_folder == "/tmp/x" and memory.recent_models == []
