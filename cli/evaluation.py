"""Headless subcommands for the evaluation: ``train-recognizer`` and ``evaluate``.

``add_evaluation_subcommands(subparsers)`` adds both to ``main.py``'s parser; they follow the
conventions of `cli.commands` (bad input: one line on stderr, exit status 2, via
``run_subcommand``, which catches the ``ValueError`` subclasses raised here; files are
written atomically).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from cli.arguments import check_model_spec, seed_argument


class EvaluationUsageError(ValueError):
    """Bad command-line input (a ValueError, so ``cli.commands.run_subcommand`` reports it)."""


def add_evaluation_subcommands(sub: argparse._SubParsersAction) -> None:
    t = sub.add_parser(
        "train-recognizer", help="train the ST-GCN recogniser used by 'evaluate' on real data"
    )
    t.add_argument(
        "--data",
        default="synthetic",
        help="'synthetic' (train seed 0, test seed 1) or a prepared cache folder with 'train' "
        "and 'test' splits",
    )
    t.add_argument("--persons", type=int, default=1)
    t.add_argument(
        "--out",
        required=True,
        help="folder (gets recognizer_<dataset>.safetensors/.json) or a .safetensors path",
    )
    t.add_argument("--epochs", type=int, default=80)
    t.add_argument("--batch", type=int, default=64)
    t.add_argument(
        "--iterations-per-epoch",
        type=int,
        default=None,
        help="batches per epoch (default: training clips / batch; raise it for a few long "
        "clips, e.g. windows / batch)",
    )
    t.add_argument("--seed", type=seed_argument, default=0, help="0..2^31-1")
    t.add_argument(
        "--dropout",
        type=float,
        default=0.5,
        help="dropout in ST-GCN blocks 2-10 (the standard network's 0.5 by default)",
    )
    t.add_argument(
        "--bn-recalibration-batches",
        type=int,
        default=8,
        help="batches of training windows that re-estimate the batch-norm statistics after "
        "training, dropout off (0: keep the running averages from training)",
    )
    t.add_argument("--sqrt-class-sampling", action="store_true")
    t.add_argument("--device", default="cpu", help="cpu, cuda, cuda:1 ...")
    t.add_argument(
        "--precision",
        choices=("auto", "fp32", "bf16"),  # core.hardware.PRECISIONS, without importing torch
        default=None,
        help="training autocast: 'fp32' (default), 'bf16', or 'auto' (bf16 where the CPU/GPU "
        "runs it natively, else fp32); evaluation stays fp32",
    )
    t.add_argument("--bf16", action="store_true", help="the same as --precision bf16")
    t.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    t.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted training from NAME.training_state.safetensors, which "
        "is written beside the output after every epoch (same data and flags)",
    )
    t.set_defaults(func=cmd_train_recognizer)

    e = sub.add_parser("evaluate", help="Accuracy / FID / Diversity of a generator (Markdown)")
    e.add_argument("--checkpoint", default="default", help="'default' or a model .safetensors")
    e.add_argument(
        "--recognizer",
        default="default",
        help="recogniser .safetensors or 'default' (resources/recognizer_synthetic_{P}p)",
    )
    e.add_argument(
        "--single-person-recognizer",
        default="auto",
        help="for FID^a: a 1-person recogniser, 'default', 'none', or 'auto' (the default one "
        "when the generator has several persons and it exists)",
    )
    e.add_argument(
        "--data",
        default="synthetic",
        help="'synthetic' or a prepared cache folder (its --real split gives the real windows)",
    )
    e.add_argument(
        "--real",
        choices=("test", "train"),
        default="test",
        help="which split gives the real windows (default: the held-out one)",
    )
    e.add_argument("--persons", type=int, default=None, help="persons (selects the default model)")
    e.add_argument("--per-class", type=int, default=100)
    e.add_argument("--repeats", type=int, default=20)
    e.add_argument("--seed", type=seed_argument, default=0, help="0..2^31-1")
    e.add_argument("--batch", type=int, default=256)
    e.add_argument("--no-progress", action="store_true")
    e.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    e.add_argument("--out", required=True, help="report .json")
    e.set_defaults(func=cmd_evaluate)


def _check_writable_folder(folder: Path, what: Path) -> None:
    if not folder.is_dir():
        raise EvaluationUsageError(f"{what}: output folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise EvaluationUsageError(f"{what}: output folder {folder} is not writable")


def _real_datasets(data: str, persons: int, split: str | None = None):
    """`core.recognition.real_data` with this command line's error."""
    from core.recognition import real_data

    return real_data(data, persons, split, error=EvaluationUsageError)


def _resolve_recognizer(spec: str, persons: int):
    """`core.recognition.resolve_recognizer` with this command line's error."""
    from core.recognition import resolve_recognizer

    return resolve_recognizer(spec, persons, error=EvaluationUsageError)


