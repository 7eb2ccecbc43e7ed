"""The fast kernel set against the reference one: values and gradients through the switch."""

import copy

import numpy as np
import pytest
import torch
from toy_data import SMALL_D_WIDTHS, small_generator_config, toy_dataset

from core.models.discriminator import DiscriminatorConfig, GraphDiscriminator
from core.models.generator import ActFormerGenerator, GeneratorConfig
from core.models.kernels import (
    build_discriminator,
    compiled_for_training,
    kernels_of,
    prepare_for_sampling,
    use_kernels,
)
from core.models.kernels.discriminator_kernels import (
    FastGraphTemporalConv,
    gather_tables,
    gathered_mixing,
    temporal_windows,
    weight_and_spectral_norm,
)
from core.models.kernels.generator_kernels import FastSelfAttention, written_attention
from core.skeleton import NTU25
from core.training import Trainer, TrainingConfig

FP32 = {"atol": 1e-4, "rtol": 1e-4}
BF16 = {"atol": 0.1, "rtol": 0.1}  # outputs; gradients: relative error of their norm
BF16_GRAD = 0.1


def _pair(module: torch.nn.Module, **options):
    """(reference, fast) copies of ``module`` with the same parameters and buffers."""
    return use_kernels(module, "reference"), use_kernels(copy.deepcopy(module), "fast", **options)


def _grads(out, inputs):
    weights = torch.arange(out.numel(), dtype=out.dtype).view_as(out) / out.numel()
    return torch.autograd.grad((out.float().square() * weights).sum(), inputs)


def _check_same(reference, fast, run, tol):
    """``run(model) -> (output, inputs)``: same outputs, same gradients, same state."""
    outs = [run(model) for model in (reference, fast)]
    torch.testing.assert_close(outs[1][0].float(), outs[0][0].float(), **tol)
    grads = [_grads(out, inputs) for out, inputs in outs]
    if tol is BF16:  # all gradients as one vector (some are ~0: the keys' bias)
        got, want = (torch.cat([g.float().flatten() for g in gs]) for gs in grads[::-1])
        assert (got - want).norm() / want.norm() < BF16_GRAD
    else:
        for got, want in zip(grads[1], grads[0], strict=True):
            torch.testing.assert_close(got, want, **tol)
    for key, value in reference.state_dict().items():  # spectral-norm vectors stepped alike
        torch.testing.assert_close(fast.state_dict()[key], value, **tol)


# --- the switch ------------------------------------------------------------------------


def test_the_switch_keeps_parameters_state_and_goes_back():
    torch.manual_seed(0)
    cfg = GeneratorConfig(num_classes=3, persons=2, width=40, heads=4, frames=8)
    gen = ActFormerGenerator(cfg)
    params = dict(gen.named_parameters())
    keys = list(gen.state_dict())
    assert kernels_of(gen) == "reference"
    assert use_kernels(gen, "fast") is gen and kernels_of(gen) == "fast"
    assert isinstance(gen.tformers[0].attn, FastSelfAttention)
    assert list(gen.state_dict()) == keys
    assert all(p is params[name] for name, p in gen.named_parameters())
    use_kernels(gen, "reference")
    assert kernels_of(gen) == "reference" and type(gen.tformers[0].attn).__name__ == "SelfAttention"
    disc = build_discriminator(
        DiscriminatorConfig(3, 25, list(NTU25.bones), widths=SMALL_D_WIDTHS), "fast"
    )
    assert [layer.method for layer in disc.layers] == ["conv", "conv", "conv", "matmul"]
    assert [layer.gathered for layer in disc.layers] == [True, False, False, False]
    use_kernels(disc, "fast", double_backward=True)
    assert not any(layer.gathered for layer in disc.layers) and not disc.compiled
    assert list(disc.state_dict()) == list(GraphDiscriminator(disc.cfg).state_dict())
    with pytest.raises(ValueError, match="kernels must be one of reference, fast"):
        use_kernels(disc, "quick")


# --- generator -------------------------------------------------------------------------


def _generator_run(cfg, n=3):
    torch.manual_seed(1)
    z = torch.randn(n, cfg.frames, cfg.latent_channels, requires_grad=True)
    labels = torch.arange(n) % cfg.num_classes

    def run(model):
        return model(z, labels), [z, *model.parameters()]

    return run


@pytest.mark.parametrize("persons", [1, 3])
@pytest.mark.parametrize("sn", [True, False])
@pytest.mark.parametrize("train", [True, False])
def test_fast_generator_equals_reference_fp32(persons, sn, train):
    torch.manual_seed(0)
    cfg = GeneratorConfig(num_classes=3, persons=persons, width=40, heads=4, frames=12,
                          latent_channels=8, use_spectral_norm=sn)  # fmt: skip
    reference, fast = _pair(ActFormerGenerator(cfg).train(train))
    _check_same(reference, fast, _generator_run(cfg), FP32)


