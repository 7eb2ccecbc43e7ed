"""``main.py prepare``: the command line of `core.data.prepare.prepare`.

The flags come from the registered data sources (`core.data.sources`): ``--dataset`` lists
them, and each source's declared options become flags, grouped by the sources that take
them. An option that several sources declare is one flag; its help names each source's
meaning where they differ. Reading the declarations imports the reader modules (torch),
so ``main.py`` adds these flags only once ``prepare`` is chosen (`cli.arguments.Subcommands`).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from cli.arguments import add_arguments_when_chosen

if TYPE_CHECKING:
    from core.data.sources import DataSource, Option


def _per_source(texts: dict[str, str | None]) -> str | None:
    """One help text: shared, or ``"a: ...; b: ..."`` where the sources differ."""
    given = {name: text for name, text in texts.items() if text}
    if not given:
        return None
    if len(set(given.values())) == 1 and len(given) == len(texts):
        return next(iter(given.values()))
    return "; ".join(f"{name}: {text}" for name, text in given.items())


def _shared_options(sources: dict[str, DataSource]) -> dict[str, list[tuple[str, Option]]]:
    """Option name → the (source, declaration) pairs, checking that declarations agree."""
    options: dict[str, list[tuple[str, Option]]] = {}
    for name, source in sources.items():
        for option in source.options:
            declared = options.setdefault(option.name, [])
            if declared:
                first_source, first = declared[0]
                same = (option.type, option.default, option.choices, option.metavar)
                if same != (first.type, first.default, first.choices, first.metavar):
                    raise ValueError(
                        f"data sources {first_source!r} and {name!r} declare option "
                        f"{option.name!r} differently (type, default, choices or metavar)"
                    )
            declared.append((name, option))
    return options


def _add_option(group, option: Option, help_text: str | None) -> None:
    if option.type is bool:
        group.add_argument(option.flag, dest=option.name, action="store_true", help=help_text)
        return
    group.add_argument(
        option.flag,
        dest=option.name,
        type=option.type,
        default=option.default,
        choices=option.choices,
        metavar=option.metavar,
        help=help_text,
    )


def add_prepare_subcommand(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "prepare",
        help="convert a dataset release once into a training cache",
        description="Convert a dataset release into a cache folder (one .npz per split + "
        "manifest.json); see docs/datasets.md for the layouts read.",
    )
    p.set_defaults(func=cmd_prepare)
    add_arguments_when_chosen(sub, p, _add_prepare_arguments)
    return p


def _add_prepare_arguments(p: argparse.ArgumentParser) -> None:
    from core.data.prepare import preparable_sources

    sources = preparable_sources()
    p.add_argument("--dataset", required=True, choices=tuple(sources),
                   help="; ".join(f"{n}: {s.description}" for n, s in sources.items()))  # fmt: skip
    p.add_argument("--source", required=True,
                   help="release folder (humanact12: the .pkl file itself)")  # fmt: skip
    p.add_argument("--out", required=True, help="cache folder to create or replace")
    p.add_argument("--persons", type=int, default=None,
                   help=_per_source({n: s.persons_help for n, s in sources.items()}))  # fmt: skip
    p.add_argument("--split", default=None,
                   help=_per_source({n: s.split_help for n, s in sources.items()}))  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    groups: dict[tuple[str, ...], argparse._ArgumentGroup] = {}
    for declared in _shared_options(sources).values():
        owners = tuple(name for name, _ in declared)
        if owners not in groups:
            groups[owners] = p.add_argument_group(", ".join(owners))
        help_text = _per_source({name: option.help for name, option in declared})
        _add_option(groups[owners], declared[0][1], help_text)


def cmd_prepare(args: argparse.Namespace) -> int:
    from core.data.prepare import preparable_sources, prepare

    source = preparable_sources()[args.dataset]
    options = {o.name: getattr(args, o.name) for o in source.options}
    result = prepare(args.dataset, args.source, args.out, args.persons, args.split,
                     progress=not args.no_progress, **options)  # fmt: skip
    m = result.manifest
    for name, info in m["splits"].items():
        print(f"{name}: {info['clips']} clips, {info['frames']} frames")
    print(f"wrote {result.out}: {m['name']}, {len(m['classes'])} classes, {m['persons']} "
          f"person(s), {m['representation']} (V={m['vertices']}, C={m['channels']}) at {m['fps']:g} fps")  # fmt: skip
    if result.skipped:
        print(f"skipped {len(result.skipped)} file(s):")
        for s in result.skipped:
            print(f"  {s.path}: {s.reason}")
    return 0
