"""This session's training-step changes against the code before them, in one process.

The machine's speed drifts by tens of per cent within minutes, so separate bench runs of
old and new code rarely compare. This bench builds one compiled bf16 trainer at the NTU-2P
shapes and alternates, iteration by iteration, between two modes::

    python -m bench.train_step_ab [--rounds 30] [--threads 2]

- ``before``: the session-6 computation: the generator's attention over time through SDPA
  (the math kernel in float32 with gradients, the fused kernel in bfloat16 without), its
  attention over persons on float32 copies, and the discriminator's gathered-mixing
  backward as one fused pass that recomputes the activation's gradient at every non-zero;
- ``after``: the code as it is (`written_attention` in float32, `short_attention` on the
  inputs as they are; `_leaky_bias_backward` then `_gathered_mixing_to`).

Both compute the same iteration up to rounding (tests check each against a reference).
Progress goes to stderr; the last stdout line is one JSON object with every iteration's
milliseconds per mode and their medians.
"""

# ruff: noqa: E402 (the allocator is tuned before torch is imported)
from __future__ import annotations

import argparse
import statistics
import time

from core.allocator import tune_for_training

ALLOCATOR = tune_for_training()  # before torch is imported (huge pages, a heap that keeps memory)

import tempfile

import torch
import torch.nn.functional as F
from torch.autograd.function import once_differentiable
from torch.nn.attention import SDPBackend, sdpa_kernel

import core.models.discriminator as discriminator_module
import core.models.generator as generator_module
from bench.common import CONFIGS, emit, log, machine_facts, random_dataset, set_threads
from core.training import Trainer, TrainingConfig

MODE = {"after": True}  # read inside the compiled generator: dynamo keeps a graph per value


def _session6_attention(q, k, v):
    """Session 6 on the CPU: SDPA's math kernel in float32 with gradients, its fused kernel
    in the activations' dtype (bfloat16) without."""
    q, k, v = (t.transpose(1, 2) for t in (q, k, v))
    if torch.is_grad_enabled():
        with sdpa_kernel([SDPBackend.MATH]):
            y = F.scaled_dot_product_attention(q.float(), k.float(), v.float())
        return y.to(q.dtype).transpose(1, 2)
    with sdpa_kernel([SDPBackend.FLASH_ATTENTION, SDPBackend.MATH]):
        return F.scaled_dot_product_attention(q, k, v).transpose(1, 2)


def _session6_short_attention(q, k, v):
    """Session 6: the persons' attention on float32 copies of q, k and v."""
    dtype = q.dtype
    q, k, v = q.float(), k.float(), v.float()
    scores = (q[:, :, None] * k[:, None]).sum(-1) * (q.shape[-1] ** -0.5)
    return (scores.softmax(dim=2)[..., None] * v[:, None]).sum(2).to(dtype)


def _session6_mixing_backward(grad, out, index_t, weight_t, slope: float):
    pre = torch.where(out > 0, grad, grad * slope)
    total = pre.to(torch.promote_types(pre.dtype, torch.float32)).sum((0, 1))
    return discriminator_module.gathered_mixing(pre, index_t, weight_t), total.to(out.dtype)


AFTER_ATTENTION = generator_module._time_attention
AFTER_SHORT_ATTENTION = generator_module.short_attention
AFTER_MIXING_BACKWARD = discriminator_module._GatheredMixing.backward
_compiled_session6_backward = torch.compile(_session6_mixing_backward, dynamic=False)


def _switchable_attention(q, k, v):
    return AFTER_ATTENTION(q, k, v) if MODE["after"] else _session6_attention(q, k, v)


def _switchable_short_attention(q, k, v):
    if MODE["after"]:
        return AFTER_SHORT_ATTENTION(q, k, v)
    return _session6_short_attention(q, k, v)


@once_differentiable
def _switchable_mixing_backward(ctx, grad):
    if MODE["after"]:
        return AFTER_MIXING_BACKWARD(ctx, grad)
    (out,) = ctx.saved_tensors
    grad_y, grad_bias = _compiled_session6_backward(
        grad.contiguous(), out, ctx.tables[2], ctx.tables[3], ctx.slope
    )
    return grad_y, grad_bias, None, None


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="python -m bench.train_step_ab")
    parser.add_argument("--rounds", type=int, default=30, help="iterations per mode")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args(argv)
    set_threads(args.threads)
    dataset = random_dataset(CONFIGS["ntu2p"], clips_per_class=2, seed=0)
    config = TrainingConfig(iterations=10**6, batch_size=64, bf16=True, compile=True, seed=0)
    generator_module._time_attention = _switchable_attention
    generator_module.short_attention = _switchable_short_attention
    discriminator_module._GatheredMixing.backward = staticmethod(_switchable_mixing_backward)
    try:
        with tempfile.TemporaryDirectory(prefix="bench-ab-") as out_dir:
            trainer = Trainer(dataset, out_dir, config)
            times: dict[str, list[float]] = {"before": [], "after": []}

            def use(mode: str) -> None:
                MODE["after"] = mode == "after"

            for mode in times:  # compile both modes' graphs first
                use(mode)
                for _ in range(2):
                    trainer.train_iteration()
            log(f"warmed up; {args.rounds} alternating rounds, {torch.get_num_threads()} threads")
            for _ in range(args.rounds):
                for mode, series in times.items():
                    use(mode)
                    start = time.perf_counter()
                    trainer.train_iteration()
                    series.append(round((time.perf_counter() - start) * 1000, 1))
    finally:
        generator_module._time_attention = AFTER_ATTENTION
        generator_module.short_attention = AFTER_SHORT_ATTENTION
        discriminator_module._GatheredMixing.backward = staticmethod(AFTER_MIXING_BACKWARD)
    result = {
        "config": "NTU-2P",
        "batch": 64,
        "bf16": True,
        "compile": True,
        "rounds": args.rounds,
        **{f"median_ms_{m}": round(statistics.median(v), 1) for m, v in times.items()},
        **{f"min_ms_{m}": min(v) for m, v in times.items()},
        "ms": times,
        "allocator": ALLOCATOR,
        **machine_facts(torch.device("cpu")),
    }
    emit(result)
    return result


if __name__ == "__main__":
    main()
