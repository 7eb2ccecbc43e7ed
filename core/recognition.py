"""Training, saving and loading the ST-GCN recogniser used by the evaluation.

Training follows the standard recipe: SGD with Nesterov momentum 0.9, lr 0.1, weight decay
1e-4, the learning rate multiplied by 0.1 once at epoch 10 and once at epoch 50 (a
``MultiStepLR``; it does not compound afterwards), 80 epochs, batch 64. Training batches are
random 60-frame windows (`WindowSampler`: ping-pong extension of short clips, optional
square-root class sampling, a random person permutation per sample); an epoch is
``ceil(len(dataset) / batch)`` iterations. The run is deterministic given the seed (model
initialisation and dropout use a forked torch RNG, so the caller's global state is untouched).
After the last epoch the batch-norm statistics are re-estimated on fresh training windows
with dropout off (`recalibrate_batch_norm`; ``bn_recalibration_batches``, 8 by default):
the running averages gathered during training include dropout's extra variance and, on the
synthetic 2-person data, are 2–11× what the evaluation meets.
After every epoch the training state (weights, SGD momentum, schedule, window sampler, torch
RNG) goes to ``NAME.training_state.safetensors`` beside the output; ``resume=True`` continues
from it bit-exactly, and the file is removed once the recogniser is written.

Held-out evaluation uses every non-overlapping 60-frame window of each test clip (a clip
shorter than 60 frames gives one ping-pong-extended window); the reported accuracy is the
mean of the per-class window accuracies.

A recogniser is saved as ``NAME.safetensors`` (weights) + ``NAME.json`` (format tag, model
config, class names, skeleton, persons, dataset name and hash, test accuracy, training
config and log), both written atomically; `load_recognizer` checks the format and that the
weights match the config. A single-person recogniser (``persons=1``) provides the per-person
features of the aggregated FID^a.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import statistics
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from core.atomic import stale_temporaries, write_text_atomic
from core.checkpoint import (
    CheckpointError,
    flatten_state,
    load_meta,
    load_tensors,
    load_training_state,
    one_line,
    save_tensors,
)
from core.data.dataset import MotionDataset, synthetic_dataset
from core.data.windows import WindowSampler, ping_pong_indices
from core.metrics import accuracy, per_class_accuracy
from core.models.recognizer import (
    STANDARD_STRIDES,
    STANDARD_WIDTHS,
    RecognizerConfig,
    STGCNRecognizer,
)
from core.skeleton import BUILTIN_SKELETONS, Skeleton

RECOGNIZER_FORMAT = "actformer-lab/recognizer"
RECOGNIZER_FORMAT_VERSION = 1
WINDOW_FRAMES = 60
RESOURCES = Path(__file__).resolve().parent.parent / "resources"


def default_recognizer_path(persons: int) -> Path:
    """``resources/recognizer_synthetic_{P}p.safetensors`` (may not exist yet)."""
    return RESOURCES / f"recognizer_synthetic_{persons}p.safetensors"


@dataclass
class RecognitionConfig:
    epochs: int = 80
    batch_size: int = 64
    lr: float = 0.1
    momentum: float = 0.9
    weight_decay: float = 1e-4
    milestones: tuple[int, ...] = (10, 50)
    gamma: float = 0.1
    frames: int = WINDOW_FRAMES
    sqrt_class_sampling: bool = False
    permute_persons: bool = True
    seed: int = 0
    iterations_per_epoch: int | None = None  # None → ceil(len(train) / batch_size)
    widths: tuple[int, ...] = STANDARD_WIDTHS
    strides: tuple[int, ...] = STANDARD_STRIDES
    temporal_kernel: int = 9
    dropout: float = 0.5
    device: str = "cpu"
    bf16: bool = False  # bf16 autocast for the training passes (evaluation stays float32)
    # batches of fresh training windows that re-estimate the batch-norm statistics after
    # training, with dropout off (0: keep the running averages gathered during training)
    bn_recalibration_batches: int = 8

    def __post_init__(self) -> None:
        self.milestones = tuple(int(m) for m in self.milestones)
        self.widths = tuple(int(w) for w in self.widths)
        self.strides = tuple(int(s) for s in self.strides)
        self.lr, self.momentum = float(self.lr), float(self.momentum)
        self.weight_decay, self.gamma = float(self.weight_decay), float(self.gamma)
        if self.epochs < 0 or self.batch_size < 1 or self.frames < 1:
            raise ValueError(
                f"epochs must be ≥ 0, batch_size and frames ≥ 1 (got {self.epochs}, "
                f"{self.batch_size}, {self.frames})"
            )
        if self.bn_recalibration_batches < 0:
            raise ValueError(
                f"bn_recalibration_batches must be ≥ 0, got {self.bn_recalibration_batches}"
            )
        if self.iterations_per_epoch is not None and self.iterations_per_epoch < 1:
            raise ValueError(f"iterations_per_epoch must be ≥ 1, got {self.iterations_per_epoch}")


def make_optimizer(
    model: torch.nn.Module, config: RecognitionConfig
) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LRScheduler]:
    """SGD (Nesterov) and the per-epoch step schedule (×gamma once at each milestone)."""
    opt = torch.optim.SGD(
        model.parameters(),
        lr=config.lr,
        momentum=config.momentum,
        nesterov=True,
        weight_decay=config.weight_decay,
    )
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, list(config.milestones), config.gamma)
    return opt, sched


@torch.no_grad()
def recalibrate_batch_norm(
    model: torch.nn.Module, sampler: WindowSampler, batches: int, batch_size: int
) -> None:
    """Replace every batch norm's running mean and variance by their averages over
    ``batches`` batches from ``sampler``, computed with dropout off (weights unchanged).

    During training each batch norm's running statistics see activations scaled by the
    dropout before it; at evaluation time dropout is off and the activations' variance is
    smaller, so the averages from training misplace the normalisation. Averaging the batch
    statistics of a dropout-free pass over training windows (a cumulative average:
    ``momentum=None``) gives the statistics the evaluation actually meets.
    """
    norms = [m for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    if batches < 1 or not norms:
        return
    was_training = model.training
    device = next(model.parameters()).device
    momenta = [m.momentum for m in norms]
    model.train()
    for m in model.modules():
        if isinstance(m, torch.nn.modules.dropout._DropoutNd):
            m.eval()
    for m in norms:
        m.reset_running_stats()
        m.momentum = None
    for _ in range(batches):
        x, _ = sampler.sample(batch_size)
        model(x.to(device).float())
    for m, momentum in zip(norms, momenta, strict=True):
        m.momentum = momentum
    model.train(was_training)


def dataset_hash(dataset: MotionDataset) -> str:
    """sha256 over every clip's shape and float32 bytes, then the int64 labels."""
    h = hashlib.sha256()
    for clip in dataset.clips:
        h.update(np.asarray(clip.shape, dtype=np.int64).tobytes())
        h.update(clip.detach().cpu().float().contiguous().numpy().tobytes())
    h.update(dataset.labels.detach().cpu().to(torch.int64).numpy().tobytes())
    return h.hexdigest()