def cmd_train_recognizer(args: argparse.Namespace) -> int:
    if args.persons < 1:
        raise EvaluationUsageError(f"--persons must be ≥ 1, got {args.persons}")
    if args.epochs < 0 or args.batch < 1:
        raise EvaluationUsageError("--epochs must be ≥ 0 and --batch ≥ 1")
    if args.iterations_per_epoch is not None and args.iterations_per_epoch < 1:
        raise EvaluationUsageError("--iterations-per-epoch must be ≥ 1")
    if not 0.0 <= args.dropout < 1.0:
        raise EvaluationUsageError(f"--dropout must be in [0, 1), got {args.dropout}")
    if args.bn_recalibration_batches < 0:
        raise EvaluationUsageError("--bn-recalibration-batches must be ≥ 0")
    if args.bf16 and args.precision not in (None, "bf16"):
        raise EvaluationUsageError(f"--bf16 contradicts --precision {args.precision}")
    out = Path(args.out)
    folder = out.parent if out.suffix in (".safetensors", ".json") else out
    if folder.exists() and not folder.is_dir():
        raise EvaluationUsageError(f"{out}: {folder} exists and is not a folder")
    probe = folder if folder.exists() else folder.parent
    _check_writable_folder(probe if str(probe) else Path("."), out)
    import torch

    from core.hardware import resolve_precision
    from core.recognition import (
        RecognitionConfig,
        recognizer_output_path,
        recognizer_state_path,
        train_recognizer,
    )

    if args.threads:
        torch.set_num_threads(args.threads)
    requested = "bf16" if args.bf16 else args.precision or "fp32"
    precision = resolve_precision(requested, torch.device(args.device))
    print(f"training in {precision.describe()}")
    if precision.warning:
        print(f"warning: {precision.warning}", file=sys.stderr)
    train, test = _real_datasets(args.data, args.persons)
    state = recognizer_state_path(recognizer_output_path(out, train))
    if args.resume and not state.is_file():
        raise EvaluationUsageError(f"--resume: {state} not found")
    if not args.resume and state.exists():
        raise EvaluationUsageError(
            f"{state} holds an unfinished training; pass --resume to continue it (or delete it)"
        )
    config = RecognitionConfig(
        epochs=args.epochs,
        batch_size=args.batch,
        seed=args.seed,
        sqrt_class_sampling=args.sqrt_class_sampling,
        device=args.device,
        bf16=precision.bf16,
        iterations_per_epoch=args.iterations_per_epoch,
        bn_recalibration_batches=args.bn_recalibration_batches,
        dropout=args.dropout,
    )
    report = train_recognizer(train, test, out, config, progress=True, resume=args.resume)
    path = recognizer_output_path(out, train)
    print(
        f"wrote {path} (+ .json): test accuracy {100 * report['test_accuracy']:.2f} % "
        f"(mean per class) on {report['test_windows']} held-out windows"
    )
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.suffix != ".json":
        raise EvaluationUsageError(f"{out}: the report must be a .json file")
    _check_writable_folder(out.parent if str(out.parent) else Path("."), out)
    if args.per_class < 2 or args.repeats < 1 or args.batch < 1:
        raise EvaluationUsageError("--per-class must be ≥ 2, --repeats and --batch ≥ 1")
    check_model_spec(args.checkpoint, args.persons)
    import torch

    from core.atomic import write_text_atomic
    from core.evaluation import evaluate, report_markdown
    from core.recognition import default_recognizer_path, load_recognizer
    from core.sampling import MotionSampler

    if args.threads:
        torch.set_num_threads(args.threads)
    sampler = MotionSampler.from_spec(args.checkpoint, args.persons)
    sampler.check_persons(args.persons)
    persons = sampler.persons
    recognizer = _resolve_recognizer(args.recognizer, persons)
    single = None
    spec = args.single_person_recognizer
    if spec == "auto":
        path = default_recognizer_path(1)
        if persons > 1 and path.is_file():
            single = load_recognizer(path)
    elif spec != "none":
        single = _resolve_recognizer(spec, 1)
    real = _real_datasets(args.data, persons, args.real)
    training = _real_datasets(args.data, persons, "train") if args.real == "test" else None
    result = evaluate(
        sampler,
        recognizer,
        real,
        per_class=args.per_class,
        repeats=args.repeats,
        single_person_recognizer=single,
        seed=args.seed,
        batch_size=args.batch,
        progress=not args.no_progress,
        training=training,
    )
    result["real_split"] = args.real
    write_text_atomic(out, json.dumps(result, indent=2) + "\n")
    sys.stdout.write(report_markdown(result))
    print(f"wrote {out}")
    return 0
