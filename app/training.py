"""Training in the background: a `QThread` worker that pulls `Trainer.steps()`.

`TrainingController` owns the thread. ``start(request)`` builds a `Trainer` on the worker
thread (through an injectable factory: tests pass a tiny model) and iterates its
`Progress` events, handing each one to the GUI thread as a signal. Nothing in the loop
ever waits for the GUI:

* pause: the worker stops pulling events and waits on a `QWaitCondition` (the trainer is
  left between two logged iterations); resume wakes it;
* stop: `Trainer.request_stop()`, then the worker pulls until the iterator ends, which saves
  a checkpoint (``model.safetensors`` + ``training_state.safetensors``);
* resuming a run folder: the factory rebuilds the trainer from the folder's ``run.json``
  and the worker calls `Trainer.resume()` before the first step.

The app keeps ``log_every`` at 1 by default, so pausing and stopping take effect after the
iteration in progress.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING

from PySide6.QtCore import (
    QCoreApplication,
    QMutex,
    QMutexLocker,
    QObject,
    QThread,
    QWaitCondition,
    Signal,
    Slot,
)

from core.run_folder import TRAINING_STATE

if TYPE_CHECKING:  # core.training is imported when a run starts, not with the window
    from core.training import Progress, Trainer, TrainingConfig


class TrainingStatus(StrEnum):
    IDLE = "idle"  # nothing started yet, or the last run ended
    STARTING = "starting"  # building the data set and the models
    RUNNING = "running"
    PAUSED = "paused"
    STOPPING = "stopping"  # stop requested: finishing the iteration, saving the checkpoint


@dataclass(frozen=True)
class TrainingRequest:
    """What the training panel asks for.

    ``resume`` continues the run in ``out_dir`` (its ``run.json`` gives the data, persons and
    model; ``iterations`` is the new total). ``options`` go to `TrainingConfig` as they are
    (with the ``model`` kind's published settings underneath). ``model`` names the kind
    (`core.models.kinds`); ``model_options`` are fields of its config for a new run (the
    ablation switches: ``tokens``, ``positional_encoding``, ``interaction``,
    ``shared_latent``). ``init_generator``: a model file a new run's generator starts from
    (`Trainer.start_from`; None: a random initialisation).
    """

    out_dir: Path
    data: str = "synthetic"
    persons: int = 1
    iterations: int = 20000
    batch_size: int = 64
    resume: bool = False
    log_every: int = 1
    checkpoint_every: int = 500
    seed: int = 0
    options: dict = field(default_factory=dict)
    model: str = "actformer"
    model_options: dict = field(default_factory=dict)
    init_generator: Path | None = None

    def training_config(self, **saved) -> TrainingConfig:
        """The run's `TrainingConfig`: ``saved`` (a resumed run's settings) overridden by the
        request's iterations, batch size, logging and checkpoint intervals."""
        from core.training import TrainingConfig

        fields = dict(saved)
        fields.update(
            iterations=self.iterations,
            batch_size=self.batch_size,
            log_every=self.log_every,
            checkpoint_every=self.checkpoint_every,
        )
        fields.setdefault("seed", self.seed)
        fields.update(self.options)
        return TrainingConfig.for_model(self.model, **fields)


TrainerFactory = Callable[[TrainingRequest], "Trainer"]


def read_run_info(out_dir: str | Path) -> dict:
    """A run folder's ``run.json``; raises ValueError when it is missing or unreadable."""
    from core.schema import read_json_file

    path = Path(out_dir) / "run.json"
    if not path.is_file():
        raise ValueError(f"{out_dir} is not a run folder ({path.name} not found)")
    info = read_json_file(path, ValueError, what="run description")
    if not isinstance(info, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(info).__name__}")
    return info


def can_resume(out_dir: str | Path) -> bool:
    folder = Path(out_dir)
    return (folder / TRAINING_STATE).is_file() and (folder / "run.json").is_file()


RESUMED_SETTINGS = ("iterations", "batch_size", "checkpoint_every")  # the panel's own fields


