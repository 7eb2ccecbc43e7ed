"""The three baselines (Action2Motion, ACTOR, conditional CSGN) at tiny sizes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from torch.distributions import Normal
from torch.distributions import kl_divergence as torch_kl

from core.models.action2motion import (
    Action2Motion,
    Action2MotionConfig,
    kl_divergence,
    shape_motion_output,
)
from core.models.actor import Actor, ActorConfig, gaussian_kl_to_standard
from core.models.csgn import (
    CSGNConfig,
    CSGNGenerator,
    GraphConv,
    VertexLinear,
    discriminator_config,
    upsampling_levels,
)
from core.models.discriminator import GraphDiscriminator
from core.prior import GaussianProcessPrior
from core.skeleton import NTU25, adjacency_from_edges, coarsening_pyramid

torch.set_num_threads(1)

FRAMES = 8
CLASSES = 3
CHANNELS = {"limbs": 3, "rot6d": 6}


def _common(persons: int, representation: str) -> dict:
    return dict(
        num_classes=CLASSES,
        vertices=25,
        channels=CHANNELS[representation],
        persons=persons,
        frames=FRAMES,
        representation=representation,
    )


def build(kind: str, persons: int = 1, representation: str = "limbs"):
    torch.manual_seed(0)
    common = _common(persons, representation)
    if kind == "action2motion":
        return Action2Motion(Action2MotionConfig(**common, hidden=16, latent=4))
    if kind == "actor":
        cfg = ActorConfig(**common, width=16, feedforward=32, heads=2, layers=1)
        return Actor(cfg)
    return CSGNGenerator(CSGNConfig(**common, latent_channels=4, widths=(8, 8, 8, 8)))


def real_batch(n: int, persons: int, representation: str, frames: int = FRAMES, seed: int = 1):
    """A valid motion batch: unit limbs or orthonormal 6D, raw root / translation."""
    g = torch.Generator().manual_seed(seed)
    raw = torch.randn(n, persons, frames, 25, CHANNELS[representation], generator=g)
    return shape_motion_output(raw, representation)


def noise(model, n: int, frames: int = FRAMES, seed: int = 2) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.randn(n, *model.noise_shape(frames), generator=g)


KINDS = ["action2motion", "actor", "csgn"]


# --- the common interface ---------------------------------------------------------------


@pytest.mark.parametrize("representation", ["limbs", "rot6d"])
@pytest.mark.parametrize("persons", [1, 2])
@pytest.mark.parametrize("kind", KINDS)
def test_output_shape_and_valid_representation(kind, persons, representation):
    model = build(kind, persons, representation).eval()
    labels = torch.tensor([0, 2])
    with torch.no_grad():
        out = model(noise(model, 2), labels)
    assert out.shape == (2, persons, FRAMES, 25, CHANNELS[representation])
    assert torch.isfinite(out).all()
    if representation == "limbs":
        norms = out[..., 1:, :].norm(dim=-1)
        torch.testing.assert_close(norms, torch.ones_like(norms), atol=1e-5, rtol=0)
    else:
        a, b = out[..., :-1, :3], out[..., :-1, 3:]
        torch.testing.assert_close(a.norm(dim=-1), torch.ones(a.shape[:-1]), atol=1e-5, rtol=0)
        torch.testing.assert_close(b.norm(dim=-1), torch.ones(b.shape[:-1]), atol=1e-5, rtol=0)
        assert (a * b).sum(-1).abs().max() < 1e-5


@pytest.mark.parametrize("kind", KINDS)
def test_same_noise_gives_same_motion(kind):
    model = build(kind).eval()
    labels = torch.tensor([1, 0])
    z = noise(model, 2)
    with torch.no_grad():
        first, second = model(z, labels), model(z.clone(), labels)
        other = model(noise(model, 2, seed=5), labels)
    assert torch.equal(first, second)
    assert not torch.allclose(first, other)


def test_noise_kinds_match_their_samplers():
    assert build("action2motion").noise_kind == "gaussian"
    assert build("actor").noise_kind == "gaussian"
    csgn = build("csgn")
    assert csgn.noise_kind == "gp"
    z = GaussianProcessPrior(frames=FRAMES, channels=4).sample(2)
    assert tuple(z.shape[1:]) == csgn.noise_shape(FRAMES)
    assert csgn.eval()(z, torch.tensor([0, 1])).shape == (2, 1, FRAMES, 25, 3)


def test_configs_round_trip_and_reject_bad_fields():
    for cfg in (build("action2motion").cfg, build("actor").cfg, build("csgn").cfg):
        assert type(cfg)(**cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="channels"):
        Action2MotionConfig(num_classes=3, channels=6, representation="limbs")
    with pytest.raises(ValueError, match="representation"):
        ActorConfig(num_classes=3, representation="quaternions")
    with pytest.raises(ValueError, match="heads"):
        ActorConfig(num_classes=3, width=30, heads=4)
    with pytest.raises(ValueError, match="widths"):
        CSGNConfig(num_classes=3, widths=(8, 8))
    with pytest.raises(ValueError, match="edges"):
        CSGNConfig(num_classes=3, vertices=7)
    with pytest.raises(ValueError, match="num_classes"):
        CSGNConfig(num_classes=0)


# --- the VAEs' losses --------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["action2motion", "actor"])
def test_training_loss_overfits_a_tiny_batch(kind):
    model = build(kind).train()
    x, labels = real_batch(4, 1, "limbs"), torch.tensor([0, 1, 2, 0])
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-2)
    g = torch.Generator().manual_seed(3)

    def evaluate() -> float:  # without dropout, with the same posterior noise each time
        with torch.no_grad():
            return model.eval().training_loss(x, labels, torch.Generator().manual_seed(7))[0].item()

    before = evaluate()
    model.train()
    for _ in range(30):
        loss, terms = model.training_loss(x, labels, generator=g)
        assert torch.isfinite(loss) and all(math.isfinite(v) for v in terms.values())
        assert terms["loss"] == pytest.approx(loss.item())
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    assert evaluate() < 0.75 * before


def test_gaussian_kl_formulas_match_torch_distributions():
    g = torch.Generator().manual_seed(4)
    mu_q, mu_p, lv_q, lv_p = torch.randn(4, 3, 5, generator=g).unbind(0)
    expected = torch_kl(Normal(mu_q, (0.5 * lv_q).exp()), Normal(mu_p, (0.5 * lv_p).exp()))
    torch.testing.assert_close(kl_divergence(mu_q, lv_q, mu_p, lv_p), expected)
    standard = torch_kl(Normal(mu_q, (0.5 * lv_q).exp()), Normal(0.0, 1.0)).sum(-1)
    torch.testing.assert_close(gaussian_kl_to_standard(mu_q, lv_q), standard)
    # by hand: KL(N(1, 1) ‖ N(0, 4)) = log 2 + (1 + 1) / 8 − 1/2
    one = torch.tensor([1.0])
    by_hand = kl_divergence(one, one * 0, one * 0, one * math.log(4.0))
    assert by_hand.item() == pytest.approx(math.log(2.0) - 0.25)


def test_action2motion_kl_term_is_kl_from_posterior_to_learned_prior():
    model = build("action2motion")
    x, labels = real_batch(2, 1, "limbs"), torch.tensor([0, 2])
    _, terms = model.training_loss(x, labels, generator=torch.Generator().manual_seed(0))
    d = model.teacher_forced(x, labels)
    q = Normal(d["mu_q"], (0.5 * d["logvar_q"]).exp())
    p = Normal(d["mu_p"], (0.5 * d["logvar_p"]).exp())
    assert terms["kl"] == pytest.approx(torch_kl(q, p).sum(-1).mean().item(), rel=1e-5)
    assert not torch.allclose(d["mu_p"], torch.zeros_like(d["mu_p"]))  # a learned prior


def test_actor_kl_term_is_kl_to_standard_normal():
    model = build("actor").eval()  # no dropout: encode() is what training_loss saw
    x, labels = real_batch(2, 1, "limbs"), torch.tensor([0, 2])
    _, terms = model.training_loss(x, labels, generator=torch.Generator().manual_seed(0))
    mu, logvar = model.encode(x, labels)
    expected = torch_kl(Normal(mu, (0.5 * logvar).exp()), Normal(0.0, 1.0)).sum(-1).mean()
    assert terms["kl"] == pytest.approx(expected.item(), rel=1e-5)


# --- Action2Motion: teacher forcing ------------------------------------------------------


def test_action2motion_teacher_forcing_feeds_real_previous_poses():
    """With the latents fixed, changing real frame k changes decoded frames after k only."""
    model = build("action2motion")
    x, labels = real_batch(2, 1, "limbs"), torch.tensor([0, 1])
    z = torch.randn(2, FRAMES, 4, generator=torch.Generator().manual_seed(0))
    k = 3
    changed = x.clone()
    changed[:, :, k] = real_batch(2, 1, "limbs", seed=9)[:, :, k]
    with torch.no_grad():
        before = model.decode_teacher_forced(x, labels, z)
        after = model.decode_teacher_forced(changed, labels, z)
        prior_before = model.teacher_forced(x, labels)["mu_p"]
        prior_after = model.teacher_forced(changed, labels)["mu_p"]
    assert torch.equal(before[:, :, : k + 1], after[:, :, : k + 1])
    assert (before[:, :, k + 1 :] - after[:, :, k + 1 :]).abs().amax(dim=(0, 1, 3, 4)).min() > 0
    assert torch.equal(prior_before[:, : k + 1], prior_after[:, : k + 1])
    assert not torch.allclose(prior_before[:, k + 1], prior_after[:, k + 1])


def test_action2motion_generation_is_the_teacher_forced_model_fed_its_own_output():
    """Free-running generation equals teacher forcing on the generated motion itself."""
    model = build("action2motion").eval()
    labels = torch.tensor([2, 0])
    eps = noise(model, 2)
    with torch.no_grad():
        generated = model(eps, labels)
        d = model.teacher_forced(generated, labels)
        z = d["mu_p"] + (0.5 * d["logvar_p"]).exp() * eps
        replayed = model.decode_teacher_forced(generated, labels, z)
    torch.testing.assert_close(replayed, generated, atol=1e-5, rtol=1e-5)


# --- ACTOR: kinematics and length --------------------------------------------------------


def test_actor_decodes_lengths_other_than_training():
    model = build("actor")
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    x, labels = real_batch(2, 1, "limbs"), torch.tensor([0, 1])
    for _ in range(3):
        loss, _ = model.training_loss(x, labels)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    model.eval()
    z = noise(model, 2)
    with torch.no_grad():
        for frames in (5, 13):
            out = model(z, labels, frames)
            assert out.shape == (2, 1, frames, 25, 3)
            assert torch.isfinite(out).all()
        loss, _ = model.training_loss(real_batch(2, 1, "limbs", frames=13), labels)
    assert torch.isfinite(loss)


def test_actor_joint_positions_use_the_given_bone_lengths():
    lengths = torch.linspace(0.05, 0.5, 25)
    model = Actor(ActorConfig(num_classes=2, width=16, feedforward=32, heads=2, layers=1),
                  bone_lengths=lengths)  # fmt: skip
    x = real_batch(1, 1, "limbs")
    joints = model.joint_positions(x)
    parents = torch.tensor([max(p, 0) for p in NTU25.parents])
    bones = (joints - joints[..., parents, :]).norm(dim=-1)[..., 1:]
    torch.testing.assert_close(bones, lengths[1:].expand_as(bones), atol=1e-5, rtol=0)
    torch.testing.assert_close(joints[..., 0, :], x[..., 0, :])
    assert "bone_lengths" in model.state_dict()


def test_actor_rot6d_joint_loss_runs_forward_kinematics():
    model = build("actor", persons=2, representation="rot6d")
    x, labels = real_batch(2, 2, "rot6d"), torch.tensor([0, 1])
    joints = model.joint_positions(x)
    assert joints.shape == (2, 2, FRAMES, 24, 3)
    loss, terms = model.training_loss(x, labels)
    assert torch.isfinite(loss) and terms["joints"] > 0


# --- CSGN: graph upsampling, conditioning, GAN step --------------------------------------


def test_graph_upsampling_follows_the_reversed_coarsening_pyramid():
    adjacency = adjacency_from_edges(25, NTU25.bones)
    pyramid = coarsening_pyramid(adjacency)
    levels = upsampling_levels(25, NTU25.bones)
    assert [u.shape for u, _ in levels] == [(5, 1), (11, 5), (25, 11)]
    assert [p.shape for _, p in levels] == [(2, 5, 5), (2, 11, 11), (2, 25, 25)]
    fine_graphs = [pyramid[1].adjacency, pyramid[0].adjacency, adjacency]
    for (unpool, _), level, fine in zip(levels, reversed(pyramid), fine_graphs, strict=True):
        np.testing.assert_allclose(unpool.sum(1), 1.0, atol=1e-6)
        # fine vertex i takes from coarse vertex c iff i is c's vertex or one of its neighbours
        for c, kept in enumerate(level.kept):
            hood = {kept} | set(np.flatnonzero(fine[kept]).tolist())
            assert set(np.flatnonzero(unpool[:, c]).tolist()) == hood


def test_csgn_generator_grows_one_vertex_to_twenty_five():
    model = build("csgn").eval()
    seen = []
    for module in [model.top, *model.blocks]:
        module.register_forward_hook(lambda _m, _i, out: seen.append(out.shape[2]))
    with torch.no_grad():
        model(noise(model, 2), torch.tensor([0, 1]))
    assert seen == [1, 5, 11, 25]


def _vertex_features(model, z, labels) -> torch.Tensor:
    """The last block's output ``(N, C, V, T)`` (what the head maps to poses)."""
    h = model.top(model.embed(z.transpose(1, 2)[:, :, None], labels), labels)
    for block in model.blocks:
        h = block(h, labels)
    return h


