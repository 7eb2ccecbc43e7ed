"""What in-training scoring costs: one training iteration against one validation score.

Trains the full 1- or 2-person generator on the synthetic data (the command line's kernels
and precision) and times ``--iterations`` iterations and ``--scores`` calls of
`core.validation.ValidationScorer.score`, then reports the slowdown a scoring period of
``--eval-every`` iterations gives: ``score_s / (eval_every · iteration_s)``::

    python -m bench.validation_cost --persons 1 --batch 32 --eval-every 500 [--threads 1]

Progress goes to stderr; the last line of stdout is one JSON object.
"""

# ruff: noqa: E402 (the allocator is tuned before torch is imported)
from __future__ import annotations

import argparse
import tempfile
import time

from core.allocator import tune_for_training

ALLOCATOR = tune_for_training()


from bench.common import emit, log, machine_facts, set_threads, summary
from core.data.dataset import load_dataset
from core.training import Trainer, TrainingConfig
from core.validation import validation_for


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m bench.validation_cost", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--persons", type=int, choices=(1, 2), default=1)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--iterations", type=int, default=10, help="timed training iterations")
    parser.add_argument("--warmup", type=int, default=2, help="untimed iterations first")
    parser.add_argument("--scores", type=int, default=2, help="timed validation scores")
    parser.add_argument("--eval-every", type=int, default=500)
    parser.add_argument("--eval-per-class", type=int, default=20)
    parser.add_argument("--kernels", default="fast")
    parser.add_argument("--precision", default="auto")
    parser.add_argument("--threads", type=int, default=None)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    set_threads(args.threads)
    dataset = load_dataset("synthetic", args.persons)
    validation = validation_for("synthetic", dataset)
    config = TrainingConfig(
        iterations=10**6, batch_size=args.batch, kernels=args.kernels, precision=args.precision,
        ema_decay=0.999, eval_every=args.eval_every, eval_per_class=args.eval_per_class,
    )  # fmt: skip
    with tempfile.TemporaryDirectory() as out:
        trainer = Trainer(dataset, out, config, validation=validation)
        log(f"warm-up: {args.warmup} iterations")
        for _ in range(args.warmup):
            trainer.train_iteration()
        iteration_ms = []
        for _ in range(args.iterations):
            start = time.perf_counter()
            trainer.train_iteration()
            iteration_ms.append(1000 * (time.perf_counter() - start))
        score_ms = []
        for _ in range(args.scores):
            start = time.perf_counter()
            trainer.validate()
            score_ms.append(1000 * (time.perf_counter() - start))
    iterations, scores = summary(iteration_ms), summary(score_ms)
    emit(
        {
            "bench": "validation_cost",
            **machine_facts(trainer.device),
            "persons": args.persons,
            "batch": args.batch,
            "kernels": args.kernels,
            "precision": trainer.precision.name,
            "eval_every": args.eval_every,
            "eval_per_class": args.eval_per_class,
            "iteration_ms": iterations,
            "score_ms": scores,
            "slowdown": scores["median"] / (args.eval_every * iterations["median"]),
        }
    )


if __name__ == "__main__":
    main()
