"""A tiny GAN training, in one process or under ``torch.distributed.run`` (gloo, CPU).

``python tests/ddp_worker.py OUT.json [--loss hinge|wgan-gp] [--iterations N]``: trains the
toy set-up of `tests/toy_data.py` and (rank 0) writes the per-iteration losses and a
checksum of the final generator weights to ``OUT.json``. `tests/test_ddp.py` runs it under
``torchrun --nproc_per_node 2`` and compares with `train` called in its own process.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import torch
import torch.distributed as dist

sys.path.insert(0, str(Path(__file__).resolve().parent))  # toy_data, when run as a script

from toy_data import SMALL_D_WIDTHS, small_generator_config, toy_dataset  # noqa: E402

from core.training import Trainer, TrainingConfig  # noqa: E402

BATCH = 8
SEED = 3


def weight_checksum(module: torch.nn.Module) -> dict[str, list[float]]:
    """Per-tensor ``[sum, sum of squares, position-weighted sum]`` of a state dict.

    The third entry (a dot product with a fixed cosine ramp) changes when values move
    between positions, which plain sums do not see.
    """
    out = {}
    for name, value in module.state_dict().items():
        v = value.detach().double().flatten().cpu()
        ramp = torch.cos(torch.arange(v.numel(), dtype=torch.float64) * 0.37)
        out[name] = [v.sum().item(), (v * v).sum().item(), (v * ramp).sum().item()]
    return out


def train(out_dir: str | os.PathLike, loss: str = "hinge", iterations: int = 3) -> dict:
    """Run the toy training; returns ``{"losses": [...], "generator": checksum}``."""
    dataset = toy_dataset()
    config = TrainingConfig(
        iterations=iterations, batch_size=BATCH, loss=loss, seed=SEED, device="cpu"
    )
    trainer = Trainer(
        dataset,
        out_dir,
        config,
        generator_config=small_generator_config(dataset),
        discriminator_widths=SMALL_D_WIDTHS,
    )
    losses = [trainer.train_iteration() for _ in range(iterations)]
    return {
        "world_size": trainer.world,
        "losses": losses,
        "generator": weight_checksum(trainer.generator),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="JSON file rank 0 writes the results to")
    parser.add_argument("--loss", default="hinge", choices=("hinge", "wgan-gp"))
    parser.add_argument("--iterations", type=int, default=3)
    args = parser.parse_args()
    distributed = int(os.environ.get("WORLD_SIZE", "1")) > 1
    if distributed:
        dist.init_process_group("gloo")
    try:
        with tempfile.TemporaryDirectory() as tmp:
            result = train(tmp, args.loss, args.iterations)
        if not distributed or dist.get_rank() == 0:
            args.out.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    finally:
        if distributed:
            dist.destroy_process_group()


if __name__ == "__main__":
    main()
