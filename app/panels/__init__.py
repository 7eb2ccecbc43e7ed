"""Dock panels and tabs of the lab window. Each one edits its `AppState` and mirrors it back."""

from app.panels.compare import ComparePanel
from app.panels.generation import GenerationPanel
from app.panels.playback import PlaybackBar
from app.panels.training import TrainingPanel

__all__ = ["ComparePanel", "GenerationPanel", "PlaybackBar", "TrainingPanel"]