def test_fast_generator_equals_reference_bf16():
    torch.manual_seed(0)
    cfg = GeneratorConfig(num_classes=3, persons=2, width=40, heads=4, frames=12, latent_channels=8)
    reference, fast = _pair(ActFormerGenerator(cfg))
    run = _generator_run(cfg)

    def autocast_run(model):
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return run(model)

    _check_same(reference, fast, autocast_run, BF16)


def test_compiled_fast_generator_equals_reference():
    torch.manual_seed(0)
    cfg = GeneratorConfig(num_classes=3, persons=2, width=40, heads=4, frames=12, latent_channels=8)
    reference, fast = _pair(ActFormerGenerator(cfg))
    compiled = compiled_for_training(fast)
    assert compiled is not fast and compiled_for_training(reference) is reference
    z, labels = torch.randn(3, 12, 8, requires_grad=True), torch.tensor([0, 1, 2])
    got, want = compiled(z, labels), reference(z, labels)
    torch.testing.assert_close(got, want, **FP32)
    grads = [_grads(y, [z, *m.parameters()]) for y, m in ((got, fast), (want, reference))]
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(a, b, **FP32)
    with torch.no_grad():
        torch.testing.assert_close(compiled(z, labels), reference(z, labels), **FP32)


def test_written_attention_is_softmax_attention_for_large_scores():
    torch.manual_seed(0)
    q, k, v = (torch.randn(2, 3, 7, 5, dtype=torch.float64) * 30 for _ in range(3))
    want = torch.softmax(q @ k.transpose(-1, -2) / 5**0.5, -1) @ v  # overflows without the max
    torch.testing.assert_close(written_attention(q, k, v), want)
    q.requires_grad_(True)
    assert torch.autograd.gradcheck(lambda t: written_attention(t, k, v), (q,))


def test_prepare_for_sampling_keeps_the_output_and_training_drops_the_frozen_projection():
    cfg = GeneratorConfig(num_classes=3, persons=2, width=40, heads=4, frames=8)

    def fresh():  # not deep copies: those share the parametrised classes that baking edits
        torch.manual_seed(0)
        return ActFormerGenerator(cfg).eval()

    z, labels = torch.randn(2, 8, cfg.latent_channels), torch.tensor([0, 2])
    with torch.no_grad():
        before = fresh()(z, labels)
    with pytest.raises(ValueError, match="bake the spectral norm"):
        use_kernels(fresh(), "fast").tformers[0].attn.freeze()
    for kernels in ("reference", "fast"):
        baked = prepare_for_sampling(fresh(), kernels)
        assert kernels_of(baked) == kernels and not baked.training
        with torch.no_grad():
            torch.testing.assert_close(baked(z, labels), before, atol=1e-5, rtol=1e-5)
    attn = baked.tformers[0].attn
    assert attn.frozen_qkv_weight is not None
    with torch.no_grad():
        attn.q.weight.mul_(2)  # a frozen layer keeps its precomputed projection ...
        frozen = baked(z, labels)
        baked.train()  # ... until training mode drops it
        assert attn.frozen_qkv_weight is None
        baked.eval()
        assert not torch.allclose(baked(z, labels), frozen)
    assert "frozen_qkv_weight" not in "".join(baked.state_dict())


# --- discriminator ---------------------------------------------------------------------


def _discriminator_run(cfg, n=4, frames=32):
    torch.manual_seed(1)
    x = torch.randn(n, cfg.persons, frames, cfg.vertices, cfg.channels, requires_grad=True)
    labels = torch.arange(n) % cfg.num_classes

    def run(model):
        return model(x, labels), [x, *model.parameters()]

    return run


@pytest.mark.parametrize("persons", [1, 2])
@pytest.mark.parametrize("filter_norm", ["per-joint", "stack"])
@pytest.mark.parametrize("sn", [True, False])
@pytest.mark.parametrize("double_backward", [True, False])  # eager, and gathered + compiled
def test_fast_discriminator_equals_reference_fp32(persons, filter_norm, sn, double_backward):
    torch.manual_seed(0)
    cfg = DiscriminatorConfig(3, 25, list(NTU25.bones), persons=persons, widths=(8, 8, 16, 16, 32),
                              use_spectral_norm=sn, filter_norm=filter_norm)  # fmt: skip
    reference, fast = _pair(GraphDiscriminator(cfg), double_backward=double_backward)
    _check_same(reference, fast, _discriminator_run(cfg), FP32)


