"""App latency: control change → new clip drawn, grid 1 → 8 → pixels, playback frames/s.

::

    python -m bench.app_latency [--persons 2] [--control seed|action|spectrum] [--n 20]
        [--grid-n 5] [--playback-s 5] [--only control|grid|playback] [--threads N] [--sync]

Opens the real `MainWindow` on the default model (T = 60) at its default size and measures:

* ``control``: n times, one control changed through its widget (the seed spin box, the
  action list, or the length-scale multiplier, each time to a value not seen before so no
  cache helps), until the viewport's ``drawn`` signal. The time covers the debounce
  (``debounce_ms``), sampling on the worker thread (or on the GUI thread with ``--sync``),
  delivery to the GUI thread, `SkeletonScene.set_motion` and ``render()``.
* ``grid``: the Samples spin box from 1 to 8 (a new seed each time), until ``drawn``: the
  debounce, sampling 8 clips, building their actors and one render ("time to pixels").
* ``playback``: the clip playing at 1× on the real clock for ``--playback-s`` seconds, at
  the default render quality (anti-aliasing off on software OpenGL) and with anti-aliasing
  forced on; frames/s counts the frames the viewport rendered.

Qt's platform is ``offscreen`` unless ``QT_QPA_PLATFORM`` or a ``DISPLAY`` says otherwise.
On ``offscreen`` the viewport gets no GL context and VTK draws nothing: the figure is then
"to the scene updated", rendering excluded (``"rendering": false``); under ``xvfb-run``
Mesa draws the frame and rendering is included. The last line of stdout is one JSON object.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("QT_API", "pyside6")

import torch  # noqa: E402
from PySide6.QtCore import QEventLoop, QTimer  # noqa: E402
from PySide6.QtGui import QGuiApplication  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from app.generation import DEBOUNCE_MS  # noqa: E402
from app.main_window import MainWindow  # noqa: E402
from app.models import default_source, load_model  # noqa: E402
from app.settings import LabSettings  # noqa: E402
from app.state import AppState  # noqa: E402
from bench.common import emit, log, processor_name  # noqa: E402


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m bench.app_latency", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--persons", type=int, default=2)
    parser.add_argument("--control", choices=("seed", "action", "spectrum"), default="seed")
    parser.add_argument("--n", type=int, default=20, help="timed control changes")
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads")
    parser.add_argument("--sync", action="store_true", help="sample on the GUI thread")
    parser.add_argument("--grid-n", type=int, default=5, help="timed grid 1 → 8 changes")
    parser.add_argument("--playback-s", type=float, default=5.0, help="seconds of playback")
    parser.add_argument("--only", choices=("control", "grid", "playback"), default=None)
    args = parser.parse_args(argv)
    if args.n < 1 or args.warmup < 0 or args.grid_n < 1 or args.playback_s <= 0:
        parser.error("--n and --grid-n must be ≥ 1, --warmup ≥ 0 and --playback-s > 0")
    return args


def _change(window: MainWindow, control: str, i: int) -> None:
    panel = window.generation_panel
    if control == "seed":
        panel.seed_spin.setValue(1000 + i)
    elif control == "action":  # consecutive i are different rows
        panel.action_list.setCurrentRow(i % panel.action_list.count())
    else:  # a multiplier never used before: the prior's factors are recomputed
        panel.multiplier_spin.setValue(0.5 + 0.01 * i)


def _time_until_drawn(window: MainWindow, change) -> float:
    """Milliseconds from ``change()`` to the viewport's ``drawn`` (the new clip rendered)."""
    loop = QEventLoop()
    window.viewport.drawn.connect(loop.quit)
    deadline = QTimer(singleShot=True, interval=30_000)
    deadline.timeout.connect(loop.quit)
    deadline.start()
    start = time.perf_counter()
    change()
    loop.exec()
    elapsed = (time.perf_counter() - start) * 1000.0
    deadline.stop()
    window.viewport.drawn.disconnect(loop.quit)
    return elapsed


def _time_one(window: MainWindow, control: str, i: int) -> float:
    return _time_until_drawn(window, lambda: _change(window, control, i))


def _summary(times: list[float]) -> dict:
    times = sorted(times)
    p95 = times[min(len(times) - 1, round(0.95 * (len(times) - 1)))]
    return {
        "ms_median": round(statistics.median(times), 1),
        "ms_p95": round(p95, 1),
        "ms_min": round(times[0], 1),
        "n": len(times),
    }


