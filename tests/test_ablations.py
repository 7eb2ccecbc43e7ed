"""The ablations of paper Tables 3-5 as switches: each changes only what its row names,
trains, resumes bit-exactly and samples; the shared latent is shared, the pooled
discriminators are invariant to the persons' order; contradicting switches are refused."""

from __future__ import annotations

import argparse
import json

import pytest
import torch
from toy_data import SMALL_D_WIDTHS, small_generator_config, toy_dataset

from cli import commands
from core.models.discriminator import POOLINGS, DiscriminatorConfig, GraphDiscriminator
from core.models.generator import TOKENS, ActFormerGenerator, GeneratorConfig
from core.models.kernels import build_discriminator, use_kernels
from core.models.kinds import get_kind
from core.sampling import MotionSampler
from core.skeleton import NTU25
from core.training import TWO_VIEW_LOSSES, Trainer, TrainingConfig, discriminator_loss

pytestmark = pytest.mark.usefixtures("one_torch_thread")

WIDTH = 50  # small, and divisible by the 25 vertices (graph tokens are 25 × 2 channels)


@pytest.fixture(scope="module")
def two():
    return toy_dataset(persons=2, clips=6)


@pytest.fixture(scope="module")
def one():
    return toy_dataset(persons=1, clips=6)


def generator_config(dataset, **switches) -> GeneratorConfig:
    fields = dict(width=WIDTH, heads=5)
    if switches.get("tokens") == "graphconv":
        fields["edges"] = list(dataset.skeleton.bones)
    return small_generator_config(dataset, **fields, **switches)


def shapes(module: torch.nn.Module) -> dict[str, tuple[int, ...]]:
    return {name: tuple(p.shape) for name, p in module.named_parameters()}


def changed(default: dict, variant: dict) -> set[str]:
    """Parameter names that were added, removed or reshaped."""
    names = set(default) | set(variant)
    return {n for n in names if default.get(n) != variant.get(n)}


def prefixes(names: set[str]) -> set[str]:
    return {n.split(".")[0] for n in names}


# --- each switch changes the model its row names, and nothing else -------------------


@pytest.mark.parametrize(
    ("persons", "switch", "touched"),
    [
        (1, {"tokens": "graphconv"}, {"embed", "head"}),
        (2, {"tokens": "graphconv"}, {"embed", "head"}),
        (1, {"positional_encoding": "sinusoidal"}, {"positions"}),
        (2, {"positional_encoding": "sinusoidal"}, {"positions"}),
        (2, {"positional_encoding": "independent"}, {"positions"}),
        (2, {"interaction": "concat"}, {"iformers", "positions", "head"}),
        (2, {"shared_latent": False}, set()),
    ],
)
def test_a_generator_switch_changes_only_its_part(one, two, persons, switch, touched):
    dataset = one if persons == 1 else two
    torch.manual_seed(0)
    default = shapes(ActFormerGenerator(generator_config(dataset)))
    variant = shapes(ActFormerGenerator(generator_config(dataset, **switch)))
    assert prefixes(changed(default, variant)) == touched
    if switch == {"interaction": "concat"}:
        assert not any(n.startswith("iformers") for n in variant)
        assert variant["head.parametrizations.weight.original"][0] == 2 * 25 * 3


def test_graph_tokens_reuse_the_csgn_blocks_and_the_t_former():
    from core.models.graph_layers import GraphConv

    small = dict(num_classes=3, frames=16, latent_channels=8, width=50, heads=5, depth=2)
    g = ActFormerGenerator(GeneratorConfig(**small, tokens="graphconv"))
    convs = [m for m in g.modules() if isinstance(m, GraphConv)]
    assert len(convs) == 4  # 1 → 5 → 11 → 25 upsampling, and the head on 25 vertices
    assert [c.partitions.shape[-1] for c in convs] == [5, 11, 25, 25]
    assert len(g.tformers) == 2 and not g.iformers
    assert GeneratorConfig(num_classes=3).tokens == "vector"
    with pytest.raises(ValueError, match="divisible by the 25 vertices"):
        GeneratorConfig(num_classes=3, tokens="graphconv", width=32, heads=4)
    with pytest.raises(ValueError, match="coarsening pyramid"):
        GeneratorConfig(num_classes=3, vertices=1, channels=3, width=8, tokens="graphconv",
                        edges=[])  # fmt: skip


