"""The package layering (core / viewers / app) holds: run import-linter's contracts."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_import_contracts_are_kept() -> None:
    lint_imports = Path(sys.executable).parent / "lint-imports"
    assert lint_imports.exists(), f"{lint_imports} not found: run `make venv`"
    result = subprocess.run(
        [str(lint_imports), "--no-cache"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stdout + result.stderr


def _graph():
    import grimp

    return grimp.build_graph("core", "app", "cli", "viewers", include_external_packages=True)


def test_no_import_cycles() -> None:
    graph = _graph()
    cycles = []
    for package in ("core", "app", "cli", "viewers"):
        for module in sorted(graph.find_descendants(package)):
            for imported in graph.find_modules_directly_imported_by(module):
                if imported.split(".")[0] not in ("core", "app", "cli", "viewers"):
                    continue
                chain = graph.find_shortest_chain(importer=imported, imported=module)
                if chain:
                    cycles.append(" -> ".join((module, *chain)))
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_no_command_line_parsing_in_core() -> None:
    importers = _graph().find_modules_that_directly_import("argparse")
    assert not {m for m in importers if m.split(".")[0] in ("core", "viewers")}
