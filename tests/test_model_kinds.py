"""Every model kind through one interface: train, resume bit-exactly, sample, the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from toy_data import SMALL_D_WIDTHS, small_generator_config, toy_dataset, write_toy_cache

from core.checkpoint import CheckpointError
from core.models.kinds import KINDS, get_kind, kind_of_description, noise_kind
from core.prior import LengthScaleSpectrum
from core.sampling import MotionSampler, SampleRequest, SamplingError
from core.training import Trainer, TrainingConfig

pytestmark = pytest.mark.usefixtures("one_torch_thread")

ROOT = Path(__file__).resolve().parent.parent
FRAMES = 16
SMALL = {
    "action2motion": dict(hidden=16, latent=4),
    "actor": dict(width=16, feedforward=32, heads=2, layers=1),
    "csgn": dict(latent_channels=4, widths=(8, 8, 8, 8)),
}
SMALL_FLAGS = {
    "actformer": ["--kernels", "reference"],
    "action2motion": ["--hidden", 16, "--latent", 4],
    "actor": ["--width", 16, "--feedforward", 32, "--heads", 2, "--layers", 1],
    "csgn": ["--latent-channels", 4, "--widths", 8, 8, 8, 8, "--kernels", "reference"],
}


def small_config(kind: str, dataset):
    if kind == "actformer":
        return small_generator_config(dataset)
    return get_kind(kind).config_for(dataset, frames=FRAMES, **SMALL[kind])


def make_trainer(kind: str, out, iterations: int, dataset=None, **settings) -> Trainer:
    dataset = dataset or toy_dataset(persons=2)
    config = TrainingConfig.for_model(
        kind, iterations=iterations, batch_size=4, checkpoint_every=2, log_every=1, seed=3,
        precision="fp32", **settings,
    )  # fmt: skip
    return Trainer(dataset, out, config, small_config(kind, dataset), SMALL_D_WIDTHS, model=kind)


def test_registry_names_every_kind_and_its_family_and_noise():
    assert list(KINDS) == ["actformer", "action2motion", "actor", "csgn"]
    assert {k: (v.family, v.noise_kind) for k, v in KINDS.items()} == {
        "actformer": ("gan", "gp"),
        "action2motion": ("vae", "gaussian"),
        "actor": ("vae", "gaussian"),
        "csgn": ("gan", "gp"),
    }
    ds = toy_dataset(persons=2)
    for kind in KINDS:
        cfg = small_config(kind, ds)
        model = get_kind(kind).build(cfg)
        assert noise_kind(cfg) == getattr(model, "noise_kind", "gp")
        z = get_kind(kind).noise(cfg).sample(2, torch.Generator().manual_seed(0))
        with torch.no_grad():
            assert model.eval()(z, torch.tensor([0, 1])).shape == (2, 2, FRAMES, 25, 3)
    assert kind_of_description({}).name == "actformer"  # files before kinds existed
    with pytest.raises(ValueError, match="unknown model kind 'gpt'.*actformer, action2motion"):
        get_kind("gpt")
    with pytest.raises(ValueError, match="no hyper-parameter 'latent'"):
        get_kind("actor").config_for(ds, latent=3)


@pytest.mark.parametrize("kind", list(KINDS))
def test_each_kind_trains_resumes_bit_exactly_and_samples(tmp_path, kind):
    straight = make_trainer(kind, tmp_path / "a", iterations=3, ema_decay=0.9)
    events = list(straight.steps())
    assert [e.iteration for e in events] == [1, 2, 3]
    first = make_trainer(kind, tmp_path / "b", iterations=2, ema_decay=0.9)
    first.run()
    resumed = make_trainer(kind, tmp_path / "b", iterations=3, ema_decay=0.9)
    resumed.resume()
    assert resumed.iteration == 2
    resumed.run()
    trained = [(straight.generator, resumed.generator)]
    if get_kind(kind).family == "gan":
        trained.append((straight.discriminator, resumed.discriminator))
    else:
        assert straight.discriminator is None and events[0].terms["loss"] == events[0].g_loss
        assert {"loss", "kl"} <= set(events[0].terms)
    for a, b in trained:
        for key, value in a.state_dict().items():
            assert torch.equal(value, b.state_dict()[key]), key
    logs = [(tmp_path / r / "metrics.jsonl").read_text().splitlines() for r in "ab"]
    strip = [[{k: v for k, v in json.loads(x).items() if k not in ("seconds", "total")} for x in log]
             for log in logs]  # fmt: skip
    assert strip[0] == strip[1]
    if get_kind(kind).family == "vae":
        assert set(strip[0][0]["terms"]) == set(events[0].terms)

    model_json = json.loads((tmp_path / "b" / "model.json").read_text())
    run_json = json.loads((tmp_path / "b" / "run.json").read_text())
    assert model_json["model"] == run_json["model"] == kind
    key = "generator" if kind == "actformer" else "model_config"
    assert model_json[key] == small_config(kind, toy_dataset(persons=2)).to_dict()
    assert ("discriminator" in run_json) == (get_kind(kind).family == "gan")

    sampler = MotionSampler.load(tmp_path / "b" / "model.safetensors")
    assert sampler.kind.name == kind and sampler.persons == 2
    request = SampleRequest("class1", (5, 6), frames=10)
    clips = sampler.serve(request)
    assert [c.joints.shape for c in clips] == [(2, 10, 25, 3)] * 2
    assert not np.array_equal(clips[0].joints, clips[1].joints)
    again = MotionSampler.load(tmp_path / "b" / "model.safetensors").serve(request)
    assert all(np.array_equal(a.joints, b.joints) for a, b in zip(clips, again, strict=True))
    blended = sampler.serve(SampleRequest("class1", (5,), interpolation=_blend(6, 1.0)))
    assert np.allclose(blended[0].joints[:, :10], clips[1].joints, atol=1e-5)
    if sampler.noise_kind == "gp":
        assert sampler.default_length_scales is not None
        sampler.serve(SampleRequest("class1", (5,), length_scales=4.0))
    else:
        assert sampler.default_length_scales is None
        for scales in (4.0, LengthScaleSpectrum(2.0, 8.0, 1.0)):
            with pytest.raises(SamplingError, match=f"'{kind}'.*takes no length-scales"):
                sampler.serve(SampleRequest("class1", (5,), length_scales=scales))


def _blend(seed_b: int, blend: float):
    from core.sampling import Interpolation

    return Interpolation(seed_b, blend)


def test_csgn_discriminator_fakes_use_batch_statistics_like_the_generator_step(tmp_path):
    trainer = make_trainer("csgn", tmp_path / "a", iterations=1)
    twin = make_trainer("csgn", tmp_path / "b", iterations=1)  # the same weights and buffers
    z, labels = trainer._noise(4 * 4)
    fakes = trainer._fakes_per_step(z, labels, 4)  # four passes of 4
    with torch.no_grad():
        twin.generator.train()
        each = torch.cat([twin.generator(z[i : i + 4], labels[i : i + 4]) for i in range(0, 16, 4)])
        twin.generator.eval()  # running statistics: what the passes must not use
        running = twin.generator(z, labels)
    torch.testing.assert_close(fakes, each, atol=1e-6, rtol=1e-5)
    assert (fakes[4:] - running[4:]).abs().max() > 1e-2
    assert trainer.generator.training and all(m.training for m in trainer.generator.modules())


def test_resume_refuses_a_run_of_another_kind(tmp_path):
    make_trainer("actor", tmp_path, iterations=1).run()
    with pytest.raises(CheckpointError, match="trains model 'actor', not 'action2motion'"):
        make_trainer("action2motion", tmp_path, iterations=2).resume()


def test_a_model_file_of_an_unknown_kind_is_refused(tmp_path):
    make_trainer("actor", tmp_path, iterations=1).run()
    info = json.loads((tmp_path / "model.json").read_text())
    (tmp_path / "model.json").write_text(json.dumps({**info, "model": "gpt"}))
    with pytest.raises(CheckpointError, match="unknown model kind 'gpt'"):
        MotionSampler.load(tmp_path / "model.safetensors")


# --- the command line ------------------------------------------------------------------


def run_main(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, str(ROOT / "main.py"), *map(str, args)],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("cache") / "toy"
    write_toy_cache(folder, persons=1, clips=6, classes=2)
    return folder


def _train_args(kind: str, cache: Path, out: Path, iterations: int) -> list:
    return ["train", "--model", kind, "--data", cache, "--persons", 1, "--batch-size", 2,
            "--iterations", iterations, "--checkpoint-every", 1, "--threads", 1,
            "--eval-every", 0, "--precision", "fp32", "--out", out,
            *SMALL_FLAGS[kind]]  # fmt: skip


@pytest.mark.parametrize("kind", list(KINDS))
def test_cli_trains_resumes_and_samples_each_kind(tmp_path, cache, kind):
    out = tmp_path / "run"
    result = run_main(*_train_args(kind, cache, out, 2))
    assert result.returncode == 0, result.stderr
    info = json.loads((out / "run.json").read_text())
    assert info["model"] == kind
    published = get_kind(kind).training
    assert info["training"]["lr"] == published["lr"]
    assert tuple(info["training"]["betas"]) == published["betas"]
    if kind == "action2motion":
        assert info["model_config"]["hidden"] == 16 and info["model_config"]["latent"] == 4
    resumed = run_main("train", "--resume", "--iterations", 3, "--out", out, "--data", cache,
                       "--persons", 1, "--threads", 1, "--eval-every", 0)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads((out / "model.json").read_text())["iteration"] == 3
    assert json.loads((out / "run.json").read_text())["training"]["batch_size"] == 2
    clip = tmp_path / "clip.npz"
    sampled = run_main("sample", "--checkpoint", out / "model.safetensors", "--action", "class1",
                       "--seed", 4, "--out", clip)  # fmt: skip
    assert sampled.returncode == 0, sampled.stderr
    assert np.load(clip)["joints"].shape[:1] == (1,)


def test_cli_refuses_bad_kinds_and_flags_in_one_line(tmp_path, cache):
    out = tmp_path / "run"
    cases = [
        (["train", "--model", "gpt", "--out", out], "invalid choice: 'gpt'"),
        (["train", "--model", "actor", "--hidden", 8, "--out", out],
         "--hidden is a flag of --model action2motion, not of --model actor"),
        (["train", "--model", "action2motion", "--loss", "hinge", "--out", out],
         "--loss is a flag of --model actformer and csgn"),
        (["train", "--unshared-latent", "--model", "csgn", "--out", out],
         "--unshared-latent is a flag of --model actformer"),
    ]  # fmt: skip
    for args, message in cases:
        result = run_main(*args)
        assert result.returncode == 2, result.stderr
        assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1
        assert not out.exists()
    trained = run_main(*_train_args("actor", cache, out, 1))
    assert trained.returncode == 0, trained.stderr
    other = run_main("train", "--resume", "--model", "csgn", "--out", out)
    assert other.returncode == 2 and "trains --model actor" in other.stderr
    scales = run_main("sample", "--checkpoint", out / "model.safetensors", "--action", "class0",
                      "--length-scale", 3, "--out", tmp_path / "x.npz")  # fmt: skip
    assert scales.returncode == 2 and "takes no length-scales" in scales.stderr
    assert len(scales.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.npz").exists()


@pytest.mark.gui
def test_the_app_state_samples_a_model_with_plain_noise(tmp_path, qapp):
    """A Gaussian-noise kind in the app: no length-scales asked for, samples served."""
    from app.generation import generate
    from app.state import AppState

    make_trainer("actor", tmp_path / "actor", iterations=1).run()
    gp_model = tmp_path / "gp"
    make_trainer("actformer", gp_model, iterations=1).run()
    state = AppState()
    state.set_model(MotionSampler.load(gp_model / "model.safetensors"))
    assert state.spectrum is not None
    actor = MotionSampler.load(tmp_path / "actor" / "model.safetensors")
    state.set_model(actor)
    assert state.spectrum is None and actor.noise_kind == "gaussian"
    clip = generate(actor, state.sample_request())
    assert clip.samples[0].joints.shape[0] == actor.persons