@pytest.mark.parametrize("pooling", ["avg", "max", "attention"])
def test_a_pooled_discriminator_changes_only_its_input_layer_and_the_pooling(pooling):
    def d(p: str):
        torch.manual_seed(0)
        cfg = DiscriminatorConfig(3, 25, NTU25.bones, persons=2, widths=(8,) * 5, pooling=p)
        return shapes(GraphDiscriminator(cfg))

    default, variant = d("concat"), d(pooling)
    names = changed(default, variant)
    extra = {"pooling.q", "pooling.k", "pooling.v"} if pooling == "attention" else set()
    assert {n for n in names if not n.startswith("pooling")} == {
        "layers.0.filters.parametrizations.weight.original"
    }
    assert {".".join(n.split(".")[:2]) for n in names if n.startswith("pooling")} == extra
    # one person's pose and motion difference per vertex instead of both persons'
    assert variant["layers.0.filters.parametrizations.weight.original"][1] == 5 * 2 * 3


@pytest.mark.parametrize("branch", ["max", "attention"])
def test_a_person_branch_adds_a_pooled_network_whose_score_adds_to_the_concatenating_one(branch):
    def d(pooling: str, persons: int = 3):
        torch.manual_seed(0)
        cfg = DiscriminatorConfig(3, 25, NTU25.bones, persons=persons, widths=(8, 8, 8, 8, 16),
                                  use_spectral_norm=False, pooling=pooling)  # fmt: skip
        return GraphDiscriminator(cfg).double()

    both, concat, pooled = d(f"concat+{branch}"), d("concat"), d(branch)
    own = {k: v for k, v in both.state_dict().items() if not k.startswith("person_branch.")}
    added = {k.removeprefix("person_branch."): v for k, v in both.state_dict().items()
             if k.startswith("person_branch.")}  # fmt: skip
    # the concatenating network unchanged, the branch exactly a pooled discriminator
    params = shapes(both)
    branch = "person_branch."
    assert shapes(concat) == {k: v for k, v in params.items() if not k.startswith(branch)}
    assert shapes(pooled) == {
        k[len(branch) :]: v for k, v in params.items() if k.startswith(branch)
    }
    concat.load_state_dict(own)
    pooled.load_state_dict(added)
    x = torch.randn(4, 3, 16, 25, 3, dtype=torch.float64)
    labels = torch.tensor([0, 1, 2, 1])
    torch.testing.assert_close(both(x, labels), concat(x, labels) + pooled(x, labels),
                               rtol=0, atol=1e-12)  # fmt: skip
    # per network: the two scores side by side (what the separate hinges train on)
    per_network = both(x, labels, per_network=True)
    assert per_network.shape == (4, 2)
    torch.testing.assert_close(per_network[:, 0], concat(x, labels), rtol=0, atol=1e-12)
    torch.testing.assert_close(per_network[:, 1], pooled(x, labels), rtol=0, atol=1e-12)
    assert torch.equal(concat(x, labels, per_network=True)[:, 0], concat(x, labels))
    # the branch sees each person alone: permuting persons moves only the concatenating score
    order = [2, 0, 1]
    torch.testing.assert_close(pooled(x[:, order], labels), pooled(x, labels), rtol=0, atol=1e-9)
    assert not torch.allclose(both(x[:, order], labels), both(x, labels))
    with pytest.raises(ValueError, match="pooling must be one of"):
        DiscriminatorConfig(3, 25, NTU25.bones, persons=2, pooling="max+concat")