def resolve_recognizer(
    spec: str, persons: int, error: type[Exception] = ValueError
) -> TrainedRecognizer:
    """``"default"`` (`default_recognizer_path` for ``persons``; ``error`` when it is not
    there, saying how to make it) or a recogniser ``.safetensors`` path."""
    if spec == "default":
        path = default_recognizer_path(persons)
        if not path.is_file():
            raise error(
                f"no default recogniser for {persons} person(s): {path} does not exist; train "
                f"one with 'main.py train-recognizer --data synthetic --persons {persons} "
                f"--out {path.parent}' or pass --recognizer PATH"
            )
        return load_recognizer(path)
    return load_recognizer(spec)


def real_data(
    data: str,
    persons: int,
    split: str | None = None,
    clips_per_action: int | None = None,
    error: type[Exception] = ValueError,
):
    """The real clips an evaluation or a recogniser uses: ``(train, test)`` for
    ``split=None``, else the one split (``"train"`` or ``"test"``).

    ``data`` is ``"synthetic"`` (train seed 0, held-out test seed 1; ``clips_per_action``
    each, None: the data set's default) or a cache folder written by ``main.py prepare``
    with a ``train`` and a ``test`` split. ``error`` says what is wrong, naming the folder.
    """
    from core.data.cache import read_manifest, resolve_cache_spec
    from core.data.dataset import load_dataset

    if data == "synthetic":
        if split is None:
            return synthetic_split(persons, clips_per_action, clips_per_action)
        kw = {} if clips_per_action is None else {"clips_per_action": clips_per_action}
        return synthetic_dataset(persons, seed=1 if split == "test" else 0, **kw)
    cache = resolve_cache_spec(data)
    if cache is None:
        raise error(
            f"unknown dataset {data!r}; expected 'synthetic' or a cache folder written by "
            "'main.py prepare'"
        )
    folder, named = cache
    if named is not None:
        raise error(f"{data}: give the cache folder alone; its 'train' and 'test' splits are used")
    splits = read_manifest(folder)["splits"]
    wanted = ("train", "test") if split is None else (split,)
    for name in wanted:
        if name not in splits:
            raise error(
                f"{folder}: the cache has no {name!r} split (it has {', '.join(sorted(splits))}); "
                "prepare it with a held-out split (for BVH: --test-pattern)"
            )
    loaded = [load_dataset(f"{folder}:{name}", persons) for name in wanted]
    return tuple(loaded) if split is None else loaded[0]


