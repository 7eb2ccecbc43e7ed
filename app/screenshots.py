"""Screenshots of the lab for the documentation: ``python -m app.screenshots OUT_DIR``.

Opens the main window on the default 2-person model and writes four PNGs into
``OUT_DIR``:

* ``main_window.png``: the Generate tab playing a handshake (paused mid-clip), the camera
  fitted to the whole clip, the legend naming the actor and the partner;
* ``group_5p.png``: the Generate tab on the default 5-person model (a gather), with its
  legend of persons;
* ``compare.png``: the Compare tab, a real handshake of the synthetic data set next to a
  generated one;
* ``training_panel.png``: the Training dock after a 2-iteration run of a tiny model on a
  small synthetic data set (in a temporary folder), so the curves show points.

Settings stay in memory (the user's are neither read nor changed). Needs a display with
OpenGL, e.g. ``xvfb-run -a -s "-screen 0 1600x1000x24" python -m app.screenshots OUT``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_API", "pyside6")

from PySide6.QtCore import QEventLoop, QTimer  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from app.main_window import GENERATE_TAB, MainWindow  # noqa: E402
from app.models import default_source, load_model  # noqa: E402
from app.settings import APPLICATION, ORGANISATION, LabSettings  # noqa: E402
from app.state import AppState  # noqa: E402
from app.training import TrainingRequest  # noqa: E402
from core.data.dataset import synthetic_dataset  # noqa: E402
from core.models.generator import GeneratorConfig  # noqa: E402
from core.training import Trainer  # noqa: E402

PERSONS = 2
ACTION = "handshake"
GROUP_PERSONS = 5
GROUP_ACTION = "gather"
WINDOW_SIZE = (1440, 900)
TRAINING_TIMEOUT_S = 180.0


def wait(ms: int) -> None:
    """Run the event loop for ``ms`` milliseconds (paints, timers, worker signals)."""
    loop = QEventLoop()
    QTimer.singleShot(ms, loop.quit)
    loop.exec()


def tiny_trainer_factory():
    """A `TrainerFactory` for a tiny model on 2 clips per action: an iteration takes a
    fraction of a second, whatever the panel asks for."""
    dataset = synthetic_dataset(persons=PERSONS, clips_per_action=2)
    generator = GeneratorConfig(
        num_classes=dataset.num_classes,
        vertices=dataset.vertices,
        channels=dataset.channels,
        persons=dataset.persons,
        frames=16,
        latent_channels=8,
        width=32,
        depth=1,
        heads=4,
    )

    def make(request: TrainingRequest) -> Trainer:
        return Trainer(
            dataset,
            request.out_dir,
            request.training_config(),
            generator_config=generator,
            discriminator_widths=(8, 8, 8, 8, 8),
        )

    return make


def save(window: MainWindow, path: Path) -> None:
    QApplication.processEvents()
    wait(300)
    window.viewport.plotter.render()
    if window.compare_panel is not None and window.comparing:
        window.compare_panel.view.plotter.render()
    wait(200)
    if not window.grab().save(str(path)):
        raise OSError(f"could not write {path}")
    print(f"wrote {path}")


def take_screenshots(out_dir: Path, run_dir: Path) -> list[Path]:
    state = AppState()
    sampler = load_model(default_source(PERSONS))
    state.set_model(sampler, default_source(PERSONS))
    state.set_action(ACTION if ACTION in sampler.class_names else sampler.class_names[0])
    window = MainWindow(
        state,
        settings=LabSettings(),
        report_error=lambda title, text: print(f"{title}: {text}", file=sys.stderr),
        trainer_factory=tiny_trainer_factory(),
        confirm_close_training=lambda: True,
        threaded=False,
        manual_clock=True,
    )
    window.resize(*WINDOW_SIZE)
    window.show()
    wait(500)
    written = []
    try:
        # 1. The Generate tab, paused mid-clip.
        window.tabs.setCurrentIndex(GENERATE_TAB)
        window.generation_dock.raise_()
        state.set_frame(min(30, state.num_frames - 1))
        written.append(out_dir / "main_window.png")
        save(window, written[-1])

        # 2. The 5-person model: five colours and the legend that names them.
        group = load_model(default_source(GROUP_PERSONS))
        state.set_model(group, default_source(GROUP_PERSONS))
        if GROUP_ACTION in group.class_names:
            state.set_action(GROUP_ACTION)
        window.generator.flush()
        state.set_frame(min(45, state.num_frames - 1))
        written.append(out_dir / "group_5p.png")
        save(window, written[-1])
        state.set_model(sampler, default_source(PERSONS))
        state.set_action(ACTION if ACTION in sampler.class_names else sampler.class_names[0])
        window.generator.flush()

        # 3. The Compare tab: real vs generated handshake.
        panel = window.show_compare()
        panel.set_action(state.action)
        panel.refresh()
        panel.state.set_frame(min(30, panel.state.num_frames - 1))
        written.append(out_dir / "compare.png")
        save(window, written[-1])

        # 4. The Training dock after a 2-iteration run.
        window.tabs.setCurrentIndex(GENERATE_TAB)
        window.training_dock.raise_()
        training = window.training_panel
        training.folder_edit.setText(str(run_dir))
        training.persons_box.setCurrentIndex(training.persons_box.findData(PERSONS))
        training.iterations_spin.setValue(2)
        training.batch_spin.setValue(min(8, training.batch_spin.maximum()))
        training.checkpoint_spin.setValue(2)
        if training.start():
            deadline = time.monotonic() + TRAINING_TIMEOUT_S
            while window.training_controller.active and time.monotonic() < deadline:
                wait(100)
            training.refresh_plots()
        written.append(out_dir / "training_panel.png")
        save(window, written[-1])
    finally:
        window.close()
        window.deleteLater()
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app.screenshots", description=__doc__)
    parser.add_argument("out_dir", type=Path, help="folder for the PNG files")
    args = parser.parse_args(argv)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setOrganizationName(ORGANISATION)
    app.setApplicationName(f"{APPLICATION} (screenshots)")
    args.out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="actformer-shots-") as tmp:
        take_screenshots(args.out_dir, Path(tmp) / "run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