def measure_grid(window: MainWindow, n: int) -> dict:
    """Samples 1 → 8 (a new seed each round, drawn at 1 first), time to pixels."""
    panel = window.generation_panel
    times, sampling, drawing = [], [], []
    for k in range(n + 1):  # the first round warms up (shaders for 8 clips, caches)
        _time_until_drawn(window, lambda k=k: panel.seed_spin.setValue(5000 + k))
        ms = _time_until_drawn(window, lambda: panel.grid_spin.setValue(8))
        if k:
            times.append(ms)
            sampling.append(window.state.clip.generation_ms)
            drawing.append(window.viewport.draw_ms)
        _time_until_drawn(window, lambda: panel.grid_spin.setValue(1))
    result = _summary(times)
    result["sampling_ms_median"] = round(statistics.median(sampling), 1)
    result["drawing_ms_median"] = round(statistics.median(drawing), 1)
    result["target_ms"] = 500
    log(
        f"  grid 1 → 8: median {result['ms_median']} ms to pixels (sampling "
        f"{result['sampling_ms_median']} ms, drawing {result['drawing_ms_median']} ms)"
    )
    return result


def measure_playback(window: MainWindow, seconds: float, antialias: bool | None) -> dict:
    """Play at 1× on the real clock for ``seconds``; frames/s = frames rendered / time."""
    viewport, state = window.viewport, window.state
    viewport.set_antialias(antialias)
    state.set_speed(1.0)
    state.set_frame(0)
    app = QApplication.instance()
    app.processEvents()
    drawn_before = viewport.frames_drawn
    shown = set()
    state.frame_changed.connect(shown.add)
    start = time.perf_counter()
    state.set_playing(True)
    loop = QEventLoop()
    QTimer.singleShot(round(seconds * 1000), loop.quit)
    loop.exec()
    state.set_playing(False)
    elapsed = time.perf_counter() - start
    state.frame_changed.disconnect(shown.add)
    drawn = viewport.frames_drawn - drawn_before
    size = viewport.plotter.render_window.GetSize()
    result = {
        "fps": round(drawn / elapsed, 1),
        "frames_drawn": drawn,
        "distinct_frames": len(shown),
        "seconds": round(elapsed, 2),
        "clip_fps": state.fps,
        "antialias": viewport.antialias,
        "view_pixels": list(size),
    }
    log(
        f"  playback ({'anti-aliased' if viewport.antialias else 'no anti-aliasing'}, "
        f"{size[0]}×{size[1]}): {result['fps']} frames/s"
    )
    return result


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    state = AppState()
    sampler = load_model(default_source(args.persons))
    sampler.threads = args.threads  # None: the sampler's own choice (one thread per clip)
    state.set_model(sampler, default_source(args.persons))
    window = MainWindow(state, settings=LabSettings(), threaded=not args.sync)
    window.show()  # the window's default size (settings in memory: no remembered geometry)
    app.processEvents()
    platform = QGuiApplication.platformName()
    threads = sampler.threads_for(state.sample_request()) or torch.get_num_threads()
    log(
        f"{args.persons} person(s), T={state.frames}, platform {platform}, OpenGL "
        f"{window.viewport.gl_renderer or '?'}, {threads} sampling thread(s), "
        f"{'GUI thread' if args.sync else 'worker thread'}"
    )
    result: dict = {}
    try:
        if args.only in (None, "control"):
            times, generation = [], []
            for k, i in enumerate(range(1, args.warmup + args.n + 1)):
                ms = _time_one(window, args.control, i)
                if k >= args.warmup:
                    times.append(ms)
                    generation.append(state.clip.generation_ms)
            result.update(_summary(times))
            result["control"] = args.control
            result["generation_ms_median"] = round(statistics.median(generation), 1)
            log(
                f"  {args.control}: median {result['ms_median']} ms, p95 {result['ms_p95']} ms "
                f"over {len(times)} (sampling {result['generation_ms_median']} ms, debounce "
                f"{DEBOUNCE_MS} ms)"
            )
        if args.only in (None, "grid"):
            result["grid_1_to_8"] = measure_grid(window, args.grid_n)
        if args.only in (None, "playback"):
            result["playback"] = measure_playback(window, args.playback_s, None)
            result["playback_antialiased"] = measure_playback(window, args.playback_s, True)
            result["playback"]["target_fps"] = 15
    finally:
        window.close()
        window.deleteLater()
        app.processEvents()
    result.update(
        {
            "debounce_ms": DEBOUNCE_MS,
            "rendering": platform not in ("offscreen", "minimal"),
            "platform": platform,
            "opengl_renderer": window.viewport.gl_renderer,
            "window_size": [window.width(), window.height()],
            "worker_thread": not args.sync,
            "persons": args.persons,
            "frames": state.frames,
            "threads": threads,
            "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
            **processor_name(torch.device("cpu")),
        }
    )
    emit(result)
    return result


if __name__ == "__main__":
    main()
