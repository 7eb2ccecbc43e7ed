"""`python main.py` opens the app on the embedded default model (smoke test via --screenshot)."""

import os
import subprocess
import sys
from pathlib import Path

from PIL import Image

ROOT = Path(__file__).resolve().parent.parent


def run_main(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, str(ROOT / "main.py"), *args],
                          capture_output=True, text=True, env=env, timeout=120)  # fmt: skip


def test_screenshot_of_default_model(tmp_path):
    shot = tmp_path / "window.png"
    result = run_main("--persons", "2", "--action", "handshake", "--screenshot", str(shot))
    assert result.returncode == 0, result.stderr
    with Image.open(shot) as image:
        assert image.width >= 640 and image.height >= 480


def test_unknown_action_is_reported(tmp_path):
    result = run_main(
        "--persons", "1", "--action", "moonwalk", "--screenshot", str(tmp_path / "x.png")
    )
    assert result.returncode == 2
    assert "unknown action 'moonwalk'" in result.stderr
    assert not (tmp_path / "x.png").exists()


def test_person_count_without_model(tmp_path):
    result = run_main("--persons", "9", "--screenshot", str(tmp_path / "x.png"))
    assert result.returncode == 2 and "no default model for 9 person(s)" in result.stderr
