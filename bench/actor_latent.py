"""Does an ACTOR model carry the clip in its latent? Posterior, reconstructions, prior samples.

Encodes ``--samples`` real windows of the synthetic data seed ``--data-seed`` (1: the
held-out seed) with the model's encoder, and recognises, with the embedded recogniser of
the model's person count: the real windows, the decodings of their posterior means μ, and
decodings of prior draws z ~ N(0, I)::

    python -m bench.actor_latent --checkpoint runs/experiments/synthetic-1p/actor-cb8720f69e/seed0/model.safetensors

Reports the posterior's mean |μ|, the spread of μ over clips and the mean σ, and the three
accuracies. A decoder that ignores its latent reconstructs no better than it samples. The
last line of stdout is one JSON object.
"""

from __future__ import annotations

import argparse

import torch

from bench.common import add_window_arguments, emit, real_windows, set_threads


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m bench.actor_latent", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--checkpoint", required=True)
    add_window_arguments(parser, samples=300)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    from core.recognition import default_recognizer_path, load_recognizer
    from core.sampling import MotionSampler

    args = parse_args(argv)
    set_threads(args.threads)
    sampler = MotionSampler.load(args.checkpoint)
    if sampler.kind.name != "actor":
        raise SystemExit(
            f"{args.checkpoint}: an ACTOR model is needed, this is {sampler.kind.name!r}"
        )
    model = sampler.generator.eval()
    cfg = model.cfg
    recognizer = load_recognizer(default_recognizer_path(cfg.persons))
    real, labels = real_windows(cfg.persons, cfg.frames, args.samples, args.data_seed, args.seed)
    truth = labels.numpy()
    with torch.no_grad():
        mu, logvar = model.encode(real, labels)
        reconstructed = model(mu, labels)
        z = torch.randn(mu.shape, generator=torch.Generator().manual_seed(args.seed))
        sampled = model(z, labels)

    def accuracy(x: torch.Tensor) -> float:
        return float((recognizer.predict(x) == truth).mean())

    emit({
        "checkpoint": args.checkpoint,
        "samples": args.samples,
        "posterior_abs_mu": mu.abs().mean().item(),
        "posterior_mu_std_over_clips": mu.std(0).mean().item(),
        "posterior_sigma": (0.5 * logvar).exp().mean().item(),
        "accuracy_real": accuracy(real),
        "accuracy_reconstructed_from_mu": accuracy(reconstructed),
        "accuracy_prior_samples": accuracy(sampled),
    })  # fmt: skip


if __name__ == "__main__":
    main()