@pytest.mark.parametrize("double_backward", [True, False])
def test_fast_discriminator_equals_reference_bf16(double_backward):
    torch.manual_seed(0)
    cfg = DiscriminatorConfig(3, 25, list(NTU25.bones), persons=2, widths=(8, 8, 16, 16, 32))
    reference, fast = _pair(GraphDiscriminator(cfg), double_backward=double_backward)
    run = _discriminator_run(cfg)

    def autocast_run(model):
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return run(model)

    _check_same(reference, fast, autocast_run, BF16)


def test_gradient_penalty_through_the_fast_discriminator_equals_reference():
    torch.manual_seed(0)
    cfg = DiscriminatorConfig(3, 25, list(NTU25.bones), persons=2, widths=(8, 8, 16, 16, 32))
    reference, fast = _pair(GraphDiscriminator(cfg), double_backward=True)
    run = _discriminator_run(cfg)
    penalties = []
    for model in (reference, fast):
        score, (x, *params) = run(model)
        (grad,) = torch.autograd.grad(score.sum(), x, create_graph=True)
        penalty = ((grad.flatten(1).norm(dim=1) - 1) ** 2).mean()
        penalties.append((penalty, torch.autograd.grad(penalty, params, allow_unused=True)))
    torch.testing.assert_close(penalties[1][0], penalties[0][0], **FP32)
    for got, want in zip(penalties[1][1], penalties[0][1], strict=True):
        assert (got is None) == (want is None)
        if want is not None:
            torch.testing.assert_close(got, want, **FP32)


def test_gathered_mixing_refuses_second_derivatives():
    from core.models.discriminator import GraphTemporalConv

    torch.manual_seed(0)
    layer = GraphTemporalConv(2, 3, torch.rand(2, 3, 4).numpy(), 3, 1, sn=False)
    layer = use_kernels(layer, "fast")
    layer.method, layer.gathered = "conv", True
    x = torch.randn(2, 6, 4, 2, requires_grad=True)  # (N, T, V, C)
    scale = torch.randn(2, 6, 3, 3, requires_grad=True)  # stands for the layers above
    (grad,) = torch.autograd.grad((layer(x) * scale).sum(), x, create_graph=True)
    with pytest.raises(RuntimeError, match="once_differentiable"):
        grad.square().sum().backward()  # what a gradient penalty does


@pytest.mark.parametrize("kernel, stride", [(5, 1), (4, 2)])
@pytest.mark.parametrize("method, gathered", [("conv", False), ("conv", True), ("matmul", False)])
def test_fast_graph_conv_layouts_equal_the_reference_layer(kernel, stride, method, gathered):
    from core.models.discriminator import GraphTemporalConv

    torch.manual_seed(0)
    mixing = torch.rand(2, 3, 4)  # K = 2 partitions, 4 joints pooled onto 3
    mixing[torch.rand(2, 3, 4) < 0.4] = 0  # sparse, with rows of different lengths
    mixing[1, 2] = 0  # and one empty row
    reference = GraphTemporalConv(5, 6, mixing.numpy(), kernel, stride, sn=False).double()
    with torch.no_grad():
        reference.bias.normal_()
    fast = use_kernels(copy.deepcopy(reference), "fast")
    fast.method, fast.gathered = method, gathered
    assert isinstance(fast, FastGraphTemporalConv)
    x = torch.randn(3, 4, 5, 11, dtype=torch.float64, requires_grad=True) * 3  # (N, V, C, T)
    # fast layouts: (N, T, V, C) for "conv", (V, C, T, N) for "matmul"
    to, back = {"conv": ((0, 3, 1, 2), (0, 2, 3, 1)), "matmul": ((1, 2, 3, 0), (3, 0, 1, 2))}[
        method
    ]
    got = fast(x.permute(*to).contiguous()).permute(*back)
    want = reference(x)
    torch.testing.assert_close(got, want)
    for a, b in zip(_grads(got, [x, fast.filters.weight, fast.bias]),
                    _grads(want, [x, reference.filters.weight, reference.bias]), strict=True):  # fmt: skip
        torch.testing.assert_close(a, b)


def test_gather_tables_rebuild_the_matrix_and_gathered_mixing_is_its_product():
    matrix = torch.tensor([[0.0, 2.0, 0.0, -1.0], [0.0, 0.0, 0.0, 0.0], [3.0, 0.0, 0.5, 0.25]])
    index, weight = gather_tables(matrix)
    assert index.shape == weight.shape == (3, 3)  # the longest row has 3 non-zeros
    rebuilt = torch.zeros_like(matrix).scatter_add_(1, index, weight)
    assert torch.equal(rebuilt, matrix)
    y = torch.randn(7, 4, 5, dtype=torch.float64)
    torch.testing.assert_close(gathered_mixing(y, index, weight), matrix.double() @ y)


