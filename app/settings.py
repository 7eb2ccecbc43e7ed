"""What the lab remembers between sessions, on top of `QSettings`.

The user's settings live under organisation ``ActFormerLab``, application ``ActFormer Lab``
(`user_settings`, an INI file: ``~/.config/ActFormerLab/ActFormer Lab.ini`` on Linux;
``main.py --reset-settings`` clears it); tests pass an INI file under a temporary folder
(`ini_settings`), and a `LabSettings` without a `QSettings` keeps everything in memory (screenshot runs, which must
not depend on or change the user's settings).
"""

from __future__ import annotations

import os
from pathlib import Path

from PySide6.QtCore import QByteArray, QSettings

ORGANISATION = "ActFormerLab"
APPLICATION = "ActFormer Lab"
MAX_RECENT = 8


def user_settings() -> QSettings:
    return QSettings(
        QSettings.Format.IniFormat, QSettings.Scope.UserScope, ORGANISATION, APPLICATION
    )


def reset_user_settings() -> str:
    """Forget everything the lab remembers (``main.py --reset-settings``); returns the
    settings file's path."""
    store = user_settings()
    store.clear()
    store.sync()
    return store.fileName()


def ini_settings(path: str | os.PathLike) -> QSettings:
    return QSettings(str(path), QSettings.Format.IniFormat)


class LabSettings:
    """Typed access to the remembered values; every setter writes through at once."""

    def __init__(self, store: QSettings | None = None) -> None:
        self.store = store
        self._memory: dict[str, object] = {}

    def _get(self, key: str, default=None):
        if self.store is None:
            return self._memory.get(key, default)
        return self.store.value(key, default)

    def _set(self, key: str, value) -> None:
        if self.store is None:
            self._memory[key] = value
        else:
            self.store.setValue(key, value)

    def sync(self) -> None:
        if self.store is not None:
            self.store.sync()

    # --- model and generation -----------------------------------------------------------

    @property
    def model_source(self) -> str:
        return str(self._get("model/source", "") or "")

    @model_source.setter
    def model_source(self, source: str) -> None:
        self._set("model/source", source)

    @property
    def recent_models(self) -> list[str]:
        value = self._get("model/recent", [])
        if isinstance(value, str):  # QSettings returns a one-item list as a plain string
            value = [value] if value else []
        return [str(v) for v in (value or [])]

    def add_recent_model(self, path: str) -> None:
        path = str(Path(path))
        recent = [p for p in self.recent_models if p != path]
        self._set("model/recent", [path, *recent][:MAX_RECENT])

    @property
    def persons(self) -> int | None:
        value = self._get("generation/persons")
        try:
            return int(value) if value not in (None, "") else None
        except (TypeError, ValueError):
            return None

    @persons.setter
    def persons(self, persons: int) -> None:
        self._set("generation/persons", int(persons))

    @property
    def action(self) -> str:
        return str(self._get("generation/action", "") or "")

    @action.setter
    def action(self, action: str) -> None:
        self._set("generation/action", action)

    # --- window and files ---------------------------------------------------------------

    @property
    def export_folder(self) -> str:
        return str(self._get("export/folder", "") or "")

    @export_folder.setter
    def export_folder(self, folder: str) -> None:
        self._set("export/folder", str(folder))

    @property
    def training_folder(self) -> str:
        """The last run folder the training panel used."""
        return str(self._get("training/folder", "") or "")

    @training_folder.setter
    def training_folder(self, folder: str) -> None:
        self._set("training/folder", str(folder))

    @property
    def training_cache(self) -> str:
        """The last prepared cache folder the training panel trained on."""
        return str(self._get("training/cache", "") or "")

    @training_cache.setter
    def training_cache(self, folder: str) -> None:
        self._set("training/cache", str(folder))

    @property
    def trails(self) -> bool:
        """View → Root trails."""
        return _as_bool(self._get("view/trails", False))

    @trails.setter
    def trails(self, enabled: bool) -> None:
        self._set("view/trails", bool(enabled))

    @property
    def ghost(self) -> bool:
        """View → Ghost of past frames."""
        return _as_bool(self._get("view/ghost", False))

    @ghost.setter
    def ghost(self, enabled: bool) -> None:
        self._set("view/ghost", bool(enabled))

    @property
    def dataset_folder(self) -> str:
        """The last prepared dataset cache the Compare tab browsed."""
        return str(self._get("compare/dataset_folder", "") or "")

    @dataset_folder.setter
    def dataset_folder(self, folder: str) -> None:
        self._set("compare/dataset_folder", str(folder))

    def window_geometry(self) -> QByteArray | None:
        value = self._get("window/geometry")
        return value if isinstance(value, QByteArray) and not value.isEmpty() else None

    def window_state(self) -> QByteArray | None:
        value = self._get("window/state")
        return value if isinstance(value, QByteArray) and not value.isEmpty() else None

    def save_window(self, geometry: QByteArray, state: QByteArray) -> None:
        self._set("window/geometry", geometry)
        self._set("window/state", state)


def _as_bool(value) -> bool:
    """QSettings' INI files give booleans back as ``"true"`` / ``"false"``."""
    if isinstance(value, str):
        return value.strip().lower() in ("true", "1", "yes")
    return bool(value)
