"""`AppState`: the lab's evented model. Panels change it; the generator and viewport listen.

Every field has a setter that validates, stores and emits the field's signal only when the
value actually changed, so a panel that mirrors the state can set a field back without
starting a loop. The state holds no widget and does no sampling or rendering: its generation
fields make one `core.sampling.SampleRequest` (`AppState.sample_request`), which
`ClipGenerator` (``app/generation.py``) serves off the GUI thread and hands back as a `Clip`
with `AppState.set_clip`; the viewport and the playback bar draw ``clip`` and ``frame``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from PySide6.QtCore import QObject, Signal

from core.motion import Motion
from core.prior import LengthScaleSpectrum
from core.sampling import MAX_SEED, Interpolation, MotionSampler, SampleRequest, check_seed

__all__ = ["MAX_GRID", "MAX_SEED", "AppState", "Clip", "LoopMode"]

MAX_GRID = 8
MIN_SPEED, MAX_SPEED = 0.25, 4.0


class LoopMode(StrEnum):
    """What playback does at the last frame."""

    LOOP = "loop"  # back to the first frame
    ONCE = "once"  # stop on the last frame
    PING_PONG = "ping-pong"  # play backwards to the first frame, then forwards again


@dataclass(frozen=True)
class Clip:
    """What the viewport shows: ``motion`` (all samples laid out side by side in one scene)
    and the ``samples`` it was made of, one `Motion` each (what File → Export writes).

    ``persons_per_sample`` is P (the colour period of the grid); ``generation_ms`` the
    wall time of the sampling that produced it (None for a clip that was not sampled).
    """

    motion: Motion
    samples: tuple[Motion, ...]
    persons_per_sample: int
    generation_ms: float | None = None
    request_id: int = -1
    metadata: dict = field(default_factory=dict)

    @classmethod
    def from_motion(cls, motion: Motion) -> Clip:
        return cls(motion, (motion,), motion.num_persons)

    @property
    def num_frames(self) -> int:
        return self.motion.num_frames


class AppState(QObject):
    """Model, generation parameters, playback position and options of the lab window.

    Fields (read them as attributes, change them with the ``set_*`` methods):

    * generation: ``sampler`` (`MotionSampler` or None) with its ``model_source`` (see
      `app.models`), ``action``, ``persons``, ``seed``, ``spectrum`` (`LengthScaleSpectrum`),
      ``frames`` (1..model frames), ``grid_count`` (k samples with seeds seed..seed+k-1),
      ``interpolate`` with ``seed_b`` and ``blend`` (0 = seed, 1 = seed B);
    * result: ``clip`` (the `Clip` on screen, or None);
    * playback: ``frame``, ``playing``, ``speed`` (0.25..4), ``loop_mode`` (`LoopMode`).
    """

    model_changed = Signal(object)  # MotionSampler
    action_changed = Signal(str)
    persons_changed = Signal(int)
    seed_changed = Signal(int)
    spectrum_changed = Signal(object)  # LengthScaleSpectrum
    frames_changed = Signal(int)
    grid_count_changed = Signal(int)
    interpolate_changed = Signal(bool)
    seed_b_changed = Signal(int)
    blend_changed = Signal(float)
    clip_changed = Signal(object)  # Clip
    frame_changed = Signal(int)
    playing_changed = Signal(bool)
    speed_changed = Signal(float)
    loop_mode_changed = Signal(str)

    def __init__(self, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.sampler: MotionSampler | None = None
        self.model_source = ""
        self.action = ""
        self.persons = 1
        self.seed = 0
        self.spectrum: LengthScaleSpectrum | None = None
        self.frames = 1
        self.grid_count = 1
        self.interpolate = False
        self.seed_b = 1
        self.blend = 0.0
        self.clip: Clip | None = None
        self.frame = 0
        self.playing = False
        self.speed = 1.0
        self.loop_mode = LoopMode.LOOP

    def _store(self, name: str, value, signal) -> bool:
        if getattr(self, name) == value:
            return False
        setattr(self, name, value)
        signal.emit(value)
        return True

    # --- model --------------------------------------------------------------------------

    @property
    def model_frames(self) -> int:
        """The longest clip the model generates (its training window)."""
        return self.sampler.config.frames if self.sampler is not None else 1

    @property
    def default_spectrum(self) -> LengthScaleSpectrum | None:
        """The model's own length-scales (`MotionSampler.default_length_scales`)."""
        if self.sampler is None:
            return None
        return self.sampler.default_length_scales

    def set_model(self, sampler: MotionSampler, source: str = "") -> None:
        """Switch to ``sampler``; the action, frames and length-scales are kept where the new
        model allows (an unknown action becomes its first class, the frames are clamped, a
        spectrum left at the old model's default follows the new model's default)."""
        old_default, old_frames = self.default_spectrum, self.model_frames
        self.sampler, self.model_source = sampler, source or sampler.source
        # Settle every dependent field before anyone hears of the new model.
        before = {k: getattr(self, k) for k in ("persons", "action", "spectrum", "frames")}
        self.persons = sampler.persons
        if self.action not in sampler.class_names:
            self.action = sampler.class_names[0]
        gp = sampler.noise_kind == "gp"  # other kinds draw plain noise: no length-scales
        if self.spectrum is None or self.spectrum == old_default or not gp:
            self.spectrum = self.default_spectrum
        frames = self.model_frames if self.frames == old_frames else self.frames
        self.frames = min(max(frames, 1), self.model_frames)
        self.model_changed.emit(sampler)
        for name, signal in (
            ("persons", self.persons_changed),
            ("action", self.action_changed),
            ("spectrum", self.spectrum_changed),
            ("frames", self.frames_changed),
        ):
            if getattr(self, name) != before[name]:
                signal.emit(getattr(self, name))

    # --- generation parameters ----------------------------------------------------------

    def sample_request(self) -> SampleRequest | None:
        """The generation fields as one request (None without a model): ``grid_count``
        seeds from ``seed``, blended with seed B (+ i) when interpolating."""
        if self.sampler is None:
            return None
        return SampleRequest.grid(
            self.action,
            self.seed,
            self.grid_count,
            length_scales=self.spectrum,
            frames=self.frames,
            persons=self.persons,
            interpolation=Interpolation(self.seed_b, self.blend) if self.interpolate else None,
        )

    def set_action(self, action: str) -> None:
        if self.sampler is not None and action not in self.sampler.class_names:
            raise ValueError(
                f"unknown action {action!r}; this model knows: {', '.join(self.sampler.class_names)}"
            )
        self._store("action", action, self.action_changed)

    def set_seed(self, seed: int) -> None:
        self._store("seed", _check_seed(seed, "seed"), self.seed_changed)

    def set_spectrum(self, spectrum: LengthScaleSpectrum) -> None:
        """Raises ValueError (saying which bound is wrong) for an invalid spectrum; the stored
        spectrum is then left as it was."""
        spectrum.values(2)  # validates positivity and minimum <= maximum
        self._store("spectrum", spectrum, self.spectrum_changed)

    def reset_spectrum(self) -> None:
        if self.default_spectrum is not None:
            self.set_spectrum(self.default_spectrum)

    def set_frames(self, frames: int) -> None:
        if not 1 <= frames <= self.model_frames:
            raise ValueError(f"frames must be between 1 and {self.model_frames}, got {frames}")
        self._store("frames", int(frames), self.frames_changed)

    def set_grid_count(self, count: int) -> None:
        if not 1 <= count <= MAX_GRID:
            raise ValueError(f"grid count must be between 1 and {MAX_GRID}, got {count}")
        self._store("grid_count", int(count), self.grid_count_changed)

    def set_interpolate(self, enabled: bool) -> None:
        self._store("interpolate", bool(enabled), self.interpolate_changed)

    def set_seed_b(self, seed: int) -> None:
        self._store("seed_b", _check_seed(seed, "seed B"), self.seed_b_changed)

    def set_blend(self, blend: float) -> None:
        if not 0.0 <= blend <= 1.0:
            raise ValueError(f"blend must be between 0 and 1, got {blend}")
        self._store("blend", float(blend), self.blend_changed)

    # --- result -------------------------------------------------------------------------

    def set_clip(self, clip: Clip) -> None:
        """Show ``clip``; the frame is kept (clamped to the new clip's length)."""
        self.clip = clip
        self.clip_changed.emit(clip)
        self.set_frame(min(self.frame, clip.num_frames - 1))

    # --- playback -----------------------------------------------------------------------

    @property
    def num_frames(self) -> int:
        return self.clip.num_frames if self.clip is not None else 0

    @property
    def fps(self) -> float:
        return self.clip.motion.fps if self.clip is not None else 30.0

    def set_frame(self, frame: int) -> None:
        last = max(self.num_frames - 1, 0)
        if not 0 <= frame <= last:
            raise IndexError(f"frame {frame} out of range 0..{last}")
        self._store("frame", int(frame), self.frame_changed)

    def set_playing(self, playing: bool) -> None:
        self._store("playing", bool(playing), self.playing_changed)

    def toggle_playing(self) -> None:
        self.set_playing(not self.playing)

    def set_speed(self, speed: float) -> None:
        if not MIN_SPEED <= speed <= MAX_SPEED:
            raise ValueError(f"speed must be between {MIN_SPEED}x and {MAX_SPEED}x, got {speed}")
        self._store("speed", float(speed), self.speed_changed)

    def set_loop_mode(self, mode: LoopMode | str) -> None:
        self._store("loop_mode", LoopMode(mode), self.loop_mode_changed)

    def step(self, delta: int) -> None:
        """Pause and move ``delta`` frames, stopping at the first and last frame."""
        self.set_playing(False)
        if self.num_frames:
            self.set_frame(min(max(self.frame + delta, 0), self.num_frames - 1))

    def first_frame(self) -> None:
        self.step(-self.num_frames)

    def last_frame(self) -> None:
        self.step(self.num_frames)


def _check_seed(seed: int, name: str) -> int:
    """`core.sampling.check_seed`: raises a ValueError naming the field."""
    return check_seed(int(seed), name)
