"""CPU seconds per training iteration of a paper-table run, on this machine.

The setting of the experiment tables' ``train`` runs (`docs/paper-tables.md`, Budgets): the
kind's default model for the synthetic data set, `TrainingConfig.for_model(kind)` at batch
32, one torch thread by default::

    python -m bench.table_iteration --model actformer --persons 2 [--precision auto|fp32|bf16]
        [--kernels reference|fast] [--iterations 6] [--warmup 2] [--threads 1]

CPU time is the process's (``time.process_time``): what a run costs on a free core even when
the machine is shared; wall time is reported beside it. Progress goes to stderr; the last
line of stdout is one JSON object (medians over the measured iterations, the warm-up's cost
with the fast kernels' compilation — this process's time only, not the compiler's worker
processes — the precision the run resolved, the machine).
"""

# ruff: noqa: E402 (the allocator is tuned before torch is imported)
from __future__ import annotations

import argparse
import statistics
import tempfile
import time

from core.allocator import tune_for_training

ALLOCATOR = tune_for_training()  # as `main.py train` does, before torch is imported

import torch

from bench.common import emit, log, machine_facts, set_threads
from core.hardware import PRECISIONS
from core.models.kernels import KERNELS
from core.models.kinds import KINDS, get_kind


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m bench.table_iteration", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--model", choices=sorted(KINDS), default="actformer")
    parser.add_argument("--persons", type=int, default=1)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--iterations", type=int, default=6, help="measured iterations")
    parser.add_argument("--warmup", type=int, default=2, help="unmeasured iterations first")
    parser.add_argument("--kernels", choices=KERNELS, default="fast")
    parser.add_argument("--precision", choices=PRECISIONS, default="auto")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    if min(args.batch, args.iterations, args.persons) < 1 or args.warmup < 0:
        parser.error("--batch, --iterations and --persons must be ≥ 1, --warmup ≥ 0")
    return args


def main(argv: list[str] | None = None) -> dict:
    from core.data.dataset import load_dataset
    from core.training import Trainer, TrainingConfig

    args = parse_args(argv)
    set_threads(args.threads)
    dataset = load_dataset("synthetic", args.persons, seed=0)
    config = TrainingConfig.for_model(
        args.model, iterations=10**6, batch_size=args.batch, kernels=args.kernels,
        precision=args.precision, eval_every=0, checkpoint_every=10**9,
    )  # fmt: skip
    kind = get_kind(args.model)
    with tempfile.TemporaryDirectory() as out:
        trainer = Trainer(dataset, out, config, kind.config_for(dataset), model=args.model)
        cpu0, wall0 = time.process_time(), time.perf_counter()
        for _ in range(args.warmup):
            trainer.train_iteration()
        warm_cpu, warm_wall = time.process_time() - cpu0, time.perf_counter() - wall0
        cpu, wall = [], []
        for index in range(args.iterations):
            cpu0, wall0 = time.process_time(), time.perf_counter()
            trainer.train_iteration()
            cpu.append(time.process_time() - cpu0)
            wall.append(time.perf_counter() - wall0)
            log(f"iteration {index + 1}/{args.iterations}: {cpu[-1]:.2f} CPU s")
        precision = trainer.precision.to_dict()
    result = {
        "benchmark": "table_iteration",
        "model": args.model,
        "persons": args.persons,
        "batch": args.batch,
        "kernels": args.kernels,
        "precision": precision,
        "cpu_s_median": statistics.median(cpu),
        "wall_s_median": statistics.median(wall),
        "cpu_s": cpu,
        "warmup_iterations": args.warmup,
        "warmup_cpu_s": warm_cpu,
        "warmup_wall_s": warm_wall,
        "machine": machine_facts(torch.device("cpu")),
        "allocator": ALLOCATOR,
    }
    emit(result)
    return result


if __name__ == "__main__":
    main()
