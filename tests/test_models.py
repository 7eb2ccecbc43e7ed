import pytest
import torch

from core.models.discriminator import (
    BlockSpectralNorm,
    DiscriminatorConfig,
    GraphDiscriminator,
    GraphTemporalConv,
    gather_tables,
    gathered_mixing,
    temporal_windows,
)
from core.models.generator import (
    ActFormerGenerator,
    GeneratorConfig,
    SelfAttention,
    written_attention,
)
from core.skeleton import NTU25


def n_params(module):
    return sum(p.numel() for p in module.parameters())


def test_generator_parameter_counts_match_reference():
    # reference-implementation facts: NTU-1P 715,075; NTU-2P 1,358,075 (free PE table)
    assert n_params(ActFormerGenerator(GeneratorConfig(num_classes=94))) == 715_075
    two = ActFormerGenerator(
        GeneratorConfig(num_classes=26, persons=2, positional_encoding="independent")
    )
    assert n_params(two) == 1_358_075
    factored = n_params(ActFormerGenerator(GeneratorConfig(num_classes=26, persons=2)))
    assert abs(factored - 1_358_075) / 1_358_075 < 0.05


def _reference_attention(attn: SelfAttention, x: torch.Tensor) -> torch.Tensor:
    """Multi-head attention written out per head: softmax(q k^T / sqrt(d)) v, then proj."""
    heads, d = attn.heads, x.shape[-1] // attn.heads
    q, k, v = (layer(x) for layer in (attn.q, attn.k, attn.v))
    outs = []
    for h in range(heads):
        sl = slice(h * d, (h + 1) * d)
        scores = q[..., sl] @ k[..., sl].transpose(-1, -2) / d**0.5
        outs.append(scores.softmax(-1) @ v[..., sl])
    return attn.proj(torch.cat(outs, dim=-1))


@pytest.mark.parametrize("tokens", [2, 5, 61])  # I-Former (short path) and T-Former lengths
def test_self_attention_matches_per_head_formula_values_and_gradients(tokens):
    torch.manual_seed(0)
    attn = SelfAttention(GeneratorConfig(num_classes=3, width=40, heads=4)).eval()
    x = torch.randn(6, tokens, 40, requires_grad=True)
    got = attn(x)
    (grad_got,) = torch.autograd.grad(got.square().sum(), x)
    want = _reference_attention(attn, x)
    (grad_want,) = torch.autograd.grad(want.square().sum(), x)
    torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(grad_got, grad_want, atol=1e-4, rtol=1e-4)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        low = attn(x)
    assert low.dtype == torch.bfloat16
    torch.testing.assert_close(low.float(), want.detach(), atol=0.05, rtol=0.05)


@pytest.mark.parametrize("tokens", [2, 61])  # compiled `short_attention`, `written_attention`
def test_compiled_attention_matches_per_head_formula_values_and_gradients(tokens):
    torch.manual_seed(0)
    attn = SelfAttention(GeneratorConfig(num_classes=3, width=40, heads=4)).eval()
    compiled = torch.compile(attn, dynamic=False)
    x = torch.randn(6, tokens, 40, requires_grad=True)
    got, want = compiled(x), _reference_attention(attn, x)
    torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-5)
    grads = [torch.autograd.grad(y.square().sum(), x)[0] for y in (got, want)]
    torch.testing.assert_close(*grads, atol=1e-4, rtol=1e-4)
    with torch.no_grad():
        torch.testing.assert_close(compiled(x), want.detach(), atol=1e-5, rtol=1e-5)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            low = compiled(x)
    assert low.dtype == torch.bfloat16
    torch.testing.assert_close(low.float(), want.detach(), atol=0.05, rtol=0.05)


def test_written_attention_is_softmax_attention_for_large_scores():
    torch.manual_seed(0)
    q, k, v = (torch.randn(2, 3, 7, 5, dtype=torch.float64) * 30 for _ in range(3))
    want = torch.softmax(q @ k.transpose(-1, -2) / 5**0.5, -1) @ v  # overflows without the max
    torch.testing.assert_close(written_attention(q, k, v), want)
    q.requires_grad_(True)
    assert torch.autograd.gradcheck(lambda t: written_attention(t, k, v), (q,))


def test_discriminator_parameter_count_near_reference():
    d = GraphDiscriminator(
        DiscriminatorConfig(num_classes=26, vertices=25, edges=list(NTU25.bones), persons=2)
    )
    assert abs(n_params(d) - 5_174_593) / 5_174_593 < 0.01


