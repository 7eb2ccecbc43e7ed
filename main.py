"""ActFormer Lab. With no subcommand, opens the app; subcommands run headless work."""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    from cli.commands import add_subcommands
    from cli.rendering import add_subcommands as add_rendering_subcommands

    parser = argparse.ArgumentParser(prog="main.py", description=__doc__)
    parser.add_argument("--screenshot", metavar="FILE.png", help="save a window screenshot, exit")
    parser.add_argument("--action", help="action shown at start-up")
    parser.add_argument("--persons", type=int, default=1, help="persons shown at start-up")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    add_subcommands(sub)
    add_rendering_subcommands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["train"]:
        from core.allocator import tune_for_training

        tune_for_training()  # before torch is imported
    args = build_parser().parse_args(argv)
    if args.command is None:
        from app.launch import launch

        return launch(args)
    from cli.commands import run_subcommand

    return run_subcommand(args)


if __name__ == "__main__":
    sys.exit(main())
