"""DistributedDataParallel training (2 CPU processes, gloo) matches one process.

Under ``torchrun`` every rank draws the same global batch from the same random states and
trains on its slice, so per-iteration losses and the final generator must agree with a
single process at the same global batch. They are not bit-exact: each rank averages over
its half of the batch and DDP all-reduces (sums) the two halves' gradients, so float32
sums run in another order (and the generator's fake pass runs on batches of another size,
so matmuls block differently). Those are rounding differences of ~1e-7 relative, hence
``rtol=1e-4, atol=1e-5``; a wrong slice, a skewed random stream or a missing all-reduce
shows up as differences of 1e-4 and more after one iteration.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from ddp_worker import train

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
WORKER = TESTS / "ddp_worker.py"
RTOL, ATOL = 1e-4, 1e-5
TIMEOUT_S = 180
QUANTITIES = ("d_loss", "g_loss", "d_real", "d_fake")


def run_distributed(out: Path, loss: str, processes: int = 2) -> dict:
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = "1"
    env["PYTHONPATH"] = os.pathsep.join(
        [str(ROOT), str(TESTS)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])
    )
    command = [
        sys.executable, "-m", "torch.distributed.run", "--standalone",
        "--nproc_per_node", str(processes), str(WORKER), str(out), "--loss", loss,
    ]  # fmt: skip
    done = subprocess.run(
        command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=TIMEOUT_S
    )
    if done.returncode != 0:  # not an AssertionError: the xfail below must not swallow it
        pytest.fail(f"torchrun failed ({done.returncode}):\n{done.stderr[-4000:]}")
    return json.loads(out.read_text(encoding="utf-8"))


def assert_same_training(single: dict, ddp: dict) -> None:
    assert ddp["world_size"] == 2 and single["world_size"] == 1
    assert len(single["losses"]) == len(ddp["losses"]) == 3
    for i, (a, b) in enumerate(zip(single["losses"], ddp["losses"], strict=True), start=1):
        for key in QUANTITIES:
            torch.testing.assert_close(
                b[key],
                a[key],
                rtol=RTOL,
                atol=ATOL,
                msg=lambda m, i=i, k=key: f"iteration {i} {k}: {m}",
            )
    assert single["generator"].keys() == ddp["generator"].keys()
    for name, checksum in single["generator"].items():
        torch.testing.assert_close(
            torch.tensor(ddp["generator"][name], dtype=torch.float64),
            torch.tensor(checksum, dtype=torch.float64),
            rtol=RTOL,
            atol=ATOL,
            msg=lambda m, n=name: f"generator weight {n}: {m}",
        )


def test_ddp_two_processes_match_single_process(tmp_path):
    single = train(tmp_path / "single", "hinge")
    ddp = run_distributed(tmp_path / "ddp.json", "hinge")
    assert_same_training(single, ddp)


def test_ddp_wgan_gp_matches_single_process(tmp_path):
    single = train(tmp_path / "single", "wgan-gp")
    ddp = run_distributed(tmp_path / "ddp.json", "wgan-gp")
    assert_same_training(single, ddp)