@pytest.mark.parametrize(
    "overrides",
    [
        {},
        {"positional_encoding": "independent"},
        {"positional_encoding": "sinusoidal"},
        {"interaction": "concat"},
        {"shared_latent": False},
    ],
)
def test_generator_variants_output_shapes_and_unit_limbs(overrides):
    cfg = GeneratorConfig(
        num_classes=5, persons=3, frames=20, latent_channels=16, width=64, heads=4, **overrides
    )
    g = ActFormerGenerator(cfg).eval()
    z_shape = (2, 20, 16) if cfg.shared_latent else (2, 3, 20, 16)
    out = g(torch.randn(z_shape), torch.tensor([0, 4]))
    assert out.shape == (2, 3, 20, 25, 3)
    torch.testing.assert_close(out[..., 1:, :].norm(dim=-1), torch.ones(2, 3, 20, 24))


def test_shared_latent_and_person_encoding_make_persons_differ_but_share_input():
    cfg = GeneratorConfig(num_classes=2, persons=2, frames=10, latent_channels=8, width=32, heads=4)
    g = ActFormerGenerator(cfg).eval()
    with torch.no_grad():
        g.positions.person.zero_()  # no person encoding: shared z gives identical persons
        same = g(torch.randn(1, 10, 8), torch.tensor([1]))
        torch.testing.assert_close(same[:, 0], same[:, 1])
        g.positions.person.normal_()
        diff = g(torch.randn(1, 10, 8), torch.tensor([1]))
    assert (diff[:, 0] - diff[:, 1]).abs().max() > 1e-3


def test_generator_depends_on_label():
    cfg = GeneratorConfig(num_classes=3, frames=10, latent_channels=8, width=32, heads=4)
    g = ActFormerGenerator(cfg).eval()
    z = torch.randn(1, 10, 8)
    assert (g(z, torch.tensor([0])) - g(z, torch.tensor([2]))).abs().max() > 1e-4


def test_rot6d_output_head():
    cfg = GeneratorConfig(
        num_classes=3, vertices=25, channels=6, frames=10, latent_channels=8, output="rot6d"
    )
    out = ActFormerGenerator(cfg).eval()(torch.randn(2, 10, 8), torch.tensor([0, 1]))
    a, b = out[..., :24, :3], out[..., :24, 3:]
    torch.testing.assert_close(a.norm(dim=-1), torch.ones(2, 1, 10, 24))
    torch.testing.assert_close((a * b).sum(-1), torch.zeros(2, 1, 10, 24), atol=1e-5, rtol=0)


def test_discriminator_scores_and_conditioning():
    cfg = DiscriminatorConfig(
        num_classes=4, vertices=25, edges=list(NTU25.bones), persons=2, widths=(8, 8, 8, 8, 8)
    )
    d = GraphDiscriminator(cfg)
    x = torch.randn(3, 2, 60, 25, 3)
    scores = d(x, torch.tensor([0, 1, 2]))
    assert scores.shape == (3,)
    assert not torch.allclose(d(x, torch.tensor([0, 0, 0])), d(x, torch.tensor([3, 3, 3])))
    # persons are concatenated, not pooled: swapping them changes the score
    assert not torch.allclose(d(x, torch.tensor([0, 1, 2])), d(x.flip(1), torch.tensor([0, 1, 2])))


def test_discriminator_sees_motion_difference():
    cfg = DiscriminatorConfig(
        num_classes=1, vertices=25, edges=list(NTU25.bones), widths=(8, 8, 8, 8, 8)
    )
    d = GraphDiscriminator(cfg).eval()
    x = torch.randn(1, 1, 60, 25, 3, requires_grad=True)
    d(x, torch.tensor([0])).sum().backward()
    assert x.grad.abs().sum() > 0


def test_frozen_attention_gives_the_same_output_and_training_drops_it():
    from core.sampling import bake_spectral_norm

    torch.manual_seed(0)
    cfg = GeneratorConfig(num_classes=3, persons=2, width=40, heads=4, frames=8)
    gen = ActFormerGenerator(cfg).eval()
    z, labels = torch.randn(2, 8, cfg.latent_channels), torch.tensor([0, 2])
    with torch.no_grad():
        before = gen(z, labels)
    attn = gen.tformers[0].attn
    with pytest.raises(ValueError, match="bake the spectral norm"):
        attn.freeze()
    bake_spectral_norm(gen)
    assert attn.frozen_qkv_weight is not None
    with torch.no_grad():
        torch.testing.assert_close(gen(z, labels), before, atol=1e-6, rtol=1e-6)
        attn.q.weight.mul_(2)  # a frozen layer keeps its precomputed projection ...
        frozen = gen(z, labels)
        gen.train()  # ... until training mode drops it
        assert attn.frozen_qkv_weight is None
        gen.eval()
        assert not torch.allclose(gen(z, labels), frozen)
    assert "frozen_qkv_weight" not in "".join(gen.state_dict())


