import json

import pytest
import torch
from toy_data import SMALL_D_WIDTHS, small_generator_config, toy_dataset

from core.checkpoint import load_tensors
from core.data.windows import WindowSampler, ping_pong_indices
from core.sampling import MotionSampler
from core.training import (
    TRAINING_STATE,
    Trainer,
    TrainingConfig,
    TrainingDiverged,
    saved_training_settings,
)


def make_trainer(out, iterations, dataset=None, **config):
    dataset = dataset or toy_dataset()
    settings = dict(iterations=iterations, batch_size=8, checkpoint_every=2, log_every=1, seed=3,
                    precision="fp32")  # fmt: skip
    settings.update(config)
    return Trainer(
        dataset,
        out,
        TrainingConfig(**settings),
        generator_config=small_generator_config(dataset),
        discriminator_widths=SMALL_D_WIDTHS,
    )


def test_ping_pong_indices():
    assert ping_pong_indices(3, 8).tolist() == [0, 1, 2, 1, 0, 1, 2, 1]
    assert ping_pong_indices(3, 4, start=2).tolist() == [2, 1, 0, 1]
    assert ping_pong_indices(1, 3).tolist() == [0, 0, 0]


def test_window_sampler_shapes_crops_and_permutation():
    ds = toy_dataset(persons=2)
    batch, labels = WindowSampler(ds, frames=16, seed=0).sample(32)
    assert batch.shape == (32, 2, 16, 25, 3) and labels.shape == (32,)

    ds.clips, ds.labels = [ds.clips[-1]], ds.labels[-1:]  # one clip of 43 frames
    clip = ds.clips[0]
    windows, _ = WindowSampler(ds, frames=16, seed=0, permute_persons=True).sample(64)
    orders = set()
    for window in windows:
        for order in ((0, 1), (1, 0)):
            starts = [t for t in range(clip.shape[1] - 15)
                      if torch.equal(window, clip[list(order), t : t + 16])]  # fmt: skip
            if starts:
                orders.add(order)
                break
        else:
            raise AssertionError("window is not a crop of the clip")
    assert orders == {(0, 1), (1, 0)}
    fixed, _ = WindowSampler(ds, frames=16, seed=0, permute_persons=False).sample(64)
    assert all(any(torch.equal(w, clip[:, t : t + 16]) for t in range(28)) for w in fixed)


def test_sqrt_class_sampling_flattens_long_tail():
    ds = toy_dataset(persons=1, clips=40, classes=2)
    ds.labels = torch.tensor([0] * 36 + [1] * 4)
    plain = WindowSampler(ds, frames=8, seed=0).sample(4000)[1].float().mean().item()
    sqrt = WindowSampler(ds, frames=8, seed=0, sqrt_class_sampling=True).sample(4000)[1]
    share = sqrt.float().mean().item()
    assert abs(plain - 0.1) < 0.03
    assert abs(share - 2 / (6 + 2)) < 0.03  # √4 / (√36 + √4)


def test_training_runs_and_logs(tmp_path):
    trainer = make_trainer(tmp_path, iterations=3)
    events = list(trainer.steps())
    assert [e.iteration for e in events] == [1, 2, 3]
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [x["iteration"] for x in lines] == [1, 2, 3]
    assert {"d_loss", "g_loss", "d_real", "d_fake", "seconds"} <= set(lines[0])
    assert (tmp_path / TRAINING_STATE).exists()
    sampler = MotionSampler.load(tmp_path / "model.safetensors")
    motion = sampler.sample("class1", seed=5)
    assert motion.joints.shape == (2, 16, 25, 3)


