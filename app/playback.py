"""`PlaybackClock`: moves the state's frame at the clip's fps × speed, by wall time.

A `QTimer` ticks a few times per frame and each tick advances the play position by the wall
time measured with a `QElapsedTimer` since the last tick, so the speed does not depend on
how long drawing takes (slow draws skip frames) and nothing ever waits in the event loop.
`PlaybackClock.advance` is the whole clock logic and takes the elapsed time as an argument,
so tests drive playback deterministically.
"""

from __future__ import annotations

import math

from PySide6.QtCore import QElapsedTimer, QObject, Qt, QTimer

from app.state import AppState, LoopMode


class PlaybackClock(QObject):
    """Drives ``state.frame`` while ``state.playing``.

    The play position is a phase ``u`` in frames (fractional). Loop: frame ``floor(u)``
    with ``u`` in ``[0, T)``. Once: ``u`` stops at the last frame and playing ends.
    Ping-pong: ``u`` in ``[0, 2L)`` (L = T - 1) visits 0, 1, …, L, L - 1, …, 1, then 0 again.

    Set ``manual`` to keep the timer from running (tests call `advance` themselves).
    """

    def __init__(self, state: AppState, parent: QObject | None = None, *, manual: bool = False):
        super().__init__(parent)
        self.state = state
        self.manual = manual
        self._phase = 0.0
        self._moving = False  # set while the clock itself changes the frame
        self._timer = QTimer(self)
        self._timer.setTimerType(Qt.TimerType.PreciseTimer)
        self._timer.timeout.connect(self._tick)
        self._elapsed = QElapsedTimer()
        state.playing_changed.connect(self._on_playing)
        state.frame_changed.connect(self._on_frame)
        state.speed_changed.connect(self._set_interval)
        state.clip_changed.connect(self._on_clip)
        state.loop_mode_changed.connect(lambda _mode: self._sync_phase())
        self._set_interval()

    @property
    def running(self) -> bool:
        """The tick timer is active."""
        return self._timer.isActive()

    @property
    def interval_ms(self) -> int:
        return self._timer.interval()

    def _set_interval(self, *_args) -> None:
        # About two ticks per displayed frame: smooth enough, and idle most of the time.
        rate = self.state.fps * self.state.speed
        self._timer.setInterval(int(min(max(500.0 / rate, 4), 40)))

    def _on_clip(self, _clip) -> None:
        self._set_interval()
        self._sync_phase()

    def _on_playing(self, playing: bool) -> None:
        last = self.state.num_frames - 1
        if playing and self.state.loop_mode == LoopMode.ONCE and self.state.frame >= last:
            self.state.set_frame(0)  # "once" at its end: play again from the start
        self._sync_phase()
        if playing and not self.manual:
            self._elapsed.start()
            self._timer.start()
        else:
            self._timer.stop()

    def _on_frame(self, frame: int) -> None:
        if not self._moving:
            self._sync_phase()

    def _sync_phase(self) -> None:
        """Put the phase on the state's frame (after a scrub, a step or a new clip)."""
        frame, last = self.state.frame, self.state.num_frames - 1
        backward = (
            self.state.loop_mode == LoopMode.PING_PONG and last > 0 and int(self._phase) > last
        )
        self._phase = float(2 * last - frame if backward and 0 < frame < last else frame)

    def _tick(self) -> None:
        self.advance(self._elapsed.restart())

    def stop(self) -> None:
        self._timer.stop()

    def advance(self, elapsed_ms: float) -> None:
        """Move the play position by ``elapsed_ms`` of wall time (no-op while paused)."""
        state = self.state
        frames = state.num_frames
        if not state.playing or frames == 0:
            return
        last = frames - 1
        # Multiply first: whole milliseconds × fps give exact frame counts (deterministic tests).
        u = self._phase + elapsed_ms * state.fps * state.speed / 1000.0
        if state.loop_mode == LoopMode.LOOP:
            u %= frames
            frame = int(u)
        elif state.loop_mode == LoopMode.ONCE:
            u = min(u, float(last))
            frame = int(u)
        elif last == 0:  # ping-pong of a single frame
            u, frame = 0.0, 0
        else:
            u %= 2 * last
            n = int(math.floor(u))
            frame = n if n <= last else 2 * last - n
        self._phase = u
        self._moving = True
        try:
            state.set_frame(frame)
        finally:
            self._moving = False
        if state.loop_mode == LoopMode.ONCE and frame == last:
            state.set_playing(False)
