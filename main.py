"""ActFormer Lab. With no subcommand, opens the app; subcommands run headless work."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

SCREENSHOT_SUFFIXES = (".png", ".jpg", ".jpeg")


def build_parser() -> argparse.ArgumentParser:
    """The whole command line; imports no torch, Qt or VTK (heavy subcommands add their
    flags once chosen: `cli.arguments.Subcommands`)."""
    from cli.arguments import OneLineParser, Subcommands
    from cli.commands import add_subcommands
    from cli.experiment import add_experiment_subcommand
    from cli.rendering import add_subcommands as add_rendering_subcommands

    parser = OneLineParser(prog="main.py", description=__doc__)
    parser.add_argument("--screenshot", metavar="FILE.png",
                        help="save a window screenshot (PNG or JPEG), exit")  # fmt: skip
    parser.add_argument("--action", help="action shown at start-up")
    parser.add_argument("--persons", type=int, default=1, help="persons shown at start-up")
    parser.add_argument("--reset-settings", action="store_true",
                        help="forget the app's remembered settings (model, folders, window), "
                        "exit")  # fmt: skip
    parser.register("action", "parsers", Subcommands)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    add_subcommands(sub)
    add_rendering_subcommands(sub)
    add_experiment_subcommand(sub)
    return parser


def check_app_arguments(args: argparse.Namespace) -> str | None:
    """What is wrong with the app's own arguments, in one line, or None; needs no model."""
    from core.input_checks import SamplingError, default_model_path

    if args.screenshot is not None:
        if Path(args.screenshot).suffix.lower() not in SCREENSHOT_SUFFIXES:
            return f"{args.screenshot}: screenshots are PNG or JPEG"
    try:
        path = default_model_path(args.persons)
    except SamplingError as exc:
        return f"--persons {args.persons}: {exc}"
    if args.action is not None:  # the default model's actions, from its description
        try:
            names = [
                str(n) for n in json.loads(path.with_suffix(".json").read_text())["class_names"]
            ]
        except (OSError, ValueError, KeyError, TypeError):
            return None  # the model loader will say what is wrong
        action = args.action
        if action not in names and not (action.isdigit() and int(action) < len(names)):
            return f"unknown action {action!r}; this model knows: {', '.join(names)}"
    return None


def import_before_qt() -> None:
    """Import the window's big non-Qt modules before PySide6 (``app`` imports it first):
    once PySide6 is loaded, shiboken reads the source of every Python module imported after
    it (PYSIDE-2029), a few tenths of a second for torch, pyvista, matplotlib and scipy."""
    import pyvista.plotting  # noqa: F401  (and the matplotlib of its colour maps)
    import scipy.ndimage  # noqa: F401  (the synthetic clips of the Compare tab)

    import core.sampling  # noqa: F401  (torch, the models)
    import viewers.skeleton_scene  # noqa: F401


def reset_settings() -> int:
    from app.settings import reset_user_settings

    print(f"settings reset: {reset_user_settings()}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["train"]:
        from core.allocator import tune_for_training

        tune_for_training()  # before torch is imported
    args = build_parser().parse_args(argv)
    if args.command is None:
        if args.reset_settings:
            return reset_settings()
        problem = check_app_arguments(args)
        if problem is not None:
            print(f"error: {problem}", file=sys.stderr)
            return 2
        import_before_qt()
        from app.launch import launch

        return launch(args)
    from cli.commands import run_subcommand

    return run_subcommand(args)


if __name__ == "__main__":
    sys.exit(main())
