"""How much generated motion moves, against real windows: root steps and limb motion.

For a model file (``--checkpoint``, or ``default`` with ``--persons``) draws ``--samples``
latents (seed ``--seed``, eval mode, labels cycling over the classes) and as many real
training-length windows of the synthetic data seed ``--data-seed`` (1: the held-out seed),
and reports for both, in the model representation (``limbs``: vertex 0 the root position,
the others unit limb directions)::

    python -m bench.motion_stats --checkpoint runs/r13_3p/best/model.safetensors --persons 3

* ``root_step_mean`` / ``_p99`` / ``_max``: the root's per-frame displacement (m);
* ``limb_std_over_time``: each limb direction's standard deviation over the window's
  frames, averaged (how much the limbs move within a clip);
* ``limb_step_mean``: the mean absolute frame-to-frame change of the limb directions.

The last line of stdout is one JSON object.
"""

from __future__ import annotations

import argparse

import torch

from bench.common import add_window_arguments, emit, real_windows, set_threads


def motion_statistics(x: torch.Tensor) -> dict[str, float]:
    """``x (N, P, T, V, C)`` in the ``limbs`` representation → the statistics above."""
    root, limbs = x[..., 0, :], x[..., 1:, :]
    step = (root[:, :, 1:] - root[:, :, :-1]).norm(dim=-1)  # (N, P, T-1)
    return {
        "root_step_mean": step.mean().item(),
        "root_step_p99": step.flatten().quantile(0.99).item(),
        "root_step_max": step.max().item(),
        "limb_std_over_time": limbs.std(dim=2).mean().item(),
        "limb_step_mean": (limbs[:, :, 1:] - limbs[:, :, :-1]).abs().mean().item(),
    }


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m bench.motion_stats", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--checkpoint", default="default")
    parser.add_argument("--persons", type=int, default=1)
    add_window_arguments(parser, samples=64)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    from core.models.kinds import representation_of
    from core.sampling import MotionSampler

    args = parse_args(argv)
    set_threads(args.threads)
    if args.checkpoint == "default":
        sampler = MotionSampler.load_default(args.persons)
    else:
        sampler = MotionSampler.load(args.checkpoint)
    model = sampler.generator.eval()
    cfg = model.cfg
    if representation_of(cfg) != "limbs":
        raise SystemExit(f"{args.checkpoint}: the statistics read the limbs representation")
    if cfg.persons != args.persons:
        raise SystemExit(
            f"{args.checkpoint}: the model has {cfg.persons} person(s), --persons is {args.persons}"
        )
    real, _ = real_windows(cfg.persons, cfg.frames, args.samples, args.data_seed, args.seed)
    noise = sampler.kind.noise(cfg).sample(args.samples, torch.Generator().manual_seed(args.seed))
    labels = torch.arange(args.samples) % cfg.num_classes
    with torch.no_grad():
        generated = model(noise, labels)
    emit({
        "checkpoint": args.checkpoint,
        "persons": cfg.persons,
        "samples": args.samples,
        "seed": args.seed,
        "data_seed": args.data_seed,
        "real": motion_statistics(real),
        "generated": motion_statistics(generated),
    })  # fmt: skip


if __name__ == "__main__":
    main()
