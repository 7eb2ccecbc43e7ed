"""Training of every model kind (`core.models.kinds`): the conditional GAN of ActFormer
(paper §3.3, Appendix B) and CSGN, and the VAE baselines (Action2Motion, ACTOR).

`Trainer.steps()` is an iterator of `Progress` events: the command line prints them with tqdm,
the app plots them, and stopping is simply ceasing to iterate (then `save()`), or calling
`request_stop()`. Under ``torchrun`` the same loop runs with DistributedDataParallel: every
rank draws the same global batch from the same random state and trains on its slice, so the
result matches a single process at the same global batch.

One GAN iteration = ``d_steps`` discriminator updates (fresh real windows and fresh noise
each) then one generator update. The fake batches of the discriminator steps come from a
single generator pass, which is the same computation since G does not change between them.
One VAE iteration = one Adam step on the model's ``training_loss`` over a real batch, its
reparametrisation noise drawn from the run's own checkpointed generator.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Literal

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch.nn.parallel import DistributedDataParallel

from core import schema
from core.atomic import remove_stale_temporaries, write_text_atomic
from core.checkpoint import (
    CheckpointError,
    flatten_state,
    load_training_state,
    one_line,
    save_model,
    save_tensors,
)
from core.data.dataset import MotionDataset
from core.data.windows import WindowSampler
from core.ema import WeightAverage, power_iteration, refresh_spectral_norms
from core.hardware import PRECISIONS, PrecisionChoice, resolve_precision
from core.models.discriminator import POOLINGS
from core.models.generator import GeneratorConfig
from core.models.kernels import (
    build_discriminator,
    build_generator,
    check_kernels,
    compiled_for_training,
    use_kernels,
)
from core.models.kinds import DEFAULT_KIND, Body, get_kind, kind_of_config, representation_of
from core.run_folder import TRAINING_STATE
from core.validation import ValidationScorer, ValidationScores, ValidationSet, check_disjoint
from core.warm_start import initial_weights

LossKind = Literal["hinge", "wgan-gp"]
BEST = "best"  # the run folder's sub-folder for the best-scoring sampling weights
KEEP_BEST = ("fid_w", "accuracy", "fid_a")  # fid_a: several persons only
# keep-best's filters, fractions in [0, 1] (0: off): TrainingConfig's fields of these names
KEEP_BEST_FILTERS = (
    "keep_best_min_accuracy",
    "keep_best_min_class_accuracy",
    "keep_best_diversity_within",
)
TWO_VIEW_LOSSES = ("joint", "separate")
# keep-best passes over weights whose closest two persons are this much closer than the
# validation split's (median ratio; near 0: one person drawn twice, which recogniser scores
# do not see) while any score has kept them apart
MIN_CLOSEST_PAIR_RATIO = 0.5


# What `Trainer.resume` reads besides the training state: ``best/best.json`` and the
# ``iteration`` of each ``metrics.jsonl`` line.
_SCORE = schema.Number(finite=False)
_KEPT_SCORES = schema.Object({
    "val_accuracy": schema.Field(_SCORE),
    "val_fid_w": schema.Field(_SCORE),
    "val_fid_a": schema.Field(_SCORE, required=False),
})  # fmt: skip
BEST_SPEC = schema.Object({
    "keep_best": schema.Field(schema.Str(32)),
    "scores": schema.Field(_KEPT_SCORES),
    "kept": schema.Field(_KEPT_SCORES, required=False),  # the scores of the weights kept
})  # fmt: skip
LOG_LINE_SPEC = schema.Object({"iteration": schema.Field(schema.Int(0, 1 << 62))})


class TrainingDiverged(RuntimeError):
    """A loss became NaN or infinite; the last good checkpoint is kept."""


@dataclass
class TrainingConfig:
    iterations: int = 20000
    batch_size: int = 64
    d_steps: int = 4
    # the first d_warmup iterations train D only (G, its optimiser and average unchanged):
    # a fresh D first learns to tell a trained G's samples (start_from) from real ones
    d_warmup: int = 0
    # G's learning rate rises linearly from 0 to lr over its first g_lr_warmup steps (after
    # d_warmup): a trained G (start_from) meets a fresh D and a fresh Adam state gently
    g_lr_warmup: int = 0
    lr: float = 2e-4
    # the discriminator's own Adam rate (None: lr), for two time-scale updates
    d_lr: float | None = None
    betas: tuple[float, float] = (0.0, 0.999)
    loss: LossKind = "hinge"  # the authors' code; "wgan-gp" is the paper's text
    gp_weight: float = 10.0
    seed: int = 0
    checkpoint_every: int = 500
    log_every: int = 10
    sqrt_class_sampling: bool = False
    permute_persons: bool = True
    # "fp32", "bf16" (autocast), or "auto": bf16 where the device runs it natively, else
    # fp32 (core.hardware). The front-ends default to "auto", this class to the portable fp32
    precision: str = "fp32"
    device: str = "auto"
    prior: str = "gp"  # or "gaussian" (ablation)
    single_length_scale: float | None = None  # one length-scale for all channels (ablation)
    # spectral norm of D's per-joint filters: "per-joint" or "stack" (docs/training.md)
    d_filter_norm: str = "per-joint"
    # D sees the persons concatenated ("concat"), or each alone, pooled: "avg", "max",
    # "attention" (the permutation-invariant ablations of Table 4; DiscriminatorConfig)
    discriminator_pooling: str = "concat"
    # with a two-view D ("concat+…"): one hinge on the summed score ("joint") or one per
    # network, the losses summed ("separate", as multi-discriminator GANs train theirs)
    two_view_loss: str = "joint"
    # "reference": the model files' standard operations; "fast": core.models.kernels, with
    # the generator compiled (about a minute at the first iteration). The same computation;
    # the front-ends default to "fast"
    kernels: str = "reference"
    # weight average of G for sampling (core.ema): 0 turns it off; the front-ends choose
    ema_decay: float = 0.0
    ema_warmup: int = 10
    # score the sampling weights every eval_every iterations on a validation split (0: off)
    eval_every: int = 0
    eval_per_class: int = 20
    eval_raw: bool = False  # with a weight average, also score the raw weights (twice the cost)
    keep_best: str | None = None  # "fid_w", "accuracy" or "fid_a": keep best/model.safetensors
    # keep-best passes over weights whose validation Accuracy is below this fraction while
    # any score has reached it (0: no floor); the acceptance bars ask for both Accuracy and FID
    keep_best_min_accuracy: float = 0.0
    # likewise for weights whose worst class's validation Accuracy is below this fraction (0:
    # no floor); the bars ask for every class at 70 % or more
    keep_best_min_class_accuracy: float = 0.0
    # likewise for weights whose validation diversity ratio (generated over real) is more than
    # this fraction away from 1 (0: no band); the bars ask for Diversity within 15 % of real
    keep_best_diversity_within: float = 0.0
    # the model file G started from (`start_from`; None: random init) and its weights' sha256
    init_generator: str | None = None
    init_generator_sha256: str | None = None

    def __post_init__(self) -> None:
        self.betas = tuple(float(b) for b in self.betas)  # YAML/JSON ints break Adam
        if self.loss not in ("hinge", "wgan-gp"):
            raise ValueError(f"loss must be 'hinge' or 'wgan-gp', got {self.loss!r}")
        if self.batch_size < 1 or self.d_steps < 1 or self.iterations < 0 or self.d_warmup < 0:
            raise ValueError("batch_size and d_steps must be ≥ 1, iterations and d_warmup ≥ 0")
        if self.d_lr is not None and not self.d_lr > 0:
            raise ValueError(f"d_lr must be > 0, got {self.d_lr}")
        if self.g_lr_warmup < 0:
            raise ValueError(f"g_lr_warmup must be ≥ 0, got {self.g_lr_warmup}")
        if self.precision not in PRECISIONS:
            raise ValueError(
                f"precision must be one of {', '.join(PRECISIONS)}, got {self.precision!r}"
            )
        check_kernels(self.kernels)
        if not 0.0 <= self.ema_decay < 1.0 or self.ema_warmup < 1:
            raise ValueError(
                f"ema_decay must be in [0, 1) and ema_warmup ≥ 1, got {self.ema_decay}, "
                f"{self.ema_warmup}"
            )
        if self.eval_every < 0 or self.eval_per_class < 2:
            raise ValueError("eval_every must be ≥ 0 and eval_per_class ≥ 2")
        if self.keep_best not in (None, *KEEP_BEST):
            raise ValueError(
                f"keep_best must be one of {', '.join(KEEP_BEST)}, got {self.keep_best!r}"
            )
        if self.keep_best and not self.eval_every:
            raise ValueError("keep_best needs eval_every > 0 (the scores it keeps the best of)")
        for name in KEEP_BEST_FILTERS:
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")
            if value and not self.keep_best:
                raise ValueError(f"{name} needs keep_best (the scores it filters)")
        if self.d_filter_norm not in ("per-joint", "stack"):
            raise ValueError(
                f"d_filter_norm must be 'per-joint' or 'stack', got {self.d_filter_norm!r}"
            )
        if self.discriminator_pooling not in POOLINGS:
            raise ValueError(
                f"discriminator_pooling must be one of {', '.join(POOLINGS)}, got "
                f"{self.discriminator_pooling!r}"
            )
        if self.two_view_loss not in TWO_VIEW_LOSSES:
            raise ValueError(
                f"two_view_loss must be one of {', '.join(TWO_VIEW_LOSSES)}, got "
                f"{self.two_view_loss!r}"
            )
        if self.two_view_loss != "joint" and "+" not in self.discriminator_pooling:
            raise ValueError(
                f"two_view_loss {self.two_view_loss} needs a two-view discriminator "
                f"(discriminator_pooling concat+…), not {self.discriminator_pooling}"
            )

    @classmethod
    def for_model(cls, model: str, **fields) -> TrainingConfig:
        """The model kind's published settings (lr, betas, batch size...), then ``fields``."""
        return cls(**{**get_kind(model).training, **fields})

    @property
    def discriminator_lr(self) -> float:
        return self.lr if self.d_lr is None else self.d_lr

    def without_scoring(self) -> TrainingConfig:
        """This config with the in-training scores off, and with them what depends on them
        (keep-best and its filters)."""
        return replace(self, eval_every=0, keep_best=None, **dict.fromkeys(KEEP_BEST_FILTERS, 0.0))