@pytest.mark.parametrize(
    "frames, kernel, stride, padding", [(7, 4, 2, 1), (12, 5, 1, 2), (9, 3, 3, 0)]
)
def test_temporal_windows_values_and_gradients(frames, kernel, stride, padding):
    x = torch.randn(2, 3, frames, 4, dtype=torch.float64, requires_grad=True)  # (V, C, T, N)
    windows = temporal_windows(x, kernel, stride, padding)
    padded = torch.nn.functional.pad(x.transpose(2, 3), (padding, padding)).transpose(2, 3)
    t_out = (frames + 2 * padding - kernel) // stride + 1
    for tap in range(kernel):
        for t in range(t_out):
            assert torch.equal(windows[:, :, tap, t], padded[:, :, stride * t + tap])
    assert torch.autograd.gradcheck(lambda t: temporal_windows(t, kernel, stride, padding), (x,))


def test_output_side_spectral_norm_equals_the_parametrised_weight():
    from core.models.discriminator import _maybe_sn, _Weight

    torch.manual_seed(0)
    layers = [_maybe_sn(_Weight(6, 9), True) for _ in range(2)]
    layers[1].load_state_dict(layers[0].state_dict())
    x = torch.randn(9, 4)
    for _ in range(3):  # training-mode calls: both run one power-iteration step each
        expected = layers[0].weight @ x
        weight, sigma = weight_and_spectral_norm(layers[1])
        torch.testing.assert_close((weight @ x) / sigma, expected)
        grads = [torch.autograd.grad(y.square().sum(), layer.parametrizations.weight.original)
                 for y, layer in (((weight @ x) / sigma, layers[1]), (expected, layers[0]))]  # fmt: skip
        torch.testing.assert_close(*[g[0] for g in grads])
    for key, value in layers[0].state_dict().items():
        torch.testing.assert_close(layers[1].state_dict()[key], value)


# --- training and sampling -------------------------------------------------------------


@pytest.mark.parametrize("loss", ["hinge", "wgan-gp"])
def test_training_with_fast_kernels_gives_the_reference_losses(tmp_path, loss):
    dataset = toy_dataset()
    losses = {}
    for kernels in ("reference", "fast"):
        config = TrainingConfig(iterations=20, batch_size=8, seed=3, loss=loss, kernels=kernels,
                                precision="fp32", checkpoint_every=100)  # fmt: skip
        trainer = Trainer(dataset, tmp_path / kernels, config, small_generator_config(dataset),
                          SMALL_D_WIDTHS)  # fmt: skip
        assert kernels_of(trainer.generator) == kernels == kernels_of(trainer.discriminator)
        losses[kernels] = [trainer.train_iteration() for _ in range(20)]
    # float rounding grows through the GAN's feedback (Adam with β1 = 0 turns tiny gradient
    # differences into whole steps): tight at first, looser by iteration 20
    for i, (fast, reference) in enumerate(zip(losses["fast"], losses["reference"], strict=True)):
        rel = 1e-3 if i < 5 else 2e-2
        for key, value in reference.items():
            assert fast[key] == pytest.approx(value, rel=rel, abs=rel), (i, key, losses)


@pytest.mark.parametrize("kernels", ["reference", "fast"])
def test_shipped_models_sample_their_golden_clips(kernels):
    """Today's code samples each shipped model as the commit that recorded its golden clips
    did (``tests/golden.py``; rerun it for a model that is shipped anew)."""
    from core.sampling import MotionSampler
    from tests.golden import GOLDEN, SEEDS, weights_sha256

    golden = np.load(GOLDEN)
    for persons in (1, 2, 3, 5):
        recorded = str(golden[f"{persons}p_sha256"])
        assert weights_sha256(persons) == recorded, (
            f"the shipped {persons}P model is not the one its golden clips were sampled from: "
            f"run python -m tests.golden {persons}"
        )
        sampler = MotionSampler.load_default(persons)
        use_kernels(sampler.generator, kernels)  # the sampler prepares the fast set
        assert kernels_of(sampler.generator) == kernels
        for a, action in enumerate(golden[f"{persons}p_actions"]):
            for seed in SEEDS:
                joints = sampler.sample(str(action), seed).joints[:, ::4]
                want = golden[f"{persons}p_{a}_{seed}"]
                assert np.abs(joints - want).max() < 1e-5, (persons, action, seed)