def test_csgn_tells_left_from_right_limbs():
    """Graph convolutions share weights over vertices: without the vertex embeddings, the
    mirror images of the skeleton (left/right limbs) get identical features from the one-
    vertex top, and with a shared head identical limb directions."""
    model = build("csgn").eval()
    z, labels = noise(model, 3), torch.tensor([0, 1, 2])
    mirror = list(zip(NTU25.left_joints, NTU25.right_joints, strict=True))  # limb j = vertex j
    with torch.no_grad():
        h = _vertex_features(model, z, labels)
        motion = model(z, labels)
        for block in model.blocks:
            block.vertex_embedding.zero_()
        blind = _vertex_features(model, z, labels)
    for left, right in mirror:
        assert (h[:, :, left] - h[:, :, right]).abs().max() > 1e-3, (left, right)
        assert (motion[..., left, :] - motion[..., right, :]).abs().max() > 1e-3, (left, right)
        torch.testing.assert_close(blind[:, :, left], blind[:, :, right])


def test_vertex_linear_maps_each_vertex_with_its_own_weights():
    torch.manual_seed(0)
    layer = VertexLinear(3, 2, vertices=4)
    x = torch.randn(2, 3, 4, 5)
    expected = torch.stack(
        [torch.einsum("oc,nct->not", layer.weight[v], x[:, :, v]) + layer.bias[v, :, None]
         for v in range(4)], dim=2,
    )  # fmt: skip
    torch.testing.assert_close(layer(x), expected)


