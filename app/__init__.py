"""ActFormer Lab desktop app (PySide6). Everything that touches Qt lives in this package.

The window is `app.main_window.MainWindow` (``run_app`` opens it); importing the package
alone imports nothing else, so light front-ends (``--reset-settings``) stay light.
"""
