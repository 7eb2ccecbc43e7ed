import pytest
import torch

from core.models.discriminator import (
    BlockSpectralNorm,
    DiscriminatorConfig,
    GraphDiscriminator,
    GraphTemporalConv,
)
from core.models.generator import ActFormerGenerator, GeneratorConfig, SelfAttention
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
def test_graph_conv_matches_per_joint_convolutions(kernel, stride):
    torch.manual_seed(0)
    mixing = torch.rand(2, 3, 4)  # K = 2 partitions, 4 joints pooled onto 3
    mixing[torch.rand(2, 3, 4) < 0.4] = 0
    layer = GraphTemporalConv(5, 6, mixing.numpy(), kernel, stride, sn=False).double()
    with torch.no_grad():
        layer.bias.normal_()
    x = torch.randn(3, 4, 5, 11, dtype=torch.float64) * 3  # (N, V, C, T), both sides of the kink
    torch.testing.assert_close(layer(x), _reference_graph_conv(layer, x))