def synthetic_split(
    persons: int,
    train_clips_per_action: int | None = None,
    test_clips_per_action: int | None = None,
) -> tuple[MotionDataset, MotionDataset]:
    """Train (``seed=0``) and held-out test (``seed=1``: different clips) synthetic sets."""
    kw_train = (
        {} if train_clips_per_action is None else {"clips_per_action": train_clips_per_action}
    )
    kw_test = {} if test_clips_per_action is None else {"clips_per_action": test_clips_per_action}
    return (
        synthetic_dataset(persons, seed=0, **kw_train),
        synthetic_dataset(persons, seed=1, **kw_test),
    )


def clip_windows(
    dataset: MotionDataset, frames: int = WINDOW_FRAMES
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Every non-overlapping ``frames``-window of every clip.

    A clip of length ``L ≥ frames`` gives ``L // frames`` windows starting at 0, frames,
    2·frames …; a shorter clip gives one ping-pong-extended window.

    Returns:
        windows ``(n, P, frames, V, C)``, labels ``(n,)``, clip index ``(n,)``.
    """
    windows, owners = [], []
    for i, clip in enumerate(dataset.clips):
        length = clip.shape[1]
        if length >= frames:
            for start in range(0, length - frames + 1, frames):
                windows.append(clip[:, start : start + frames])
                owners.append(i)
        else:
            windows.append(clip[:, ping_pong_indices(length, frames)])
            owners.append(i)
    owners_t = torch.tensor(owners, dtype=torch.int64)
    return torch.stack(windows), dataset.labels[owners_t], owners_t


def recognizer_config_for(dataset: MotionDataset, config: RecognitionConfig) -> RecognizerConfig:
    return RecognizerConfig(
        num_classes=dataset.num_classes,
        edges=list(dataset.skeleton.bones),
        vertices=dataset.vertices,
        channels=dataset.channels,
        persons=dataset.persons,
        widths=config.widths,
        strides=config.strides,
        temporal_kernel=config.temporal_kernel,
        dropout=config.dropout,
    )


def _same_skeleton(a: Skeleton, b: Skeleton) -> bool:
    return a.name == b.name and a.parents == b.parents


def _describe(skeleton: Skeleton, class_names, persons: int) -> str:
    return (
        f"skeleton {skeleton.name} ({skeleton.num_joints} joints), {persons} person(s), "
        f"{len(class_names)} classes [{', '.join(class_names)}]"
    )


@dataclass
class TrainedRecognizer:
    """A recogniser network plus the metadata it was trained with."""

    model: STGCNRecognizer
    class_names: tuple[str, ...]
    skeleton: Skeleton
    persons: int
    info: dict = field(default_factory=dict)
    source: str = ""

    @property
    def config(self) -> RecognizerConfig:
        return self.model.cfg

    @property
    def feature_dim(self) -> int:
        return self.config.feature_dim

    def describe(self) -> str:
        return _describe(self.skeleton, self.class_names, self.persons)

    @torch.no_grad()
    def features_and_logits(
        self, x: torch.Tensor, batch_size: int = 256
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(n, P, T, V, C)`` → features ``(n, d)`` float64 and logits ``(n, classes)``."""
        self.model.eval()
        device = next(self.model.parameters()).device
        feats, logits = [], []
        for start in range(0, x.shape[0], batch_size):
            f = self.model.features(x[start : start + batch_size].to(device).float())
            feats.append(f.double().cpu())
            logits.append(self.model.classify(f).double().cpu())
        if not feats:
            d, k = self.feature_dim, self.config.num_classes
            return np.zeros((0, d)), np.zeros((0, k))
        return torch.cat(feats).numpy(), torch.cat(logits).numpy()

    def features(self, x: torch.Tensor, batch_size: int = 256) -> np.ndarray:
        return self.features_and_logits(x, batch_size)[0]

    def predict(self, x: torch.Tensor, batch_size: int = 256) -> np.ndarray:
        return self.features_and_logits(x, batch_size)[1].argmax(1)

    def per_person_features(self, x: torch.Tensor, batch_size: int = 256) -> np.ndarray:
        """Single-person recogniser on each person of ``(n, P, T, V, C)`` → ``(n, P, d)``.

        Each person becomes a one-person clip: its root translation (vertex 0) is re-centred
        on its own mean over frames, as in single-person data (multi-person clips are
        centred on the mean over all persons).
        """
        if self.persons != 1:
            raise ValueError(
                f"per-person features need a single-person recogniser; {self.source or 'this'} "
                f"one takes {self.persons} persons"
            )
        n, p = x.shape[:2]
        single = x.reshape(n * p, 1, *x.shape[2:]).clone()
        single[..., 0, :] -= single[..., 0, :].mean(dim=2, keepdim=True)
        return self.features(single, batch_size).reshape(n, p, -1)


def _training_windows(train: MotionDataset, config: RecognitionConfig, seed: int) -> WindowSampler:
    return WindowSampler(
        train,
        frames=config.frames,
        seed=seed,
        sqrt_class_sampling=config.sqrt_class_sampling,
        permute_persons=config.permute_persons,
    )


def recognizer_state_path(path: str | os.PathLike) -> Path:
    """Where the unfinished training of the recogniser ``path`` (``NAME.safetensors``) keeps
    its state: ``NAME.training_state.safetensors`` beside it, removed once ``path`` is written."""
    path = Path(path)
    return path.with_name(f"{path.stem}.training_state.safetensors")


def training_progress(path: str | os.PathLike) -> tuple[int, int, float | None] | None:
    """How far the unfinished training of the recogniser ``path`` got, from its state file's
    header alone: (epochs done, epochs in all, median wall seconds of the last 10 epochs or
    None); None when there is no state file. Raises `CheckpointError` for a state file that
    is not one."""
    state = recognizer_state_path(path)
    if not state.exists():
        return None
    meta = load_meta(state)
    saved = meta.get("recognizer_training")
    log = saved.get("log") if isinstance(saved, dict) else None
    config = saved.get("config") if isinstance(saved, dict) else None
    epochs = config.get("epochs") if isinstance(config, dict) else None
    if not isinstance(log, list) or not isinstance(epochs, int) or isinstance(epochs, bool):
        raise CheckpointError(f"{state}: not the training state of a recogniser")
    seconds = [e["seconds"] for e in log[-10:] if isinstance(e, dict)
               and isinstance(e.get("seconds"), int | float)]  # fmt: skip
    return len(log), epochs, statistics.median(seconds) if seconds else None


def train_recognizer(
    train: MotionDataset,
    test: MotionDataset,
    out: str | os.PathLike,
    config: RecognitionConfig | None = None,
    progress: bool = False,
    on_epoch: Callable[[dict], None] | None = None,
    resume: bool = False,
) -> dict:
    """Train on ``train``, evaluate on ``test``'s windows, save, and return the report.

    ``out`` is either a ``.safetensors`` path or a folder, which then receives
    ``recognizer_<dataset name>.safetensors`` / ``.json`` (``synthetic-2p`` →
    ``recognizer_synthetic_2p``, the default resource name). After every epoch the training
    state goes to `recognizer_state_path`; ``resume=True`` continues from it bit-exactly
    (the same data and config; ``CheckpointError`` otherwise).

    Returns:
        the saved JSON description (``test_accuracy``, ``log`` with one entry per epoch ...).
    """
    config = config or RecognitionConfig()
    _check_datasets(train, test)
    path = recognizer_output_path(out, train)
    path.parent.mkdir(parents=True, exist_ok=True)
    state_path = recognizer_state_path(path)
    model_cfg = recognizer_config_for(train, config)
    device = torch.device(config.device)
    per_epoch = config.iterations_per_epoch or max(1, math.ceil(len(train) / config.batch_size))
    run = {"config": _jsonable(asdict(config)), "dataset_hash": dataset_hash(train)}
    log: list[dict] = []
    with torch.random.fork_rng(devices=[device] if device.type == "cuda" else []):
        torch.manual_seed(config.seed)
        model = STGCNRecognizer(model_cfg).to(device)
        sampler = _training_windows(train, config, seed=config.seed + 1)
        opt, sched = make_optimizer(model, config)
        parts = {"model": model, "optimizer": opt, "scheduler": sched, "sampler": sampler}
        done = 0
        if resume:
            for left in stale_temporaries(path.parent):  # this recogniser's, killed mid-write
                if left.name.startswith(f".{path.stem}."):
                    left.unlink(missing_ok=True)
            done, log = _load_training_state(state_path, parts, run, device)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(
                total=config.epochs * per_epoch, initial=done * per_epoch, unit="it",
                dynamic_ncols=True,
            )  # fmt: skip
        for epoch in range(done, config.epochs):
            model.train()
            start, total, correct, seen = time.perf_counter(), 0.0, 0, 0
            lr = opt.param_groups[0]["lr"]
            for _ in range(per_epoch):
                x, y = sampler.sample(config.batch_size)
                x, y = x.to(device), y.to(device)
                with torch.autocast(device.type, dtype=torch.bfloat16, enabled=config.bf16):
                    logits = model(x)
                loss = F.cross_entropy(logits.float(), y)
                if not torch.isfinite(loss):
                    raise RuntimeError(
                        f"recogniser training diverged at epoch {epoch} (loss {loss.item()}); "
                        "nothing was saved"
                    )
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                total += loss.item() * y.shape[0]
                correct += int((logits.argmax(1) == y).sum())
                seen += y.shape[0]
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(epoch=epoch, loss=f"{loss.item():.3f}", lr=f"{lr:g}")
            sched.step()
            entry = {
                "epoch": epoch,
                "lr": lr,
                "loss": total / seen,
                "train_accuracy": correct / seen,
                "seconds": time.perf_counter() - start,
            }
            log.append(entry)
            _save_training_state(state_path, parts, run, epoch + 1, log, device)
            if on_epoch:
                on_epoch(entry)
        if bar is not None:
            bar.close()
        recalibration = _training_windows(train, config, seed=config.seed + 2)
        recalibrate_batch_norm(
            model, recalibration, config.bn_recalibration_batches, config.batch_size
        )
    recognizer = TrainedRecognizer(
        model.eval(), train.class_names, train.skeleton, train.persons, source=str(path)
    )
    windows, labels, _ = clip_windows(test, config.frames)
    predictions = recognizer.predict(windows)
    per_class = per_class_accuracy(predictions, labels.numpy())
    info = {
        "format": RECOGNIZER_FORMAT,
        "version": RECOGNIZER_FORMAT_VERSION,
        "recognizer": model_cfg.to_dict(),
        "class_names": list(train.class_names),
        "skeleton": train.skeleton.to_dict(),
        "persons": train.persons,
        "representation": train.representation,
        "frames": config.frames,
        "dataset": train.name,
        "dataset_hash": run["dataset_hash"],
        "dataset_metadata": _metadata_summary(train.metadata),
        "test_dataset": test.name,
        "test_dataset_hash": dataset_hash(test),
        "test_dataset_metadata": _metadata_summary(test.metadata),
        "test_windows": int(labels.shape[0]),
        "test_accuracy": accuracy(predictions, labels.numpy()),
        "test_accuracy_overall": float((predictions == labels.numpy()).mean()),
        "test_accuracy_per_class": {train.class_names[c]: a for c, a in per_class.items()},
        "training": run["config"],
        "iterations_per_epoch": per_epoch,
        "log": log,
    }
    text = json.dumps(info, indent=2) + "\n"  # before any file is written: all or nothing
    # the description first: weights on disk mean a complete recogniser
    write_text_atomic(path.with_suffix(".json"), text)
    save_tensors(path, model.state_dict(), {"format": RECOGNIZER_FORMAT})
    state_path.unlink(missing_ok=True)
    return info


def _rng_states(device: torch.device) -> dict[str, torch.Tensor]:
    """torch's global generators, which dropout draws from."""
    states = {"torch": torch.get_rng_state()}
    if device.type == "cuda":
        states["device"] = torch.cuda.get_rng_state(device)
    return states


def _save_training_state(
    path: Path, parts: dict, run: dict, epochs: int, log: list[dict], device: torch.device
) -> None:
    """Write the model, optimiser, schedule, window sampler and RNG after ``epochs`` epochs."""
    tensors: dict[str, torch.Tensor] = {}
    layout: dict = {}
    states = {name: part.state_dict() for name, part in parts.items()}
    states["rng"] = _rng_states(device)
    for name, state in states.items():
        flat, layout[name] = flatten_state(name, state)
        tensors.update(flat)
    meta = {"iteration": epochs, "layout": layout, "recognizer_training": {**run, "log": log}}
    save_tensors(path, tensors, meta)


def _load_training_state(
    path: Path, parts: dict, run: dict, device: torch.device
) -> tuple[int, list[dict]]:
    """Restore ``parts`` from `_save_training_state`'s file; returns (epochs done, log)."""
    state, meta = load_training_state(path)
    saved = meta.get("recognizer_training")
    if not isinstance(saved, dict) or not isinstance(saved.get("log"), list):
        raise CheckpointError(f"{path}: not the training state of a recogniser")
    for key, what in (("dataset_hash", "training data"), ("config", "training config")):
        mine, theirs = run[key], saved.get(key)
        if key == "config" and isinstance(theirs, dict):  # another device is the same run
            mine, theirs = {**mine, "device": None}, {**theirs, "device": None}
        if mine != theirs:
            raise CheckpointError(
                f"{path}: the {what} differs from this run's ({theirs} vs {mine}); "
                "resume with the same data and flags"
            )
    epochs = int(meta["iteration"])
    if epochs != len(saved["log"]) or epochs > run["config"]["epochs"]:
        raise CheckpointError(
            f"{path}: {epochs} epochs done but {len(saved['log'])} logged "
            f"(of {run['config']['epochs']})"
        )
    try:
        sched = dict(state["scheduler"])
        sched["milestones"] = Counter({int(k): int(v) for k, v in sched["milestones"].items()})
        parts["model"].load_state_dict(state["model"])
        parts["optimizer"].load_state_dict(state["optimizer"])
        parts["scheduler"].load_state_dict(sched)
        parts["sampler"].load_state_dict(state["sampler"])
        torch.set_rng_state(state["rng"]["torch"])
        if device.type == "cuda" and "device" in state["rng"]:
            torch.cuda.set_rng_state(state["rng"]["device"], device)
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as exc:
        raise CheckpointError(
            f"{path}: the training state does not fit this run ({one_line(exc)})"
        ) from None
    return epochs, saved["log"]


def _jsonable(d: dict) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def _metadata_summary(metadata: dict) -> dict:
    """The JSON-representable part of a dataset's metadata; arrays (per-clip origins, bone
    lengths of a cache) are recorded by shape only."""
    summary = {}
    for key, value in metadata.items():
        if isinstance(value, (torch.Tensor, np.ndarray)):
            summary[key] = {"array_shape": list(value.shape)}
        elif isinstance(value, (str, int, float, bool)) or value is None:
            summary[key] = value
        elif isinstance(value, (list, tuple)) and all(
            isinstance(v, (str, int, float, bool)) for v in value
        ):
            summary[key] = list(value)
        else:
            summary[key] = repr(value)[:200]
    return summary


def recognizer_output_path(out: str | os.PathLike, dataset: MotionDataset) -> Path:
    out = Path(out)
    if out.suffix in (".safetensors", ".json"):
        return out.with_suffix(".safetensors")
    # a cache's split is named "<cache>:<split>": keep file names to letters, digits and _
    return out / f"recognizer_{re.sub(r'[^A-Za-z0-9_]', '_', dataset.name)}.safetensors"


def _check_datasets(train: MotionDataset, test: MotionDataset) -> None:
    if (
        not _same_skeleton(train.skeleton, test.skeleton)
        or train.class_names != test.class_names
        or train.persons != test.persons
        or (train.vertices, train.channels) != (test.vertices, test.channels)
    ):
        raise ValueError(
            f"train set {train.name!r} ({_describe(train.skeleton, train.class_names, train.persons)}) "
            f"and test set {test.name!r} ({_describe(test.skeleton, test.class_names, test.persons)}) "
            "do not match"
        )


def load_recognizer(path: str | os.PathLike) -> TrainedRecognizer:
    """Read a recogniser written by `train_recognizer` (the .safetensors or the .json path)."""
    path = Path(path)
    path = path.with_suffix(".safetensors")
    info_path = path.with_suffix(".json")
    if not path.is_file():
        raise CheckpointError(f"{path}: recogniser file not found")
    if not info_path.is_file():
        raise CheckpointError(
            f"{info_path}: recogniser description (JSON) not found next to {path.name}"
        )
    try:
        info = json.loads(info_path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{info_path}: not valid JSON ({exc})") from None
    if not isinstance(info, dict) or info.get("format") != RECOGNIZER_FORMAT:
        found = info.get("format") if isinstance(info, dict) else None
        raise CheckpointError(
            f"{info_path}: field 'format' is {found!r}, expected {RECOGNIZER_FORMAT!r}"
        )
    if info.get("version") != RECOGNIZER_FORMAT_VERSION:
        raise CheckpointError(
            f"{info_path}: format version {info.get('version')!r} is not supported "
            f"(expected {RECOGNIZER_FORMAT_VERSION})"
        )
    tensors, meta = load_tensors(path)
    if meta.get("format") != RECOGNIZER_FORMAT:
        raise CheckpointError(
            f"{path}: not a recogniser weights file (format {meta.get('format')!r})"
        )
    try:
        cfg = RecognizerConfig(**info["recognizer"])
        model = STGCNRecognizer(cfg)
        model.load_state_dict(tensors)
        skeleton = Skeleton.from_dict(info["skeleton"])
        class_names = tuple(str(c) for c in info["class_names"])
        persons = int(info["persons"])
    except (KeyError, TypeError, RuntimeError, ValueError) as exc:
        raise CheckpointError(
            f"{path}: recogniser does not match its description ({exc})"
        ) from None
    builtin = BUILTIN_SKELETONS.get(skeleton.name)
    if builtin is not None and builtin.parents == skeleton.parents:
        skeleton = builtin
    if (
        len(class_names) != cfg.num_classes
        or persons != cfg.persons
        or skeleton.num_joints > cfg.vertices
    ):
        raise CheckpointError(
            f"{path}: description is inconsistent ({len(class_names)} class names for "
            f"{cfg.num_classes} outputs, persons {persons} vs {cfg.persons}, skeleton "
            f"{skeleton.name} with {skeleton.num_joints} joints vs {cfg.vertices} vertices)"
        )
    return TrainedRecognizer(model.eval(), class_names, skeleton, persons, info, str(path))