# Runs saved before `d_filter_norm` existed trained their discriminator with this one.
LEGACY_FILTER_NORM = "stack"


# Runs saved before `kernels` existed trained on what is now the fast set.
LEGACY_KERNELS = "fast"


def saved_training_settings(run_info: dict) -> dict:
    """The `TrainingConfig` fields a run folder's ``run.json`` records (unknown keys
    dropped). Older runs: no filter norm → `LEGACY_FILTER_NORM`; ``"bf16": true/false`` →
    ``precision`` ``"bf16"``/``"fp32"``; no kernels → `LEGACY_KERNELS`."""
    training = run_info.get("training", {})
    fields = {k: v for k, v in training.items() if k in TrainingConfig.__dataclass_fields__}
    fields.setdefault("d_filter_norm", LEGACY_FILTER_NORM)
    if "precision" not in fields and "bf16" in training:
        fields["precision"] = "bf16" if training["bf16"] else "fp32"
    if training:
        fields.setdefault("kernels", LEGACY_KERNELS)
    return fields


@dataclass
class Progress:
    """One logged iteration. ``d_real``/``d_fake`` are mean discriminator scores. VAE runs
    have no discriminator: ``g_loss`` is their total loss, the D fields are 0.0, and
    ``terms`` holds the loss terms (``loss``, ``kl``, the reconstructions)."""

    iteration: int
    total: int
    d_loss: float
    g_loss: float
    d_real: float
    d_fake: float
    seconds: float
    checkpointed: bool = False
    # the validation row of this iteration (`Trainer.validate`), when one was scored
    validation: dict | None = None
    terms: dict | None = None  # a VAE's loss terms

    def to_dict(self) -> dict:
        """The step's line of ``metrics.jsonl`` (validation rows are lines of their own)."""
        d = asdict(self)
        d.pop("validation")
        if d["terms"] is None:
            d.pop("terms")
        return d


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def discriminator_loss(kind: LossKind, real: torch.Tensor, fake: torch.Tensor) -> torch.Tensor:
    """The D loss of ``(N,)`` scores, or of ``(N, K)`` per-network ones: each column its
    own loss, summed (the Wasserstein loss is linear: the same as on the summed score)."""
    if real.dim() == 2:
        columns = zip(real.unbind(-1), fake.unbind(-1), strict=True)
        return sum(_loss_of_scores(kind, r, f) for r, f in columns)
    return _loss_of_scores(kind, real, fake)


