"""Live resampling: a `core.sampling.SampleRequest` → a `Clip`, off the GUI thread.

`generate` is the plain function (sampler + request in, clip out, a grid of samples laid out
in rows and columns by `lay_out_grid`; no Qt). `ClipGenerator`
waits for the controls to settle (a short single-shot debounce), builds a job on the GUI
thread and runs it on one worker thread. By default the job is the `AppState`'s request
(`AppState.sample_request`) served by its sampler; the Compare tab passes its own job
builder, so both tabs sample on the same kind of worker through `MotionSampler.serve`. At
most one job is in flight; while it runs, newer jobs replace each other, and a result that
is already out of date when it arrives is dropped, so clips reach the state in order and
only the latest one is shown.

Threads: `MotionSampler.serve` runs a small (interactive) request on one intra-op thread of
the thread that calls it and restores the count afterwards (`core.sampling.sampling_threads`),
so the worker's clip stays fast on a busy machine, and a training thread of the app (its own
thread, `app.training`) keeps the count it runs with.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from PySide6.QtCore import QEventLoop, QObject, QThread, QTimer, Signal, Slot

from app.state import AppState, Clip
from core.motion import Motion
from core.sampling import MotionSampler, SampleRequest

DEBOUNCE_MS = 40
# Grid layout: samples stand in rows and columns, this far apart at least (metres).
MIN_SPACING = 1.2
GAP = 0.8

Job = Callable[[], Clip]  # built on the GUI thread from immutable values, run on the worker


def grid_shape(k: int) -> tuple[int, int]:
    """``(rows, columns)`` for k samples: one row up to 4, then rows of about twice as
    many columns (8 samples: 2 × 4), wide like the view."""
    rows = max(1, round(math.sqrt(k / 2)))
    return rows, math.ceil(k / rows)


def lay_out_grid(samples: list[Motion]) -> Motion:
    """One `Motion` with the persons of every sample, laid out in rows and columns.

    Joints ``(k·P, T, J, 3)``: persons ``i·P .. i·P + P - 1`` are sample i, in row
    ``i // columns`` and column ``i % columns`` (`grid_shape`). Columns run along x, rows
    go back along -z (row 0 nearest a front camera), every other row shifted by half a
    column so that its samples show between those in front; the grid is centred on the
    origin. The spacing fits the widest (deepest) sample plus a gap.
    """
    if len(samples) == 1:
        return samples[0]
    k = len(samples)
    rows, columns = grid_shape(k)
    widths = [float(np.ptp(m.joints[..., 0])) for m in samples]
    depths = [float(np.ptp(m.joints[..., 2])) for m in samples]
    spacing = max(MIN_SPACING, max(widths) + GAP)
    row_spacing = max(MIN_SPACING, max(depths) + GAP)
    stagger = 0.5 if rows > 1 else 0.0
    mean_shift = np.mean([(i // columns) % 2 for i in range(k)]) * stagger
    shifted = []
    for i, m in enumerate(samples):
        r, c = divmod(i, columns)
        in_row = min(columns, k - r * columns)  # a short last row is centred too
        joints = m.joints.copy()
        joints[..., 0] += (c - (in_row - 1) / 2 + (r % 2) * stagger - mean_shift) * spacing
        joints[..., 2] -= (r - (rows - 1) / 2) * row_spacing
        shifted.append(joints)
    first = samples[0]
    return Motion(
        np.concatenate(shifted, axis=0),
        first.skeleton,
        first.fps,
        first.action,
        first.seed,
        metadata={
            "grid": k,
            "rows": rows,
            "columns": columns,
            "spacing": spacing,
            "row_spacing": row_spacing,
            "persons_per_sample": first.num_persons,
        },
    )


lay_out_side_by_side = lay_out_grid  # the name from before grids had rows


def generate(sampler: MotionSampler, request: SampleRequest) -> Clip:
    """Serve ``request`` and lay its samples out in a grid (`lay_out_grid`); raises
    `core.sampling.SamplingError` for bad input."""
    start = time.perf_counter()
    samples = sampler.serve(request)
    return Clip(
        motion=lay_out_grid(samples),
        samples=tuple(samples),
        persons_per_sample=sampler.persons,
        generation_ms=(time.perf_counter() - start) * 1000.0,
    )


def state_job(state: AppState) -> Job | None:
    """The state's current request served by its sampler (None without a model); raises
    `core.sampling.SamplingError` for fields no request can hold."""
    request = state.sample_request()
    if request is None:
        return None
    sampler = state.sampler
    return lambda: generate(sampler, request)


def _error_text(exc: Exception) -> str:
    if isinstance(exc, ValueError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


class _Worker(QObject):
    """Lives on the generator's thread; runs one job at a time."""

    done = Signal(int, object, object)  # request id, Clip or None, error text or None

    @Slot(int, object)
    def run(self, request_id: int, job: Job) -> None:
        clip, error = _run(job, request_id)
        self.done.emit(request_id, clip, error)


