"""Sampling speed: one clip end to end, and batched generator throughput.

::

    python -m bench.sample [--checkpoint default|PATH] [--persons 2] [--device auto|cpu|cuda]
        [--threads N] [--repeats 50] [--batch 256] [--busy] [--busy-threads N]

* ``ms_per_sample``: median wall time of ``MotionSampler.serve`` of a one-seed
  `SampleRequest` (batch 1, T = 60: latent draw, generator, limbs → joints, `Motion`), after
  a warm-up, with the thread count the sampler picks for it (``sample_threads``; ``--threads``
  forces one count for every request); ``_min``, ``_max``, ``_p90`` and ``_mean`` beside it.
* ``samples_per_s_batch256``: ``batch`` latents drawn with ``MotionSampler.latents``, then
  the generator forward + decode (``MotionSampler.decode``) timed; the latent draw is
  reported on its own (``ms_latents_batch256``).

With ``--busy`` a second process keeps the CPU busy the whole time (a float32 matmul loop on
``--busy-threads`` torch threads, all cores by default), as training beside the app does.

Without a default model for ``--persons`` (``core.sampling.available_default_persons()``)
it times a freshly initialised generator of the paper's NTU shape (``"model": "untrained
ntu2p"``): speed does not depend on the weights. The last line of stdout is one JSON object.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from contextlib import contextmanager

import numpy as np
import torch

from bench.common import (
    CONFIGS,
    FPS,
    emit,
    log,
    machine_facts,
    rest_bone_lengths,
    set_threads,
    summary,
    timed_ms,
)
from core.models.generator import ActFormerGenerator, GeneratorConfig
from core.representations import limbs_to_joints
from core.sampling import MotionSampler, SampleRequest, available_default_persons
from core.skeleton import NTU25
from core.training import resolve_device


class DeviceSampler(MotionSampler):
    """`MotionSampler` whose generator runs on another device (its `decode` is CPU-only).

    Latents are still drawn on the CPU (bit-identical to the CPU sampler); the joints come
    back to the CPU as numpy, as `MotionSampler.decode` returns them.
    """

    def __init__(self, sampler: MotionSampler, device: torch.device) -> None:
        super().__init__(sampler.generator.to(device), sampler.info, sampler.source)
        self.device = device
        self.bone_lengths = self.bone_lengths.to(device)

    @torch.no_grad()
    def decode(self, z: torch.Tensor, labels: torch.Tensor) -> np.ndarray:
        out = self.generator(z.to(self.device), labels.to(self.device))
        joints = limbs_to_joints(out, self.bone_lengths, self.skeleton)
        joints[..., 1] -= joints[..., 1].amin(dim=(1, 2, 3), keepdim=True)
        return joints.float().cpu().numpy()


def untrained_sampler(persons: int) -> tuple[MotionSampler, str]:
    """A freshly initialised generator of the NTU shape for ``persons`` (ntu1p / ntu2p)."""
    names = {c.persons: c for c in CONFIGS.values()}
    if persons not in names:
        raise SystemExit(
            f"no default model for {persons} person(s) and no NTU configuration to fall back "
            f"on (untrained fallbacks exist for {', '.join(map(str, sorted(names)))} person(s))"
        )
    bench = names[persons]
    torch.manual_seed(0)
    config = GeneratorConfig(
        num_classes=bench.classes, vertices=NTU25.num_joints, channels=3, persons=persons
    )
    info = {
        "class_names": [f"action{c:03d}" for c in range(bench.classes)],
        "skeleton": NTU25.to_dict(),
        "fps": FPS,
        "bone_lengths": rest_bone_lengths(),
        "generator": config.to_dict(),
    }
    return MotionSampler(ActFormerGenerator(config), info), f"untrained {bench.name}"


def load_sampler(checkpoint: str, persons: int) -> tuple[MotionSampler, str]:
    if checkpoint != "default":
        sampler = MotionSampler.load(checkpoint)
        sampler.check_persons(persons)
        return sampler, checkpoint
    if persons in available_default_persons():
        sampler = MotionSampler.load_default(persons)
        return sampler, f"default {persons}p ({sampler.source})"
    log(f"no default model for {persons} person(s): timing an untrained generator instead")
    return untrained_sampler(persons)


BUSY_LOOP = """
import sys, torch
torch.set_num_threads(int(sys.argv[1]))
a = torch.randn(512, 512)
print("busy", flush=True)
while True:
    a = torch.tanh(a @ a)