def _loss_of_scores(kind: LossKind, real: torch.Tensor, fake: torch.Tensor) -> torch.Tensor:
    if kind == "hinge":
        return F.relu(1 - real).mean() + F.relu(1 + fake).mean()
    return fake.mean() - real.mean()


def _distributed() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


@dataclass
class RunInfo:
    """What a run folder says about its data and model (written to ``run.json``).

    ``model`` names the kind; its config is under the kind's key (`ModelKind.config_key`):
    ``generator`` for ActFormer, ``model_config`` for the others. VAE kinds have no
    ``discriminator``. `to_dict` leaves the absent ones out.
    """

    dataset: str
    persons: int
    class_names: list[str]
    skeleton: dict
    fps: float
    bone_lengths: list[float]
    generator: dict | None
    discriminator: dict | None
    training: dict
    extra: dict = field(default_factory=dict)
    model: str = DEFAULT_KIND
    model_config: dict | None = None

    def to_dict(self) -> dict:
        return {k: v for k, v in asdict(self).items() if v is not None}


class Trainer:
    """Owns the model (``generator``), D for GAN kinds, the optimisers, the noise, the
    window sampler and the run folder."""

    def __init__(
        self,
        dataset: MotionDataset,
        out_dir: str | os.PathLike,
        config: TrainingConfig,
        generator_config=None,
        discriminator_widths: tuple[int, ...] | None = None,
        validation: ValidationSet | None = None,
        model: str | None = None,
    ) -> None:
        """``model``: the kind (`core.models.kinds`); None: the kind of ``generator_config``,
        else ActFormer. ``generator_config``: that kind's config (None: its defaults for
        ``dataset``). ``validation``: the recognisers and validation split that `validate`
        scores the sampling weights with, every ``config.eval_every`` iterations."""
        if model is None:
            model = DEFAULT_KIND if generator_config is None else kind_of_config(generator_config)
        self.kind = get_kind(model)
        self.dataset, self.config = dataset, config
        self.out_dir = Path(out_dir)
        self.rank, self.world = _distributed()
        self.device = resolve_device(config.device)
        if config.batch_size % self.world:
            raise ValueError(
                f"batch size {config.batch_size} is not divisible by {self.world} processes"
            )
        torch.manual_seed(config.seed)  # model init and spectral-norm vectors
        self.g_config = generator_config or self.kind.config_for(dataset)
        self.kind.check_config(self.g_config)
        self._check_compatible()
        self.body = Body.of(
            dataset.skeleton, dataset.bone_lengths, dataset.metadata.get("rest_joints")
        )
        gan = self.kind.family == "gan"
        for name in ("d_warmup", "g_lr_warmup", "d_lr"):  # a GAN's settings
            if getattr(config, name) and not gan:
                raise ValueError(f"{name}: model {self.kind.name} has no discriminator")
        self.d_config = None
        if gan:
            self.d_config = self.kind.discriminator_config(
                self.g_config,
                dataset.metadata.get("graph_edges", dataset.skeleton.bones),
                filter_norm=config.d_filter_norm,
                pooling=config.discriminator_pooling,
                **({"widths": discriminator_widths} if discriminator_widths else {}),
            )
        self.precision: PrecisionChoice = resolve_precision(config.precision, self.device)
        if isinstance(self.g_config, GeneratorConfig):
            self.generator = build_generator(self.g_config, config.kernels)
        else:  # the kernel sets cover ActFormer's and D's layers only
            self.generator = use_kernels(self.kind.build(self.g_config, self.body), "reference")
        self.generator = self.generator.to(self.device)
        # the fused kernel is the same update as the default loop, several times faster
        fused = self.device.type in ("cpu", "cuda")
        self.g_opt = torch.optim.Adam(
            self.generator.parameters(), config.lr, config.betas, fused=fused
        )
        self.discriminator = self.d_opt = None
        if gan:
            # the gradient penalty differentiates D's gradients: the fast set keeps what can
            self.discriminator = build_discriminator(
                self.d_config, config.kernels, double_backward=config.loss == "wgan-gp"
            ).to(self.device)
            self.d_opt = torch.optim.Adam(
                self.discriminator.parameters(),
                config.discriminator_lr,
                config.betas,
                fused=fused,
            )
        self.latent_noise = self.kind.noise(
            self.g_config,
            length_scales=config.single_length_scale if self.kind.noise_kind == "gp" else None,
            prior=config.prior,
        )
        self.prior = self.latent_noise.prior  # the GP prior (None for gaussian-noise kinds)
        self.sampler = WindowSampler(
            dataset,
            frames=self.g_config.frames,
            seed=config.seed + 1,
            sqrt_class_sampling=config.sqrt_class_sampling,
            permute_persons=config.permute_persons,
        )
        self.noise = torch.Generator().manual_seed(config.seed + 2)
        # a VAE's reparametrisation noise, drawn where the model runs
        self.vae_noise = torch.Generator(self.device).manual_seed(config.seed + 3)
        self.iteration = 0
        self._stop = False
        self.average = (
            WeightAverage(self.generator, config.ema_decay, config.ema_warmup)
            if config.ema_decay > 0
            else None
        )
        if config.keep_best == "fid_a" and (validation is None or not validation.single_person):
            raise ValueError(
                "keep_best 'fid_a' needs several persons and a single-person recogniser "
                "for the validation scores"
            )
        self.scorer: ValidationScorer | None = None
        if validation is not None and config.eval_every and self.rank == 0:  # rank 0 scores
            check_disjoint(dataset, validation.split)
            self.scorer = ValidationScorer(
                validation.recognizer, validation.split, self.latent_noise, None,
                config.eval_per_class, single_person=validation.single_person,
            )  # fmt: skip
        self.best: dict | None = None  # the best validation row so far (keep_best)
        self.notes: list[str] = []  # what a front-end should tell the user about this run
        # _g_fakes makes the discriminator steps' fakes, _g_train runs the generator step
        self._g_fakes = compiled_for_training(self.generator)
        self._g_train, self._d_train = self._g_fakes, self.discriminator
        if self.world > 1 and gan:
            ids = [self.device.index] if self.device.type == "cuda" else None
            ddp = DistributedDataParallel(self.generator, device_ids=ids)
            self._g_train = compiled_for_training(ddp)
            self._d_train = DistributedDataParallel(self.discriminator, device_ids=ids)
        elif self.world > 1:  # VAE: training_loss is not forward, gradients averaged by hand
            for p in self.generator.parameters():
                dist.broadcast(p.data, 0)

    def _check_compatible(self) -> None:
        ds, g = self.dataset, self.g_config
        if (g.num_classes, g.vertices, g.channels, g.persons) != (
            ds.num_classes, ds.vertices, ds.channels, ds.persons
        ):  # fmt: skip
            raise ValueError(
                f"{self.kind.name} config (classes {g.num_classes}, vertices {g.vertices}, channels "
                f"{g.channels}, persons {g.persons}) does not match dataset {ds.name!r} (classes "
                f"{ds.num_classes}, vertices {ds.vertices}, channels {ds.channels}, persons "
                f"{ds.persons})"
            )
        if representation_of(g) != ds.representation:
            raise ValueError(
                f"{self.kind.name} output {representation_of(g)!r} does not match dataset {ds.name!r}, whose "
                f"clips are in the {ds.representation!r} representation"
            )

    def start_from(self, path: str | os.PathLike) -> dict | None:
        """Before the first iteration: G takes the weights of the model at ``path``
        (`core.warm_start`: same kind, config and classes; the persons may differ, new
        person rows are drawn with the run's seed), the
        weight average restarts from them, and, with in-training evaluation, they are
        scored as iteration 0 (the row is logged, returned, and may become best/)."""
        if self.iteration:
            raise ValueError("start_from: the run has already trained")
        start = initial_weights(
            path, self.kind, self.g_config.to_dict(), list(self.dataset.class_names),
            self.generator.state_dict(), seed=self.config.seed,
        )  # fmt: skip
        self.generator.load_state_dict(start.state)
        if self.average is not None:
            self.average = WeightAverage(
                self.generator, self.config.ema_decay, self.config.ema_warmup
            )
        self.config = replace(
            self.config, init_generator=start.source, init_generator_sha256=start.sha256
        )
        if self.scorer is None:
            return None
        self.out_dir.mkdir(parents=True, exist_ok=True)
        row = self.validate()
        self._log_row(row)
        return row

    # --- one iteration ---------------------------------------------------------------

    def _autocast(self):
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.precision.bf16)

    def _my_slice(self, t: torch.Tensor) -> torch.Tensor:
        b = t.shape[0] // self.world
        return t[self.rank * b : (self.rank + 1) * b].to(self.device)

    def _noise(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        z = self.latent_noise.sample(n, self.noise)
        labels = torch.randint(self.g_config.num_classes, (n,), generator=self.noise)
        return z, labels

    def _gradient_penalty(self, real, fake, labels) -> torch.Tensor:
        # drawn for the global batch so every rank consumes the same random numbers
        alpha = torch.rand(self.config.batch_size, 1, 1, 1, 1, generator=self.noise)
        alpha = self._my_slice(alpha)
        mixed = (alpha * real + (1 - alpha) * fake).requires_grad_(True)
        score = self.discriminator(mixed, labels)
        (grad,) = torch.autograd.grad(score.sum(), mixed, create_graph=True)
        return ((grad.flatten(1).norm(dim=1) - 1) ** 2).mean()

    def _fakes_per_step(self, z: torch.Tensor, labels: torch.Tensor, local: int) -> torch.Tensor:
        """The D steps' fakes ``(d_steps·local, P, T, V, C)`` float32, from the generator as
        it stands: one no-grad pass per step's batch, which keeps the activations in cache
        (a quarter faster than one pass over all of them, ``docs/performance.md``). The first
        pass takes the spectral norms' power-iteration step; the others reuse those vectors,
        so every pass uses the same weights, as one pass would. Everything else stays in
        training mode: CSGN's batch-norm normalises each pass with its batch's statistics,
        as in the generator step (in eval mode, its running statistics gave the
        discriminator fakes unlike those the generator is trained on)."""
        parts = []
        with torch.no_grad(), self._autocast():
            for start in range(0, z.shape[0], local):
                power_iteration(self.generator, start == 0)
                parts.append(self._g_fakes(z[start : start + local], labels[start : start + local]))
        power_iteration(self.generator, True)
        return torch.cat(parts).float()

    def train_iteration(self) -> dict[str, float]:
        """One iteration of the kind's family; the logged values (`Progress` fields, and
        ``terms`` for a VAE)."""
        if self.kind.family == "vae":
            return self._vae_iteration()
        return self._gan_iteration()

    def _vae_iteration(self) -> dict:
        self.generator.train()
        real, labels = self.sampler.sample(self.config.batch_size)
        real, labels = self._my_slice(real), self._my_slice(labels)
        with self._autocast():
            loss, terms = self.generator.training_loss(real, labels, generator=self.vae_noise)
        self.g_opt.zero_grad(set_to_none=True)
        loss.backward()
        if self.world > 1:
            for p in self.generator.parameters():
                if p.grad is not None:
                    dist.all_reduce(p.grad)
                    p.grad /= self.world
        self.g_opt.step()
        if self.average is not None:
            self.average.update(self.generator)
        names = list(terms)
        stats = torch.tensor([terms[k] for k in names], dtype=torch.float64)
        if self.world > 1:
            stats = stats.to(self.device)
            dist.all_reduce(stats)
            stats /= self.world
        terms = dict(zip(names, stats.tolist(), strict=True))
        values = {"d_loss": 0.0, "g_loss": terms["loss"], "d_real": 0.0, "d_fake": 0.0}
        self._check_finite(terms)
        self.iteration += 1
        return {**values, "terms": terms}

    def _check_finite(self, values: dict[str, float]) -> None:
        if not all(math.isfinite(v) for v in values.values()):
            raise TrainingDiverged(
                f"iteration {self.iteration + 1}: loss is not finite ({values}); training stopped, "
                f"the last good checkpoint in {self.out_dir} is kept"
            )

    def _gan_iteration(self) -> dict[str, float]:
        cfg, b = self.config, self.config.batch_size
        self.generator.train()
        self.discriminator.train()
        z, fake_labels = self._noise(cfg.d_steps * b)
        local = b // self.world
        fake_labels = self._my_slice_steps(fake_labels)
        fakes = self._fakes_per_step(self._my_slice_steps(z), fake_labels, local)
        for k in range(cfg.d_steps):
            real, real_labels = self.sampler.sample(b)
            real, real_labels = self._my_slice(real), self._my_slice(real_labels)
            fake = fakes[k * local : (k + 1) * local]
            fl = fake_labels[k * local : (k + 1) * local]
            with self._autocast():
                scores = self._d_train(torch.cat([real, fake]), torch.cat([real_labels, fl]),
                                       per_network=cfg.two_view_loss == "separate")  # fmt: skip
            scores = scores.float()  # (2·local,) or (2·local, 2)
            d_loss = discriminator_loss(cfg.loss, scores[:local], scores[local:])
            if scores.dim() == 2:
                scores = scores.sum(-1)
            d_real, d_fake = scores[:local], scores[local:]
            if cfg.loss == "wgan-gp":
                d_loss = d_loss + cfg.gp_weight * self._gradient_penalty(real, fake, real_labels)
            self.d_opt.zero_grad(set_to_none=True)
            d_loss.backward()
            self.d_opt.step()
        z, labels = self._noise(b)
        z, labels = self._my_slice(z), self._my_slice(labels)
        self.discriminator.requires_grad_(False)
        g_step = self.iteration >= cfg.d_warmup  # during the warm-up G's loss is only logged
        with self._autocast(), torch.set_grad_enabled(g_step):
            g_loss = -self.discriminator(self._g_train(z, labels), labels).float().mean()
        if g_step:
            self.g_opt.zero_grad(set_to_none=True)
            g_loss.backward()
            for group in self.g_opt.param_groups:
                group["lr"] = self._generator_rate(self.iteration)
            self.g_opt.step()
            if self.average is not None:
                self.average.update(self.generator)
        self.discriminator.requires_grad_(True)
        stats = torch.stack([d_loss.detach(), g_loss.detach(), d_real.mean(), d_fake.mean()])
        if self.world > 1:
            dist.all_reduce(stats)
            stats /= self.world
        values = dict(zip(("d_loss", "g_loss", "d_real", "d_fake"), stats.tolist(), strict=True))
        self._check_finite(values)
        self.iteration += 1
        return values

    def _generator_rate(self, iteration: int) -> float:
        """G's Adam rate in iteration ``iteration`` (0-based): ``lr``, ramped linearly over
        G's first ``g_lr_warmup`` steps, which follow the ``d_warmup`` iterations."""
        cfg = self.config
        if not cfg.g_lr_warmup or iteration < cfg.d_warmup:
            return cfg.lr
        return cfg.lr * min(1.0, (iteration - cfg.d_warmup + 1) / cfg.g_lr_warmup)

    def _my_slice_steps(self, t: torch.Tensor) -> torch.Tensor:
        """This rank's share of each of the d_steps global batches, concatenated."""
        if self.world == 1:
            return t.to(self.device)
        steps = t.view(self.config.d_steps, self.config.batch_size, *t.shape[1:])
        return torch.cat([self._my_slice(s) for s in steps])

    # --- the loop --------------------------------------------------------------------

    def request_stop(self) -> None:
        self._stop = True

    def steps(self, on_progress: Callable[[Progress], None] | None = None) -> Iterator[Progress]:
        """Train until ``config.iterations`` (or a stop request), yielding logged iterations.

        A checkpoint is written every ``checkpoint_every`` iterations and at the end (also
        at iteration 0: ``iterations=0`` after `start_from` writes the adapted model).
        """
        cfg = self.config
        self.out_dir.mkdir(parents=True, exist_ok=True)
        if self.rank == 0:
            self._write_run_info()
        while self.iteration < cfg.iterations and not self._stop:
            start = time.perf_counter()
            values = self.train_iteration()
            seconds = time.perf_counter() - start
            checkpointed = self.iteration % cfg.checkpoint_every == 0
            if checkpointed:
                self.save()
            scored = self.scorer is not None and self.iteration % cfg.eval_every == 0
            row = self.validate() if scored and self.rank == 0 else None
            if self.iteration % cfg.log_every == 0 or checkpointed or scored or self.iteration == 1:
                event = Progress(self.iteration, cfg.iterations, seconds=seconds,
                                 checkpointed=checkpointed, validation=row, **values)  # fmt: skip
                if self.rank == 0:
                    self._log(event)
                if on_progress:
                    on_progress(event)
                yield event
        if self.iteration % cfg.checkpoint_every or not (self.out_dir / TRAINING_STATE).exists():
            self.save()

    def run(self) -> int:
        for _ in self.steps():
            pass
        return self.iteration

    # --- persistence -----------------------------------------------------------------

    def run_info(self) -> RunInfo:
        ds = self.dataset
        actformer = self.kind.config_key == "generator"
        return RunInfo(
            dataset=ds.name,
            persons=ds.persons,
            class_names=list(ds.class_names),
            skeleton=ds.skeleton.to_dict(),
            fps=ds.fps,
            bone_lengths=ds.bone_lengths.tolist(),
            generator=self.g_config.to_dict() if actformer else None,
            model_config=None if actformer else self.g_config.to_dict(),
            discriminator=self.d_config.to_dict() if self.d_config is not None else None,
            model=self.kind.name,
            training={**asdict(self.config), "resolved_precision": self.precision.to_dict()},
            # scalar facts (clip name lists and per-clip tensors stay in the dataset)
            extra={
                k: v
                for k, v in ds.metadata.items()
                if isinstance(v, (str, int, float, bool)) or k == "rest_joints"
            },  # the rest pose is what 6D models need to turn rotations into joints
        )

    def _write_run_info(self) -> None:
        path = self.out_dir / "run.json"
        write_text_atomic(path, json.dumps(self.run_info().to_dict(), indent=2) + "\n")

    def _log(self, event: Progress) -> None:
        self._log_row(event.to_dict())
        if event.validation is not None:
            self._log_row(event.validation)

    def _log_row(self, row: dict) -> None:
        with open(self.out_dir / "metrics.jsonl", "a", encoding="utf-8") as f:
            f.write(json.dumps(row) + "\n")

    # --- sampling weights and validation ---------------------------------------------

    def sampling_generator(self) -> torch.nn.Module:
        """The weights samples come from: a copy holding the weight average (its spectral
        norms re-estimated) when there is one, else the generator itself."""
        if self.average is None:
            return self.generator
        with torch.random.fork_rng(devices=[]):  # building it must not move the run's RNG
            copy = self.kind.build(self.g_config, self.body).to(self.device)
        return refresh_spectral_norms(self.average.copy_to(copy))

    def validate(self) -> dict:
        """Score the sampling weights (and, with a weight average and ``eval_raw``, the raw
        ones as ``raw_val_*``) on the validation split; keep the best when asked. The row
        that goes into ``metrics.jsonl``."""
        if self.scorer is None:
            raise ValueError("no validation split and recogniser were given to this trainer")
        start = time.perf_counter()
        sampling = self.sampling_generator()
        scores = self.scorer.score(sampling, self.iteration)
        row = scores.to_dict()
        # (scores, weights, what they are): the candidates for best/
        candidates = [(scores, sampling, "average" if self.average is not None else "raw")]
        if self.average is not None and self.config.eval_raw:
            raw = scores  # before its first update the average is the raw weights
            if self.average.updates:
                raw = self.scorer.score(self.generator, self.iteration)
            row.update({f"raw_{k}": v for k, v in raw.to_dict().items() if k != "iteration"})
            candidates.append((raw, self.generator, "raw"))
        row["eval_seconds"] = round(time.perf_counter() - start, 3)
        if self.config.keep_best:
            better = max(candidates, key=lambda c: self._rank(c[0].to_dict()))  # the first on ties
            if self.best is None or self._rank(better[0].to_dict()) > self._rank(self.best):
                self._save_best(row, *better)
        return row

    def _rank(self, scores: dict) -> tuple[float, ...]:
        """Higher is better, by ``keep_best`` (accuracy: ties broken by the lower FID_w),
        after the persons being apart (`MIN_CLOSEST_PAIR_RATIO`; one person always is), then
        the Accuracy reaching ``keep_best_min_accuracy``, then the worst class's reaching
        ``keep_best_min_class_accuracy``, then the diversity ratio within
        ``keep_best_diversity_within`` of 1 (scores without the worst class or the ratio, from
        older runs, are not known to pass a filter; with a filter off, every score does)."""
        config = self.config
        apart = float(scores.get("val_closest_pair_ratio", 1.0) >= MIN_CLOSEST_PAIR_RATIO)
        accurate = float(scores["val_accuracy"] >= config.keep_best_min_accuracy)
        floor, worst = config.keep_best_min_class_accuracy, scores.get("val_worst_class_accuracy")
        every_class = float(not floor or (worst is not None and worst >= floor))
        band, ratio = config.keep_best_diversity_within, scores.get("val_diversity_ratio")
        varied = float(not band or (ratio is not None and abs(ratio - 1.0) <= band))
        passed = (apart, accurate, every_class, varied)
        if config.keep_best == "accuracy":
            return (*passed, scores["val_accuracy"], -scores["val_fid_w"])
        if config.keep_best == "fid_a":
            return (*passed, -scores["val_fid_a"])
        return (*passed, -scores["val_fid_w"])

    def _save_best(
        self, row: dict, scores: ValidationScores, weights: torch.nn.Module, which: str
    ) -> None:
        """best/: ``weights`` (the sampling weights or, scored with ``eval_raw``, the raw
        ones, whichever scored better) with ``best.json``: the iteration, the whole row,
        and which weights were kept with their scores."""
        folder = self.out_dir / BEST
        folder.mkdir(parents=True, exist_ok=True)
        kept = scores.to_dict()
        info = {**self.run_info().to_dict(), "iteration": self.iteration, "weights": which,
                "scores": row}  # fmt: skip
        save_model(folder / "model", weights, info)
        self.best = kept
        best = {"iteration": self.iteration, "keep_best": self.config.keep_best,
                "min_accuracy": self.config.keep_best_min_accuracy,
                "min_class_accuracy": self.config.keep_best_min_class_accuracy,
                "diversity_within": self.config.keep_best_diversity_within, "weights": which,
                "kept": kept, "scores": row}  # fmt: skip
        write_text_atomic(folder / "best.json", json.dumps(best, indent=2) + "\n")

    def save(self) -> None:
        """Write the training state and the sampling model (rank 0 only), atomically."""
        if self.rank != 0:
            return
        self.out_dir.mkdir(parents=True, exist_ok=True)
        tensors: dict[str, torch.Tensor] = {}
        layout = {}
        parts = {
            "generator": self.generator.state_dict(),
            "g_opt": self.g_opt.state_dict(),
            "sampler": self.sampler.state_dict(),
            "noise": {"state": self.noise.get_state()},
        }
        if self.discriminator is not None:
            parts["discriminator"] = self.discriminator.state_dict()
            parts["d_opt"] = self.d_opt.state_dict()
        else:  # and torch's global generator, which dropout draws from
            parts["vae_noise"] = {"state": self.vae_noise.get_state(), **self._global_rng()}
        if self.average is not None:
            parts["average"] = self.average.state_dict()
        for name, state in parts.items():
            flat, layout[name] = flatten_state(name, state)
            tensors.update(flat)
        meta = {"iteration": self.iteration, "layout": layout, "run": self.run_info().to_dict()}
        save_tensors(self.out_dir / TRAINING_STATE, tensors, meta)
        info = self.run_info().to_dict()
        info["iteration"] = self.iteration
        info["weights"] = "average" if self.average is not None else "raw"
        save_model(self.out_dir / "model", self.sampling_generator(), info)

    def _global_rng(self) -> dict[str, torch.Tensor]:
        states = {"torch": torch.get_rng_state()}
        if self.device.type == "cuda":
            states["device"] = torch.cuda.get_rng_state(self.device)
        return states

    def resume(self) -> None:
        """Continue from ``out_dir/training_state.safetensors`` bit-exactly (temporaries a
        killed write left behind are removed first)."""
        if self.rank == 0:
            for folder in (self.out_dir, self.out_dir / BEST):
                for left in remove_stale_temporaries(folder):
                    print(f"removed {left}, left by an interrupted write")
        path = self.out_dir / TRAINING_STATE
        state, meta = load_training_state(path)
        saved_kind = meta.get("run", {}).get("model", DEFAULT_KIND)
        if saved_kind != self.kind.name:
            raise CheckpointError(
                f"{path}: the run trains model {saved_kind!r}, not {self.kind.name!r}"
            )
        key = self.kind.config_key
        saved_cfg = meta.get("run", {}).get(key)
        try:  # fields added since the run was saved take their defaults
            saved_cfg = self.kind.config_from_dict(saved_cfg).to_dict()
        except (TypeError, ValueError):
            pass  # reported as a difference below
        if saved_cfg != self.g_config.to_dict():
            what = "generator" if key == "generator" else self.kind.name
            raise CheckpointError(
                f"{path}: {what} config differs from this run's ({saved_cfg} vs "
                f"{self.g_config.to_dict()})"
            )
        saved_d = meta.get("run", {}).get("discriminator")
        if saved_d is not None:
            saved_d = {"filter_norm": LEGACY_FILTER_NORM, "pooling": "concat", **saved_d}
        if saved_d is not None and saved_d != self.d_config.to_dict():
            raise CheckpointError(
                f"{path}: discriminator config differs from this run's ({saved_d} vs "
                f"{self.d_config.to_dict()})"
            )
        try:  # parts missing, or not of this run's shapes
            self.generator.load_state_dict(state["generator"])
            self.g_opt.load_state_dict(state["g_opt"])
            if self.discriminator is not None:
                self.discriminator.load_state_dict(state["discriminator"])
                self.d_opt.load_state_dict(state["d_opt"])
            else:
                self.vae_noise.set_state(state["vae_noise"]["state"])
                torch.set_rng_state(state["vae_noise"]["torch"])
                if "device" in state["vae_noise"]:
                    torch.cuda.set_rng_state(state["vae_noise"]["device"], self.device)
            self.sampler.load_state_dict(state["sampler"])
            self.noise.set_state(state["noise"]["state"])
        except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as exc:
            raise CheckpointError(
                f"{path}: the training state does not fit this run ({one_line(exc)})"
            ) from None
        self.iteration = int(meta["iteration"])
        self._apply_learning_rate(path)
        if self.average is not None:
            if "average" in state:
                self.average.load_state_dict(state["average"])
            else:  # a run saved without one: the average starts from the weights as they are
                self.average = WeightAverage(
                    self.generator, self.config.ema_decay, self.config.ema_warmup
                )
        best = self.out_dir / BEST / "best.json"
        if self.config.keep_best and best.is_file():
            kept = schema.check(
                schema.read_json_file(best, CheckpointError, what="best scores", allow_nan=True),
                BEST_SPEC, str(best), CheckpointError,
            )  # fmt: skip
            if kept["keep_best"] == self.config.keep_best:
                self.best = kept.get("kept", kept["scores"])
        self._truncate_log()

    def _apply_learning_rate(self, path: Path) -> None:
        """Loading an optimiser's state brings back the learning rate it was saved with; the
        run's configured one wins (a resumed run may continue at another rate), said once.
        Inside G's rate ramp the rate the last step took is the one expected back."""
        d_rate, step = self.config.discriminator_lr, self.iteration
        rates = (("generator", self.g_opt, self._generator_rate(step - 1),
                  self._generator_rate(step)),
                 ("discriminator", self.d_opt, d_rate, d_rate))  # fmt: skip
        for name, opt, expected, lr in rates:
            if opt is None:
                continue
            saved = {group["lr"] for group in opt.param_groups}
            for group in opt.param_groups:
                group["lr"] = lr
            if saved != {expected} and self.rank == 0:
                before = ", ".join(f"{rate:g}" for rate in sorted(saved))
                print(f"{path}: {name} learning rate {before} → {lr:g} from "
                      f"iteration {self.iteration + 1}")  # fmt: skip

    def _truncate_log(self) -> None:
        """Drop log lines written after the checkpoint being resumed from."""
        log = self.out_dir / "metrics.jsonl"
        if self.rank != 0 or not log.exists():
            return
        text = log.read_text(encoding="utf-8", errors="replace")  # bad bytes: a bad line
        lines = [line for line in text.splitlines() if line.strip()]
        kept = []
        for number, line in enumerate(lines, start=1):
            try:
                row = schema.parse_json(line, f"{log}:{number}", CheckpointError, allow_nan=True)
                iteration = schema.check(row, LOG_LINE_SPEC, "", CheckpointError)["iteration"]
            except CheckpointError:
                if number == len(lines):  # torn by a crash while it was written
                    print(f"{log}:{number}: dropped an incomplete last line")
                    continue
                raise CheckpointError(f"{log}:{number}: not a log line ({line[:60]!r})") from None
            if iteration <= self.iteration:
                kept.append(line)
        write_text_atomic(log, "".join(line + "\n" for line in kept))
