"""Headless subcommands of ``main.py``: sample, train, actions.

Every command reports bad input as one line on stderr and exit status 2, and writes
nothing partial (files are written atomically).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from cli.arguments import add_arguments_when_chosen, check_model_spec, seed_argument
from cli.convert import add_convert_subcommand
from cli.evaluation import add_evaluation_subcommands
from cli.prepare import add_prepare_subcommand

USAGE_ERROR = 2
DEFAULT_EMA_DECAY = 0.0  # off until it is shown to help (docs/training.md)
DEFAULT_EVAL_EVERY = 500
KEEP_BEST = ("fid_w", "accuracy", "fid_a")  # core.training.KEEP_BEST, without importing it


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


@dataclass(frozen=True)
class ModelFlag:
    """A ``train`` flag that some model kinds take: ``fields`` maps each kind to its config
    field (None: a `TrainingConfig` field of the same name as ``dest``)."""

    option: str
    fields: dict[str, str | None]
    help: str
    type: Callable | None = None
    nargs: str | None = None
    choices: tuple[str, ...] | None = None
    invert: bool = False  # a store_true flag that sets its field to False

    @property
    def dest(self) -> str:
        return self.option.removeprefix("--").replace("-", "_")

    @property
    def kinds(self) -> tuple[str, ...]:
        return tuple(self.fields)


def _fields(kinds: str, name: str | None) -> dict[str, str | None]:
    return {kind: name for kind in kinds.split()}


# the choices of the ablation switches (core.models.discriminator.POOLINGS and
# core.models.generator.TOKENS; spelled out here so that --help imports no model code)
_PERSON_POOLINGS = ("avg", "max", "attention")
DISCRIMINATOR_POOLINGS = ("concat", *_PERSON_POOLINGS, *(f"concat+{p}" for p in _PERSON_POOLINGS))
GENERATOR_TOKENS = ("vector", "graphconv")
TWO_VIEW_LOSSES = ("joint", "separate")  # core.training.TWO_VIEW_LOSSES

# Grouped in --help by the kinds that take them, in this order.
MODEL_FLAGS = (
    ModelFlag("--loss", _fields("actformer csgn", None), "GAN loss", choices=("hinge", "wgan-gp")),
    ModelFlag(
        "--d-filter-norm",
        _fields("actformer csgn", None),
        "spectral norm of the discriminator's per-joint filters: per joint (new runs' "
        "default) or over all joints stacked (the authors' code); see docs/training.md. "
        "--resume keeps the run's own setting",
        choices=("per-joint", "stack"),
    ),
    ModelFlag(
        "--prior",
        _fields("actformer csgn", None),
        "latent prior (gaussian: white noise, the ablation of Table 3 (1))",
        choices=("gp", "gaussian"),
    ),
    ModelFlag(
        "--single-length-scale",
        _fields("actformer csgn", None),
        "one GP length-scale for every channel (ablation)",
        float,
    ),
    ModelFlag(
        "--discriminator-pooling",
        _fields("actformer csgn", None),
        "the discriminator sees the persons concatenated (concat), or each person alone "
        "with shared weights, their features pooled by avg, max or attention (Table 4 "
        "(5)-(7)), or both: concat+avg|max|attention adds such a per-person network to the "
        "concatenating one, their scores summed (this lab's; docs/training.md); needs "
        "--persons > 1",
        choices=DISCRIMINATOR_POOLINGS,
    ),
    ModelFlag(
        "--two-view-loss",
        _fields("actformer csgn", None),
        "with --discriminator-pooling concat+…: one hinge on the two networks' summed score "
        "(joint), or each network its own hinge, the losses summed (separate; this lab's, "
        "docs/training.md)",
        choices=TWO_VIEW_LOSSES,
    ),
    ModelFlag(
        "--positional-encoding",
        _fields("actformer", "positional_encoding"),
        "the generator's positional encodings: learnable temporal ⊕ person (factored), "
        "learnable per token (independent: Table 4 (9), needs --persons > 1) or fixed "
        "sine/cosine (sinusoidal: Table 3 (3), Table 4 (8))",
        choices=("factored", "independent", "sinusoidal"),
    ),
    ModelFlag(
        "--interaction",
        _fields("actformer", "interaction"),
        "persons as tokens mixed by I-Formers (iformer), or concatenated in one token per "
        "step (concat: Table 5 (2), needs --persons > 1)",
        choices=("iformer", "concat"),
    ),
    ModelFlag(
        "--unshared-latent",
        _fields("actformer", "shared_latent"),
        "one latent sequence per person instead of one shared (Table 5 (1); needs --persons "
        "> 1 and --interaction iformer)",
        invert=True,
    ),
    ModelFlag(
        "--generator-tokens",
        _fields("actformer", "tokens"),
        "tokens as pose vectors (vector), or skeleton graphs built by graph upsampling and "
        "decoded by a graph convolution, the T-Former kept (graphconv: Table 3 (2); needs a "
        "skeleton graph with a coarsening pyramid)",
        choices=GENERATOR_TOKENS,
    ),
    ModelFlag(
        "--kl-weight", _fields("action2motion actor", "kl_weight"), "weight of the KL term", float
    ),
    ModelFlag("--hidden", _fields("action2motion", "hidden"), "GRU width", int),
    ModelFlag("--latent", _fields("action2motion", "latent"), "latent channels per frame", int),
    ModelFlag("--prior-layers", _fields("action2motion", "prior_layers"), "prior GRU layers", int),
    ModelFlag(
        "--posterior-layers",
        _fields("action2motion", "posterior_layers"),
        "posterior GRU layers",
        int,
    ),
    ModelFlag(
        "--decoder-layers", _fields("action2motion", "decoder_layers"), "decoder GRU layers", int
    ),
    ModelFlag("--width", _fields("actor", "width"), "Transformer width (= latent size)", int),
    ModelFlag("--feedforward", _fields("actor", "feedforward"), "feed-forward width", int),
    ModelFlag("--heads", _fields("actor", "heads"), "attention heads", int),
    ModelFlag("--layers", _fields("actor", "layers"), "encoder and decoder layers", int),
    ModelFlag("--dropout", _fields("actor", "dropout"), "dropout", float),
    ModelFlag(
        "--representation-weight",
        _fields("actor", "representation_weight"),
        "weight of the representation reconstruction",
        float,
    ),
    ModelFlag(
        "--joints-weight",
        _fields("actor", "joints_weight"),
        "weight of the joint-position reconstruction",
        float,
    ),
    ModelFlag("--latent-channels", _fields("csgn", "latent_channels"), "GP latent channels", int),
    ModelFlag(
        "--widths",
        _fields("csgn", "widths"),
        "channels per graph level, coarsest first (one more than the pyramid's levels)",
        int,
        nargs="+",
    ),
    ModelFlag("--kernel", _fields("csgn", "kernel"), "temporal kernel (odd)", int),
)
# the TrainingConfig fields of the ablation flags (a resumed run keeps its own unless given)
ABLATION_FIELDS = ("loss", "prior", "single_length_scale", "discriminator_pooling", "two_view_loss")
# what the TrainingConfig flags mean when not given
TRAINING_DEFAULTS = {
    "loss": "hinge",
    "prior": "gp",
    "d_filter_norm": "per-joint",
    "discriminator_pooling": "concat",
    "two_view_loss": "joint",
}


def _flag_default(flag: ModelFlag) -> str:
    """``default X`` (or ``default X for a, Y for b``) from the kinds' published configs."""
    from core.models.kinds import get_kind

    values = {}
    for kind, name in flag.fields.items():
        if name is None:
            values[kind] = TRAINING_DEFAULTS.get(flag.dest, "off")
        else:
            value = get_kind(kind).defaults()[name]
            if isinstance(value, tuple):
                value = " ".join(map(str, value))
            values[kind] = (not value) if flag.invert else value
    if flag.invert or len(set(map(str, values.values()))) == 1:
        return "" if flag.invert else f"default {next(iter(values.values()))}"
    return "default " + ", ".join(f"{v} for {k}" for k, v in values.items())