def test_resume_is_bit_exact(tmp_path):
    straight = make_trainer(tmp_path / "a", iterations=4)
    straight.run()
    first = make_trainer(tmp_path / "b", iterations=2)
    first.run()
    resumed = make_trainer(tmp_path / "b", iterations=4)
    resumed.resume()
    assert resumed.iteration == 2
    resumed.run()
    for key, value in straight.generator.state_dict().items():
        assert torch.equal(value, resumed.generator.state_dict()[key]), key
    for key, value in straight.discriminator.state_dict().items():
        assert torch.equal(value, resumed.discriminator.state_dict()[key]), key
    log_a = (tmp_path / "a" / "metrics.jsonl").read_text().splitlines()
    log_b = (tmp_path / "b" / "metrics.jsonl").read_text().splitlines()
    strip = [
        {k: v for k, v in json.loads(x).items() if k not in ("seconds", "total")} for x in log_a
    ]
    assert strip == [
        {k: v for k, v in json.loads(x).items() if k not in ("seconds", "total")} for x in log_b
    ]


def test_same_seed_same_weights(tmp_path):
    a, b = make_trainer(tmp_path / "a", 2), make_trainer(tmp_path / "b", 2)
    a.run(), b.run()
    assert all(
        torch.equal(v, b.generator.state_dict()[k]) for k, v in a.generator.state_dict().items()
    )


@pytest.mark.parametrize("loss", ["hinge", "wgan-gp"])
def test_losses_and_bf16(tmp_path, loss):
    trainer = make_trainer(tmp_path, iterations=2, loss=loss, precision="bf16")
    assert trainer.precision.bf16
    events = list(trainer.steps())
    assert all(torch.isfinite(torch.tensor(e.d_loss)) for e in events)


def test_nan_stops_and_keeps_last_good_checkpoint(tmp_path):
    trainer = make_trainer(tmp_path, iterations=10, checkpoint_every=1)
    steps = trainer.steps()
    next(steps)  # iteration 1 is checkpointed
    before = load_tensors(tmp_path / TRAINING_STATE)[1]["iteration"]
    with torch.no_grad():
        for p in trainer.generator.parameters():
            p.fill_(float("nan"))
    with pytest.raises(TrainingDiverged, match="not finite.*last good checkpoint"):
        next(steps)
    tensors, meta = load_tensors(tmp_path / TRAINING_STATE)
    assert meta["iteration"] == before == 1
    assert all(torch.isfinite(t).all() for k, t in tensors.items() if t.is_floating_point())


def test_stop_request_saves_checkpoint(tmp_path):
    trainer = make_trainer(tmp_path, iterations=50, checkpoint_every=100)
    for event in trainer.steps():
        if event.iteration == 3:
            trainer.request_stop()
    assert load_tensors(tmp_path / TRAINING_STATE)[1]["iteration"] == 3


def test_resume_rejects_other_model(tmp_path):
    make_trainer(tmp_path, iterations=1).run()
    ds = toy_dataset()
    other = Trainer(ds, tmp_path, TrainingConfig(iterations=2, batch_size=8),
                    generator_config=small_generator_config(ds, width=64),
                    discriminator_widths=SMALL_D_WIDTHS)  # fmt: skip
    with pytest.raises(ValueError, match="generator config differs"):
        other.resume()


def test_filter_norm_default_resume_check_and_legacy_runs(tmp_path):
    assert TrainingConfig().d_filter_norm == "per-joint"
    straight = make_trainer(tmp_path / "a", iterations=4, d_filter_norm="stack")
    straight.run()
    first = make_trainer(tmp_path / "b", iterations=2, d_filter_norm="stack")
    first.run()
    resumed = make_trainer(tmp_path / "b", iterations=4, d_filter_norm="stack")
    resumed.resume()
    resumed.run()
    for key, value in straight.discriminator.state_dict().items():
        assert torch.equal(value, resumed.discriminator.state_dict()[key]), key
    other = make_trainer(tmp_path / "b", iterations=6)  # the default: "per-joint"
    with pytest.raises(ValueError, match="discriminator config differs.*stack"):
        other.resume()
    # a run.json from before the option existed means "stack"
    info = json.loads((tmp_path / "b" / "run.json").read_text())
    del info["training"]["d_filter_norm"]
    assert saved_training_settings(info)["d_filter_norm"] == "stack"
    with pytest.raises(ValueError, match="d_filter_norm must be"):
        TrainingConfig(d_filter_norm="global")


