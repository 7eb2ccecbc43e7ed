"""Two training set-ups in one process, alternating iteration by iteration.

The machine's speed drifts by tens of per cent within minutes, so separate bench runs
rarely compare. This bench builds one `Trainer` per set-up at the NTU-2P shapes (batch 64)
and alternates between them::

    python -m bench.train_step_ab [--a reference-fp32] [--b fast-auto] [--rounds 20]
        [--warmup 2] [--threads N]

A set-up is ``KERNELS-PRECISION``: kernels ``reference`` or ``fast``, precision ``auto``,
``fp32`` or ``bf16``. Progress goes to stderr; the last stdout line is one JSON object with
every iteration's milliseconds per set-up, their medians and the paired ratios.
"""

# ruff: noqa: E402 (the allocator is tuned before torch is imported)
from __future__ import annotations

import argparse
import statistics
import tempfile
import time

from core.allocator import tune_for_training

ALLOCATOR = tune_for_training()  # before torch is imported (huge pages, a heap that keeps memory)

import torch

from bench.common import CONFIGS, emit, log, machine_facts, random_dataset, set_threads
from core.hardware import PRECISIONS
from core.models.kernels import KERNELS
from core.training import Trainer, TrainingConfig


def setup(name: str) -> tuple[str, str]:
    """``"fast-auto"`` → ``("fast", "auto")``."""
    kernels, _, precision = name.partition("-")
    if kernels not in KERNELS or precision not in PRECISIONS:
        raise argparse.ArgumentTypeError(
            f"{name!r}: expected KERNELS-PRECISION with kernels in {KERNELS} and precision "
            f"in {PRECISIONS}"
        )
    return kernels, precision


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="python -m bench.train_step_ab")
    parser.add_argument("--a", default="reference-fp32", type=str)
    parser.add_argument("--b", default="fast-auto", type=str)
    parser.add_argument("--rounds", type=int, default=20, help="measured iterations per set-up")
    parser.add_argument("--warmup", type=int, default=2, help="unmeasured iterations each")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args(argv)
    names = (args.a, args.b)
    for name in names:
        try:
            setup(name)
        except argparse.ArgumentTypeError as exc:
            parser.error(str(exc))
    set_threads(args.threads)
    dataset = random_dataset(CONFIGS["ntu2p"], clips_per_class=2, seed=0)
    with tempfile.TemporaryDirectory(prefix="bench-ab-") as out_dir:
        trainers = {}
        for i, name in enumerate(names):
            kernels, precision = setup(name)
            config = TrainingConfig(iterations=10**6, batch_size=64, seed=0, kernels=kernels,
                                    precision=precision)  # fmt: skip
            trainers[name] = Trainer(dataset, f"{out_dir}/{i}", config)
            log(f"{name}: {trainers[name].precision.describe()}")
        for trainer in trainers.values():  # compiles the fast set's graphs
            for _ in range(args.warmup):
                trainer.train_iteration()
        log(f"warmed up; {args.rounds} alternating rounds, {torch.get_num_threads()} threads")
        times: dict[str, list[float]] = {name: [] for name in names}
        for r in range(args.rounds):
            order = names if r % 2 == 0 else names[::-1]  # neither always runs first
            for name in order:
                start = time.perf_counter()
                trainers[name].train_iteration()
                times[name].append(round((time.perf_counter() - start) * 1000, 1))
            log(f"  round {r + 1}: " + ", ".join(f"{n} {times[n][-1]:.0f} ms" for n in names))
    ratios = [b / a for a, b in zip(times[args.a], times[args.b], strict=True)]
    result = {
        "bench": "train_step_ab",
        "config": "ntu2p",
        "batch": 64,
        "rounds": args.rounds,
        "setups": list(names),
        "precision": {n: t.precision.to_dict() for n, t in trainers.items()},
        "ms": times,
        "median_ms": {n: statistics.median(t) for n, t in times.items()},
        "min_ms": {n: min(t) for n, t in times.items()},
        "median_ratio_b_over_a": round(statistics.median(ratios), 4),
        "allocator": ALLOCATOR,
        **machine_facts(torch.device("cpu")),
    }
    emit(result)
    return result


if __name__ == "__main__":
    main()
