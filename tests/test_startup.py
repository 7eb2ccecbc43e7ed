"""Start-up stays light: the command line is built without torch, Qt or VTK, and the window
imports no training, plotting or video-writing code until it is used."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("torch", "PySide6", "vtkmodules", "pyvista", "matplotlib", "scipy")


def _modules_after(code: str, names: tuple[str, ...], **env: str) -> list[str]:
    """The ``names`` that are in ``sys.modules`` after running ``code`` in a fresh python."""
    probe = f"import sys\n{code}\nprint([n for n in {names!r} if n in sys.modules])"
    result = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True,
                            text=True, timeout=120, env={**os.environ, **env})  # fmt: skip
    assert result.returncode == 0, result.stderr
    return eval(result.stdout.strip().splitlines()[-1])


def test_the_parser_builds_without_torch() -> None:
    code = "from main import build_parser\nbuild_parser().parse_args(['sample', '--help'])"
    code = f"try:\n    {code.replace(chr(10), chr(10) + '    ')}\nexcept SystemExit:\n    pass"
    assert _modules_after(code, HEAVY) == []


def test_the_help_stays_complete() -> None:
    """The flags added once a subcommand is chosen (``prepare``, ``train``) are all there."""
    from cli.arguments import Subcommands
    from main import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, Subcommands)]
    assert set(sub.deferred.values()) and "prepare" in sub.choices and "train" in sub.choices
    sub.add_all_deferred()
    flags = {name: {o for a in p._actions for o in a.option_strings} for name, p in sub.choices.items()}  # fmt: skip
    assert {"--dataset", "--source", "--test-pattern", "--fps"} <= flags["prepare"]
    assert {"--model", "--kernels", "--precision", "--width", "--kl-weight"} <= flags["train"]
    assert "--model actor" in sub.choices["train"].format_help()


def test_the_window_imports_no_training_or_plotting_code() -> None:
    loaded = _modules_after(
        "import app.launch",
        ("core.training", "core.validation", "viewers.training_plot", "imageio", "torch._dynamo"),
        QT_QPA_PLATFORM="offscreen",
    )
    assert loaded == []


def test_the_window_names_the_training_state_file_as_training_does() -> None:
    import app.training
    import core.training

    assert app.training.TRAINING_STATE == core.training.TRAINING_STATE
