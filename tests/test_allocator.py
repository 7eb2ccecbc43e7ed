"""`core.allocator.tune_for_training`, each case in a fresh interpreter (its settings are
process-wide)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc and THP")

PROBE = """
import json, sys
{before}
from core.allocator import tune_for_training
applied = tune_for_training()
import torch
buffer = torch.ones(16 * 2**20)  # 64 MiB
huge_kb = [int(l.split()[1]) for l in open("/proc/self/smaps_rollup") if l.startswith("AnonHuge")]
print(json.dumps({{"applied": applied, "huge_kb": huge_kb[0]}}))
"""


def probe(before: str = "", **env: str) -> dict:
    ours = ("THP_MEM_ALLOC_ENABLE", "ACTFORMER_DEFAULT_ALLOCATOR")
    environment = {k: v for k, v in os.environ.items() if k not in ours}
    environment.update(env, PYTHONPATH=str(ROOT))
    result = subprocess.run(
        [sys.executable, "-c", PROBE.format(before=before)],
        capture_output=True, text=True, env=environment, check=True,
    )  # fmt: skip
    return json.loads(result.stdout.splitlines()[-1])


def transparent_huge_pages_available() -> bool:
    setting = Path("/sys/kernel/mm/transparent_hugepage/enabled")
    return setting.is_file() and "[never]" not in setting.read_text()


def test_before_torch_both_settings_apply_and_large_buffers_get_huge_pages() -> None:
    result = probe()
    assert result["applied"] == {"huge_pages": True, "heap": True}
    if transparent_huge_pages_available():
        assert result["huge_kb"] >= 32 * 1024  # most of the 64 MiB buffer


def test_an_explicit_environment_setting_wins() -> None:
    result = probe(THP_MEM_ALLOC_ENABLE="0")
    assert result["applied"] == {"huge_pages": False, "heap": True}
    assert result["huge_kb"] == 0


def test_the_opt_out_leaves_everything_alone() -> None:
    result = probe(ACTFORMER_DEFAULT_ALLOCATOR="1")
    assert result["applied"] == {"huge_pages": False, "heap": False}
    assert result["huge_kb"] == 0


def test_after_torch_only_the_heap_setting_applies() -> None:
    result = probe(before="import torch")
    assert result["applied"] == {"huge_pages": False, "heap": True}
    assert result["huge_kb"] == 0
