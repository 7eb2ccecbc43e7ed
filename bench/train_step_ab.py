"""This session's training-step changes against the code before them, in one process.

The machine's speed drifts by tens of per cent within minutes, so separate bench runs of
old and new code rarely compare. This bench builds one compiled bf16 trainer at the NTU-2P
shapes and alternates, iteration by iteration, between two modes::

    python -m bench.train_step_ab [--rounds 30] [--threads 2]

- ``before``: the session-5 computation: `F.linear` for every generator linear, the dense
  joint mixing and eager layout copies in the discriminator, and the D steps' fakes from
  one generator pass over all of them;
- ``after``: the code as it is (`affine`, `use_compiled_kernels`, `_fakes_per_step`).

Both compute the same iteration (tests check each change against the old computation).
Progress goes to stderr; the last stdout line is one JSON object with every iteration's
milliseconds per mode and their medians.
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
import torch.nn.functional as F

import core.models.generator as generator_module
from bench.common import CONFIGS, emit, log, machine_facts, random_dataset, set_threads
from core.training import Trainer, TrainingConfig


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="python -m bench.train_step_ab")
    parser.add_argument("--rounds", type=int, default=30, help="iterations per mode")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args(argv)
    set_threads(args.threads)
    dataset = random_dataset(CONFIGS["ntu2p"], clips_per_class=2, seed=0)
    config = TrainingConfig(iterations=10**6, batch_size=64, bf16=True, compile=True, seed=0)
    affine, before_affine = generator_module.affine, {"on": True}

    def switchable_affine(x, weight, bias):
        return affine(x, weight, bias) if before_affine["on"] else F.linear(x, weight, bias)

    generator_module.affine = switchable_affine
    try:
        with tempfile.TemporaryDirectory(prefix="bench-ab-") as out_dir:
            trainer = Trainer(dataset, out_dir, config)
            per_step = trainer._fakes_per_step

            def one_pass(z, labels, local):
                with torch.no_grad(), trainer._autocast():
                    return trainer._g_fakes(z, labels).float()

            def use(mode: str) -> None:
                after = mode == "after"
                before_affine["on"] = after
                trainer.discriminator.use_compiled_kernels(after)
                trainer._fakes_per_step = per_step if after else one_pass

            times: dict[str, list[float]] = {"before": [], "after": []}
            for mode in times:  # compile both modes' graphs first
                use(mode)
                for _ in range(2):
                    trainer.train_iteration()
            log(f"warmed up; {args.rounds} alternating rounds, {torch.get_num_threads()} threads")
            for _ in range(args.rounds):
                for mode, series in times.items():
                    use(mode)
                    start = time.perf_counter()
                    trainer.train_iteration()
                    series.append(round((time.perf_counter() - start) * 1000, 1))
    finally:
        generator_module.affine = affine
    result = {
        "config": "NTU-2P",
        "batch": 64,
        "bf16": True,
        "compile": True,
        "rounds": args.rounds,
        **{f"median_ms_{m}": round(statistics.median(v), 1) for m, v in times.items()},
        **{f"min_ms_{m}": min(v) for m, v in times.items()},
        "ms": times,
        "allocator": ALLOCATOR,
        **machine_facts(torch.device("cpu")),
    }
    emit(result)
    return result


if __name__ == "__main__":
    main()
