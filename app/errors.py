"""How the lab tells the user that something failed, without ever stopping the app.

Every failure goes through an `ErrorReporter` ``(title, message)``. The window's default
shows a modal `QMessageBox`; tests inject one that records the messages instead.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable

from PySide6.QtWidgets import QMessageBox, QWidget

ErrorReporter = Callable[[str, str], None]


def message_box_reporter(parent: QWidget | None) -> ErrorReporter:
    """Modal message boxes over ``parent``, held weakly: the window keeps its reporter, and
    a reporter holding the window would keep a closed window (and its VTK objects) alive."""
    owner = None if parent is None else weakref.ref(parent)

    def report(title: str, message: str) -> None:
        QMessageBox.critical(None if owner is None else owner(), title, message)

    return report