def test_graph_conv_matches_an_explicit_neighbour_sum():
    torch.manual_seed(0)
    partitions = np.random.default_rng(0).random((2, 4, 4)).astype(np.float32)
    conv = GraphConv(3, 2, partitions)
    x = torch.randn(1, 3, 4, 5)
    out = conv(x)
    y = conv.linear(x).view(1, 2, 2, 4, 5)  # (N, K, C_out, V, T)
    expected = torch.zeros(1, 2, 4, 5)
    for v in range(4):
        for k in range(2):
            for w in range(4):
                expected[:, :, v] += float(partitions[k, v, w]) * y[:, k, :, w]
    torch.testing.assert_close(out, expected)


def test_csgn_conditional_batch_norm_depends_on_the_label():
    model = build("csgn")
    z = noise(model, 1).expand(2, -1, -1)
    labels = torch.tensor([0, 2])
    with torch.no_grad():
        train_out = model.train()(z, labels)
        eval_out = model.eval()(z, labels)
    assert not torch.allclose(train_out[0], train_out[1])
    assert not torch.allclose(eval_out[0], eval_out[1])
    with torch.no_grad():
        same = model(z, torch.tensor([1, 1]))
    torch.testing.assert_close(same[0], same[1])


@pytest.mark.parametrize("persons", [1, 2])
def test_csgn_hinge_gan_step_against_graph_discriminator(persons):
    frames = 16  # the discriminator halves time four times
    torch.manual_seed(0)
    cfg = CSGNConfig(**(_common(persons, "limbs") | {"frames": frames}), latent_channels=4,
                     widths=(8, 8, 8, 8))  # fmt: skip
    generator = CSGNGenerator(cfg).train()
    discriminator = GraphDiscriminator(discriminator_config(cfg, widths=(4, 4, 8, 8, 8))).train()
    opt_g = torch.optim.Adam(generator.parameters(), lr=cfg.lr, betas=(0.0, 0.999))
    opt_d = torch.optim.Adam(discriminator.parameters(), lr=cfg.lr, betas=(0.0, 0.999))
    g_before = [p.detach().clone() for p in generator.parameters()]
    d_before = [p.detach().clone() for p in discriminator.parameters()]
    labels = torch.tensor([0, 1])
    real = real_batch(2, persons, "limbs", frames=frames)
    z = GaussianProcessPrior(frames=frames, channels=4).sample(2)

    fake = generator(z, labels)
    d_loss = F.relu(1 - discriminator(real, labels)).mean()
    d_loss = d_loss + F.relu(1 + discriminator(fake.detach(), labels)).mean()
    opt_d.zero_grad()
    d_loss.backward()
    opt_d.step()

    g_loss = -discriminator(generator(z, labels), labels).mean()
    opt_g.zero_grad()
    g_loss.backward()
    opt_g.step()

    assert torch.isfinite(d_loss) and torch.isfinite(g_loss)
    for before, model in ((g_before, generator), (d_before, discriminator)):
        after = list(model.parameters())
        assert any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))