def _add_model_flags(t: argparse.ArgumentParser) -> None:
    from core.models.kinds import KINDS

    groups: dict[tuple[str, ...], argparse._ArgumentGroup] = {}
    for flag in MODEL_FLAGS:
        if flag.kinds not in groups:
            names = " | ".join(flag.kinds)
            if len(flag.kinds) == 1:
                names += ": " + KINDS[flag.kinds[0]].description
            groups[flag.kinds] = t.add_argument_group(f"--model {names}")
        default = _flag_default(flag)
        text = flag.help + (f" ({default})" if default else "")
        if flag.invert:
            groups[flag.kinds].add_argument(flag.option, action="store_true", help=text)
            continue
        groups[flag.kinds].add_argument(flag.option, type=flag.type, nargs=flag.nargs,
                                        choices=flag.choices, default=None, help=text)  # fmt: skip


def model_flags_given(args: argparse.Namespace, kind: str) -> tuple[dict, dict]:
    """The model flags given on the command line: ``(config fields, TrainingConfig
    fields)``. A flag that ``kind`` does not take raises `UsageError`."""
    model, training = {}, {}
    for flag in MODEL_FLAGS:
        value = getattr(args, flag.dest)
        if value is None or value is False:
            continue
        if kind not in flag.fields:
            takes = " and ".join(flag.kinds)
            raise UsageError(f"{flag.option} is a flag of --model {takes}, not of --model {kind}")
        name = flag.fields[kind]
        if name is None:
            training[flag.dest] = value
        else:
            model[name] = (not value) if flag.invert else value
    return model, training