def test_baked_sampler_matches_trained_generator(tmp_path):
    trainer = make_trainer(tmp_path, iterations=1)
    trainer.run()
    sampler = MotionSampler.load(tmp_path / "model.safetensors")
    z, labels = torch.randn(3, 16, 8), torch.tensor([0, 1, 2])
    trainer.generator.eval()
    with torch.no_grad():
        expected = trainer.generator(z, labels)
        # the sampler runs the fast kernels (fused q/k/v): equal up to float rounding
        torch.testing.assert_close(sampler.generator(z, labels), expected, atol=1e-5, rtol=1e-5)
    assert not any("parametrizations" in k for k in sampler.generator.state_dict())


@pytest.mark.parametrize(
    "overrides, config",
    [
        ({"shared_latent": False}, {}),
        ({"interaction": "concat"}, {}),
        ({"positional_encoding": "sinusoidal"}, {"prior": "gaussian"}),
        ({}, {"single_length_scale": 5.0}),
    ],
)
def test_ablations_train_and_sample(tmp_path, overrides, config):
    ds = toy_dataset()
    settings = dict(iterations=1, batch_size=4, **config)
    Trainer(ds, tmp_path, TrainingConfig(**settings),
            generator_config=small_generator_config(ds, **overrides),
            discriminator_widths=SMALL_D_WIDTHS).run()  # fmt: skip
    sampler = MotionSampler.load(tmp_path / "model.safetensors")
    prior = sampler.prior()
    assert prior.kind == config.get("prior", "gp")
    if "single_length_scale" in config:
        assert (prior.length_scales == 5.0).all()
    assert sampler.sample("class0", seed=1).joints.shape == (2, 16, 25, 3)


def test_run_files_keep_only_scalar_dataset_metadata(tmp_path):
    ds = toy_dataset()
    ds.metadata = {"source": "cache", "split": "train", "origins": torch.zeros(3), "names": ["a"]}
    make_trainer(tmp_path, iterations=1, dataset=ds).run()
    extra = json.loads((tmp_path / "run.json").read_text())["extra"]
    assert extra == {"source": "cache", "split": "train"}


def test_run_json_records_kernels_and_precision_and_old_runs_resume_with_their_choice(tmp_path):
    make_trainer(tmp_path, iterations=1, precision="fp32").run()
    info = json.loads((tmp_path / "run.json").read_text())
    assert info["training"]["kernels"] == "reference"
    assert info["training"]["precision"] == "fp32"
    assert info["training"]["resolved_precision"]["precision"] == "fp32"
    settings = saved_training_settings(info)
    assert settings["kernels"] == "reference" and settings["precision"] == "fp32"
    TrainingConfig(**settings)  # the recorded resolution is not a config field
    for old_bf16, precision in ((True, "bf16"), (False, "fp32")):  # before `precision`
        old = {"training": {"bf16": old_bf16, "compile": True, "d_filter_norm": "per-joint"}}
        settings = saved_training_settings(old)
        assert settings == {"d_filter_norm": "per-joint", "precision": precision, "kernels": "fast"}
        TrainingConfig(**settings)
    with pytest.raises(ValueError, match="precision must be one of auto, fp32, bf16"):
        TrainingConfig(precision="fp16")
    with pytest.raises(ValueError, match="kernels must be one of reference, fast"):
        TrainingConfig(kernels="quick")


def test_fakes_per_step_equal_one_pass_with_one_power_iteration(tmp_path):
    chunked = make_trainer(tmp_path / "a", iterations=1)
    single = make_trainer(tmp_path / "b", iterations=1)
    z, labels = chunked._noise(4 * 8)
    fakes = chunked._fakes_per_step(z, labels, 8)  # four passes of 8
    with torch.no_grad():
        expected = single.generator(z, labels)  # one pass in training mode
    assert fakes.shape == expected.shape and fakes.dtype == torch.float32
    torch.testing.assert_close(fakes, expected, atol=1e-6, rtol=1e-5)
    assert chunked.generator.training
    vectors = {k: v for k, v in single.generator.state_dict().items() if k.endswith(("_u", "_v"))}
    assert vectors  # the generator has spectral norms, and they stepped once in both
    for key, value in vectors.items():
        assert torch.equal(chunked.generator.state_dict()[key], value), key
