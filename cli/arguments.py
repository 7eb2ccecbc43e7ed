"""The parser pieces every subcommand shares; importable without torch.

`OneLineParser` reports bad arguments as one line on stderr with exit status 2 (no usage
block); `Subcommands` adds a subcommand's arguments only when that subcommand is chosen, so
that ``main.py --help`` and the light subcommands never import the modules a heavy one
needs to declare its flags (`add_arguments_when_chosen`); `seed_argument` is the ``--seed``
type of every command, the same check as the app's seed box (`core.input_checks.check_seed`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from core.input_checks import check_seed, default_model_path, model_file_path

USAGE_ERROR = 2


class OneLineParser(argparse.ArgumentParser):
    """``error`` prints ``prog: error: message`` as one line and exits with status 2."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(USAGE_ERROR)


class Subcommands(argparse._SubParsersAction):
    """Subparsers of which some get their arguments only once chosen on the command line."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.deferred: dict[argparse.ArgumentParser, Callable[[argparse.ArgumentParser], None]]
        self.deferred = {}

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        chosen = self._name_parser_map.get(values[0])
        add_arguments = self.deferred.pop(chosen, None)
        if add_arguments is not None:
            add_arguments(chosen)
        super().__call__(parser, namespace, values, option_string)

    def add_all_deferred(self) -> None:
        """Add every deferred subcommand's arguments now (tests, documentation)."""
        for chosen, add_arguments in list(self.deferred.items()):
            add_arguments(chosen)
        self.deferred.clear()


def add_arguments_when_chosen(
    sub: argparse._SubParsersAction,
    parser: argparse.ArgumentParser,
    add_arguments: Callable[[argparse.ArgumentParser], None],
) -> None:
    """``add_arguments(parser)`` once its subcommand is chosen under a `Subcommands` action
    (``main.py``'s parser), else at once (a plain parser, as tests build)."""
    if isinstance(sub, Subcommands):
        sub.deferred[parser] = add_arguments
    else:
        add_arguments(parser)


def seed_argument(text: str) -> int:
    """``--seed``: an integer in 0..2^31-1, checked as the app's seed box checks it."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be an integer, got {text!r}") from None
    try:
        return check_seed(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def check_model_spec(spec: str, persons: int | None) -> None:
    """``--checkpoint`` (with ``--persons``) before any model code is imported: ``default``
    needs a shipped default model for the person count, a path must name an existing model
    file. Raises ValueError naming what the user gave."""
    if spec == "default":
        try:
            default_model_path(persons or 1)
        except ValueError as exc:
            raise ValueError(f"--persons {persons}: {exc}") from None
    elif not (file := model_file_path(spec)).is_file():
        raise ValueError(f"{file}: model file not found")