def test_block_spectral_norm_gives_each_block_unit_spectral_norm():
    torch.manual_seed(0)
    weight = torch.randn(5 * 6, 4) * torch.arange(1, 6).repeat_interleave(6)[:, None]
    norm = BlockSpectralNorm(weight, blocks=5)
    for _ in range(30):  # training-mode calls run the power iteration
        normed = norm(weight)
    blocks = normed.view(5, 6, 4)
    torch.testing.assert_close(torch.linalg.matrix_norm(blocks, ord=2), torch.ones(5))
    # the whole stack's norm is then above 1, whereas "stack" would make it exactly 1
    assert torch.linalg.matrix_norm(normed, ord=2) > 1.5
    norm.eval()  # eval mode reuses the vectors: same output
    torch.testing.assert_close(norm(weight), normed)
    with pytest.raises(ValueError, match="does not split into 7 blocks"):
        BlockSpectralNorm(weight, blocks=7)


@pytest.mark.parametrize("filter_norm", ["stack", "per-joint"])
def test_discriminator_filter_norms_bound_the_filters_as_documented(filter_norm):
    cfg = DiscriminatorConfig(
        num_classes=4, vertices=25, edges=list(NTU25.bones), filter_norm=filter_norm
    )
    d = GraphDiscriminator(cfg)
    layer = d.layers[1]
    assert isinstance(layer, GraphTemporalConv)
    for _ in range(20):
        w = layer.filters.weight
    v_in = layer.mixing.shape[2]
    per_joint = torch.linalg.matrix_norm(w.detach().view(v_in, -1, w.shape[1]), ord=2)
    whole = torch.linalg.matrix_norm(w.detach(), ord=2)
    if filter_norm == "stack":
        assert abs(whole.item() - 1) < 0.05 and per_joint.max() < 0.9
    else:
        # a power-iteration estimate of σ: within a few per cent after 35 iterations
        torch.testing.assert_close(per_joint, torch.ones(v_in), atol=0.05, rtol=0)
        assert whole > 1.5
    assert sum(p.numel() for p in d.parameters()) == sum(
        p.numel()
        for p in GraphDiscriminator(DiscriminatorConfig(4, 25, list(NTU25.bones))).parameters()
    )
    with pytest.raises(ValueError, match="filter_norm must be"):
        DiscriminatorConfig(num_classes=4, vertices=25, filter_norm="global")


def _reference_graph_conv(layer: GraphTemporalConv, x: torch.Tensor) -> torch.Tensor:
    """Per input joint and partition: a plain conv1d over time, then the joint mixing.

    ``x (N, V_in, C_in, T)`` → ``(N, V_out, C_out, T')``.
    """
    k, v_out, v_in = layer.mixing.shape
    n, _, c_in, _ = x.shape
    weight = layer.filters.weight.view(v_in, k, layer.n_out, c_in, layer.kernel)
    out = 0
    for v in range(v_in):
        for part in range(k):
            y = torch.nn.functional.conv1d(
                x[:, v], weight[v, part], stride=layer.stride, padding=layer.padding
            )  # (N, C_out, T')
            out = out + layer.mixing[part, :, v, None, None, None].to(x.dtype) * y[None]
    out = out.permute(1, 0, 2, 3) + layer.bias.to(x.dtype)
    return torch.nn.functional.leaky_relu(out, 0.2)  # (N, V_out, C_out, T')


@pytest.mark.parametrize("kernel, stride", [(5, 1), (4, 2)])
def test_graph_conv_methods_match_per_joint_convolutions(kernel, stride):
    torch.manual_seed(0)
    mixing = torch.rand(2, 3, 4)  # K = 2 partitions, 4 joints pooled onto 3
    mixing[torch.rand(2, 3, 4) < 0.4] = 0  # sparse, with rows of different lengths
    mixing[1, 2] = 0  # and one empty row
    layers = {
        m: GraphTemporalConv(5, 6, mixing.numpy(), kernel, stride, sn=False, method=m).double()
        for m in ("conv", "matmul", "gathered")
    }
    with torch.no_grad():
        layers["conv"].bias.normal_()
    for method in ("matmul", "gathered"):
        layers[method].load_state_dict(layers["conv"].state_dict())
    layers["gathered"].method, layers["gathered"].compiled_mixing = "conv", True
    x = torch.randn(3, 4, 5, 11, dtype=torch.float64, requires_grad=True)  # (N, V, C, T)
    x = x * 3  # both sides of the activation's kink
    expected = _reference_graph_conv(layers["conv"], x)
    # (N, T, V, C) for "conv" (and "gathered"), (V, C, T, N) for "matmul"
    layouts = {"conv": (0, 3, 1, 2), "matmul": (1, 2, 3, 0), "gathered": (0, 3, 1, 2)}
    back = {"conv": (0, 2, 3, 1), "matmul": (3, 0, 1, 2), "gathered": (0, 2, 3, 1)}
    grads = []
    for name, layer in layers.items():
        out = layer(x.permute(*layouts[name]).contiguous()).permute(*back[name])
        torch.testing.assert_close(out, expected)
        loss = (out.square() * torch.arange(out.numel()).view_as(out)).sum()
        grads.append(torch.autograd.grad(loss, [x, layer.filters.weight, layer.bias]))
    for a, b, c in zip(*grads, strict=True):
        torch.testing.assert_close(a, b)
        torch.testing.assert_close(c, b)


