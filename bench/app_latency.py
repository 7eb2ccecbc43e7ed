"""App latency: from a control change to the new clip drawn in the lab window.

::

    python -m bench.app_latency [--persons 2] [--control seed|action|spectrum] [--n 20]
        [--threads N] [--sync]

Opens the real `MainWindow` on the default model (T = 60) and, n times, changes one
control through its widget (the seed spin box, the action list, or the length-scale
multiplier, each time to a value not seen before so no cache helps), then waits for the
viewport's ``drawn`` signal. The time covers the debounce (``debounce_ms``), sampling on
the worker thread (or on the GUI thread with ``--sync``), delivery to the GUI thread,
`SkeletonScene.set_motion` and ``render()``.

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
    args = parser.parse_args(argv)
    if args.n < 1 or args.warmup < 0:
        parser.error("--n must be ≥ 1 and --warmup ≥ 0")
    return args


def _change(window: MainWindow, control: str, i: int) -> None:
    panel = window.generation_panel
    if control == "seed":
        panel.seed_spin.setValue(1000 + i)
    elif control == "action":  # consecutive i are different rows
        panel.action_list.setCurrentRow(i % panel.action_list.count())
    else:  # a multiplier never used before: the prior's factors are recomputed
        panel.multiplier_spin.setValue(0.5 + 0.01 * i)


def _time_one(window: MainWindow, control: str, i: int) -> float:
    loop = QEventLoop()
    window.viewport.drawn.connect(loop.quit)
    deadline = QTimer(singleShot=True, interval=30_000)
    deadline.timeout.connect(loop.quit)
    deadline.start()
    start = time.perf_counter()
    _change(window, control, i)
    loop.exec()
    elapsed = (time.perf_counter() - start) * 1000.0
    deadline.stop()
    window.viewport.drawn.disconnect(loop.quit)
    return elapsed


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    state = AppState()
    sampler = load_model(default_source(args.persons))
    sampler.threads = args.threads  # None: the sampler's own choice (one thread per clip)
    state.set_model(sampler, default_source(args.persons))
    window = MainWindow(state, threaded=not args.sync)
    window.resize(1024, 700)
    window.show()
    app.processEvents()
    platform = QGuiApplication.platformName()
    threads = sampler.threads_for(state.sample_request()) or torch.get_num_threads()
    log(
        f"{args.control} changes, {args.persons} person(s), T={state.frames}, platform "
        f"{platform}, {threads} sampling thread(s), "
        f"{'GUI thread' if args.sync else 'worker thread'}"
    )
    try:
        steps = range(1, args.warmup + args.n + 1)
        times, generation = [], []
        for k, i in enumerate(steps):
            ms = _time_one(window, args.control, i)
            if k >= args.warmup:
                times.append(ms)
                generation.append(state.clip.generation_ms)
    finally:
        window.close()
        window.deleteLater()
        app.processEvents()
    times.sort()
    p95 = times[min(len(times) - 1, round(0.95 * (len(times) - 1)))]
    result = {
        "control": args.control,
        "ms_median": round(statistics.median(times), 1),
        "ms_p95": round(p95, 1),
        "ms_min": round(times[0], 1),
        "n": len(times),
        "generation_ms_median": round(statistics.median(generation), 1),
        "debounce_ms": DEBOUNCE_MS,
        "rendering": platform not in ("offscreen", "minimal"),
        "platform": platform,
        "worker_thread": not args.sync,
        "persons": args.persons,
        "frames": state.frames,
        "threads": threads,
        "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        **processor_name(torch.device("cpu")),
    }
    log(
        f"  median {result['ms_median']} ms, p95 {result['ms_p95']} ms over {len(times)} "
        f"(sampling {result['generation_ms_median']} ms, debounce {DEBOUNCE_MS} ms)"
    )
    emit(result)
    return result


if __name__ == "__main__":
    main()
