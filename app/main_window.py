"""The lab window: viewport and playback bar, generation and training docks, menus, status bar.

`MainWindow` only wires parts that each own one job: `AppState` (the evented model),
`ClipGenerator` (live resampling off the GUI thread), `PlaybackClock` (wall-time playback),
`Viewport` (the VTK view), `GenerationPanel` and `PlaybackBar` (the controls),
`TrainingPanel` over a `TrainingController` (training on a worker thread), and the Compare
tab (`ComparePanel`: real vs generated, model A vs model B), built the first time it is
shown. File → Export video… writes the tab on screen (`app.video_export`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from PySide6.QtCore import Qt, QTimer
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import (
    QApplication,
    QDockWidget,
    QFileDialog,
    QLabel,
    QMainWindow,
    QMessageBox,
    QScrollArea,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from app.dialogs import ShortcutsDialog
from app.errors import ErrorReporter, message_box_reporter
from app.export import MotionWriter, bvh_writer, export_motions
from app.generation import ClipGenerator
from app.models import display_name
from app.panels.compare import ComparePanel
from app.panels.generation import GenerationPanel, PathChooser
from app.panels.playback import PlaybackBar
from app.panels.results import ResultsPanel
from app.panels.training import FolderChooser, TrainingPanel
from app.playback import PlaybackClock
from app.settings import APPLICATION, ORGANISATION, LabSettings, user_settings
from app.state import AppState, Clip
from app.training import TrainerFactory, TrainingController
from app.video_export import (
    VideoExport,
    VideoOptionsChooser,
    VideoRequest,
    VideoSource,
    check_request,
    video_options_dialog,
    with_suffix,
)
from app.viewport import Viewport
from core.motion import Motion
from viewers.skeleton_scene import PERSON_COLOURS

# How long to wait for the viewport's first frame before taking a screenshot anyway.
_SCREENSHOT_FALLBACK_MS = 5000

ExportPathChooser = Callable[[str, str], str | None]  # (format, suggested path) -> path
Confirm = Callable[[], bool]
GENERATE_TAB, COMPARE_TAB, RESULTS_TAB = 0, 1, 2

# (key, what it does, AppState method name): the Playback menu and the Help dialog.
SHORTCUTS: tuple[tuple[str, str, str], ...] = (
    ("Space", "Play / pause", "toggle_playing"),
    ("Left", "Step back one frame", "step_back"),
    ("Right", "Step forward one frame", "step_forward"),
    ("Home", "First frame", "first_frame"),
    ("End", "Last frame", "last_frame"),
)


class MainWindow(QMainWindow):
    """The ActFormer Lab window over an `AppState`.

    Args:
        state: the model; a new empty `AppState` if None. With a sampler and no clip, the
            first clip is sampled before the window opens.
        settings: what is remembered between sessions (in memory if None).
        report_error: shows failures (default: a `QMessageBox`); tests record them.
        ask_model_path / ask_export_path: file choosers (default: `QFileDialog`); the export
            chooser also picks video paths (format ``"mp4"`` or ``"gif"``).
        ask_video_options: the Export video dialog (returns a `VideoRequest` or None).
        ask_training_folder: picks a run folder for the training panel.
        trainer_factory: builds the `Trainer` of a training request (tests: a tiny model).
        confirm_close_training: asked when the window closes during training; True stops
            the run (with a checkpoint) and closes, False keeps the window open.
        threaded: resample on a worker thread (False: on the GUI thread, for tests).
        manual_clock: playback advances only through ``clock.advance(ms)`` (tests).
    """

    def __init__(
        self,
        state: AppState | None = None,
        *,
        settings: LabSettings | None = None,
        report_error: ErrorReporter | None = None,
        ask_model_path: PathChooser | None = None,
        ask_export_path: ExportPathChooser | None = None,
        ask_video_options: VideoOptionsChooser | None = None,
        ask_training_folder: FolderChooser | None = None,
        trainer_factory: TrainerFactory | None = None,
        confirm_close_training: Confirm | None = None,
        threaded: bool = True,
        manual_clock: bool = False,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle(APPLICATION)
        self.resize(1280, 800)
        self.state = state if state is not None else AppState(self)
        self.settings = settings if settings is not None else LabSettings()
        self.report_error = report_error or message_box_reporter(self)
        self.ask_export_path = ask_export_path or self._ask_export_path
        self.ask_video_options = ask_video_options or video_options_dialog(self)
        self.confirm_close_training = confirm_close_training or self._confirm_close_training
        self._ask_model_path = ask_model_path
        self._manual_clock = manual_clock
        self.last_video_request: VideoRequest | None = None
        self.video_export: VideoExport | None = None  # the export in progress
        self.video_frame_hook: Callable[[int, int], None] | None = None  # per frame (tests)
        self.compare_panel: ComparePanel | None = None

        self.generator = ClipGenerator(self.state, threaded=threaded, parent=self)
        self.clock = PlaybackClock(self.state, self, manual=manual_clock)

        self.tabs = QTabWidget(self)
        self.tabs.setDocumentMode(True)
        central = QWidget(self.tabs)
        layout = QVBoxLayout(central)
        layout.setContentsMargins(0, 0, 0, 0)
        self.viewport = Viewport(self.state, central)
        self.playback_bar = PlaybackBar(self.state, central)
        self.playback_bar.camera_chosen.connect(self.viewport.set_camera)
        self.playback_bar.fit_requested.connect(self.fit_view)
        layout.addWidget(self.viewport, stretch=1)
        layout.addWidget(self.playback_bar)
        self.tabs.addTab(central, "Generate")
        self._compare_page = QWidget(self.tabs)  # the ComparePanel goes in when first shown
        QVBoxLayout(self._compare_page).setContentsMargins(0, 0, 0, 0)
        self.tabs.addTab(self._compare_page, "Compare")
        self.results_panel = ResultsPanel(
            self.state, self.report_error, threaded=threaded, parent=self.tabs
        )
        self.tabs.addTab(self.results_panel, "Results")
        self._generation_dock_shown: bool | None = None  # before the Compare tab hid it
        self._generation_dock_raised = True
        self.tabs.currentChanged.connect(self._on_tab)
        self.setCentralWidget(self.tabs)

        self.generation_panel = GenerationPanel(
            self.state, self.settings, self.report_error, ask_model_path, self
        )
        self.generation_dock = self._add_dock("Generation", self.generation_panel)
        self.training_controller = TrainingController(trainer_factory, self)
        self.training_panel = TrainingPanel(
            self.training_controller, self.settings, self.report_error, ask_training_folder, self
        )
        self.training_panel.preview_requested.connect(self.preview_model)
        self.training_dock = self._add_dock("Training", self.training_panel)
        self.tabifyDockWidget(self.generation_dock, self.training_dock)
        self.generation_dock.raise_()

        self._build_menus()
        self._build_status_bar()
        self.generator.generated.connect(self._on_generated)
        self.generator.failed.connect(lambda reason: self.report_error("Sampling failed", reason))
        self.state.model_changed.connect(self._show_status)
        self.state.seed_changed.connect(self._show_status)
        self.state.clip_changed.connect(self._on_clip)

        self._restore_window()
        self.trails_action.setChecked(self.settings.trails)
        self.ghost_action.setChecked(self.settings.ghost)
        if self.state.sampler is not None and self.state.clip is None:
            self.generator.generate_here()  # the window opens on a clip, not a blank view
        self._show_status()

    # --- building -----------------------------------------------------------------------

    def _add_dock(self, title: str, panel: QWidget) -> QDockWidget:
        dock = QDockWidget(title, self)
        dock.setObjectName(f"{title.lower()}_dock")  # saveState() keys docks by name
        scroll = QScrollArea(dock)
        scroll.setWidgetResizable(True)
        scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        scroll.setMinimumWidth(panel.sizeHint().width() + 24)
        scroll.setWidget(panel)
        dock.setWidget(scroll)
        self.addDockWidget(Qt.DockWidgetArea.LeftDockWidgetArea, dock)
        return dock

    def _build_menus(self) -> None:
        menus = self.menuBar()
        file_menu = menus.addMenu("&File")
        file_menu.setToolTipsVisible(True)
        self.open_model_action = file_menu.addAction("&Open model…")
        self.open_model_action.setShortcut(QKeySequence.StandardKey.Open)
        self.open_model_action.triggered.connect(self.open_model_dialog)
        file_menu.addSeparator()
        self.export_npz_action = file_menu.addAction("&Export motion (NPZ)…")
        self.export_npz_action.setShortcut(QKeySequence("Ctrl+E"))
        self.export_npz_action.triggered.connect(lambda: self.export_current("npz"))
        self.export_bvh_action = file_menu.addAction("Export motion (&BVH)…")
        self._bvh_writer, reason = bvh_writer()
        self.export_bvh_action.setToolTip(reason or "Write the current sample(s) as BVH")
        self.export_bvh_action.triggered.connect(lambda: self.export_current("bvh"))
        self.export_video_action = file_menu.addAction("Export &video…")
        self.export_video_action.setShortcut(QKeySequence("Ctrl+Shift+E"))
        self.export_video_action.setToolTip("Render the view on screen to MP4 or GIF")
        self.export_video_action.triggered.connect(self.export_video)
        file_menu.addSeparator()
        quit_action = file_menu.addAction("&Quit")
        quit_action.setShortcut(QKeySequence.StandardKey.Quit)
        quit_action.triggered.connect(self.close)

        view_menu = menus.addMenu("&View")
        view_menu.addAction(self.generation_dock.toggleViewAction())
        view_menu.addAction(self.training_dock.toggleViewAction())
        view_menu.addSeparator()
        self.trails_action = view_menu.addAction("Root &trails")
        self.trails_action.setCheckable(True)
        self.trails_action.setToolTip("Draw each person's root path over the frames so far")
        self.trails_action.toggled.connect(self.set_trails)
        self.ghost_action = view_menu.addAction("&Ghost of past frames")
        self.ghost_action.setCheckable(True)
        self.ghost_action.setToolTip("Draw fading poses of a few earlier frames")
        self.ghost_action.toggled.connect(self.set_ghost)
        view_menu.addSeparator()
        self.fit_view_action = view_menu.addAction("&Fit view")
        self.fit_view_action.setShortcut(QKeySequence("F"))
        self.fit_view_action.setShortcutContext(Qt.ShortcutContext.WindowShortcut)
        self.fit_view_action.setToolTip("Aim the camera preset at every person and frame")
        self.fit_view_action.triggered.connect(self.fit_view)
        self.addAction(self.fit_view_action)  # works while the menu bar is hidden, too
        self.antialias_action = view_menu.addAction("Smooth &edges (anti-aliasing)")
        self.antialias_action.setCheckable(True)
        self.antialias_action.setToolTip(
            "4× multisampling; off by default on software OpenGL, where it halves the frame rate"
        )
        self.antialias_action.setChecked(self.viewport.antialias)
        self.antialias_action.toggled.connect(self.set_antialias)
        self.viewport.antialias_decided.connect(self._show_antialias)
        view_menu.addSeparator()
        self.compare_action = view_menu.addAction("&Compare real vs generated")
        self.compare_action.triggered.connect(lambda: self.tabs.setCurrentIndex(COMPARE_TAB))

        playback_menu = menus.addMenu("&Playback")
        self.shortcut_actions: dict[str, QAction] = {}
        handlers = {  # they act on the tab on screen
            "toggle_playing": lambda: self.shown_state.toggle_playing(),
            "step_back": lambda: self.shown_state.step(-1),
            "step_forward": lambda: self.shown_state.step(1),
            "first_frame": lambda: self.shown_state.first_frame(),
            "last_frame": lambda: self.shown_state.last_frame(),
        }
        for key, text, name in SHORTCUTS:
            action = QAction(text, self)
            action.setShortcut(QKeySequence(key))
            action.setShortcutContext(Qt.ShortcutContext.WindowShortcut)
            action.triggered.connect(handlers[name])
            playback_menu.addAction(action)
            self.addAction(action)  # works while the menu bar is hidden, too
            self.shortcut_actions[name] = action

        help_menu = menus.addMenu("&Help")
        self.shortcuts_help_action = help_menu.addAction("&Shortcuts…")
        self.shortcuts_help_action.triggered.connect(self.show_shortcuts)
        self.shortcuts_dialog: ShortcutsDialog | None = None
        self._update_export_actions()

    def _build_status_bar(self) -> None:
        bar = self.statusBar()
        self.model_label = QLabel(self)
        self.seed_label = QLabel(self)
        self.timing_label = QLabel(self)
        for label in (self.model_label, self.seed_label, self.timing_label):
            bar.addPermanentWidget(label)

    # --- state → window -----------------------------------------------------------------

    def _on_clip(self, _clip: Clip) -> None:
        self._update_export_actions()

    def _on_generated(self, clip: Clip) -> None:
        self._show_timing(clip)
        self._show_status()

    def _show_timing(self, clip: Clip) -> None:
        """The status bar's "sampled in X ms, drawn in Y ms" for the clip on screen."""
        parts = []
        if clip.generation_ms is not None:
            parts.append(f"sampled in {clip.generation_ms:.0f} ms")
        if self.viewport.draw_ms is not None:
            parts.append(f"drawn in {self.viewport.draw_ms:.0f} ms")
        self.timing_label.setText(", ".join(parts))

    def _show_status(self, *_args) -> None:
        state = self.state
        if state.sampler is None:
            self.model_label.setText("no model")
            self.seed_label.setText("")
        else:
            self.model_label.setText(f"model: {display_name(state.model_source)}")
            seeds = f"{state.seed}…{state.seed + state.grid_count - 1}"
            self.seed_label.setText(f"seed {seeds if state.grid_count > 1 else state.seed}")
            self.setWindowTitle(f"{APPLICATION} — {display_name(state.model_source)}")

    def _update_export_actions(self) -> None:
        has_clip = self.state.clip is not None
        self.export_npz_action.setEnabled(has_clip)
        self.export_bvh_action.setEnabled(has_clip and self._bvh_writer is not None)
        self.export_video_action.setEnabled(self.shown_state.clip is not None)

    # --- tabs ---------------------------------------------------------------------------

    @property
    def comparing(self) -> bool:
        """The Compare tab is on screen."""
        return self.tabs.currentIndex() == COMPARE_TAB

    @property
    def shown_state(self) -> AppState:
        """The state of the tab on screen (the lab's, or the comparison's)."""
        if self.comparing and self.compare_panel is not None:
            return self.compare_panel.state
        return self.state

    def _on_tab(self, index: int) -> None:
        self._show_generation_dock(index != COMPARE_TAB)
        if index == COMPARE_TAB:
            self.show_compare()
        self._update_export_actions()

    def _show_generation_dock(self, shown: bool) -> None:
        """The Compare tab hides the Generation dock (its own seed and models drive what it
        shows); the other tabs bring it back as it was."""
        dock = self.generation_dock
        if not shown and self._generation_dock_shown is None:
            self._generation_dock_shown = dock.toggleViewAction().isChecked()
            self._generation_dock_raised = dock.isVisible()  # not behind the Training tab
            dock.hide()
        elif shown and self._generation_dock_shown is not None:
            dock.setVisible(self._generation_dock_shown)
            if self._generation_dock_raised:
                dock.raise_()
            self._generation_dock_shown = None

    def show_compare(self) -> ComparePanel:
        """Switch to the Compare tab, building it (and its render window) the first time."""
        if self.compare_panel is None:
            panel = ComparePanel(
                self.state,
                self.settings,
                self.report_error,
                self._ask_model_path,
                manual_clock=self._manual_clock,
                threaded=self.generator.threaded,
                parent=self._compare_page,
            )
            self._compare_page.layout().addWidget(panel)
            panel.view.set_trails(self.trails_action.isChecked())
            panel.view.set_ghost(self.ghost_action.isChecked())
            panel.state.clip_changed.connect(lambda _clip: self._update_export_actions())
            panel.playback_bar.fit_requested.connect(self.fit_view)
            self.compare_panel = panel
            if panel.generator.threaded:
                panel.generator.generate_now()  # on the worker: the tab shows it when done
            else:
                panel.refresh()
        if self.tabs.currentIndex() != COMPARE_TAB:
            self.tabs.setCurrentIndex(COMPARE_TAB)
        return self.compare_panel

    # --- view options -------------------------------------------------------------------

    def fit_view(self) -> None:
        """View → Fit view (F): the tab on screen's camera preset, fitted to its clip."""
        if self.comparing and self.compare_panel is not None:
            view = self.compare_panel.view
            view.set_camera(view.camera_preset)
        else:
            self.viewport.fit_view()

    def set_antialias(self, enabled: bool) -> None:
        """View → Smooth edges: multisample anti-aliasing in the Generate tab's view."""
        self.viewport.set_antialias(bool(enabled))

    def _show_antialias(self, enabled: bool) -> None:
        """The viewport chose its default (from the OpenGL renderer): tick to match."""
        self.antialias_action.blockSignals(True)
        self.antialias_action.setChecked(enabled)
        self.antialias_action.blockSignals(False)

    def set_trails(self, enabled: bool) -> None:
        """View → Root trails, in both tabs; remembered in the settings."""
        enabled = bool(enabled)
        if self.trails_action.isChecked() != enabled:
            self.trails_action.setChecked(enabled)  # comes back here through toggled
            return
        self.viewport.set_trails(enabled)
        if self.compare_panel is not None:
            self.compare_panel.view.set_trails(enabled)
        self.settings.trails = enabled

    def set_ghost(self, enabled: bool) -> None:
        """View → Ghost of past frames, in both tabs; remembered in the settings."""
        enabled = bool(enabled)
        if self.ghost_action.isChecked() != enabled:
            self.ghost_action.setChecked(enabled)
            return
        self.viewport.set_ghost(enabled)
        if self.compare_panel is not None:
            self.compare_panel.view.set_ghost(enabled)
        self.settings.ghost = enabled

    # --- commands -----------------------------------------------------------------------

    def show_motion(self, motion: Motion) -> None:
        """Show a fixed clip (not sampled): playback works, the generation panel idles."""
        self.state.set_clip(Clip.from_motion(motion))

    def preview_model(self, path: str) -> bool:
        """Show a sample of the model file ``path`` (the training panel's Preview)."""
        self.tabs.setCurrentIndex(GENERATE_TAB)
        loaded = self.generation_panel.open_model(path)
        if loaded:
            self.statusBar().showMessage(f"preview of {path}", 5000)
        return loaded

    def open_model_dialog(self) -> None:
        path = self.generation_panel.ask_model_path()
        if path:
            self.generation_panel.open_model(path)

    def show_shortcuts(self) -> ShortcutsDialog:
        if self.shortcuts_dialog is None:
            rows = [(key, text) for key, text, _ in SHORTCUTS] + [("F", "Fit view")]
            self.shortcuts_dialog = ShortcutsDialog(rows, self)
        self.shortcuts_dialog.show()
        self.shortcuts_dialog.raise_()
        return self.shortcuts_dialog

    def suggested_export_path(self, fmt: str) -> str:
        folder = self.settings.export_folder or str(Path.home())
        state = self.state
        name = f"{state.action or 'motion'}-seed{state.seed}".replace(" ", "_")
        return str(Path(folder) / f"{name}.{fmt}")

    def _ask_export_path(self, fmt: str, suggested: str) -> str | None:
        filters = {"npz": "Motion files (*.npz)", "bvh": "BVH files (*.bvh)"}
        path, _ = QFileDialog.getSaveFileName(self, "Export motion", suggested, filters[fmt])
        return path or None

    def export_current(self, fmt: str = "npz") -> list[Path]:
        """Ask for a path and write the clip's sample(s); errors are reported, not raised."""
        clip = self.state.clip
        if clip is None:
            return []
        writer: MotionWriter | None = None
        if fmt == "bvh":
            if self._bvh_writer is None:
                self.report_error("Export failed", self.export_bvh_action.toolTip())
                return []
            writer = self._bvh_writer
        path = self.ask_export_path(fmt, self.suggested_export_path(fmt))
        if not path:
            return []
        if not Path(path).suffix:
            path = f"{path}.{fmt}"
        try:
            written = export_motions(clip.samples, path, writer)
        except Exception as exc:  # noqa: BLE001 - any failure is reported; the app goes on
            self.report_error("Export failed", f"{path}: {exc}")
            return []
        self.settings.export_folder = str(Path(path).parent)
        self.statusBar().showMessage(
            f"exported {len(written)} file(s) to {Path(path).parent}", 5000
        )
        return written

    def video_source(self) -> VideoSource | None:
        """What Export video writes: the Compare tab's pair when it is on screen, else the
        lab's clip (all grid samples in one view, coloured as on screen)."""
        if self.comparing and self.compare_panel is not None:
            clip = self.compare_panel.state.clip
            if clip is None:
                return None
            titles = tuple(clip.metadata.get("titles", ("", "")))
            name = f"compare-{clip.metadata.get('mode', 'real')}-{clip.samples[0].action}"
            return VideoSource(
                motions=tuple(clip.samples),
                titles=titles,
                person_colours=None,
                camera=self.compare_panel.view.camera_preset,
                fps=clip.motion.fps,
                name=name.replace(" ", "_"),
            )
        clip = self.state.clip
        if clip is None:
            return None
        k = clip.motion.num_persons // max(clip.persons_per_sample, 1)
        colours = tuple(PERSON_COLOURS[: clip.persons_per_sample]) if k > 1 else None
        return VideoSource(
            motions=(clip.motion,),
            titles=None,
            person_colours=(colours,),
            camera=self.viewport.camera_preset,
            fps=clip.motion.fps,
            name=Path(self.suggested_export_path("mp4")).stem,
        )

    def export_video(self) -> Path | None:
        """Ask for options and a path, render the view on screen with a progress dialog.
        Returns the file written, or None (nothing to export, cancelled, or failed: failures
        are reported)."""
        source = self.video_source()
        if source is None:
            return None
        request = self.ask_video_options(source, self.last_video_request)
        if request is None:
            return None
        try:
            check_request(request)
        except ValueError as exc:
            self.report_error("Video export failed", str(exc))
            return None
        self.last_video_request = request
        folder = self.settings.export_folder or str(Path.home())
        suggested = str(Path(folder) / f"{source.name}.{request.format}")
        chosen = self.ask_export_path(request.format, suggested)
        if not chosen:
            return None
        path = with_suffix(chosen, request.format)
        was_playing = self.shown_state.playing
        self.shown_state.set_playing(False)
        self.video_export = VideoExport(self, source.num_frames, path)
        self.video_export.frame_written = self.video_frame_hook
        try:
            written = self.video_export.run(source, path, request)
        except Exception as exc:  # noqa: BLE001 - any failure is reported; the app goes on
            self.report_error("Video export failed", f"{path}: {exc}")
            return None
        finally:
            self.video_export = None
            self.shown_state.set_playing(was_playing)
        if not written:
            self.statusBar().showMessage("video export cancelled", 5000)
            return None
        self.settings.export_folder = str(path.parent)
        self.statusBar().showMessage(f"wrote {path}", 5000)
        return path

    # --- settings -----------------------------------------------------------------------

    def _restore_window(self) -> None:
        geometry = self.settings.window_geometry()
        if geometry is not None:
            self.restoreGeometry(geometry)
        window_state = self.settings.window_state()
        if window_state is not None:
            self.restoreState(window_state)

    def save_settings(self) -> None:
        state = self.state
        if state.sampler is not None:
            self.settings.model_source = state.model_source
            self.settings.persons = state.persons
            self.settings.action = state.action
        self.settings.save_window(self.saveGeometry(), self.saveState())
        self.settings.sync()

    def _confirm_close_training(self) -> bool:
        answer = QMessageBox.question(
            self,
            "Training in progress",
            "A model is being trained. Stop the training (a checkpoint is saved) and quit?",
            QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No,
            QMessageBox.StandardButton.No,
        )
        return answer == QMessageBox.StandardButton.Yes

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt override
        if self.training_controller.active:
            if not self.confirm_close_training():
                event.ignore()
                return
            self.statusBar().showMessage("stopping the training and saving a checkpoint…")
            QApplication.processEvents()
            self.training_controller.stop_and_wait()
        self._show_generation_dock(True)  # the saved layout is the Generate tab's
        self.results_panel.close_runner()
        self.save_settings()
        self.clock.stop()
        self.generator.close()
        self.viewport.close_plotter()  # frees the VTK render window while its GL context exists
        if self.compare_panel is not None:
            self.compare_panel.close_view()
        if self.shortcuts_dialog is not None:
            self.shortcuts_dialog.close()
        super().closeEvent(event)


