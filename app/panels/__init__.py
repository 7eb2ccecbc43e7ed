"""Dock panels of the lab window. Each one edits the `AppState` and mirrors it back.

Planned next to these: a training panel and a comparison view.
"""

from app.panels.generation import GenerationPanel
from app.panels.playback import PlaybackBar

__all__ = ["GenerationPanel", "PlaybackBar"]