def _run(job: Job, request_id: int) -> tuple[Clip | None, str | None]:
    try:
        return replace(job(), request_id=request_id), None
    except Exception as exc:  # noqa: BLE001 - every failure is reported, none crashes
        return None, _error_text(exc)


class ClipGenerator(QObject):
    """Regenerates the state's clip whenever a generation field changes.

    Args:
        state: the `AppState` to hand clips to (and, without ``make_job``, to listen to).
        threaded: sample on a worker thread (the app); False samples on the calling thread
            when the debounce fires (simple, deterministic tests).
        debounce_ms: how long the controls must be still before sampling starts.
        make_job: called on the GUI thread when sampling starts; returns the `Job` to run
            (or None: nothing to sample) and may raise ValueError (reported as ``failed``).
            Default: `state_job`, scheduled by the state's generation fields; with another
            builder the owner calls `schedule` itself.

    Signals: ``generated(Clip)`` after the state got a new clip, ``failed(str)`` with the
    reason when sampling raised (the previous clip stays), ``idle()`` when nothing is
    scheduled or running any more.
    """

    generated = Signal(object)
    failed = Signal(str)
    idle = Signal()
    _submit = Signal(int, object)

    def __init__(
        self,
        state: AppState,
        *,
        threaded: bool = True,
        debounce_ms: int = DEBOUNCE_MS,
        make_job: Callable[[], Job | None] | None = None,
        parent: QObject | None = None,
    ) -> None:
        super().__init__(parent)
        self.state = state
        self.make_job = make_job or (lambda: state_job(state))
        self._latest_id = 0
        self._in_flight = False
        self._pending: tuple[int, Job] | None = None
        self._closed = False
        self.dropped = 0  # results that arrived out of date (for tests and the status bar)

        self._debounce = QTimer(self, singleShot=True, interval=debounce_ms)
        self._debounce.timeout.connect(self.generate_now)
        if make_job is None:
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
        """Sample the current request at once (no debounce)."""
        self._debounce.stop()
        if self._closed:
            return
        job = self._next_job()
        if job is None:
            self._emit_idle_if_done()
        elif self._thread is None:
            self._run_here(*job)
        elif self._in_flight:
            self._pending = job  # replaces an older waiting job
        else:
            self._in_flight = True
            self._submit.emit(*job)

    def generate_here(self) -> bool:
        """Sample the current request on the calling thread and wait for it (start-up, so
        that the window opens on a clip; the Compare tab's refresh). A job still running
        elsewhere is outdated by this one and will be dropped. Returns whether a clip was
        delivered."""
        self._debounce.stop()
        if self._closed:
            return False
        self._pending = None
        job = self._next_job()
        return job is not None and self._run_here(*job)

    def _next_job(self) -> tuple[int, Job] | None:
        """A new request id and the job to run; a job builder's error is reported here."""
        self._latest_id += 1
        try:
            job = self.make_job()
        except ValueError as exc:
            self._deliver(None, _error_text(exc))
            return None
        return None if job is None else (self._latest_id, job)

    def _run_here(self, request_id: int, job: Job) -> bool:
        clip, error = _run(job, request_id)
        self._deliver(clip, error)
        self._emit_idle_if_done()
        return error is None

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
            job, self._pending = self._pending, None
            self._in_flight = True
            self._submit.emit(*job)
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
