"""A run's generator started from a trained model (``train --init-generator``): the weights
it takes, the person tables fitted to another person count, the refusals, the score at
iteration 0 and the record in the run's files."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
import torch
from toy_data import SMALL_D_WIDTHS, small_generator_config, toy_dataset, write_toy_cache

from core.checkpoint import CheckpointError, load_model_files
from core.data.cache import file_sha256
from core.data.dataset import synthetic_dataset
from core.training import BEST, Trainer, TrainingConfig
from core.validation import validation_for
from core.warm_start import person_rows
from main import main

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def make_trainer(out, dataset, iterations=1, validation=None, **overrides):
    config = TrainingConfig(iterations=iterations, batch_size=4, checkpoint_every=1,
                            log_every=1, seed=3, precision="fp32", **overrides)  # fmt: skip
    return Trainer(dataset, out, config, generator_config=small_generator_config(dataset),
                   discriminator_widths=SMALL_D_WIDTHS, validation=validation)  # fmt: skip


def trained_model(folder, persons=2, classes=3):
    make_trainer(folder, toy_dataset(persons, classes=classes)).run()
    return folder / "model.safetensors"


def test_person_rows_keep_the_first_rows_and_draw_distinct_new_ones():
    table = torch.tensor([[0.0, 1.0, 2.0], [4.0, 1.0, 0.0], [8.0, 1.0, 4.0]])
    assert torch.equal(person_rows(table, 2), table[:2])
    grown = person_rows(table, 5, seed=4)
    assert grown.shape == (5, 3) and torch.equal(grown[:3], table)
    mean = torch.tensor([4.0, 1.0, 2.0])
    std = torch.tensor([4.0, 0.0, 2.0])  # sample std (n − 1) of each column
    eps = torch.randn(2, 3, generator=torch.Generator().manual_seed(4), dtype=torch.float64)
    torch.testing.assert_close(grown[3:], (mean + std * eps).float())
    assert not torch.equal(grown[3], grown[4])  # two added persons do not share a row
    assert torch.equal(grown[3:, 1], torch.ones(2))  # no spread: the source's value
    assert torch.equal(person_rows(table, 5, seed=4), grown)  # seeded
    assert not torch.equal(person_rows(table, 5, seed=5), grown)
    with pytest.raises(ValueError, match="1 source row"):
        person_rows(table[:1], 3)


@pytest.mark.parametrize("persons", [2, 3])
def test_the_generator_takes_the_source_weights(tmp_path, persons):
    source = trained_model(tmp_path / "src")
    saved, _ = load_model_files(source)
    trainer = make_trainer(tmp_path / "run", toy_dataset(persons))
    assert trainer.start_from(source) is None  # no validation split: nothing scored
    state = trainer.generator.state_dict()
    assert set(state) == set(saved)
    for key, value in state.items():
        if key == "positions.person":
            rows = saved[key]
            want = rows if persons == 2 else person_rows(rows, 3, seed=3)  # the run's seed
            assert torch.equal(value, want)
        else:
            assert torch.equal(value, saved[key]), key
    assert trainer.config.init_generator == str(source)
    assert trainer.config.init_generator_sha256 == file_sha256(source)
    trainer.run()
    written = json.loads((tmp_path / "run" / "model.json").read_text())["training"]
    assert written["init_generator"] == str(source)


def test_zero_iterations_write_the_adapted_model(tmp_path):
    source = trained_model(tmp_path / "src")
    trainer = make_trainer(tmp_path / "run", toy_dataset(3), iterations=0)
    trainer.start_from(source)
    assert trainer.run() == 0
    written, info = load_model_files(tmp_path / "run" / "model.safetensors")
    assert info["iteration"] == 0 and info["persons"] == 3
    assert all(torch.equal(v, trainer.generator.state_dict()[k]) for k, v in written.items())
    assert (tmp_path / "run" / "training_state.safetensors").exists()


def test_the_weight_average_starts_from_the_source(tmp_path):
    source = trained_model(tmp_path / "src")
    saved, _ = load_model_files(source)
    trainer = make_trainer(tmp_path / "run", toy_dataset(2), ema_decay=0.9)
    trainer.start_from(source)
    assert all(torch.equal(saved[k], v) for k, v in trainer.average.averaged.items())


def test_a_source_that_does_not_fit_is_refused(tmp_path):
    source = trained_model(tmp_path / "src")
    other_classes = make_trainer(tmp_path / "a", toy_dataset(2, classes=2))
    with pytest.raises(CheckpointError, match="config field 'num_classes' is 3, this run's is 2"):
        other_classes.start_from(source)
    data = toy_dataset(2)
    wider = Trainer(
        data, tmp_path / "b", TrainingConfig(iterations=1, batch_size=4, precision="fp32"),
        generator_config=small_generator_config(data, width=48),
        discriminator_widths=SMALL_D_WIDTHS,
    )  # fmt: skip
    with pytest.raises(CheckpointError, match="config field 'width' is 32, this run's is 48"):
        wider.start_from(source)
    one_person = make_trainer(tmp_path / "c", toy_dataset(1))  # one table, no person rows
    with pytest.raises(CheckpointError, match="tensor 'positions.table' is missing"):
        one_person.start_from(source)
    with pytest.raises(CheckpointError, match="model file not found"):
        make_trainer(tmp_path / "d", toy_dataset(2)).start_from(tmp_path / "none.safetensors")
    trained = make_trainer(tmp_path / "e", toy_dataset(2), iterations=2)
    trained.run()
    with pytest.raises(ValueError, match="already trained"):
        trained.start_from(source)


def scored_warm_start(tmp_path, **config) -> Trainer:
    """A 2-iteration 2P run scored every 2 iterations, about to start from the model of a
    1-iteration run (``tmp_path/src``), into ``tmp_path/run``."""
    training = synthetic_dataset(2, seed=0, clips_per_action=1)
    validation = validation_for("synthetic", training)
    validation = replace(validation, split=synthetic_dataset(2, seed=2, clips_per_action=2))
    make_trainer(tmp_path / "src", training).run()
    return make_trainer(tmp_path / "run", training, iterations=2, validation=validation,
                        eval_every=2, eval_per_class=2, **config)  # fmt: skip


def test_the_starting_weights_are_scored_as_iteration_0_and_can_be_the_best(tmp_path):
    trainer = scored_warm_start(tmp_path, keep_best="fid_w")
    row = trainer.start_from(tmp_path / "src" / "model.safetensors")
    assert row["iteration"] == 0
    trainer.run()
    rows = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    scored = [r for r in rows if "val_fid_w" in r]
    assert [r["iteration"] for r in scored] == [0, 2]
    assert scored[0] == row
    best = min(scored, key=lambda r: r["val_fid_w"])
    kept = json.loads((tmp_path / "run" / BEST / "best.json").read_text())
    assert kept["iteration"] == best["iteration"]


def test_the_starting_weights_are_scored_once_for_both_weight_sets(tmp_path):
    trainer = scored_warm_start(tmp_path, ema_decay=0.9, eval_raw=True)
    scored = []
    score = trainer.scorer.score
    trainer.scorer.score = lambda g, i: scored.append(i) or score(g, i)
    row = trainer.start_from(tmp_path / "src" / "model.safetensors")
    assert scored == [0]  # the average has not moved from the raw weights yet
    assert row["raw_val_fid_w"] == row["val_fid_w"]
    trainer.run()
    assert scored == [0, 2, 2]  # from the first update on, each set is scored


def test_command_line_starts_resumes_and_refuses(tmp_path, capsys):
    cache2, cache3 = tmp_path / "cache2", tmp_path / "cache3"
    write_toy_cache(cache2, persons=2)
    write_toy_cache(cache3, persons=3)
    base = ["train", "--batch-size", "4", "--kernels", "reference", "--precision", "fp32",
            "--eval-every", "0"]  # fmt: skip
    src = tmp_path / "src"
    assert main([*base, "--data", str(cache2), "--persons", "2", "--out", str(src),
                 "--iterations", "1"]) == 0  # fmt: skip
    run = ["--data", str(cache3), "--persons", "3", "--out", str(tmp_path / "run")]
    model = str(src / "model.safetensors")
    assert main([*base, *run, "--iterations", "1", "--init-generator", model]) == 0
    assert main([*base, *run, "--iterations", "2", "--resume"]) == 0
    training = json.loads((tmp_path / "run" / "model.json").read_text())["training"]
    assert training["init_generator"] == model
    assert json.loads((tmp_path / "run" / "model.json").read_text())["iteration"] == 2
    capsys.readouterr()
    assert main([*base, *run, "--iterations", "3", "--resume", "--init-generator", model]) == 2
    assert "--init-generator starts a run" in capsys.readouterr().err
    missing = ["--out", str(tmp_path / "r2"), "--init-generator", str(tmp_path / "no.safetensors")]
    assert (
        main([*base, "--data", str(cache3), "--persons", "3", "--iterations", "1", *missing]) == 2
    )
    last = capsys.readouterr().err.splitlines()[-1]
    assert last.startswith("error: --init-generator:") and last.endswith("model file not found")


def test_the_discriminator_warm_up_leaves_the_generator_alone(tmp_path):
    source = trained_model(tmp_path / "src")
    saved, _ = load_model_files(source)
    trainer = make_trainer(tmp_path / "run", toy_dataset(2), iterations=2, d_warmup=2)
    trainer.start_from(source)
    d_before = {k: v.clone() for k, v in trainer.discriminator.state_dict().items()}
    values = trainer.train_iteration(), trainer.train_iteration()
    assert all(torch.isfinite(torch.tensor(v["g_loss"])) for v in values)  # logged, not used
    # the weights stay; the spectral norms' power-iteration vectors (buffers) go on updating
    weights = dict(trainer.generator.named_parameters())
    assert weights and all(torch.equal(v, saved[k]) for k, v in weights.items())
    assert not all(
        torch.equal(v, d_before[k]) for k, v in trainer.discriminator.state_dict().items()
    )
    trainer.train_iteration()  # the third: G's first step
    assert not torch.equal(trainer.generator.state_dict()["head.bias"], saved["head.bias"])


def test_a_resume_inside_the_warm_up_is_bit_exact(tmp_path):
    source = trained_model(tmp_path / "src")
    straight = make_trainer(tmp_path / "a", toy_dataset(2), iterations=3, d_warmup=2)
    straight.start_from(source)
    straight.run()
    first = make_trainer(tmp_path / "b", toy_dataset(2), iterations=1, d_warmup=2)
    first.start_from(source)
    first.run()
    resumed = make_trainer(tmp_path / "b", toy_dataset(2), iterations=3, d_warmup=2)
    resumed.resume()
    resumed.run()
    for a, b in (
        (straight.generator, resumed.generator),
        (straight.discriminator, resumed.discriminator),
    ):
        assert all(torch.equal(v, b.state_dict()[k]) for k, v in a.state_dict().items())


def test_the_generator_rate_ramps_up_after_the_discriminator_warm_up(tmp_path):
    source = trained_model(tmp_path / "src")
    trainer = make_trainer(tmp_path / "run", toy_dataset(2), iterations=6, d_warmup=1,
                           g_lr_warmup=4, lr=1e-3)  # fmt: skip
    trainer.start_from(source)
    rates, largest_moves = [], []
    for _ in range(6):
        before = {k: v.detach().clone() for k, v in trainer.generator.named_parameters()}
        trainer.train_iteration()
        rates.append(trainer.g_opt.param_groups[0]["lr"])
        largest_moves.append(max((v.detach() - before[k]).abs().max().item()
                                 for k, v in trainer.generator.named_parameters()))  # fmt: skip
    # iteration 1 trains D only; G's steps 1..4 take lr/4 .. lr, then lr
    assert rates == pytest.approx([1e-3, 2.5e-4, 5e-4, 7.5e-4, 1e-3, 1e-3])
    assert largest_moves[0] == 0
    # Adam's first step moves each weight by at most its rate (|m̂ / √v̂| ≤ 1)
    assert 0.5 * 2.5e-4 < largest_moves[1] <= 2.5e-4 * 1.0001


def test_a_resume_inside_the_rate_ramp_is_bit_exact(tmp_path, capsys):
    source = trained_model(tmp_path / "src")
    settings = dict(d_warmup=1, g_lr_warmup=4, lr=1e-3)
    straight = make_trainer(tmp_path / "a", toy_dataset(2), iterations=4, **settings)
    straight.start_from(source)
    straight.run()
    first = make_trainer(tmp_path / "b", toy_dataset(2), iterations=2, **settings)
    first.start_from(source)
    first.run()
    resumed = make_trainer(tmp_path / "b", toy_dataset(2), iterations=4, **settings)
    capsys.readouterr()
    resumed.resume()
    assert "learning rate" not in capsys.readouterr().out  # the ramp's rate is expected back
    resumed.run()
    for key, value in straight.generator.state_dict().items():
        assert torch.equal(value, resumed.generator.state_dict()[key]), key


def test_a_model_without_discriminator_refuses_a_warm_up(tmp_path, capsys):
    with pytest.raises(ValueError, match="d_warmup: model actor has no discriminator"):
        Trainer(toy_dataset(1), tmp_path, TrainingConfig(d_warmup=1), model="actor")
    args = ["train", "--model", "actor", "--out", str(tmp_path / "r"), "--d-warmup", "5"]
    assert main(args) == 2
    assert capsys.readouterr().err.strip() == "error: --d-warmup: model actor has no discriminator"
    with pytest.raises(ValueError, match="g_lr_warmup: model actor has no discriminator"):
        Trainer(toy_dataset(1), tmp_path, TrainingConfig(g_lr_warmup=1), model="actor")
    assert main([*args[:-2], "--g-lr-warmup", "5"]) == 2
    assert capsys.readouterr().err.strip() == (
        "error: --g-lr-warmup: model actor has no discriminator"
    )
    with pytest.raises(ValueError, match="g_lr_warmup must be ≥ 0, got -1"):
        TrainingConfig(g_lr_warmup=-1)
    assert main(["train", "--out", str(tmp_path / "r"), "--g-lr-warmup", "-1"]) == 2
    assert capsys.readouterr().err.strip() == (
        "error: --g-lr-warmup: expected a number of iterations ≥ 0, got -1"
    )
