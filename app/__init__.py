"""ActFormer Lab desktop app (PySide6). Everything that touches Qt lives in this package."""

from app.main_window import MainWindow, run_app

__all__ = ["MainWindow", "run_app"]