def test_separate_hinges_train_a_network_whose_margin_the_summed_score_already_meets():
    """Joint: one hinge on the summed score; separate: each column its own, summed. Here
    the sum meets the margin (joint loss 0, no gradient) while the second network is wrong
    on both samples (separate loss 3)."""
    real = torch.tensor([[2.0, -0.5]], requires_grad=True)
    fake = torch.tensor([[-2.0, 0.5]], requires_grad=True)
    joint = discriminator_loss("hinge", real.sum(-1), fake.sum(-1))
    separate = discriminator_loss("hinge", real, fake)
    assert joint.item() == 0.0
    assert separate.item() == 3.0  # relu(1 - 2) + relu(1 + 0.5), twice
    separate.backward()
    assert real.grad.tolist() == [[0.0, -1.0]] and fake.grad.tolist() == [[0.0, 1.0]]
    # one column is the (N,) loss; the Wasserstein loss is linear, so it cannot tell them apart
    r, f = torch.randn(5, 2, dtype=torch.float64), torch.randn(5, 2, dtype=torch.float64)
    assert torch.equal(discriminator_loss("hinge", r[:, :1], f[:, :1]),
                       discriminator_loss("hinge", r[:, 0], f[:, 0]))  # fmt: skip
    torch.testing.assert_close(discriminator_loss("wgan-gp", r, f),
                               discriminator_loss("wgan-gp", r.sum(-1), f.sum(-1)))  # fmt: skip
    with pytest.raises(ValueError, match="two_view_loss separate needs a two-view"):
        TrainingConfig(two_view_loss="separate", discriminator_pooling="attention")
    with pytest.raises(ValueError, match="two_view_loss must be one of joint, separate"):
        TrainingConfig(two_view_loss="each", discriminator_pooling="concat+max")


@pytest.mark.parametrize(("two_view_loss", "columns"), [("joint", None), ("separate", 2)])
def test_the_trainer_hands_the_loss_the_summed_or_the_per_network_scores(
    tmp_path, two, monkeypatch, two_view_loss, columns
):
    import core.training

    seen, loss = [], core.training.discriminator_loss
    monkeypatch.setattr(core.training, "discriminator_loss",
                        lambda kind, real, fake: seen.append(real.shape) or loss(kind, real, fake))  # fmt: skip
    training = {"discriminator_pooling": "concat+avg", "two_view_loss": two_view_loss}
    trainer = _trainer(two, tmp_path, 1, {}, training)
    trainer.run()
    assert seen == [torch.Size([2] if columns is None else [2, columns])] * 4  # 4 D steps


# --- the shared latent, the pooled discriminators' invariance --------------------------


def test_a_shared_latent_gives_the_persons_identical_inputs_an_unshared_one_does_not(two):
    for shared in (True, False):
        torch.manual_seed(0)
        g = ActFormerGenerator(generator_config(two, shared_latent=shared)).eval()
        with torch.no_grad():  # without the person encodings, only the latents tell them apart
            g.positions.temporal.zero_()
            g.positions.person.zero_()
        seen = []
        g.embed.register_forward_hook(lambda module, args, out, seen=seen: seen.append(out))
        noise = get_kind("actformer").noise(g.cfg)  # what the trainer and the sampler draw
        z = noise.sample(4, torch.Generator().manual_seed(1))
        with torch.no_grad():
            out = g(z, torch.tensor([0, 1, 2, 0]))
        tokens = seen[0]
        if shared:
            assert z.shape == (4, 16, 8) and tokens.shape == (4, 16, WIDTH)  # one per sample
            assert torch.equal(out[:, 0], out[:, 1])
        else:
            assert z.shape == (4, 2, 16, 8) and tokens.shape == (4, 2, 16, WIDTH)
            assert not torch.equal(z[:, 0], z[:, 1])
            assert not torch.allclose(out[:, 0], out[:, 1])