"""


@contextmanager
def busy_process(threads: int | None):
    """A CPU-bound process (a matmul loop on ``threads`` torch threads) for the block's
    duration; None: nothing. Yields its description for the JSON."""
    if threads is None:
        yield None
        return
    busy = subprocess.Popen(
        [sys.executable, "-c", BUSY_LOOP, str(threads)], stdout=subprocess.PIPE, text=True
    )
    try:
        busy.stdout.readline()  # running
        time.sleep(0.5)
        yield {"kind": "torch float32 512x512 matmul loop", "threads": threads}
    finally:
        busy.terminate()
        busy.wait()


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m bench.sample", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--checkpoint", default="default", help="'default' or a model path")
    parser.add_argument("--persons", type=int, default=2)
    parser.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads")
    parser.add_argument("--repeats", type=int, default=50, help="timed single samples")
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--batch-repeats", type=int, default=5, help="timed batched decodes")
    parser.add_argument("--busy", action="store_true", help="time beside a CPU-bound process")
    parser.add_argument("--busy-threads", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args(argv)
    if min(args.persons, args.repeats, args.batch, args.batch_repeats) < 1 or args.warmup < 0:
        parser.error("--persons, --repeats, --batch and --batch-repeats must be ≥ 1")
    if args.device == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda: no CUDA device is available to this torch build")
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    with busy_process(args.busy_threads if args.busy else None) as busy:
        return run(args, busy)


def run(args: argparse.Namespace, busy: dict | None) -> dict:
    set_threads(args.threads)
    device = resolve_device(args.device)
    sampler, model = load_sampler(args.checkpoint, args.persons)
    if device.type != "cpu":
        sampler = DeviceSampler(sampler, device)
    sampler.threads = args.threads  # None: the sampler's own choice per request
    cfg = sampler.config
    action = sampler.class_names[0]
    sample_threads = sampler.threads_for(SampleRequest(action)) or torch.get_num_threads()
    log(
        f"{model}: {cfg.persons} person(s), T={cfg.frames}, {len(sampler.class_names)} classes, "
        f"{device}, {sample_threads} thread(s) per sample, {torch.get_num_threads()} batched"
        + (f", beside {busy['kind']} on {busy['threads']} thread(s)" if busy else "")
    )

    def one(seed: int) -> None:
        sampler.serve(SampleRequest(action, (seed,)))

    for seed in range(args.warmup):
        one(seed)
    single = [
        timed_ms(lambda s=seed: one(s), device)
        for seed in range(args.warmup, args.warmup + args.repeats)
    ]
    one = summary(single)
    log(f"  one sample: median {one['median']:.2f} ms over {args.repeats} (min {one['min']:.2f})")

    seeds = list(range(args.batch))
    latents_ms = timed_ms(lambda: sampler.latents(seeds), device)
    z = sampler.latents(seeds)
    labels = torch.arange(args.batch) % len(sampler.class_names)
    sampler.decode(z, labels)  # warm-up
    batched = [
        timed_ms(lambda: sampler.decode(z, labels), device) for _ in range(args.batch_repeats)
    ]
    many = summary(batched)
    log(
        f"  batch {args.batch}: decode median {many['median']:.1f} ms over {args.batch_repeats}, "
        f"latents {latents_ms:.1f} ms"
    )
    result = {
        "model": model,
        "persons": cfg.persons,
        "frames": cfg.frames,
        "ms_per_sample": round(one["median"], 3),
        "ms_per_sample_min": round(one["min"], 3),
        "ms_per_sample_max": round(one["max"], 3),
        "ms_per_sample_p90": round(float(np.percentile(single, 90)), 3),
        "ms_per_sample_mean": round(float(np.mean(single)), 3),
        "sample_threads": sample_threads,
        "busy": busy,
        "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "repeats": args.repeats,
        "batch": args.batch,
        "samples_per_s_batch256": round(args.batch / (many["median"] / 1000.0), 1),
        "ms_decode_batch256": round(many["median"], 2),
        "ms_latents_batch256": round(latents_ms, 2),
        "samples_per_s_batch256_with_latents": round(
            args.batch / ((many["median"] + latents_ms) / 1000.0), 1
        ),
        **machine_facts(device),
    }
    emit(result)
    return result


if __name__ == "__main__":
    main()
