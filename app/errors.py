"""How the lab tells the user that something failed, without ever stopping the app.

Every failure goes through an `ErrorReporter` ``(title, message)``. The window's default
shows a modal `QMessageBox`; tests inject one that records the messages instead.
"""

from __future__ import annotations

from collections.abc import Callable

from PySide6.QtWidgets import QMessageBox, QWidget

ErrorReporter = Callable[[str, str], None]


def message_box_reporter(parent: QWidget | None) -> ErrorReporter:
    def report(title: str, message: str) -> None:
        QMessageBox.critical(parent, title, message)

    return report