def _save_screenshot_when_drawn(window: MainWindow, path: Path) -> None:
    """Grab the whole window into ``path`` once the viewport has drawn a frame, then quit."""
    # frameSwapped: the viewport (a QOpenGLWidget) composed a frame; let that paint settle.
    # The fallback covers platforms where it never draws (Qt's offscreen platform).
    settle = QTimer(window, singleShot=True, interval=50)
    fallback = QTimer(window, singleShot=True, interval=_SCREENSHOT_FALLBACK_MS)

    grabbed = False

    def grab() -> None:
        nonlocal grabbed
        if grabbed:
            return
        grabbed = True
        settle.stop()
        fallback.stop()
        window.state.set_playing(False)  # hold the frame that is about to be grabbed
        window.viewport.plotter.render()
        QApplication.processEvents()
        ok = window.grab().save(str(path))
        QApplication.instance().exit(0 if ok else 1)

    settle.timeout.connect(grab)
    fallback.timeout.connect(grab)
    fallback.start()
    window.viewport.plotter.frameSwapped.connect(
        settle.start, Qt.ConnectionType.SingleShotConnection
    )


def run_app(
    argv: list[str],
    make_motion: Callable[[], Motion] | None = None,
    screenshot: str | None = None,
    *,
    state: AppState | None = None,
    settings: LabSettings | None = None,
) -> int:
    """Open the main window and run the Qt event loop; returns the exit code.

    The window shows ``state`` (a sampler and its generation fields) or, without one, the
    fixed clip ``make_motion()``. Settings are the user's unless given; a ``screenshot``
    run keeps them in memory, so it neither depends on nor changes them. With
    ``screenshot``, the window is saved to that PNG after its first frame is drawn and the
    app quits (exit code 1 if the file could not be written).
    """
    os.environ.setdefault("QT_API", "pyside6")
    app = QApplication.instance() or QApplication(argv)
    app.setOrganizationName(ORGANISATION)
    app.setApplicationName(APPLICATION)
    if settings is None:
        settings = LabSettings(None if screenshot is not None else user_settings())
    window = MainWindow(state, settings=settings)
    if make_motion is not None and window.state.clip is None:
        window.show_motion(make_motion())
    if screenshot is not None:
        path = Path(screenshot)
        path.parent.mkdir(parents=True, exist_ok=True)
        _save_screenshot_when_drawn(window, path)
    window.show()
    window.state.set_playing(True)
    code = app.exec()
    window.close()
    window.deleteLater()
    return code
