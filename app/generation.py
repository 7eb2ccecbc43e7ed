"""Live resampling: the state's generation fields → a `Clip`, off the GUI thread.

`generate` is the plain function (request in, clip out; no Qt). `ClipGenerator` listens to
the `AppState`, waits for the controls to settle (a short single-shot debounce), and runs
`generate` on one worker thread. At most one request is in flight; while it runs, newer
requests replace each other, and a result that is already out of date when it arrives is
dropped, so clips reach the state in order and only the latest one is shown.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np
import torch
from PySide6.QtCore import QEventLoop, QObject, QThread, QTimer, Signal, Slot

from app.state import AppState, Clip
from core.motion import Motion
from core.prior import LengthScaleSpectrum
from core.sampling import MotionSampler

DEBOUNCE_MS = 40
# Grid layout: samples stand side by side along x, this far apart at least (metres).
MIN_SPACING = 1.2
GAP = 0.8


def limit_sampling_threads() -> int:
    """Give torch half the cores (at least one) unless ``OMP_NUM_THREADS`` says otherwise.

    One interactive clip is small work; more intra-op threads than that only compete with
    the GUI thread and the renderer. On the shared 2-core development machine two threads
    made a sample 3-8x slower than one. Returns the thread count in use.
    """
    if "OMP_NUM_THREADS" not in os.environ:
        torch.set_num_threads(max(1, (os.cpu_count() or 2) // 2))
    return torch.get_num_threads()


@dataclass(frozen=True)
class GenerationRequest:
    """Everything one clip depends on.

    ``seeds`` are the k grid samples; with ``seeds_b`` each latent is blended with the
    matching seed-B latent by ``blend`` (see `blend_latents`).
    """

    sampler: MotionSampler
    action: str
    seeds: tuple[int, ...]
    spectrum: LengthScaleSpectrum | None
    frames: int
    seeds_b: tuple[int, ...] | None = None
    blend: float = 0.0
    request_id: int = 0

    @classmethod
    def from_state(cls, state: AppState, request_id: int = 0) -> GenerationRequest | None:
        if state.sampler is None:
            return None
        k = state.grid_count
        return cls(
            sampler=state.sampler,
            action=state.action,
            seeds=tuple(state.seed + i for i in range(k)),
            spectrum=state.spectrum,
            frames=state.frames,
            seeds_b=tuple(state.seed_b + i for i in range(k)) if state.interpolate else None,
            blend=state.blend,
            request_id=request_id,
        )


def blend_latents(z_a: torch.Tensor, z_b: torch.Tensor, a: float) -> torch.Tensor:
    """``((1 - a) z_A + a z_B) / sqrt((1 - a)^2 + a^2)``: a straight line between two prior
    draws, rescaled so that the blend of two independent unit-variance draws has unit
    variance again (a = 0 gives z_A, a = 1 gives z_B exactly)."""
    return ((1.0 - a) * z_a + a * z_b) / math.sqrt((1.0 - a) ** 2 + a**2)


def lay_out_side_by_side(samples: list[Motion]) -> Motion:
    """One `Motion` with the persons of every sample, sample i shifted along x.

    Joints ``(k·P, T, J, 3)``: persons ``i·P .. i·P + P - 1`` are sample i, offset by
    ``(i - (k - 1) / 2) × spacing`` so the row is centred; the spacing fits the widest
    sample plus a gap.
    """
    if len(samples) == 1:
        return samples[0]
    widths = [float(np.ptp(m.joints[..., 0])) for m in samples]
    spacing = max(MIN_SPACING, max(widths) + GAP)
    k = len(samples)
    shifted = []
    for i, m in enumerate(samples):
        joints = m.joints.copy()
        joints[..., 0] += (i - (k - 1) / 2) * spacing
        shifted.append(joints)
    first = samples[0]
    return Motion(
        np.concatenate(shifted, axis=0),
        first.skeleton,
        first.fps,
        first.action,
        first.seed,
        metadata={"grid": k, "spacing": spacing, "persons_per_sample": first.num_persons},
    )


def generate(request: GenerationRequest) -> Clip:
    """Sample the request's clip(s); raises `core.sampling.SamplingError` for bad input."""
    start = time.perf_counter()
    sampler = request.sampler
    if request.seeds_b is None:
        samples = sampler.sample_many(
            request.action, list(request.seeds), request.spectrum, request.frames
        )
    else:
        index = sampler.action_index(request.action)
        frames = sampler.config.frames
        z_a = sampler.latents(list(request.seeds), request.spectrum, frames)
        z_b = sampler.latents(list(request.seeds_b), request.spectrum, frames)
        z = blend_latents(z_a, z_b, request.blend)
        labels = torch.full((len(request.seeds),), index, dtype=torch.int64)
        joints = sampler.decode(z, labels)[:, :, : request.frames]  # (k, P, T, J, 3)
        samples = [
            Motion(
                j,
                sampler.skeleton,
                sampler.fps,
                sampler.class_names[index],
                seed,
                metadata={"seed_b": seed_b, "blend": request.blend},
            )
            for j, seed, seed_b in zip(joints, request.seeds, request.seeds_b, strict=True)
        ]
    motion = lay_out_side_by_side(samples)
    return Clip(
        motion=motion,
        samples=tuple(samples),
        persons_per_sample=sampler.persons,
        generation_ms=(time.perf_counter() - start) * 1000.0,
        request_id=request.request_id,
    )