def _run_persons(info: dict, persons: int) -> int:
    """The persons a run trains: a resumed run's own, else ``--persons``."""
    return int(info.get("persons", persons)) if info else persons


def check_ablation_flags(model: dict, training: dict, persons: int) -> None:
    """`UsageError` (one line naming both flags) for ablation switches that contradict each
    other or the person count. ``model``/``training``: `model_flags_given`'s fields."""
    if persons == 1:
        one = f"--persons {persons}"
        if model.get("shared_latent") is False:
            raise UsageError(f"--unshared-latent needs several persons, not {one}")
        if training.get("discriminator_pooling", "concat") != "concat":
            pooling = training["discriminator_pooling"]
            raise UsageError(
                f"--discriminator-pooling {pooling} pools over persons; it needs several, not {one}"
            )
        if model.get("interaction") == "concat":
            raise UsageError(
                f"--interaction concat concatenates persons; it needs several, not {one}"
            )
        if model.get("positional_encoding") == "independent":
            raise UsageError(
                f"--positional-encoding independent differs from factored only for several "
                f"persons, not {one}"
            )
    if model.get("shared_latent") is False and model.get("interaction") == "concat":
        raise UsageError(
            "--unshared-latent contradicts --interaction concat: concatenated persons share one "
            "token stream, hence one latent"
        )
    pooling = training.get("discriminator_pooling", "concat")
    if training.get("two_view_loss", "joint") != "joint" and "+" not in pooling:
        raise UsageError(
            f"--two-view-loss {training['two_view_loss']} needs a two-view discriminator "
            f"(--discriminator-pooling concat+avg|concat+max|concat+attention), not "
            f"--discriminator-pooling {pooling}"
        )
    if training.get("prior") == "gaussian" and training.get("single_length_scale") is not None:
        raise UsageError(
            "--single-length-scale contradicts --prior gaussian: white noise has no length-scale"
        )


