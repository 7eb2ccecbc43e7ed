"""Bad input is reported at once, as one line that names what the user gave, exit status 2;
seeds are checked by one rule everywhere (0..2^31-1, the app's seed box)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cli.arguments import Subcommands, seed_argument
from core.input_checks import MAX_SEED
from main import build_parser, main

ROOT = Path(__file__).resolve().parent.parent
SEED_RANGE = f"seed must be between 0 and {MAX_SEED}"


def run_main(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "main.py"), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, env=env)  # fmt: skip


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--screenshot", "shot.txt"], "error: shot.txt: screenshots are PNG or JPEG"),
        (
            ["--persons", "4"],
            "error: --persons 4: no default model for 4 person(s); "
            "default models exist for 1, 2, 3, 5",
        ),
        (
            ["sample", "--checkpoint", "README.md", "--action", "walk", "--out", "x.npz"],
            "error: README.md: not a model file (.safetensors expected)",
        ),
        (
            ["sample", "--seed", "-1", "--action", "walk", "--out", "x.npz"],
            f"main.py sample: error: argument --seed: {SEED_RANGE}, got -1",
        ),
        (
            ["actions", "--checkpoint", "missing.safetensors"],
            "error: missing.safetensors: model file not found",
        ),
        (
            ["plot-training", "no_run", "--out", "x.png"],
            "error: no_run: neither a run folder with metrics.jsonl nor such a file",
        ),
        (["montage", "--out", "x.jpg"], "error: x.jpg: the montage must be a .png file"),
        (
            ["--persons", "3", "--action", "moonwalk"],
            "error: unknown action 'moonwalk'; this model knows: brawl, gather",
        ),
    ],
)
def test_bad_input_is_one_line_naming_it(args, message) -> None:
    result = run_main(*args)
    assert (result.returncode, result.stderr, result.stdout) == (2, message + "\n", "")


def _seed_commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, Subcommands)]
    sub.add_all_deferred()
    return {
        name: p
        for name, p in sub.choices.items()
        if any("--seed" in a.option_strings for a in p._actions)
    }


def test_every_seed_flag_uses_the_shared_check() -> None:
    commands = _seed_commands()
    assert {"sample", "train", "montage", "render", "evaluate", "train-recognizer"} <= set(commands)
    for name, p in commands.items():
        (seed,) = [a for a in p._actions if "--seed" in a.option_strings]
        assert seed.type is seed_argument, name


REQUIRED = {  # the arguments each command needs besides --seed
    "sample": ["--action", "walk", "--out", "x.npz"],
    "train": ["--out", "run"],
    "montage": ["--out", "x.png"],
    "render": ["--action", "walk", "--out", "x.gif"],
    "evaluate": ["--out", "x.json"],
    "train-recognizer": ["--out", "r"],
}


@pytest.mark.parametrize("command", sorted(REQUIRED))
@pytest.mark.parametrize(
    ("seed", "message"),
    [
        ("-1", f"{SEED_RANGE}, got -1"),
        (str(MAX_SEED + 1), f"{SEED_RANGE}, got {MAX_SEED + 1}"),
        ("1.5", "seed must be an integer, got '1.5'"),
    ],
)
def test_bad_seeds_are_refused_alike(command, seed, message, capsys) -> None:
    with pytest.raises(SystemExit) as exit_:
        main([command, "--seed", seed, *REQUIRED[command]])
    assert exit_.value.code == 2
    assert capsys.readouterr().err == f"main.py {command}: error: argument --seed: {message}\n"


def test_the_app_checks_seeds_by_the_same_rule() -> None:
    from app.state import MAX_SEED as APP_MAX_SEED
    from app.state import AppState

    assert APP_MAX_SEED == MAX_SEED  # the seed boxes' range
    with pytest.raises(ValueError, match=f"^{SEED_RANGE}, got -1$"):
        AppState().set_seed(-1)
    assert seed_argument(str(MAX_SEED)) == MAX_SEED


def test_the_app_names_a_file_that_is_not_a_model() -> None:
    from app.models import ModelLoadError, load_model

    with pytest.raises(ModelLoadError, match=r"^README\.md: not a model file \(\.safetensors"):
        load_model("README.md")


def test_headless_rendering_prints_no_library_warnings(tmp_path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = tmp_path / "clip.gif"
    result = run_main("render", "--action", "0", "--frames", "2", "--size", "64x48",
                      "--out", str(out), env=env)  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stderr == "" and out.exists()


def test_reset_settings_clears_the_users_settings(tmp_path) -> None:
    ini = tmp_path / "ActFormerLab" / "ActFormer Lab.ini"
    ini.parent.mkdir()
    ini.write_text("[model]\nsource=default:2\n")
    env = {**os.environ, "XDG_CONFIG_HOME": str(tmp_path), "HOME": str(tmp_path)}
    result = run_main("--reset-settings", env=env)
    assert (result.returncode, result.stderr) == (0, "")
    assert result.stdout == f"settings reset: {ini}\n"
    assert "source" not in ini.read_text()


@pytest.mark.parametrize("unbuffered", ["1", ""])  # the write, or the flush at the end, fails
def test_a_reader_that_leaves_early_gets_no_error_message(unbuffered):
    read, write = os.pipe()
    os.close(read)  # like `main.py experiment status ... | head -1` once head has left
    command = [sys.executable, str(ROOT / "main.py"), "experiment", "status",
               "experiments/table4_synthetic.toml", "experiments/table5_group.toml"]  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    env.update({"PYTHONUNBUFFERED": unbuffered} if unbuffered else {})
    result = subprocess.run(command, cwd=ROOT, stdout=write, stderr=subprocess.PIPE,
                            text=True, timeout=120, env=env)  # fmt: skip
    os.close(write)
    assert (result.returncode, result.stderr) == (1, "")