def _is_count(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def resumable_settings(out_dir: str | Path) -> dict[str, int]:
    """The persons, iterations, batch size and checkpoint period of the resumable run in
    ``out_dir`` (its ``run.json``); ``{}`` when the folder holds no run that can be resumed
    or its description cannot be read."""
    if not can_resume(out_dir):
        return {}
    try:
        info = read_run_info(out_dir)
    except (ValueError, OSError):
        return {}
    training = info.get("training", {})
    settings = {"persons": info["persons"]} if _is_count(info.get("persons")) else {}
    if isinstance(training, dict):
        settings.update({k: training[k] for k in RESUMED_SETTINGS if _is_count(training.get(k))})
    return settings


def default_trainer_factory(request: TrainingRequest) -> Trainer:
    """The full model on ``request.data``; a resumed run takes its model from ``run.json``.
    Where no recogniser or validation split fits the data, the run trains without scores
    and ``trainer.notes`` says why."""
    from core.data.dataset import load_dataset
    from core.models.kinds import get_kind, kind_of_description
    from core.training import Trainer, saved_training_settings

    if not request.resume:
        data = request.data
        dataset = load_dataset(data, request.persons, seed=0)
        kind = get_kind(request.model)
        config, widths = request.training_config(), None
        model = kind.config_for(dataset, **request.model_options)
    else:
        info = read_run_info(request.out_dir)
        extra = info.get("extra", {})
        data = run_data(info, request.data)
        dataset = load_dataset(data, int(info["persons"]), seed=int(extra.get("seed", 0)))
        config = request.training_config(**saved_training_settings(info))
        kind = kind_of_description(info)
        model = kind.config_from_dict(info[kind.config_key])
        widths = tuple(info.get("discriminator", {}).get("widths", ())) or None
    validation, notes = None, []
    if config.eval_every:
        from core.checkpoint import CheckpointError
        from core.validation import ValidationError, validation_for

        try:
            validation = validation_for(data, dataset)
        except (ValidationError, CheckpointError) as exc:
            notes.append(f"in-training evaluation is off: {exc}")
            config = config.without_scoring()
    trainer = Trainer(
        dataset, request.out_dir, config, model, widths, validation=validation, model=kind.name
    )
    trainer.notes.extend(notes)
    return trainer


def run_data(info: dict, fallback: str) -> str:
    """The data a run (its ``run.json``) was trained on, as a ``data`` spec: the synthetic
    data set, or ``DIR:SPLIT`` of the prepared cache; ``fallback`` when the run does not say."""
    extra = info.get("extra", {})
    if extra.get("source") == "synthetic":
        return "synthetic"
    if extra.get("source") == "cache" and extra.get("cache"):
        split = extra.get("split")
        return f"{extra['cache']}:{split}" if split else str(extra["cache"])
    return fallback


def prepare_request(request: TrainingRequest) -> TrainingRequest:
    """Check a request on the GUI thread; raises ValueError saying what is wrong.

    A new run needs a folder without a run in it; a resumed run needs one with a training
    state, and more iterations than it has done (``persons`` is then read from the run).
    """
    if request.iterations < 1 or request.batch_size < 1:
        raise ValueError("iterations and batch size must be at least 1")
    folder = Path(request.out_dir)
    if request.resume and request.init_generator is not None:
        raise ValueError("a resumed run keeps its own weights: clear 'Start from' to resume")
    if request.init_generator is not None and not Path(request.init_generator).is_file():
        raise ValueError(f"{request.init_generator}: model file not found ('Start from')")
    if request.resume:
        if not can_resume(folder):
            raise ValueError(f"{folder}: no training state to resume ({TRAINING_STATE})")
        info = read_run_info(folder)
        persons = int(info.get("persons", request.persons))
        return replace(request, persons=persons, model=info.get("model", "actformer"))
    if (folder / TRAINING_STATE).exists():
        raise ValueError(f"{folder} already holds a run; resume it or choose another folder")
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{folder} is a file, not a folder")
    return request


class _Worker(QObject):
    """Lives on the training thread for one run."""

    progress = Signal(object)  # Progress
    started_at = Signal(int, int)  # first iteration (0, or where a resumed run stood), total
    saved = Signal(int)  # a checkpoint asked for with save_soon() was written at this iteration
    held = Signal(int)  # paused: the worker now waits, after this iteration
    finished = Signal(int, bool)  # last iteration, whether a checkpoint exists
    failed = Signal(str)
    note = Signal(str)  # something the user should know; the run goes on

    def __init__(self, factory: TrainerFactory, request: TrainingRequest) -> None:
        super().__init__()
        self.factory, self.request = factory, request
        self.trainer: Trainer | None = None
        self._mutex = QMutex()
        self._wake = QWaitCondition()
        self._paused = False
        self._stop = False
        self._save_requested = False

    # Called from the GUI thread.
    def set_paused(self, paused: bool) -> None:
        with QMutexLocker(self._mutex):
            self._paused = paused
            self._wake.wakeAll()

    def stop(self) -> None:
        with QMutexLocker(self._mutex):
            self._stop = True
            self._paused = False
            if self.trainer is not None:
                self.trainer.request_stop()
            self._wake.wakeAll()

    def save_soon(self) -> None:
        """Write a checkpoint after the iteration in progress (at once while paused)."""
        with QMutexLocker(self._mutex):
            self._save_requested = True
            self._wake.wakeAll()

    def _between_steps(self, trainer: Trainer) -> None:
        """Where the worker thread pauses, stops and saves on request."""
        announced = False
        while True:
            with QMutexLocker(self._mutex):
                if self._stop:
                    trainer.request_stop()
                    return
                save, self._save_requested = self._save_requested, False
                if not save:
                    if not self._paused:
                        return
                    if announced:
                        self._wake.wait(self._mutex)
                        continue
            if not save:  # the first time round while paused: say so, then wait
                announced = True
                self.held.emit(trainer.iteration)
                continue
            trainer.save()  # outside the lock: the GUI thread never waits for it
            self.saved.emit(trainer.iteration)

    @Slot()
    def run(self) -> None:
        # this thread's own intra-op thread count, set before its first torch operation
        # (the count is per thread; a sample running at that moment must not decide it)
        import torch

        torch.set_num_threads(os.cpu_count() or 1)
        trainer = None
        try:
            trainer = self.factory(self.request)
            for note in getattr(trainer, "notes", ()):  # injected factories may lack them
                self.note.emit(note)
            if self.request.resume:
                trainer.resume()
            elif self.request.init_generator is not None:  # scored as iteration 0 if scoring
                trainer.start_from(self.request.init_generator)
            with QMutexLocker(self._mutex):
                self.trainer = trainer
                if self._stop:
                    trainer.request_stop()
            self.started_at.emit(trainer.iteration, trainer.config.iterations)
            for event in trainer.steps():
                self.progress.emit(event)
                self._between_steps(trainer)
        except Exception as exc:  # noqa: BLE001 - reported in the panel; the app goes on
            message = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
            self.failed.emit(message)
        folder = Path(self.request.out_dir)
        iteration = trainer.iteration if trainer is not None else 0
        self.finished.emit(iteration, (folder / "model.safetensors").is_file())
        QThread.currentThread().quit()  # the run is over: let the thread end (and be waited for)


class TrainingController(QObject):
    """Start, pause, resume and stop one training run at a time, off the GUI thread.

    Signals: ``progress(Progress)`` per logged iteration, ``started(first, total)`` once the
    models are built, ``saved(iteration)`` after a checkpoint asked for with `save_soon`,
    ``held(iteration)`` once a pause took hold (no iteration follows until `resume`),
    ``finished(iteration, checkpointed)`` when the run's thread ended (stopped, done or
    failed), ``failed(message)``, ``note(message)`` (the run goes on, e.g. without scores),
    ``status_changed(str)`` (a `TrainingStatus`).
    """

    progress = Signal(object)
    started = Signal(int, int)
    saved = Signal(int)
    held = Signal(int)
    finished = Signal(int, bool)
    failed = Signal(str)
    note = Signal(str)
    status_changed = Signal(str)

    def __init__(self, factory: TrainerFactory | None = None, parent: QObject | None = None):
        super().__init__(parent)
        self.factory = factory or default_trainer_factory
        self.status = TrainingStatus.IDLE
        self.request: TrainingRequest | None = None
        self.last_iteration = 0
        self._thread: QThread | None = None
        self._worker: _Worker | None = None

    @property
    def active(self) -> bool:
        """A run's thread is alive (starting, running, paused or stopping)."""
        return self._thread is not None

    def _set_status(self, status: TrainingStatus) -> None:
        if status != self.status:
            self.status = status
            self.status_changed.emit(status.value)

    def start(self, request: TrainingRequest) -> TrainingRequest:
        """Validate ``request`` (ValueError if it cannot run) and start it in the background."""
        if self.active:
            raise ValueError("a training run is already in progress")
        request = prepare_request(request)
        Path(request.out_dir).mkdir(parents=True, exist_ok=True)
        self.request = request
        thread = QThread(self)
        thread.setObjectName("training")
        worker = _Worker(self.factory, request)
        worker.moveToThread(thread)
        thread.started.connect(worker.run)
        worker.progress.connect(self._on_progress)
        worker.started_at.connect(self._on_started)
        worker.saved.connect(self.saved)
        worker.held.connect(self.held)
        worker.failed.connect(self.failed)
        worker.note.connect(self.note)
        worker.finished.connect(self._on_finished)
        self._thread, self._worker = thread, worker
        self._set_status(TrainingStatus.STARTING)
        thread.start()
        return request

    def pause(self) -> None:
        if self._worker is not None and self.status == TrainingStatus.RUNNING:
            self._worker.set_paused(True)
            self._set_status(TrainingStatus.PAUSED)

    def resume(self) -> None:
        if self._worker is not None and self.status == TrainingStatus.PAUSED:
            self._worker.set_paused(False)
            self._set_status(TrainingStatus.RUNNING)

    def save_soon(self) -> bool:
        """Ask for a checkpoint after the iteration in progress; ``saved`` follows. False
        when no run is going."""
        if self._worker is None or self.status in (TrainingStatus.STOPPING, TrainingStatus.IDLE):
            return False
        self._worker.save_soon()
        return True

    def stop(self) -> None:
        """Ask the run to end; it finishes the iteration in progress and saves a checkpoint."""
        if self._worker is not None and self.status != TrainingStatus.STOPPING:
            self._worker.stop()
            self._set_status(TrainingStatus.STOPPING)

    def wait(self, timeout_ms: int | None = None) -> bool:
        """Block until the run's thread ended (True) or ``timeout_ms`` passed (False), then
        deliver what it reported. For closing the window and for tests."""
        thread = self._thread
        if thread is None:
            return True
        done = thread.wait() if timeout_ms is None else thread.wait(timeout_ms)
        if done:
            QCoreApplication.sendPostedEvents(self)  # the queued progress and finished signals
            if self._thread is thread:  # finished was not delivered: clean up here
                self._cleanup()
        return done

    def stop_and_wait(self, timeout_ms: int | None = None) -> bool:
        self.stop()
        return self.wait(timeout_ms)

    @Slot(object)
    def _on_progress(self, event: Progress) -> None:
        self.last_iteration = event.iteration
        self.progress.emit(event)

    @Slot(int, int)
    def _on_started(self, first: int, total: int) -> None:
        self.last_iteration = first
        if self.status == TrainingStatus.STARTING:
            self._set_status(TrainingStatus.RUNNING)
        self.started.emit(first, total)

    @Slot(int, bool)
    def _on_finished(self, iteration: int, checkpointed: bool) -> None:
        self.last_iteration = iteration
        self._cleanup()
        self.finished.emit(iteration, checkpointed)

    def _cleanup(self) -> None:
        # The worker is owned by Python: it is released only after its thread has ended, so
        # it is never deleted while that thread still runs its slots (a race that crashed).
        thread, worker = self._thread, self._worker
        if thread is not None:
            thread.quit()
            thread.wait()
            thread.deleteLater()
        self._thread = self._worker = None
        del worker
        self._set_status(TrainingStatus.IDLE)


def rate_and_eta(samples: list[tuple[float, int]], total: int) -> tuple[float | None, float | None]:
    """Iterations per second over ``samples`` ``(monotonic seconds, iteration)`` (oldest
    first) and the seconds left to ``total`` at that rate; None where unknown."""
    if len(samples) < 2:
        return None, None
    (t0, i0), (t1, i1) = samples[0], samples[-1]
    if t1 <= t0 or i1 <= i0:
        return None, None
    rate = (i1 - i0) / (t1 - t0)
    return rate, max(total - i1, 0) / rate


def now() -> float:
    return time.monotonic()