def test_gather_tables_rebuild_the_matrix_and_gathered_mixing_is_its_product():
    matrix = torch.tensor([[0.0, 2.0, 0.0, -1.0], [0.0, 0.0, 0.0, 0.0], [3.0, 0.0, 0.5, 0.25]])
    index, weight = gather_tables(matrix)
    assert index.shape == weight.shape == (3, 3)  # the longest row has 3 non-zeros
    rebuilt = torch.zeros_like(matrix).scatter_add_(1, index, weight)
    assert torch.equal(rebuilt, matrix)
    y = torch.randn(7, 4, 5, dtype=torch.float64)
    torch.testing.assert_close(gathered_mixing(y, index, weight), matrix.double() @ y)


def test_compiled_mixing_refuses_second_derivatives():
    torch.manual_seed(0)
    layer = GraphTemporalConv(2, 3, torch.rand(2, 3, 4).numpy(), 3, 1, sn=False, method="conv")
    layer.compiled_mixing = True
    x = torch.randn(2, 6, 4, 2, requires_grad=True)  # (N, T, V, C)
    scale = torch.randn(2, 6, 3, 3, requires_grad=True)  # stands for the layers above
    (grad,) = torch.autograd.grad((layer(x) * scale).sum(), x, create_graph=True)
    with pytest.raises(RuntimeError, match="once_differentiable"):
        grad.square().sum().backward()  # what a gradient penalty does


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


def test_final_layer_norm_on_the_output_equals_the_parametrised_weight():
    from core.models.discriminator import _weight_and_spectral_norm

    torch.manual_seed(0)
    layers = [_maybe_sn_weight(6, 9) for _ in range(2)]
    layers[1].load_state_dict(layers[0].state_dict())
    x = torch.randn(9, 4)
    for _ in range(3):  # training-mode calls: both run one power-iteration step each
        expected = layers[0].weight @ x
        weight, sigma = _weight_and_spectral_norm(layers[1])
        torch.testing.assert_close((weight @ x) / sigma, expected)
        grads = [torch.autograd.grad(y.square().sum(), layer.parametrizations.weight.original)
                 for y, layer in (((weight @ x) / sigma, layers[1]), (expected, layers[0]))]  # fmt: skip
        torch.testing.assert_close(*[g[0] for g in grads])
    for key, value in layers[0].state_dict().items():
        torch.testing.assert_close(layers[1].state_dict()[key], value)


def _maybe_sn_weight(rows, cols):
    from core.models.discriminator import _maybe_sn, _Weight

    return _maybe_sn(_Weight(rows, cols), True)


def test_compiled_kernels_give_the_discriminator_the_same_scores_and_gradients():
    torch.manual_seed(0)
    cfg = DiscriminatorConfig(3, 25, list(NTU25.bones), persons=2, widths=(8, 8, 16, 16, 32))
    disc = GraphDiscriminator(cfg).eval()  # eval: spectral norms keep their vectors
    x = torch.randn(4, 2, 32, 25, 3, requires_grad=True)
    labels = torch.tensor([0, 1, 2, 1])
    results = []
    for compiled in (False, True):
        disc.use_compiled_kernels(compiled)
        assert disc.layers[0].compiled_mixing == compiled and not disc.layers[1].compiled_mixing
        scores = disc(x, labels)
        weights = [disc.layers[0].bias, disc.layers[0].filters.parametrizations.weight.original]
        grads = torch.autograd.grad((scores * torch.arange(1.0, 5.0)).sum(), [x, *weights])
        results.append((scores.detach(), grads))
    torch.testing.assert_close(results[1][0], results[0][0])
    for a, b in zip(results[1][1], results[0][1], strict=True):
        torch.testing.assert_close(a, b)