def add_subcommands(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("sample", help="generate one clip to the project's .npz motion file")
    s.add_argument("--checkpoint", default="default", help="'default' or a model .safetensors")
    s.add_argument("--action", required=True, help="action name (see 'actions')")
    s.add_argument("--persons", type=int, default=None, help="number of persons (default 1)")
    s.add_argument("--seed", type=seed_argument, default=0, help="0..2^31-1")
    scales = s.add_mutually_exclusive_group()
    scales.add_argument("--length-scales", type=float, nargs=3, metavar=("MIN", "MAX", "MULT"),
                        help="a GP length-scale spectrum (default: the model's own)")  # fmt: skip
    scales.add_argument("--length-scale", type=float, metavar="L",
                        help="one GP length-scale for every latent channel")  # fmt: skip
    s.add_argument("--frames", type=int, default=None)
    s.add_argument("--out", required=True, help="output .npz")
    s.set_defaults(func=cmd_sample)

    t = sub.add_parser("train", help="train a model (ActFormer or a baseline) on a dataset")
    add_arguments_when_chosen(sub, t, _add_train_arguments)  # they import torch
    t.set_defaults(func=cmd_train)
    t.error = _one_line_error(t)  # type: ignore[method-assign]

    a = sub.add_parser("actions", help="list the actions a checkpoint knows")
    a.add_argument("--checkpoint", default="default")
    a.add_argument("--persons", type=int, default=1, help="which default model (with 'default')")
    a.set_defaults(func=cmd_actions)

    add_convert_subcommand(sub)
    add_evaluation_subcommands(sub)
    add_prepare_subcommand(sub)


def _add_train_arguments(t: argparse.ArgumentParser) -> None:
    from core.hardware import PRECISIONS
    from core.models.kernels import KERNELS
    from core.models.kinds import KINDS

    t.add_argument("--model", choices=tuple(KINDS), default=None,
                   help="model kind (default actformer; --resume keeps the run's own)")  # fmt: skip
    t.add_argument("--data", default="synthetic", help="'synthetic' or a prepared dataset")
    t.add_argument("--persons", type=int, default=1)
    t.add_argument("--out", required=True, help="run folder (checkpoints, metrics.jsonl)")
    t.add_argument("--resume", action="store_true", help="continue from the run folder")
    t.add_argument("--init-generator", default=None, metavar="MODEL",
                   help="start the generator from this model's weights (same kind, config and "
                   "classes; the persons may differ: docs/training.md); not with --resume")  # fmt: skip
    t.add_argument("--iterations", type=int, default=None,
                   help="default: the model's published budget, else 20000; --resume keeps "
                   "the run's own unless given")  # fmt: skip
    t.add_argument("--batch-size", type=int, default=None,
                   help="default: the model's published one (actformer, csgn 64; "
                   "action2motion 128; actor 20)")  # fmt: skip
    t.add_argument("--lr", type=float, default=None,
                   help="Adam learning rate (default: the model's published one); betas are "
                   "(0, 0.999) for GAN kinds, (0.9, 0.999) for VAE kinds")  # fmt: skip
    t.add_argument("--d-lr", type=float, default=None, metavar="LR",
                   help="the discriminator's own Adam rate (default: --lr; two time-scale "
                   "updates); --resume keeps the run's own unless given")  # fmt: skip
    t.add_argument("--d-warmup", type=int, default=None, metavar="N",
                   help="the first N iterations train the discriminator only (default 0; for a "
                   "fresh discriminator facing an --init-generator model); --resume keeps the "
                   "run's own")  # fmt: skip
    t.add_argument("--g-lr-warmup", type=int, default=None, metavar="N",
                   help="the generator's learning rate rises linearly from 0 to --lr over its "
                   "first N steps, after --d-warmup (default 0: off; for an --init-generator "
                   "model); --resume keeps the run's own")  # fmt: skip
    t.add_argument("--seed", type=seed_argument, default=None,
                   help="0..2^31-1 (default 0); --resume keeps the run's own")  # fmt: skip
    t.add_argument("--checkpoint-every", type=int, default=None,
                   help="default 500; --resume keeps the run's own unless given")  # fmt: skip
    t.add_argument("--log-every", type=int, default=None,
                   help="default 10; --resume keeps the run's own unless given")  # fmt: skip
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
                         help="weight average of G for sampling, e.g. 0.999 (default 0: off); "
                         "--resume keeps the run's own")  # fmt: skip
    quality.add_argument("--eval-every", type=int, default=None, metavar="N",
                         help=f"score the sampling weights every N iterations on a validation "
                         f"split (default {DEFAULT_EVAL_EVERY} where a recogniser fits the data, "
                         "else off; 0: off); --resume keeps the run's own unless given")  # fmt: skip
    quality.add_argument("--eval-per-class", type=int, default=None, metavar="K",
                         help="generated samples per class for each score (fixed latents; "
                         "default 20); --resume keeps the run's own unless given")  # fmt: skip
    quality.add_argument("--eval-raw", action="store_true",
                         help="with a weight average, also score the raw weights (raw_val_*); "
                         "--keep-best then keeps whichever set scores better")  # fmt: skip
    quality.add_argument("--keep-best", choices=KEEP_BEST, default=None,
                         help="keep the best-scoring weights in best/model.safetensors (fid_a: "
                         "several persons); --resume keeps the run's own unless given")  # fmt: skip
    quality.add_argument("--keep-best-min-accuracy", type=float, default=None, metavar="A",
                         help="with --keep-best: pass over weights whose validation Accuracy "
                         "is below A (a fraction, e.g. 0.9) while any has reached it "
                         "(default 0); --resume keeps the run's own unless given")  # fmt: skip
    quality.add_argument("--keep-best-min-class-accuracy", type=float, default=None, metavar="A",
                         help="with --keep-best: pass over weights whose worst class's "
                         "validation Accuracy is below A (e.g. 0.7) while any has reached it "
                         "(default 0); --resume keeps the run's own unless given")  # fmt: skip
    quality.add_argument("--keep-best-diversity-within", type=float, default=None, metavar="F",
                         help="with --keep-best: pass over weights whose validation Diversity "
                         "is more than F (a fraction, e.g. 0.15) from the real one while any "
                         "is within it (default 0: no band); --resume keeps the run's own "
                         "unless given")  # fmt: skip
    quality.add_argument("--recognizer", default="default",
                         help="recogniser for the scores: 'default' or a file")  # fmt: skip
    quality.add_argument("--validation", default="auto", metavar="SPEC",
                         help="validation split: 'auto' (synthetic: data seed 2; a cache: its "
                         "'val' split) or a --data spec")  # fmt: skip
    quality.add_argument("--single-person-recognizer", default="default", metavar="FILE",
                         help="several persons: the one-person recogniser of the validation "
                         "FID^a: 'default' (the embedded one where it fits the skeleton), "
                         "'none' or a file")  # fmt: skip
    _add_model_flags(t)