def _error_text(exc: Exception) -> str:
    if isinstance(exc, ValueError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


class _Worker(QObject):
    """Lives on the generator's thread; runs one request at a time."""

    done = Signal(int, object, object)  # request id, Clip or None, error text or None

    @Slot(object)
    def run(self, request: GenerationRequest) -> None:
        try:
            clip = generate(request)
        except Exception as exc:  # noqa: BLE001 - every failure is reported, none crashes
            self.done.emit(request.request_id, None, _error_text(exc))
        else:
            self.done.emit(request.request_id, clip, None)


class ClipGenerator(QObject):
    """Regenerates the state's clip whenever a generation field changes.

    Args:
        state: the `AppState` to listen to and to hand clips to.
        threaded: sample on a worker thread (the app); False samples on the calling thread
            when the debounce fires (simple, deterministic tests).
        debounce_ms: how long the controls must be still before sampling starts.

    Signals: ``generated(Clip)`` after the state got a new clip, ``failed(str)`` with the
    reason when sampling raised (the previous clip stays), ``idle()`` when nothing is
    scheduled or running any more.
    """

    generated = Signal(object)
    failed = Signal(str)
    idle = Signal()
    _submit = Signal(object)

    def __init__(
        self,
        state: AppState,
        *,
        threaded: bool = True,
        debounce_ms: int = DEBOUNCE_MS,
        parent: QObject | None = None,
    ) -> None:
        super().__init__(parent)
        self.state = state
        self._latest_id = 0
        self._in_flight = False
        self._pending: GenerationRequest | None = None
        self._closed = False
        self.dropped = 0  # results that arrived out of date (for tests and the status bar)

        self._debounce = QTimer(self, singleShot=True, interval=debounce_ms)
        self._debounce.timeout.connect(self.generate_now)
        for signal in (
            state.model_changed,
            state.action_changed,
            state.seed_changed,
            state.spectrum_changed,
            state.frames_changed,
            state.grid_count_changed,
            state.interpolate_changed,
            state.seed_b_changed,
            state.blend_changed,
        ):
            signal.connect(self.schedule)

        self._thread: QThread | None = None
        self._worker: _Worker | None = None
        if threaded:
            self._thread = QThread(self)
            self._thread.setObjectName("clip-generator")
            self._worker = _Worker()
            self._worker.moveToThread(self._thread)
            self._thread.finished.connect(self._worker.deleteLater)
            self._submit.connect(self._worker.run)
            self._worker.done.connect(self._on_done)
            self._thread.start()

    # --- requests -----------------------------------------------------------------------

    @property
    def busy(self) -> bool:
        """A request is scheduled, running or waiting to run."""
        return self._debounce.isActive() or self._in_flight or self._pending is not None

    @property
    def threaded(self) -> bool:
        return self._thread is not None

    def schedule(self, *_args) -> None:
        """(Re)start the debounce: sampling starts once the controls were still for a bit."""
        if not self._closed:
            self._debounce.start()

    def generate_now(self) -> None:
        """Sample the state's current request at once (no debounce)."""
        self._debounce.stop()
        if self._closed:
            return
        self._latest_id += 1
        request = GenerationRequest.from_state(self.state, self._latest_id)
        if request is None:
            self._emit_idle_if_done()
            return
        if self._thread is None:
            self._run_here(request)
        elif self._in_flight:
            self._pending = request  # replaces an older waiting request
        else:
            self._in_flight = True
            self._submit.emit(request)

    def generate_here(self) -> None:
        """Sample the state's current request on the calling thread and wait for it (start-up,
        so that the window opens on a clip). A request still running elsewhere is outdated
        by this one and will be dropped."""
        self._debounce.stop()
        if self._closed:
            return
        self._latest_id += 1
        request = GenerationRequest.from_state(self.state, self._latest_id)
        self._pending = None
        if request is not None:
            self._run_here(request)

    def _run_here(self, request: GenerationRequest) -> None:
        try:
            clip = generate(request)
        except Exception as exc:  # noqa: BLE001 - reported, the app keeps running
            self._deliver(None, _error_text(exc))
        else:
            self._deliver(clip, None)
        self._emit_idle_if_done()

    @Slot(int, object, object)
    def _on_done(self, request_id: int, clip: Clip | None, error: str | None) -> None:
        self._in_flight = False
        if self._closed:
            return
        if request_id != self._latest_id:
            self.dropped += 1  # a newer request exists: this result is stale
        else:
            self._deliver(clip, error)
        if self._pending is not None:
            request, self._pending = self._pending, None
            self._in_flight = True
            self._submit.emit(request)
        self._emit_idle_if_done()

    def _deliver(self, clip: Clip | None, error: str | None) -> None:
        if error is not None:
            self.failed.emit(error)
        else:
            self.state.set_clip(clip)
            self.generated.emit(clip)

    def _emit_idle_if_done(self) -> None:
        if not self.busy:
            self.idle.emit()

    def flush(self, timeout_ms: int = 20000) -> bool:
        """Run a scheduled request now and wait (processing events) until every request has
        been delivered; returns False on timeout. For tests, benchmarks and start-up."""
        if self._debounce.isActive():
            self.generate_now()
        if not self.busy:
            return True
        loop = QEventLoop()
        deadline = QTimer(singleShot=True, interval=timeout_ms)
        deadline.timeout.connect(loop.quit)
        self.idle.connect(loop.quit)
        deadline.start()
        loop.exec()
        deadline.stop()
        self.idle.disconnect(loop.quit)
        return not self.busy

    def close(self) -> None:
        """Stop listening and join the worker thread (a running request finishes first)."""
        if self._closed:
            return
        self._closed = True
        self._debounce.stop()
        self._pending = None
        if self._thread is not None:
            self._thread.quit()
            self._thread.wait()
