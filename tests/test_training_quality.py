"""The weight average and the in-training scores inside the trainer: what is saved, bit-exact
resume, the best checkpoint, a torn log line, and the command line's choices."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
import torch
from toy_data import SMALL_D_WIDTHS, small_generator_config, toy_dataset

from core.checkpoint import load_model_files
from core.data.dataset import synthetic_dataset
from core.recognition import default_recognizer_path, load_recognizer
from core.training import BEST, Trainer, TrainingConfig
from core.validation import ValidationError, ValidationScores, validation_for
from main import main

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def make_trainer(out, iterations, dataset=None, validation=None, **config):
    dataset = dataset or toy_dataset()
    settings = dict(iterations=iterations, batch_size=8, checkpoint_every=2, log_every=1, seed=3,
                    precision="fp32", ema_decay=0.9, ema_warmup=2)  # fmt: skip
    settings.update(config)
    return Trainer(
        dataset,
        out,
        TrainingConfig(**settings),
        generator_config=small_generator_config(dataset),
        discriminator_widths=SMALL_D_WIDTHS,
        validation=validation,
    )


def test_model_file_holds_the_average_and_the_state_holds_both(tmp_path):
    trainer = make_trainer(tmp_path, iterations=3)
    trainer.run()
    tensors, info = load_model_files(tmp_path / "model.safetensors")
    assert info["weights"] == "average" and info["training"]["ema_decay"] == 0.9
    key = "embed.parametrizations.weight.original"
    assert torch.equal(tensors[key], trainer.average.averaged[key])
    assert not torch.equal(tensors[key], trainer.generator.state_dict()[key])
    plain = make_trainer(tmp_path / "plain", iterations=1, ema_decay=0.0)
    plain.run()
    assert plain.average is None
    assert load_model_files(tmp_path / "plain" / "model.safetensors")[1]["weights"] == "raw"


def test_resume_continues_the_average_bit_exactly(tmp_path):
    straight = make_trainer(tmp_path / "a", iterations=5)
    straight.run()
    first = make_trainer(tmp_path / "b", iterations=2)
    first.run()
    resumed = make_trainer(tmp_path / "b", iterations=5)
    resumed.resume()
    assert resumed.average.updates == 2
    resumed.run()
    for key, value in straight.average.averaged.items():
        assert torch.equal(value, resumed.average.averaged[key]), key


def test_resume_drops_a_torn_last_log_line_and_stale_temporaries(tmp_path, capsys):
    make_trainer(tmp_path, iterations=2).run()
    log = tmp_path / "metrics.jsonl"
    log.write_text(log.read_text() + '{"iteration": 3, "d_lo')
    stale = tmp_path / ".training_state.safetensors.abc123.tmp.safetensors"
    stale.write_bytes(b"half")
    trainer = make_trainer(tmp_path, iterations=3)
    trainer.resume()
    out = capsys.readouterr().out
    assert "dropped an incomplete last line" in out and stale.name in out
    assert not stale.exists()
    assert [json.loads(line)["iteration"] for line in log.read_text().splitlines()] == [1, 2]
    log.write_text('{"iteration": 1}\nnot json\n{"iteration": 2}\n')
    with pytest.raises(ValueError, match=r"metrics.jsonl:2: not a log line"):
        make_trainer(tmp_path, iterations=3).resume()


@pytest.fixture(scope="module")
def synthetic_run_data():
    training = synthetic_dataset(1, seed=0, clips_per_action=2)
    validation = validation_for("synthetic", training)
    # a smaller validation split than the real one (same data seed), to keep the tests short
    return training, replace(validation, split=synthetic_dataset(1, seed=2, clips_per_action=3))


def test_scores_are_logged_and_the_best_weights_kept(tmp_path, synthetic_run_data):
    training, validation = synthetic_run_data
    trainer = make_trainer(tmp_path, iterations=6, dataset=training, validation=validation,
                           eval_every=2, eval_per_class=2, keep_best="fid_w", eval_raw=True)  # fmt: skip
    events = [e for e in trainer.steps() if e.validation is not None]
    assert [e.iteration for e in events] == [2, 4, 6]
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    scored = [r for r in rows if "val_fid_w" in r]
    assert [r["iteration"] for r in scored] == [2, 4, 6]
    assert all("raw_val_fid_w" in r and r["eval_seconds"] >= 0 for r in scored)
    # best/ holds whichever weight set scored the lowest FID_w at any score, average or raw
    candidates = [(r["val_fid_w"], r["iteration"], "average") for r in scored]
    candidates += [(r["raw_val_fid_w"], r["iteration"], "raw") for r in scored]
    fid_w, iteration, which = min(candidates, key=lambda c: c[0])
    kept = json.loads((tmp_path / BEST / "best.json").read_text())
    assert (kept["iteration"], kept["weights"], kept["kept"]["val_fid_w"]) == (
        iteration,
        which,
        fid_w,
    )
    assert kept["scores"] == next(r for r in scored if r["iteration"] == iteration)
    _, info = load_model_files(tmp_path / BEST / "model.safetensors")
    assert (info["iteration"], info["weights"]) == (iteration, which)
    # a resumed run compares new scores with the kept ones, not the average's row
    resumed = make_trainer(tmp_path, iterations=6, dataset=training, validation=validation,
                           eval_every=2, eval_per_class=2, keep_best="fid_w", eval_raw=True)  # fmt: skip
    resumed.resume()
    assert resumed.best == kept["kept"]


def test_the_raw_weights_are_kept_when_they_score_better(tmp_path, synthetic_run_data):
    training, validation = synthetic_run_data
    trainer = make_trainer(tmp_path, iterations=2, dataset=training, validation=validation,
                           eval_every=2, eval_per_class=2, keep_best="fid_w", eval_raw=True)  # fmt: skip
    for _ in trainer.steps():
        pass
    scores = iter([ValidationScores(2, 0.5, 9.0, 9.0), ValidationScores(2, 0.4, 3.0, 9.0)])
    trainer.scorer.score = lambda generator, iteration: next(scores)  # average, then raw
    trainer.best = None
    trainer.validate()
    kept = json.loads((tmp_path / BEST / "best.json").read_text())
    assert kept["weights"] == "raw" and kept["kept"]["val_fid_w"] == 3.0
    weights, _ = load_model_files(tmp_path / BEST / "model.safetensors")
    for key, value in trainer.generator.state_dict().items():
        assert torch.equal(weights[key], value), key


def keep_best_probe(folder, synthetic_run_data, **config):
    """A scored trainer with nothing kept yet, and ``kept_after(scores)``: the iteration that
    best/ holds after a validation whose scores are ``scores`` (a `ValidationScores`)."""
    training, validation = synthetic_run_data
    trainer = make_trainer(folder, iterations=2, dataset=training, validation=validation,
                           eval_every=2, eval_per_class=2, **config)  # fmt: skip
    for _ in trainer.steps():
        pass
    trainer.best = None

    def kept_after(scores: ValidationScores) -> int:
        trainer.iteration = scores.iteration
        trainer.scorer.score = lambda g, i: scores
        trainer.validate()
        return json.loads((folder / BEST / "best.json").read_text())["iteration"]

    return trainer, kept_after


def test_weights_that_draw_a_person_twice_are_not_kept_while_others_keep_them_apart(
    tmp_path, synthetic_run_data
):
    _, probe = keep_best_probe(tmp_path, synthetic_run_data, keep_best="fid_w")

    def kept_after(fid_w: float, ratio: float, iteration: int) -> int:
        return probe(ValidationScores(iteration, 0.5, fid_w, 9.0, None, ratio))

    assert kept_after(8.0, 0.1, 10) == 10  # nothing better yet: kept, though collapsed
    assert kept_after(9.0, 0.9, 20) == 20  # apart beats together, whatever the FID
    assert kept_after(1.0, 0.3, 30) == 20  # a far lower FID with a duplicate: not kept
    assert kept_after(7.0, 0.5, 40) == 40  # at the bound: apart, and a lower FID
    training, validation = synthetic_run_data
    resumed = make_trainer(tmp_path, iterations=2, dataset=training, validation=validation,
                           eval_every=2, eval_per_class=2, keep_best="fid_w")  # fmt: skip
    resumed.resume()
    assert resumed._rank(resumed.best) == (1.0, 1.0, 1.0, 1.0, -7.0)


def test_an_accuracy_floor_passes_over_inaccurate_weights_while_others_reach_it(
    tmp_path, synthetic_run_data
):
    settings = dict(keep_best="fid_w", keep_best_min_accuracy=0.9)
    _, probe = keep_best_probe(tmp_path, synthetic_run_data, **settings)

    def kept_after(accuracy: float, fid_w: float, iteration: int) -> int:
        return probe(ValidationScores(iteration, accuracy, fid_w, 9.0))

    assert kept_after(0.5, 8.0, 10) == 10  # nothing better yet: kept, though inaccurate
    assert kept_after(0.6, 7.5, 15) == 15  # both below the floor: the lower FID wins
    assert kept_after(0.95, 9.0, 20) == 20  # at the floor beats below it, whatever the FID
    assert kept_after(0.6, 1.0, 30) == 20  # a far lower FID below the floor: not kept
    assert kept_after(0.9, 7.0, 40) == 40  # at the bound, and a lower FID
    best = json.loads((tmp_path / BEST / "best.json").read_text())
    assert best["min_accuracy"] == 0.9 and best["kept"]["val_accuracy"] == 0.9
    # resumed under a higher floor, the kept weights no longer reach it
    training, validation = synthetic_run_data
    resumed = make_trainer(tmp_path, iterations=2, dataset=training, validation=validation,
                           eval_every=2, eval_per_class=2,
                           **{**settings, "keep_best_min_accuracy": 0.95})  # fmt: skip
    resumed.resume()
    assert resumed._rank(resumed.best) == (1.0, 0.0, 1.0, 1.0, -7.0)
    with pytest.raises(ValueError, match=r"keep_best_min_accuracy must be in \[0, 1\], got 1.5"):
        TrainingConfig(eval_every=2, keep_best="fid_w", keep_best_min_accuracy=1.5)
    with pytest.raises(ValueError, match="keep_best_min_accuracy needs keep_best"):
        TrainingConfig(eval_every=2, keep_best_min_accuracy=0.9)


def test_a_class_floor_passes_over_weights_that_miss_a_class(tmp_path, synthetic_run_data):
    trainer, probe = keep_best_probe(
        tmp_path, synthetic_run_data, keep_best="fid_w", keep_best_min_class_accuracy=0.7
    )

    def kept_after(worst: float, fid_w: float, iteration: int) -> int:
        scores = ValidationScores(iteration, 0.95, fid_w, 9.0, worst_class="kick",
                                  worst_class_accuracy=worst)  # fmt: skip
        return probe(scores)

    assert kept_after(0.2, 8.0, 10) == 10  # nothing better yet: kept, though a class is missed
    assert kept_after(0.4, 7.5, 15) == 15  # both below the floor: the lower FID wins
    assert kept_after(0.75, 9.0, 20) == 20  # every class at the floor beats below it
    assert kept_after(0.5, 1.0, 30) == 20  # a far lower FID, a class missed: not kept
    assert kept_after(0.7, 8.5, 40) == 40  # at the bound, and a lower FID
    best = json.loads((tmp_path / BEST / "best.json").read_text())
    assert best["min_class_accuracy"] == 0.7 and best["kept"]["val_worst_class_accuracy"] == 0.7
    # a row without a worst class (an older run) is not known to reach the floor
    assert trainer._rank({"val_accuracy": 1.0, "val_fid_w": 2.0}) == (1.0, 1.0, 0.0, 1.0, -2.0)
    with pytest.raises(ValueError, match=r"keep_best_min_class_accuracy must be in \[0, 1\]"):
        TrainingConfig(eval_every=2, keep_best="fid_w", keep_best_min_class_accuracy=70.0)
    with pytest.raises(ValueError, match="keep_best_min_class_accuracy needs keep_best"):
        TrainingConfig(eval_every=2, keep_best_min_class_accuracy=0.7)


def test_a_diversity_band_passes_over_weights_too_narrow_or_too_wide(tmp_path, synthetic_run_data):
    trainer, probe = keep_best_probe(
        tmp_path, synthetic_run_data, keep_best="fid_w", keep_best_diversity_within=0.15
    )

    def kept_after(ratio: float | None, fid_w: float, iteration: int) -> int:
        return probe(ValidationScores(iteration, 1.0, fid_w, 9.0, diversity_ratio=ratio))

    assert kept_after(0.5, 8.0, 10) == 10  # nothing better yet: kept, though too narrow
    assert kept_after(1.3, 7.0, 15) == 15  # both outside the band: the lower FID wins
    assert kept_after(0.86, 9.0, 20) == 20  # within the band beats outside, whatever the FID
    assert kept_after(0.7, 1.0, 30) == 20  # a far lower FID, too narrow: not kept
    assert kept_after(1.2, 1.0, 35) == 20  # too wide: not kept either
    assert kept_after(1.15, 8.5, 40) == 40  # at the bound, and a lower FID
    best = json.loads((tmp_path / BEST / "best.json").read_text())
    assert best["diversity_within"] == 0.15 and best["kept"]["val_diversity_ratio"] == 1.15
    # a kept row of an older run (no ratio) is not known to be within a band, and without a
    # band every row is
    assert trainer._rank({"val_accuracy": 1.0, "val_fid_w": 2.0}) == (1.0, 1.0, 1.0, 0.0, -2.0)
    plain = make_trainer(tmp_path / "plain", iterations=2, eval_every=2, keep_best="fid_w")
    assert plain._rank({"val_accuracy": 1.0, "val_fid_w": 2.0}) == (1.0, 1.0, 1.0, 1.0, -2.0)
    with pytest.raises(ValueError, match=r"keep_best_diversity_within must be in \[0, 1\]"):
        TrainingConfig(eval_every=2, keep_best="fid_w", keep_best_diversity_within=-0.1)
    with pytest.raises(ValueError, match="keep_best_diversity_within needs keep_best"):
        TrainingConfig(eval_every=2, keep_best_diversity_within=0.15)
    assert TrainingConfig(eval_every=2, keep_best="fid_w", keep_best_diversity_within=0.15,
                          keep_best_min_accuracy=0.9, keep_best_min_class_accuracy=0.7
                          ).without_scoring() == TrainingConfig()  # fmt: skip


def test_the_diversity_band_on_the_command_line(tmp_path, capsys):
    base = ["train", "--data", "synthetic", "--persons", "1", "--iterations", "1",
            "--out", str(tmp_path / "r")]  # fmt: skip
    assert main([*base, "--keep-best-diversity-within", "0.15"]) == 2
    assert capsys.readouterr().err.strip() == (
        "error: --keep-best-diversity-within needs --keep-best"
    )
    assert main([*base, "--keep-best", "fid_w", "--keep-best-diversity-within", "15"]) == 2
    assert capsys.readouterr().err.strip() == (
        "error: --keep-best-diversity-within 15.0: a fraction in [0, 1]"
    )
    assert not (tmp_path / "r").exists()
    assert "--keep-best-diversity-within F" in _train_help(capsys)


@pytest.mark.parametrize("flag", ["--keep-best-min-accuracy", "--keep-best-min-class-accuracy"])
def test_the_accuracy_floors_on_the_command_line(tmp_path, capsys, flag):
    base = ["train", "--data", "synthetic", "--persons", "1", "--iterations", "1",
            "--out", str(tmp_path / "r")]  # fmt: skip
    assert main([*base, flag, "0.9"]) == 2
    assert capsys.readouterr().err.strip() == f"error: {flag} needs --keep-best"
    assert main([*base, "--keep-best", "fid_w", flag, "90"]) == 2
    assert capsys.readouterr().err.strip() == f"error: {flag} 90.0: a fraction in [0, 1]"
    assert not (tmp_path / "r").exists()
    assert f"{flag} A" in _train_help(capsys)


def _train_help(capsys) -> str:
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    return capsys.readouterr().out


def test_scoring_does_not_change_the_training(tmp_path, synthetic_run_data):
    training, validation = synthetic_run_data
    scored = make_trainer(tmp_path / "a", iterations=3, dataset=training, validation=validation,
                          eval_every=1, eval_per_class=2)  # fmt: skip
    plain = make_trainer(tmp_path / "b", iterations=3, dataset=training)
    scored.run()
    plain.run()
    for key, value in plain.generator.state_dict().items():
        assert torch.equal(value, scored.generator.state_dict()[key]), key


def test_validation_needs_a_fitting_recogniser_and_a_separate_split(synthetic_run_data):
    training, _ = synthetic_run_data
    with pytest.raises(ValidationError, match="no validation split is known"):
        validation_for("elsewhere", training)
    with pytest.raises(ValidationError, match="does not fit the training data"):
        validation_for("synthetic", training, recognizer=str(default_recognizer_path(2)))
    with pytest.raises(ValidationError, match="shares 20 clip"):
        validation_for("synthetic", training, split="synthetic")
    assert load_recognizer(default_recognizer_path(1)).persons == 1
    with pytest.raises(ValueError, match="keep_best needs eval_every"):
        TrainingConfig(keep_best="fid_w")


def test_command_line_eval_flags(tmp_path, capsys):
    from toy_data import write_toy_cache

    cache = tmp_path / "cache"
    write_toy_cache(cache)
    base = ["train", "--data", str(cache), "--persons", "2", "--iterations", "1",
            "--batch-size", "4", "--kernels", "reference", "--precision", "fp32"]  # fmt: skip
    assert main([*base, "--out", str(tmp_path / "r1"), "--eval-every", "1"]) == 2
    err = capsys.readouterr().err
    assert "--eval-every:" in err and "no 'val' split" in err and len(err.splitlines()) == 1
    assert main([*base, "--out", str(tmp_path / "r2")]) == 0
    assert "in-training evaluation is off" in capsys.readouterr().err
    assert (
        main([*base, "--out", str(tmp_path / "r3"), "--keep-best", "fid_w", "--eval-every", "0"])
        == 2
    )
    run = json.loads((tmp_path / "r2" / "run.json").read_text())["training"]
    assert run["ema_decay"] == 0.0 and run["eval_every"] == 0


def test_a_resumed_run_takes_its_configured_learning_rate(tmp_path, capsys):
    make_trainer(tmp_path, iterations=2).run()
    same = make_trainer(tmp_path, iterations=3)
    same.resume()
    assert "learning rate" not in capsys.readouterr().out
    slower = make_trainer(tmp_path, iterations=3, lr=5e-5)
    slower.resume()  # the optimisers' saved states hold 2e-4
    assert {g["lr"] for opt in (slower.g_opt, slower.d_opt) for g in opt.param_groups} == {5e-5}
    out = capsys.readouterr().out
    assert "generator learning rate 0.0002 → 5e-05 from iteration 3" in out
    assert "discriminator learning rate 0.0002 → 5e-05 from iteration 3" in out


def test_the_discriminator_can_take_its_own_learning_rate(tmp_path, capsys):
    two = make_trainer(tmp_path, iterations=1, d_lr=1e-3)
    assert [g["lr"] for g in two.g_opt.param_groups] == [2e-4]
    assert [g["lr"] for g in two.d_opt.param_groups] == [1e-3]
    two.run()
    # one time scale again on resume: only the discriminator's rate changes, and is said
    resumed = make_trainer(tmp_path, iterations=2)
    resumed.resume()
    assert {g["lr"] for opt in (resumed.g_opt, resumed.d_opt) for g in opt.param_groups} == {2e-4}
    out = capsys.readouterr().out
    assert "discriminator learning rate 0.001 → 0.0002 from iteration 2" in out
    assert "generator learning rate" not in out
    with pytest.raises(ValueError, match="d_lr must be > 0, got 0"):
        TrainingConfig(d_lr=0)
    with pytest.raises(ValueError, match="d_lr: model actor has no discriminator"):
        Trainer(toy_dataset(1), tmp_path / "v", TrainingConfig(d_lr=1e-3), model="actor")
    base = ["train", "--out", str(tmp_path / "cli"), "--iterations", "0"]
    assert main([*base, "--d-lr", "-1"]) == 2
    assert capsys.readouterr().err.strip() == "error: --d-lr: expected a rate > 0, got -1"
    assert main([*base, "--model", "actor", "--d-lr", "1e-3"]) == 2
    assert capsys.readouterr().err.strip() == "error: --d-lr: model actor has no discriminator"


def test_several_persons_can_keep_the_weights_of_the_best_fid_a(tmp_path):
    training = synthetic_dataset(2, seed=0, clips_per_action=1)
    validation = validation_for("synthetic", training)
    assert validation.single_person is not None and validation.single_person.persons == 1
    # a smaller validation split than the real one, to keep the test short
    validation = replace(validation, split=synthetic_dataset(2, seed=2, clips_per_action=2))
    trainer = make_trainer(tmp_path, iterations=4, dataset=training, validation=validation,
                           eval_every=2, eval_per_class=2, keep_best="fid_a")  # fmt: skip
    trainer.run()
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    scored = [r for r in rows if "val_fid_a" in r]
    assert [r["iteration"] for r in scored] == [2, 4]
    best = min(scored, key=lambda r: r["val_fid_a"])
    kept = json.loads((tmp_path / BEST / "best.json").read_text())
    assert (kept["iteration"], kept["kept"]["val_fid_a"]) == (best["iteration"], best["val_fid_a"])
    resumed = make_trainer(tmp_path, iterations=4, dataset=training, validation=validation,
                           eval_every=2, eval_per_class=2, keep_best="fid_a")  # fmt: skip
    resumed.resume()
    assert resumed.best == kept["kept"]


def test_fid_a_selection_is_refused_for_one_person(tmp_path, synthetic_run_data, capsys):
    training, validation = synthetic_run_data
    assert validation.single_person is None
    with pytest.raises(ValueError, match="keep_best 'fid_a' needs several persons"):
        make_trainer(tmp_path, iterations=2, dataset=training, validation=validation,
                     eval_every=2, keep_best="fid_a")  # fmt: skip
    args = ["train", "--data", "synthetic", "--persons", "1", "--iterations", "1",
            "--out", str(tmp_path / "r"), "--eval-every", "1", "--keep-best", "fid_a"]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err == "error: --keep-best fid_a: FID^a needs several persons; this run has one"
    assert not (tmp_path / "r").exists()


def test_a_bad_fid_a_recogniser_file_is_a_usage_error(tmp_path, capsys):
    bad = tmp_path / "broken.safetensors"
    bad.write_bytes(b"not a recogniser")
    args = ["train", "--data", "synthetic", "--persons", "2", "--iterations", "1",
            "--out", str(tmp_path / "r"), "--single-person-recognizer", str(bad)]  # fmt: skip
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: --eval-every:") and "broken.json" in err and "not found" in err
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "r").exists()


def test_the_training_log_prints_each_score_of_a_validation_row():
    from cli.commands import _validation_text

    row = ValidationScores(5, 0.5, 2.0, 3.0, 4.0, 0.9, 0.75, "kick", 0.16).to_dict()
    assert _validation_text({**row, "eval_seconds": 1.25}) == (
        "validation accuracy 50.0 %, FID_w 2.000, FID_m 3.000, FID^a 4.000, closest pair "
        "×0.90 of real, Diversity ×0.75 of real, worst class kick 16.0 % (1.2 s)"
    )
    one_person = ValidationScores(5, 0.5, 2.0, 3.0).to_dict()
    assert _validation_text({**one_person, "eval_seconds": 1.0}) == (
        "validation accuracy 50.0 %, FID_w 2.000, FID_m 3.000 (1.0 s)"
    )