@pytest.mark.parametrize("pooling", POOLINGS)
def test_pooled_discriminators_are_invariant_to_the_order_of_persons(pooling):
    torch.manual_seed(0)
    cfg = DiscriminatorConfig(3, 25, NTU25.bones, persons=3, widths=(8, 8, 8, 8, 16),
                              use_spectral_norm=False, pooling=pooling)  # fmt: skip
    d = GraphDiscriminator(cfg).double()
    x = torch.randn(4, 3, 16, 25, 3, dtype=torch.float64)
    labels = torch.tensor([0, 1, 2, 1])
    scores = d(x, labels)
    for order in ([1, 0, 2], [2, 1, 0], [1, 2, 0]):
        permuted = d(x[:, order], labels)
        if pooling.startswith("concat"):  # the paper's D: not invariant (persons augmented)
            assert not torch.allclose(scores, permuted)
        elif pooling == "max":
            assert torch.equal(scores, permuted)
        else:
            torch.testing.assert_close(permuted, scores, rtol=0, atol=1e-9)


@pytest.mark.parametrize("pooling", ["attention", "concat+attention"])
def test_fast_pooled_discriminator_matches_the_reference_with_second_derivatives(pooling):
    torch.manual_seed(0)
    cfg = DiscriminatorConfig(3, 25, NTU25.bones, persons=2, widths=(8, 8, 8, 8, 16),
                              pooling=pooling)  # fmt: skip
    reference = build_discriminator(cfg).eval()
    fast = build_discriminator(cfg, "fast", double_backward=True).eval()
    fast.load_state_dict(reference.state_dict())
    x = torch.randn(3, 2, 16, 25, 3)
    labels = torch.tensor([0, 2, 1])
    grads = []
    for d in (reference, fast):
        mixed = x.clone().requires_grad_(True)
        (grad,) = torch.autograd.grad(d(mixed, labels).sum(), mixed, create_graph=True)
        penalty = ((grad.flatten(1).norm(dim=1) - 1) ** 2).mean()
        penalty.backward()  # the gradient penalty's second derivative
        grads.append(
            (d(x, labels), grad, d.layers[0].filters.parametrizations.weight.original.grad)
        )
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-5)


def test_fast_graph_token_generator_matches_the_reference(two):
    torch.manual_seed(0)
    g = ActFormerGenerator(generator_config(two, tokens="graphconv")).eval()
    z, labels = torch.randn(3, 16, 8), torch.tensor([0, 1, 2])
    with torch.no_grad():
        expected = g(z, labels)
        use_kernels(g, "fast")
        torch.testing.assert_close(g(z, labels), expected, rtol=1e-5, atol=1e-5)


# --- every switch trains, resumes bit-exactly and samples ------------------------------

# name: (persons, generator switches, training switches); the switches' effects are pinned
# one by one above, so runs combine switches that fit together to keep the suite short
SWITCHED_RUNS = {
    "graphconv": (1, {"tokens": "graphconv"}, {}),
    "graphconv-max": (2, {"tokens": "graphconv"}, {"discriminator_pooling": "max"}),
    "avg": (2, {}, {"discriminator_pooling": "avg"}),
    "attention-wgan-gp": (2, {}, {"discriminator_pooling": "attention", "loss": "wgan-gp"}),
    "concat+max": (2, {}, {"discriminator_pooling": "concat+max"}),
    "concat+attention-separate": (
        2,
        {},
        {"discriminator_pooling": "concat+attention", "two_view_loss": "separate"},
    ),
    "sinusoidal-gaussian": (1, {"positional_encoding": "sinusoidal"}, {"prior": "gaussian"}),
    "independent-unshared": (2, {"positional_encoding": "independent", "shared_latent": False}, {}),
    "concat": (2, {"interaction": "concat"}, {}),
}


