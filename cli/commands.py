"""Headless subcommands of ``main.py``: sample, train, actions.

Every command reports bad input as one line on stderr and exit status 2, and writes
nothing partial (files are written atomically).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path

from cli.convert import add_convert_subcommand
from cli.evaluation import add_evaluation_subcommands
from cli.prepare import add_prepare_subcommand
from core.checkpoint import CheckpointError
from core.hardware import PRECISIONS
from core.models.kernels import KERNELS
from core.motion import MotionFileError
from core.prior import LengthScaleSpectrum
from core.sampling import MotionSampler, SampleRequest

USAGE_ERROR = 2
DEFAULT_EMA_DECAY = 0.999
DEFAULT_EVAL_EVERY = 250
KEEP_BEST = ("fid_w", "accuracy")


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


def add_subcommands(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("sample", help="generate one clip to the project's .npz motion file")
    s.add_argument("--checkpoint", default="default", help="'default' or a model .safetensors")
    s.add_argument("--action", required=True, help="action name (see 'actions')")
    s.add_argument("--persons", type=int, default=None, help="number of persons (default 1)")
    s.add_argument("--seed", type=int, default=0, help="0..2^31-1")
    scales = s.add_mutually_exclusive_group()
    scales.add_argument("--length-scales", type=float, nargs=3, metavar=("MIN", "MAX", "MULT"),
                        help="a GP length-scale spectrum (default: the model's own)")  # fmt: skip
    scales.add_argument("--length-scale", type=float, metavar="L",
                        help="one GP length-scale for every latent channel")  # fmt: skip
    s.add_argument("--frames", type=int, default=None)
    s.add_argument("--out", required=True, help="output .npz")
    s.set_defaults(func=cmd_sample)

    t = sub.add_parser("train", help="train ActFormer (GAN) on a dataset")
    t.add_argument("--data", default="synthetic", help="'synthetic' or a prepared dataset")
    t.add_argument("--persons", type=int, default=1)
    t.add_argument("--out", required=True, help="run folder (checkpoints, metrics.jsonl)")
    t.add_argument("--resume", action="store_true", help="continue from the run folder")
    t.add_argument("--iterations", type=int, default=None)
    t.add_argument("--batch-size", type=int, default=64)
    t.add_argument("--loss", choices=("hinge", "wgan-gp"), default="hinge")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--checkpoint-every", type=int, default=500)
    t.add_argument("--log-every", type=int, default=10)
    t.add_argument("--sqrt-class-sampling", action="store_true")
    t.add_argument("--no-person-permutation", action="store_true")
    t.add_argument(
        "--kernels",
        choices=KERNELS,
        default=None,
        help="'fast' (default: core/models/kernels, generator compiled, ~1 min first) or "
        "'reference' (the model files' standard operations); --resume keeps the run's own",
    )
    t.add_argument(
        "--precision",
        choices=PRECISIONS,
        default=None,
        help="'auto' (default: bf16 where the CPU/GPU runs it natively, else fp32), 'fp32' "
        "or 'bf16'; --resume keeps the run's own",
    )
    t.add_argument("--bf16", action="store_true", help="deprecated: --precision bf16")
    t.add_argument("--compile", action="store_true", help="deprecated: --kernels fast")
    t.add_argument("--device", default="auto", help="auto, cpu, cuda, cuda:1 ...")
    t.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    quality = t.add_argument_group("sampling weights and in-training evaluation")
    quality.add_argument("--ema-decay", type=float, default=None, metavar="D",
                         help=f"weight average of G for sampling (default {DEFAULT_EMA_DECAY}; "
                         "0: off); --resume keeps the run's own")  # fmt: skip
    quality.add_argument("--eval-every", type=int, default=None, metavar="N",
                         help=f"score the sampling weights every N iterations on a validation "
                         f"split (default {DEFAULT_EVAL_EVERY} where a recogniser fits the data, "
                         "else off; 0: off)")  # fmt: skip
    quality.add_argument("--eval-per-class", type=int, default=20, metavar="K",
                         help="generated samples per class for each score (fixed latents)")  # fmt: skip
    quality.add_argument("--keep-best", choices=KEEP_BEST, default=None,
                         help="keep the best-scoring weights in best/model.safetensors")  # fmt: skip
    quality.add_argument("--recognizer", default="default",
                         help="recogniser for the scores: 'default' or a file")  # fmt: skip
    quality.add_argument("--validation", default="auto", metavar="SPEC",
                         help="validation split: 'auto' (synthetic: data seed 2; a cache: its "
                         "'val' split) or a --data spec")  # fmt: skip
    t.add_argument(
        "--d-filter-norm",
        choices=("per-joint", "stack"),
        default=None,
        help="spectral norm of the discriminator's per-joint filters: per joint (new runs' "
        "default) or over all joints stacked (the authors' code); see docs/training.md. "
        "--resume keeps the run's own setting",
    )
    ablation = t.add_argument_group("ablations (paper Tables 3-5)")
    ablation.add_argument("--positional-encoding", default="factored",
                          choices=("factored", "independent", "sinusoidal"))  # fmt: skip
    ablation.add_argument("--interaction", default="iformer", choices=("iformer", "concat"))
    ablation.add_argument("--unshared-latent", action="store_true", help="one z per person")
    ablation.add_argument("--prior", default="gp", choices=("gp", "gaussian"))
    ablation.add_argument("--single-length-scale", type=float, default=None, metavar="L")
    t.set_defaults(func=cmd_train)
    t.error = _one_line_error(t)  # type: ignore[method-assign]

    a = sub.add_parser("actions", help="list the actions a checkpoint knows")
    a.add_argument("--checkpoint", default="default")
    a.add_argument("--persons", type=int, default=1, help="which default model (with 'default')")
    a.set_defaults(func=cmd_actions)

    add_convert_subcommand(sub)
    add_evaluation_subcommands(sub)
    add_prepare_subcommand(sub)


def _one_line_error(parser: argparse.ArgumentParser):
    """``parser.error`` as one line on stderr, exit status 2 (no usage block)."""

    def error(message: str):
        print(f"{parser.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(USAGE_ERROR)

    return error


def run_subcommand(args: argparse.Namespace) -> int:
    try:
        return args.func(args)
    except (UsageError, CheckpointError, MotionFileError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return USAGE_ERROR


def _check_writable(path: Path) -> None:
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise UsageError(f"{path}: output folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise UsageError(f"{path}: output folder {folder} is not writable")


def cmd_sample(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.suffix != ".npz":
        raise UsageError(f"{out}: output must be a .npz file")
    _check_writable(out)
    if args.length_scales:
        length_scales = LengthScaleSpectrum(*args.length_scales)
    else:
        length_scales = args.length_scale
    request = SampleRequest(
        args.action, (args.seed,), length_scales, frames=args.frames, persons=args.persons
    )
    sampler = MotionSampler.from_spec(args.checkpoint, args.persons)
    (motion,) = sampler.serve(request)
    motion.save_npz(out)
    print(f"wrote {out}: {motion.num_persons} person(s), {motion.num_frames} frames, "
          f"action {motion.action}, seed {motion.seed}")  # fmt: skip
    return 0


def cmd_actions(args: argparse.Namespace) -> int:
    sampler = MotionSampler.from_spec(args.checkpoint, args.persons)
    for i, name in enumerate(sampler.class_names):
        print(f"{i}\t{name}")
    return 0


def _run_info(out: Path) -> dict:
    """``out/run.json`` of an existing run, or ``{}`` when there is none (older runs)."""
    path = out / "run.json"
    if not path.exists():
        return {}
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise UsageError(f"{path}: cannot read the run description ({exc})") from None


def cmd_train(args: argparse.Namespace) -> int:
    import torch
    import torch.distributed as dist
    from tqdm import tqdm

    from core.data.dataset import load_dataset
    from core.models.generator import GeneratorConfig
    from core.training import TRAINING_STATE, Trainer, TrainingConfig, saved_training_settings

    if args.threads:
        torch.set_num_threads(args.threads)
    out = Path(args.out)
    state = out / TRAINING_STATE
    if args.resume and not state.exists():
        raise UsageError(f"--resume: {state} not found")
    if not args.resume and state.exists():
        raise UsageError(f"{out} already holds a run; pass --resume to continue it")
    distributed = int(os.environ.get("WORLD_SIZE", "1")) > 1
    if distributed:
        backend = "nccl" if torch.cuda.is_available() and args.device != "cpu" else "gloo"
        dist.init_process_group(backend)
        if backend == "nccl":
            torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
    try:
        dataset = load_dataset(args.data, args.persons, seed=0)
        info = _run_info(out) if args.resume else {}
        saved = saved_training_settings(info) if info else {}  # the run's own choices
        filter_norm = args.d_filter_norm or saved.get("d_filter_norm")
        for flag, use in (("--bf16", "--precision bf16"), ("--compile", "--kernels fast")):
            if getattr(args, flag[2:]):
                print(f"warning: {flag} is deprecated, use {use}", file=sys.stderr)
        kernels = args.kernels or ("fast" if args.compile else saved.get("kernels", "fast"))
        precision = args.precision or ("bf16" if args.bf16 else saved.get("precision", "auto"))
        ema_decay = args.ema_decay
        if ema_decay is None:
            ema_decay = (
                saved.get("ema_decay", DEFAULT_EMA_DECAY) if args.resume else DEFAULT_EMA_DECAY
            )
        eval_explicit = args.eval_every is not None or args.keep_best is not None
        eval_every = args.eval_every if args.eval_every is not None else DEFAULT_EVAL_EVERY
        if args.keep_best and not eval_every:
            raise UsageError("--keep-best needs --eval-every > 0")
        config = TrainingConfig(
            iterations=args.iterations if args.iterations is not None else 20000,
            batch_size=args.batch_size,
            loss=args.loss,
            seed=args.seed,
            checkpoint_every=args.checkpoint_every,
            log_every=args.log_every,
            sqrt_class_sampling=args.sqrt_class_sampling,
            permute_persons=not args.no_person_permutation,
            precision=precision,
            kernels=kernels,
            ema_decay=ema_decay,
            eval_every=eval_every,
            eval_per_class=args.eval_per_class,
            keep_best=args.keep_best,
            device=args.device,
            prior=args.prior,
            single_length_scale=args.single_length_scale,
            **({"d_filter_norm": filter_norm} if filter_norm else {}),
        )
        generator_config = GeneratorConfig(
            num_classes=dataset.num_classes,
            vertices=dataset.vertices,
            channels=dataset.channels,
            persons=dataset.persons,
            output=dataset.representation,
            positional_encoding=args.positional_encoding,
            interaction=args.interaction,
            shared_latent=not args.unshared_latent,
        )
        validation = None
        if config.eval_every:
            from core.validation import ValidationError, validation_for

            try:
                validation = validation_for(args.data, dataset, args.recognizer, args.validation)
            except (ValidationError, CheckpointError) as exc:
                if eval_explicit:  # asked for: a usage error
                    raise UsageError(f"--eval-every: {exc}") from None
                print(f"note: in-training evaluation is off: {exc}", file=sys.stderr)
                config = replace(config, eval_every=0, keep_best=None)
        trainer = Trainer(dataset, out, config, generator_config, validation=validation)
        if trainer.rank == 0:
            print(f"kernels {config.kernels}, {trainer.precision.describe()}", file=sys.stderr)
            if trainer.precision.warning:
                print(f"warning: {trainer.precision.warning}", file=sys.stderr)
        if args.resume:
            trainer.resume()
        show = trainer.rank == 0
        bar = tqdm(total=config.iterations, initial=trainer.iteration, disable=not show,
                   unit="it", dynamic_ncols=True)  # fmt: skip
        last = trainer.iteration
        for event in trainer.steps():
            bar.update(event.iteration - last)
            last = event.iteration
            bar.set_postfix(d=f"{event.d_loss:.3f}", g=f"{event.g_loss:.3f}",
                            real=f"{event.d_real:.2f}", fake=f"{event.d_fake:.2f}")  # fmt: skip
            if event.validation is not None and show:
                v = event.validation
                bar.write(f"iteration {event.iteration}: validation accuracy "
                          f"{100 * v['val_accuracy']:.1f} %, FID_w {v['val_fid_w']:.3f}, "
                          f"FID_m {v['val_fid_m']:.3f} ({v['eval_seconds']:.1f} s)")  # fmt: skip
        bar.update(trainer.iteration - last)
        bar.close()
        if show:
            print(f"trained to iteration {trainer.iteration}; model in {out / 'model.safetensors'}")
    finally:
        if distributed:
            dist.destroy_process_group()
    return 0
