"""Milliseconds per GAN training iteration at the paper's NTU shapes.

One iteration is one `Trainer.train_iteration()`: ``d_steps`` (4) discriminator updates and
one generator update, with the paper's generator (T = 60, C0 = 120, width 200, depth 2) and
discriminator (widths 32…512) on a random-but-valid NTU-25 data set::

    python -m bench.train_step --config ntu2p --batch 64 [--iterations 5] [--warmup 1]
        [--kernels reference|fast] [--precision auto|fp32|bf16] [--device auto|cpu|cuda]
        [--threads N]

Progress goes to stderr; the last line of stdout is one JSON object (``ms_per_iter`` is the
median over the measured iterations).
"""

# ruff: noqa: E402 (the allocator is tuned before torch is imported)
from __future__ import annotations

import argparse
import tempfile

from core.allocator import tune_for_training

ALLOCATOR = tune_for_training()  # before torch is imported (huge pages, a heap that keeps memory)

import torch

from bench.common import (
    CONFIGS,
    emit,
    log,
    machine_facts,
    random_dataset,
    set_threads,
    summary,
    timed_ms,
)
from core.hardware import PRECISIONS
from core.models.kernels import KERNELS
from core.training import Trainer, TrainingConfig, resolve_device


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m bench.train_step", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--config", choices=sorted(CONFIGS), default="ntu2p")
    parser.add_argument("--batch", type=int, default=64, help="global batch size")
    parser.add_argument("--iterations", type=int, default=5, help="measured iterations")
    parser.add_argument("--warmup", type=int, default=1, help="unmeasured iterations first")
    parser.add_argument("--kernels", choices=KERNELS, default="fast",
                        help="kernel set (fast: the generator compiles in the warm-up)")  # fmt: skip
    parser.add_argument("--precision", choices=PRECISIONS, default="auto")
    parser.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads")
    parser.add_argument("--clips-per-class", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.batch < 1 or args.iterations < 1 or args.warmup < 0 or args.clips_per_class < 1:
        parser.error("--batch, --iterations and --clips-per-class must be ≥ 1, --warmup ≥ 0")
    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: no CUDA device is available to this torch build")
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    set_threads(args.threads)
    bench = CONFIGS[args.config]
    device = resolve_device(args.device)
    log(f"building a random {bench.name} data set ({args.clips_per_class} clips per class)…")
    dataset = random_dataset(bench, clips_per_class=args.clips_per_class, seed=args.seed)
    config = TrainingConfig(
        iterations=args.warmup + args.iterations,
        batch_size=args.batch,
        kernels=args.kernels,
        precision=args.precision,
        device=str(device),
        seed=args.seed,
    )
    with tempfile.TemporaryDirectory(prefix="bench-train-") as out_dir:
        trainer = Trainer(dataset, out_dir, config)  # nothing is written unless it saves
        g_params = sum(p.numel() for p in trainer.generator.parameters())
        d_params = sum(p.numel() for p in trainer.discriminator.parameters())
        log(
            f"{bench.name}: G {g_params:,} params, D {d_params:,} params, batch {args.batch}, "
            f"{config.d_steps} D steps + 1 G step, {device}, {torch.get_num_threads()} threads"
            f", kernels {args.kernels}, {trainer.precision.describe()}"
        )
        times = []
        for i in range(args.warmup + args.iterations):
            ms = timed_ms(trainer.train_iteration, device)
            if i < args.warmup:
                log(f"  warm-up {i + 1}/{args.warmup}: {ms:.1f} ms")
            else:
                times.append(ms)
                log(f"  iteration {len(times)}/{args.iterations}: {ms:.1f} ms")
    stats = summary(times)
    result = {
        "config": bench.name,
        "persons": bench.persons,
        "classes": bench.classes,
        "frames": bench.frames,
        "batch": args.batch,
        "d_steps": config.d_steps,
        "ms_per_iter": round(stats["median"], 2),
        "ms_min": round(stats["min"], 2),
        "ms_max": round(stats["max"], 2),
        "ms_all": [round(t, 2) for t in times],
        "iterations": args.iterations,
        "warmup": args.warmup,
        "g_params": g_params,
        "d_params": d_params,
        "kernels": args.kernels,
        "precision": trainer.precision.to_dict(),
        "d_filter_norm": config.d_filter_norm,
        "allocator": ALLOCATOR,
        **machine_facts(device),
    }
    emit(result)
    return result


if __name__ == "__main__":
    main()