def _trainer(dataset, out, iterations, switches, training):
    config = TrainingConfig(iterations=iterations, batch_size=2, checkpoint_every=1, log_every=1,
                            seed=3, **training)  # fmt: skip
    cfg = generator_config(dataset, **switches)
    return Trainer(dataset, out, config, generator_config=cfg, discriminator_widths=SMALL_D_WIDTHS)


@pytest.mark.parametrize("name", list(SWITCHED_RUNS))
def test_each_switch_trains_resumes_bit_exactly_and_samples(tmp_path, one, two, name):
    persons, switches, training = SWITCHED_RUNS[name]
    dataset = one if persons == 1 else two
    straight = _trainer(dataset, tmp_path / "a", 2, switches, training)
    straight.run()
    _trainer(dataset, tmp_path / "b", 1, switches, training).run()
    resumed = _trainer(dataset, tmp_path / "b", 2, switches, training)
    resumed.resume()
    resumed.run()
    for a, b in ((straight.generator, resumed.generator),
                 (straight.discriminator, resumed.discriminator)):  # fmt: skip
        for key, value in a.state_dict().items():
            assert torch.equal(value, b.state_dict()[key]), key
    info = json.loads((tmp_path / "b" / "model.json").read_text())
    run = json.loads((tmp_path / "b" / "run.json").read_text())
    for key, value in switches.items():
        assert info["generator"][key] == value == run["generator"][key]
    for key, value in training.items():
        assert info["training"][key] == value == run["training"][key]
    if "discriminator_pooling" in training:
        assert info["discriminator"]["pooling"] == training["discriminator_pooling"]
    sampler = MotionSampler.load(tmp_path / "b" / "model.safetensors")
    assert sampler.config == resumed.g_config
    motion = sampler.sample("class1", seed=5)
    assert motion.joints.shape == (persons, 16, 25, 3)
    again = MotionSampler.load(tmp_path / "a" / "model.safetensors").sample("class1", seed=5)
    assert (motion.joints == again.joints).all()


def test_model_files_without_the_new_fields_load_with_the_defaults(tmp_path, two):
    trainer = _trainer(two, tmp_path, 1, {}, {})
    trainer.run()
    for name in ("model.json", "run.json"):
        info = json.loads((tmp_path / name).read_text())
        del info["generator"]["tokens"], info["generator"]["edges"]
        del info["discriminator"]["pooling"], info["training"]["discriminator_pooling"]
        (tmp_path / name).write_text(json.dumps(info))
    assert MotionSampler.load(tmp_path / "model.safetensors").config.tokens == "vector"
    resumed = _trainer(two, tmp_path, 2, {}, {})
    resumed.resume()  # an older run: the new fields take their defaults
    assert resumed.iteration == 1


# --- the command line -------------------------------------------------------------------


def test_train_help_lists_every_switch(capsys):
    from main import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--help"])
    text = capsys.readouterr().out
    for switch in ("--prior {gp,gaussian}", "--generator-tokens {vector,graphconv}",
                   "--positional-encoding {factored,independent,sinusoidal}",
                   "--interaction {iformer,concat}", "--unshared-latent",
                   "--discriminator-pooling {concat,avg,max,attention,concat+avg,concat+max,"
                   "concat+attention}", "--two-view-loss {joint,separate}",
                   "--model {actformer,action2motion,actor,csgn}"):  # fmt: skip
        assert switch in text
    assert commands.DISCRIMINATOR_POOLINGS == POOLINGS
    assert commands.GENERATOR_TOKENS == TOKENS
    assert commands.TWO_VIEW_LOSSES == TWO_VIEW_LOSSES


def _run(argv: list, capsys) -> tuple[int, str]:
    from main import build_parser

    args = build_parser().parse_args([str(a) for a in argv])
    code = commands.run_subcommand(args)
    return code, capsys.readouterr().err


