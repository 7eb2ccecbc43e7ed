"""How quickly a fresh discriminator learns to tell real windows from a model's samples.

A diagnostic for GAN training: the generator only learns what the discriminator can see.
For each spectral-norm setting of the discriminator's per-joint filters, a freshly
initialised discriminator (the training run's shape) is trained alone with the hinge loss
and the training optimiser (Adam 2e-4, betas (0, 0.999), bf16 autocast) on random real
60-frame windows against a fixed pool of the checkpoint's samples::

    python -m bench.discriminator_capacity [--checkpoint default|PATH] [--persons 1]
        [--steps 200] [--batch 32] [--modes stack per-joint none] [--threads N]

Reported per mode, every 50 steps: the hinge loss and the discriminator's accuracy (real
scored > 0, fake < 0) on the current batch, and at the end the mean accuracy over the last
50 steps. The data set is the one the checkpoint was trained on when it is the synthetic
one (``--data`` otherwise). The last line of stdout is one JSON object.
"""

from __future__ import annotations

import argparse

import torch
import torch.nn.functional as F

from bench.common import emit, log, machine_facts, set_threads
from core.data.dataset import load_dataset
from core.data.windows import WindowSampler
from core.models.discriminator import DiscriminatorConfig
from core.models.kernels import build_discriminator
from core.sampling import MotionSampler

POOL = 1024  # generated clips the discriminator sees (drawn once)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m bench.discriminator_capacity", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--checkpoint", default="default")
    parser.add_argument("--persons", type=int, default=1)
    parser.add_argument("--data", default="synthetic")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--batch", type=int, default=32, help="real and fake clips per step")
    parser.add_argument(
        "--modes", nargs="+", default=["stack", "per-joint", "none"],
        choices=("stack", "per-joint", "none"),
        help="filter spectral norm: stacked (authors' code), per joint, or no spectral norm",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args(argv)
    if args.steps < 1 or args.batch < 1:
        parser.error("--steps and --batch must be ≥ 1")
    return args


def generated_pool(sampler: MotionSampler, classes: int, seed: int):
    """``POOL`` samples of the checkpoint with uniform labels, in its representation."""
    g = torch.Generator().manual_seed(seed)
    prior = sampler.prior()
    z = prior.sample(POOL, g, None if sampler.config.shared_latent else sampler.persons)
    labels = torch.randint(classes, (POOL,), generator=g)
    with torch.no_grad():
        fakes = torch.cat(
            [sampler.generator(z[i : i + 256], labels[i : i + 256]) for i in range(0, POOL, 256)]
        )
    return fakes, labels


def train_discriminator(dataset, fakes, labels, mode: str, args) -> dict:
    """Every mode sees the same initial seed, real windows and fake picks."""
    torch.manual_seed(args.seed)
    g = torch.Generator().manual_seed(args.seed + 1)
    cfg = DiscriminatorConfig(
        num_classes=dataset.num_classes,
        vertices=dataset.vertices,
        edges=list(dataset.metadata.get("graph_edges", dataset.skeleton.bones)),
        channels=dataset.channels,
        persons=dataset.persons,
        use_spectral_norm=mode != "none",
        filter_norm="per-joint" if mode == "per-joint" else "stack",
    )
    d = build_discriminator(cfg, "fast")
    opt = torch.optim.Adam(d.parameters(), lr=2e-4, betas=(0.0, 0.999))
    windows = WindowSampler(dataset, seed=args.seed)
    b, trace, accuracies = args.batch, [], []
    for step in range(1, args.steps + 1):
        real, real_labels = windows.sample(b)
        pick = torch.randint(len(fakes), (b,), generator=g)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            scores = d(torch.cat([real, fakes[pick]]), torch.cat([real_labels, labels[pick]]))
        d_real, d_fake = scores.float()[:b], scores.float()[b:]
        loss = F.relu(1 - d_real).mean() + F.relu(1 + d_fake).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        acc = 0.5 * ((d_real > 0).float().mean() + (d_fake < 0).float().mean()).item()
        accuracies.append(acc)
        if step % 50 == 0 or step == args.steps:
            trace.append({"step": step, "loss": round(loss.item(), 4), "accuracy": round(acc, 3)})
            log(f"  {mode}: step {step}, hinge loss {loss.item():.3f}, accuracy {acc:.2f}")
    tail = accuracies[-50:]
    return {"trace": trace, "final_accuracy_last50": round(sum(tail) / len(tail), 3)}


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    set_threads(args.threads)
    sampler = MotionSampler.from_spec(args.checkpoint, args.persons)
    dataset = load_dataset(args.data, sampler.persons, seed=0)
    if tuple(dataset.class_names) != sampler.class_names:
        raise SystemExit(f"{args.checkpoint}: its classes do not match the data set {args.data}")
    fakes, labels = generated_pool(sampler, dataset.num_classes, args.seed)
    log(f"{sampler.source}: {POOL} samples; {args.steps} steps of batch {args.batch} per mode")
    modes = {mode: train_discriminator(dataset, fakes, labels, mode, args) for mode in args.modes}
    result = {
        "checkpoint": sampler.source,
        "persons": sampler.persons,
        "data": args.data,
        "steps": args.steps,
        "batch": args.batch,
        "modes": modes,
        **machine_facts(torch.device("cpu")),
    }
    emit(result)
    return result


if __name__ == "__main__":
    main()