def _one_line_error(parser: argparse.ArgumentParser):
    """``parser.error`` as one line on stderr, exit status 2 (no usage block)."""

    def error(message: str):
        print(f"{parser.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(USAGE_ERROR)

    return error


def run_subcommand(args: argparse.Namespace) -> int:
    try:
        code = args.func(args)
        sys.stdout.flush()  # where buffered output meets a reader that has left
        return code
    except BrokenPipeError:  # the reader of the output left early (`... | head`): no message
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nor at exit
        return 1
    except (UsageError, ValueError, OSError) as exc:  # CheckpointError, MotionFileError...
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
    check_model_spec(args.checkpoint, args.persons)
    from core.prior import LengthScaleSpectrum
    from core.sampling import MotionSampler, SampleRequest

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
    check_model_spec(args.checkpoint, args.persons)
    from core.sampling import MotionSampler

    sampler = MotionSampler.from_spec(args.checkpoint, args.persons)
    for i, name in enumerate(sampler.class_names):
        print(f"{i}\t{name}")
    return 0


def _run_info(out: Path) -> dict:
    """``out/run.json`` of an existing run, or ``{}`` when there is none (older runs)."""
    path = out / "run.json"
    if not path.exists():
        return {}
    from core.schema import read_json_file

    info = read_json_file(path, UsageError, what="run description")
    if not isinstance(info, dict):
        raise UsageError(f"{path}: expected a JSON object, got {type(info).__name__}")
    return info


def _validation_text(v: dict) -> str:
    """One validation row (`Trainer.validate`) as the training log prints it."""
    return (
        f"validation accuracy {100 * v['val_accuracy']:.1f} %, FID_w {v['val_fid_w']:.3f}, "
        f"FID_m {v['val_fid_m']:.3f}"
        + (f", FID^a {v['val_fid_a']:.3f}" if "val_fid_a" in v else "")
        + (
            f", closest pair ×{v['val_closest_pair_ratio']:.2f} of real"
            if "val_closest_pair_ratio" in v
            else ""
        )
        + (
            f", Diversity ×{v['val_diversity_ratio']:.2f} of real"
            if "val_diversity_ratio" in v
            else ""
        )
        + (
            f", worst class {v['val_worst_class']} {100 * v['val_worst_class_accuracy']:.1f} %"
            if "val_worst_class" in v
            else ""
        )
        + f" ({v['eval_seconds']:.1f} s)"
    )


@contextlib.contextmanager
def _stop_on_signals(trainer, distributed: bool):
    """While training, SIGINT and SIGTERM ask ``trainer`` to stop after its current
    iteration (`Trainer.steps` then saves a resumable state); a second signal acts as
    usual. Yields the list that receives the signal's number. Off under torchrun, where
    the ranks must stop at the same iteration."""
    caught: list[int] = []
    if distributed or threading.current_thread() is not threading.main_thread():
        yield caught
        return

    def stop(signum, _frame):
        caught.append(signum)
        signal.signal(signum, previous[signum])
        trainer.request_stop()

    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield caught
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def _training_config(args: argparse.Namespace, kind, saved: dict, training_fields: dict, out: Path):
    """The `TrainingConfig` of this run: each setting as given on the command line, else the
    resumed run's own (``saved``), else the model kind's published default."""
    from core.training import KEEP_BEST_FILTERS, TrainingConfig

    def own(given, field: str, default):
        """A flag given on the command line, else the resumed run's own, else `default`."""
        return given if given is not None else saved.get(field, default)

    for flag, use in (("--bf16", "--precision bf16"), ("--compile", "--kernels fast")):
        if getattr(args, flag[2:]):
            print(f"warning: {flag} is deprecated, use {use}", file=sys.stderr)
    eval_every = own(args.eval_every, "eval_every", DEFAULT_EVAL_EVERY)
    keep_best = own(args.keep_best, "keep_best", None) if eval_every else args.keep_best
    if keep_best and not eval_every:
        raise UsageError("--keep-best needs --eval-every > 0")
    filters = {}  # keep-best's accuracy floors and diversity band: fractions, with keep-best
    for field in KEEP_BEST_FILTERS:
        flag, given = "--" + field.replace("_", "-"), getattr(args, field)
        value = own(given, field, 0.0)
        if given is not None and not 0.0 <= value <= 1.0:
            raise UsageError(f"{flag} {value}: a fraction in [0, 1]")
        if given and not keep_best:
            raise UsageError(f"{flag} needs --keep-best")
        filters[field] = value if keep_best else 0.0
    if args.seed is not None and args.seed != saved.get("seed", args.seed):
        raise UsageError(f"--seed {args.seed}: the run in {out} has --seed {saved['seed']}")
    filter_norm = training_fields.get("d_filter_norm") or saved.get("d_filter_norm")
    published = kind.training
    ablations = {
        name: training_fields.get(name, saved.get(name, TRAINING_DEFAULTS.get(name)))
        for name in ABLATION_FIELDS
    }
    return TrainingConfig.for_model(
        kind.name,
        iterations=own(args.iterations, "iterations", published.get("iterations", 20000)),
        batch_size=own(args.batch_size, "batch_size", published["batch_size"]),
        lr=own(args.lr, "lr", published["lr"]),
        d_lr=own(args.d_lr, "d_lr", None),
        seed=own(args.seed, "seed", 0),
        checkpoint_every=own(args.checkpoint_every, "checkpoint_every", 500),
        log_every=own(args.log_every, "log_every", 10),
        sqrt_class_sampling=args.sqrt_class_sampling or saved.get("sqrt_class_sampling", False),
        permute_persons=not args.no_person_permutation and saved.get("permute_persons", True),
        precision=args.precision or ("bf16" if args.bf16 else saved.get("precision", "auto")),
        kernels=args.kernels or ("fast" if args.compile else saved.get("kernels", "fast")),
        ema_decay=own(args.ema_decay, "ema_decay", DEFAULT_EMA_DECAY),
        eval_every=eval_every,
        eval_per_class=own(args.eval_per_class, "eval_per_class", 20),
        eval_raw=args.eval_raw or saved.get("eval_raw", False),
        keep_best=keep_best,
        **filters,
        d_warmup=own(args.d_warmup, "d_warmup", 0),
        g_lr_warmup=own(args.g_lr_warmup, "g_lr_warmup", 0),
        init_generator=saved.get("init_generator"),  # a resumed run's, for the record
        init_generator_sha256=saved.get("init_generator_sha256"),
        device=args.device,
        **ablations,
        **({"d_filter_norm": filter_norm} if filter_norm else {}),
    )


def _model_config(args: argparse.Namespace, kind, info: dict, dataset, model_fields: dict,
                  out: Path):  # fmt: skip
    """The model's config: a resumed run's own with the model flags applied, else the kind's
    config for ``dataset`` with them."""
    if info.get(kind.config_key) is not None:
        try:
            model_config = kind.config_from_dict(info[kind.config_key])
        except (TypeError, ValueError) as exc:
            raise UsageError(f"{out / 'run.json'}: {kind.config_key}: {exc}") from None
        return replace(model_config, **model_fields)
    try:
        return kind.config_for(dataset, **model_fields)
    except ValueError as exc:
        if model_fields.get("tokens") != "graphconv":
            raise
        raise UsageError(f"--generator-tokens graphconv with --data {args.data}: {exc}") from None


def _in_training_validation(args: argparse.Namespace, dataset, config):
    """The validation set that scores the run every ``config.eval_every`` iterations, and
    the config, with the scoring turned off where no recogniser fits and none was asked for."""
    from core.checkpoint import CheckpointError

    validation = None
    if config.eval_every:
        from core.validation import ValidationError, validation_for

        asked = (  # asked for: a recogniser or split that cannot score is an error
            args.eval_every is not None
            or args.keep_best is not None
            or args.recognizer != "default"
            or args.single_person_recognizer != "default"
        )
        try:
            validation = validation_for(args.data, dataset, args.recognizer, args.validation,
                                        args.single_person_recognizer)  # fmt: skip
        except (ValidationError, CheckpointError) as exc:
            if asked:
                raise UsageError(f"--eval-every: {exc}") from None
            print(f"note: in-training evaluation is off: {exc}", file=sys.stderr)
            config = config.without_scoring()
    if config.keep_best == "fid_a" and (validation is None or not validation.single_person):
        raise UsageError(
            "--keep-best fid_a: FID^a needs several persons; this run has one"
            if dataset.persons == 1
            else f"--keep-best fid_a: no one-person recogniser of skeleton "
            f"{dataset.skeleton.name} for FID^a (--single-person-recognizer "
            f"{args.single_person_recognizer})"
        )
    return validation, config


def _start(trainer, args: argparse.Namespace) -> None:
    """Report the trainer's kernels and precision, then resume the run or warm-start it."""
    from core.checkpoint import CheckpointError

    if trainer.rank == 0:
        print(f"model {trainer.kind.name}, kernels {trainer.config.kernels}, "
              f"{trainer.precision.describe()}", file=sys.stderr)  # fmt: skip
        if trainer.precision.warning:
            print(f"warning: {trainer.precision.warning}", file=sys.stderr)
    if args.resume:
        trainer.resume()
    elif args.init_generator:
        try:
            row = trainer.start_from(args.init_generator)
        except CheckpointError as exc:
            raise UsageError(f"--init-generator: {exc}") from None
        if row is not None and trainer.rank == 0:
            print(f"iteration 0 (from {args.init_generator}): {_validation_text(row)}",
                  file=sys.stderr)  # fmt: skip


def _train_with_progress(trainer, out: Path, distributed: bool) -> int:
    """Train to the config's iterations with a progress bar; the exit status (128 + the
    signal's number when a signal stopped it)."""
    from tqdm import tqdm

    show = trainer.rank == 0
    bar = tqdm(total=trainer.config.iterations, initial=trainer.iteration, disable=not show,
               unit="it", dynamic_ncols=True)  # fmt: skip
    last = trainer.iteration
    with _stop_on_signals(trainer, distributed) as caught:
        for event in trainer.steps():
            bar.update(event.iteration - last)
            last = event.iteration
            if event.terms is not None:
                bar.set_postfix({k: f"{v:.3f}" for k, v in event.terms.items()})
            else:
                bar.set_postfix(d=f"{event.d_loss:.3f}", g=f"{event.g_loss:.3f}",
                                real=f"{event.d_real:.2f}", fake=f"{event.d_fake:.2f}")  # fmt: skip
            if event.validation is not None and show:
                bar.write(f"iteration {event.iteration}: {_validation_text(event.validation)}")
    bar.update(trainer.iteration - last)
    bar.close()
    if caught:
        name = signal.Signals(caught[0]).name
        print(f"stopped by {name} at iteration {trainer.iteration}: the training state is "
              f"saved in {out}; --resume continues", file=sys.stderr)  # fmt: skip
        return 128 + caught[0]
    if show:
        print(f"trained to iteration {trainer.iteration}; model in {out / 'model.safetensors'}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    import torch
    import torch.distributed as dist

    from core.data.dataset import load_dataset
    from core.models.kinds import DEFAULT_KIND, get_kind
    from core.training import TRAINING_STATE, Trainer, saved_training_settings

    if args.threads:
        torch.set_num_threads(args.threads)
    out = Path(args.out)
    state = out / TRAINING_STATE
    if args.resume and not state.exists():
        raise UsageError(f"--resume: {state} not found")
    if not args.resume and state.exists():
        raise UsageError(f"{out} already holds a run; pass --resume to continue it")
    if args.resume and args.init_generator:
        raise UsageError(
            "--init-generator starts a run; --resume continues one with its own weights"
        )
    info = _run_info(out) if args.resume else {}
    kind_name = info.get("model", DEFAULT_KIND) if info else (args.model or DEFAULT_KIND)
    if args.model and args.model != kind_name:
        raise UsageError(f"--model {args.model}: the run in {out} trains --model {kind_name}")
    kind = get_kind(kind_name)
    gan_settings = {"--d-warmup": args.d_warmup, "--g-lr-warmup": args.g_lr_warmup,
                    "--d-lr": args.d_lr}  # fmt: skip
    for flag, value in gan_settings.items():
        if value and kind.family != "gan":
            raise UsageError(f"{flag}: model {kind.name} has no discriminator")
    for flag in ("--d-warmup", "--g-lr-warmup"):  # counts of iterations
        value = gan_settings[flag]
        if value is not None and value < 0:
            raise UsageError(f"{flag}: expected a number of iterations ≥ 0, got {value}")
    if args.d_lr is not None and not args.d_lr > 0:
        raise UsageError(f"--d-lr: expected a rate > 0, got {args.d_lr:g}")
    model_fields, training_fields = model_flags_given(args, kind.name)
    # a resumed run's pooling stands unless given again
    pooling = info.get("training", {}).get("discriminator_pooling") if info else None
    check_ablation_flags(
        model_fields,
        {**({"discriminator_pooling": pooling} if pooling else {}), **training_fields},
        _run_persons(info, args.persons),
    )
    distributed = int(os.environ.get("WORLD_SIZE", "1")) > 1
    if distributed:
        backend = "nccl" if torch.cuda.is_available() and args.device != "cpu" else "gloo"
        dist.init_process_group(backend)
        if backend == "nccl":
            torch.cuda.set_device(int(os.environ.get("LOCAL_RANK", "0")))
    try:
        dataset = load_dataset(args.data, args.persons, seed=0)
        saved = saved_training_settings(info) if info else {}  # the run's own choices
        config = _training_config(args, kind, saved, training_fields, out)
        model_config = _model_config(args, kind, info, dataset, model_fields, out)
        validation, config = _in_training_validation(args, dataset, config)
        trainer = Trainer(
            dataset, out, config, model_config, validation=validation, model=kind.name
        )
        _start(trainer, args)
        return _train_with_progress(trainer, out, distributed)
    finally:
        if distributed:
            dist.destroy_process_group()