@pytest.mark.parametrize(
    ("flags", "names"),
    [
        (["--unshared-latent"], ("--unshared-latent", "--persons 1")),
        (["--discriminator-pooling", "max"], ("--discriminator-pooling max", "--persons 1")),
        (
            ["--discriminator-pooling", "concat+attention"],
            ("--discriminator-pooling concat+attention", "--persons 1"),
        ),
        (["--interaction", "concat"], ("--interaction concat", "--persons 1")),
        (
            ["--persons", 2, "--two-view-loss", "separate"],
            ("--two-view-loss separate", "--discriminator-pooling concat"),
        ),
        (
            ["--persons", 2, "--two-view-loss", "separate", "--discriminator-pooling", "max"],
            ("--two-view-loss separate", "--discriminator-pooling max"),
        ),
        (["--positional-encoding", "independent"], ("--positional-encoding", "--persons 1")),
        (
            ["--persons", 2, "--unshared-latent", "--interaction", "concat"],
            ("--unshared-latent", "--interaction concat"),
        ),
        (
            ["--prior", "gaussian", "--single-length-scale", 5],
            ("--single-length-scale", "--prior gaussian"),
        ),
    ],  # fmt: skip
)
def test_contradicting_switches_are_refused_in_one_line(tmp_path, capsys, flags, names):
    out = tmp_path / "run"
    code, err = _run(["train", "--out", out, "--iterations", 1, *flags], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and all(n in err for n in names), err
    assert not out.exists()


def test_graph_tokens_on_a_skeleton_without_a_pyramid_are_refused(tmp_path, capsys, monkeypatch):
    from types import SimpleNamespace

    from core.data import dataset as data

    point = SimpleNamespace(num_classes=2, vertices=1, channels=3, persons=1,
                            representation="limbs", metadata={}, skeleton=SimpleNamespace(bones=[]))  # fmt: skip
    monkeypatch.setattr(data, "load_dataset", lambda *args, **kwargs: point)
    out = tmp_path / "run"
    code, err = _run(["train", "--out", out, "--generator-tokens", "graphconv"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "--generator-tokens graphconv" in err and "--data synthetic" in err
    assert "coarsening pyramid" in err and not out.exists()


def test_the_ablation_checks_pass_what_fits(capsys):
    commands.check_ablation_flags({"shared_latent": False}, {"discriminator_pooling": "avg"}, 2)
    commands.check_ablation_flags({"tokens": "graphconv"}, {"prior": "gaussian"}, 1)
    commands.check_ablation_flags(
        {}, {"discriminator_pooling": "concat+max", "two_view_loss": "separate"}, 2
    )
    args = argparse.Namespace(**{flag.dest: None for flag in commands.MODEL_FLAGS})
    args.generator_tokens, args.discriminator_pooling = "graphconv", "attention"
    assert commands.model_flags_given(args, "actformer") == (
        {"tokens": "graphconv"},
        {"discriminator_pooling": "attention"},
    )


@pytest.mark.parametrize("switch", [{}, {"interaction": "concat"}, {"tokens": "graphconv"}])
def test_each_step_token_decodes_to_its_own_frame_of_every_person(two, switch):
    """Without Transformer blocks, latent step t reaches frame t only, for all persons
    (the concatenating head once spread a token's output over other frames)."""
    torch.manual_seed(0)
    g = ActFormerGenerator(generator_config(two, depth=0, **switch)).eval()
    z, labels = torch.randn(2, 16, 8), torch.tensor([0, 1])
    bumped = z.clone()
    bumped[:, 3] += 1.0
    with torch.no_grad():
        moved = (g(bumped, labels) - g(z, labels)).abs().amax(dim=(0, 3, 4))  # (P, T)
    assert moved.shape == (2, 16)
    assert (moved[:, 3] > 0).all() and moved[:, :3].eq(0).all() and moved[:, 4:].eq(0).all()
