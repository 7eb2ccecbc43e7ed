"""How a GAN run's discriminator scores real windows and its generator's samples, per network.

For a run folder on the synthetic data (``run.json`` and ``training_state.safetensors``,
the state as last saved) builds the discriminator and the raw generator, draws
``--samples`` real windows of the synthetic data seed ``--data-seed`` (default 0: the
training set the discriminator saw) and as many generated ones (latent seed ``--seed``,
labels cycling over the classes), and reports, for each network of the discriminator (one,
or the concatenating and the per-person one of a ``concat+…`` pooling) and for their sum::

    python -m bench.discriminator_scores --run runs/r25_3p_dual

* ``real_mean`` / ``real_std``, ``fake_mean`` / ``fake_std``: the scores;
* ``hinge``: ``relu(1 - real).mean() + relu(1 + fake).mean()`` of those scores (2: the
  network does not tell them apart; 0: every sample beyond the margin);
* for the sum, ``inside_margin_real`` / ``_fake``: the share of samples inside the summed
  score's margin, the ones that train the networks under ``--two-view-loss joint``.

The last line of stdout is one JSON object.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
import torch.nn.functional as F

from bench.common import add_window_arguments, emit, real_windows, set_threads


def load_run(folder: Path) -> tuple[torch.nn.Module, torch.nn.Module, dict, int]:
    """``(discriminator, raw generator, run.json, iteration)`` of an ActFormer run folder's
    saved training state, eval mode."""
    from core.checkpoint import load_tensors
    from core.models.discriminator import DiscriminatorConfig, GraphDiscriminator
    from core.models.generator import ActFormerGenerator, GeneratorConfig
    from core.training import TRAINING_STATE

    info = json.loads((folder / "run.json").read_text())
    if info.get("model", "actformer") != "actformer" or "discriminator" not in info:
        raise SystemExit(f"{folder / 'run.json'}: not an ActFormer GAN run")
    state, meta = load_tensors(folder / TRAINING_STATE)
    iteration = int(meta["iteration"])

    def part(module: torch.nn.Module, prefix: str) -> torch.nn.Module:
        module.load_state_dict({k.removeprefix(prefix): v for k, v in state.items()
                                if k.startswith(prefix)})  # fmt: skip
        return module.eval()

    discriminator = GraphDiscriminator(DiscriminatorConfig(**info["discriminator"]))
    generator = ActFormerGenerator(GeneratorConfig(**info["generator"]))
    return part(discriminator, "discriminator."), part(generator, "generator."), info, iteration


def score_statistics(real: torch.Tensor, fake: torch.Tensor) -> dict[str, float]:
    """``(N,)`` scores of real and of generated windows → the statistics above."""
    return {
        "real_mean": real.mean().item(),
        "real_std": real.std().item(),
        "fake_mean": fake.mean().item(),
        "fake_std": fake.std().item(),
        "hinge": (F.relu(1 - real).mean() + F.relu(1 + fake).mean()).item(),
    }


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m bench.discriminator_scores", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--run", type=Path, required=True, help="a run folder")
    add_window_arguments(parser, samples=64)
    parser.set_defaults(data_seed=0)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    from core.models.kinds import get_kind

    args = parse_args(argv)
    set_threads(args.threads)
    discriminator, generator, info, iteration = load_run(args.run)
    if not str(info.get("dataset", "")).startswith("synthetic"):
        raise SystemExit(f"{args.run / 'run.json'}: dataset {info.get('dataset')!r}, not synthetic")
    cfg = generator.cfg
    real, real_labels = real_windows(cfg.persons, cfg.frames, args.samples, args.data_seed,
                                     args.seed)  # fmt: skip
    noise = (
        get_kind("actformer")
        .noise(cfg)
        .sample(args.samples, torch.Generator().manual_seed(args.seed))
    )
    labels = torch.arange(args.samples) % cfg.num_classes
    with torch.no_grad():
        fake = generator(noise, labels)
        real_scores = discriminator(real, real_labels, per_network=True)  # (N, K)
        fake_scores = discriminator(fake, labels, per_network=True)
    names = ["concatenated" if discriminator.cfg.own_pooling == "concat" else "per-person"]
    if discriminator.person_branch is not None:
        names.append("per-person branch")
    total_real, total_fake = real_scores.sum(-1), fake_scores.sum(-1)
    emit({
        "run": str(args.run),
        "iteration": iteration,
        "pooling": discriminator.cfg.pooling,
        "samples": args.samples,
        "seed": args.seed,
        "data_seed": args.data_seed,
        "networks": {name: score_statistics(real_scores[:, i], fake_scores[:, i])
                     for i, name in enumerate(names)},
        "sum": {
            **score_statistics(total_real, total_fake),
            "inside_margin_real": (total_real < 1).float().mean().item(),
            "inside_margin_fake": (total_fake > -1).float().mean().item(),
        },
    })  # fmt: skip


if __name__ == "__main__":
    main()
