"""The ST-GCN recogniser, its training / files, and the evaluation (tiny configs only)."""

import argparse
import hashlib
import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

import cli.evaluation as eval_cli
import core.recognition as recognition
from cli.commands import run_subcommand
from core.checkpoint import CheckpointError
from core.evaluation import EvaluationError, evaluate, most_taken_for, report_markdown, split_real
from core.models.recognizer import (
    STANDARD_STRIDES,
    STANDARD_WIDTHS,
    RecognizerConfig,
    STGCNRecognizer,
    spatial_partitions,
)
from core.recognition import (
    RecognitionConfig,
    clip_windows,
    dataset_hash,
    load_recognizer,
    make_optimizer,
    recalibrate_batch_norm,
    recognizer_output_path,
    recognizer_state_path,
    synthetic_split,
    train_recognizer,
)
from core.skeleton import NTU25, SMPL24, adjacency_from_edges

TINY = dict(widths=(16, 32), strides=(1, 2), batch_size=32)


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def split():
    return synthetic_split(1, train_clips_per_action=8, test_clips_per_action=6)


@pytest.fixture(scope="module")
def trained(split, tmp_path_factory):
    """A tiny recogniser trained for 48 iterations on 80 synthetic clips."""
    train, test = split
    out = tmp_path_factory.mktemp("recognizer")
    config = RecognitionConfig(
        epochs=6, iterations_per_epoch=8, milestones=(5,), dropout=0.0, seed=0, **TINY
    )
    report = train_recognizer(train, test, out, config)
    return out / "recognizer_synthetic_1p.safetensors", report


# --- the network -------------------------------------------------------------------------


def test_standard_recognizer_shapes_and_layout():
    cfg = RecognizerConfig(num_classes=8, edges=list(NTU25.bones), persons=2)
    assert cfg.widths == STANDARD_WIDTHS == (64, 64, 64, 64, 128, 128, 128, 256, 256, 256)
    assert cfg.strides == STANDARD_STRIDES and cfg.strides[4] == cfg.strides[7] == 2
    model = STGCNRecognizer(cfg).eval()
    assert model.data_bn.num_features == 25 * 3 * 2
    assert model.blocks[0].gcn.conv.in_channels == 6  # persons' channels concatenated
    assert model.blocks[0].residual is None and model.blocks[1].residual is not None
    assert model.blocks[1].tcn[2].kernel_size == (9, 1)
    assert model.blocks[1].tcn[4].p == 0.5
    assert len(model.edge_importance) == 10
    assert model.edge_importance[0].shape == (3, 25, 25) and model.edge_importance[0].requires_grad
    x = torch.randn(2, 2, 16, 25, 3)
    with torch.no_grad():
        feats = model.features(x)
        logits = model(x)
    assert feats.shape == (2, 256) and logits.shape == (2, 8)
    with pytest.raises(ValueError, match=r"expects \(N, 2, T, 25, 3\)"):
        model(torch.randn(2, 1, 16, 25, 3))


def test_spatial_partition_subsets_sum_to_the_normalised_neighbourhood():
    adjacency = NTU25.adjacency()
    parts = spatial_partitions(adjacency, center=0)
    assert parts.shape == (3, 25, 25)
    hood = np.eye(25) + adjacency
    np.testing.assert_allclose(parts.sum(0), hood / hood.sum(0, keepdims=True), atol=1e-7)
    np.testing.assert_allclose(parts.sum((0, 1)), np.ones(25), atol=1e-6)  # columns sum to 1
    assert np.count_nonzero(parts[0]) == 25 and np.all(np.diag(parts[0]) > 0)  # root: itself
    assert np.count_nonzero(parts[1]) == 24 and np.count_nonzero(parts[2]) == 24
    for child, parent in NTU25.bones:
        assert parts[1, parent, child] > 0  # the parent is closer to the root: centripetal
        assert parts[2, child, parent] > 0  # the child is farther: centrifugal
    # neighbours as far from the centre as the vertex itself join the root subset
    triangle = spatial_partitions(adjacency_from_edges(3, [(0, 1), (1, 2), (2, 0)]), center=0)
    assert triangle[0, 2, 1] > 0 and triangle[0, 1, 2] > 0 and triangle[1, 0, 1] > 0
    np.testing.assert_allclose(triangle.sum((0, 1)), np.ones(3), atol=1e-6)


def test_lr_schedule_steps_once_at_10_and_50():
    opt, sched = make_optimizer(torch.nn.Linear(2, 2), RecognitionConfig())
    assert opt.defaults["nesterov"] and opt.defaults["momentum"] == 0.9
    assert opt.defaults["weight_decay"] == 1e-4
    lrs = []
    for _ in range(80):
        lrs.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    assert [lrs[e] for e in (0, 9, 10, 49, 50, 79)] == pytest.approx(
        [0.1, 0.1, 0.01, 0.01, 0.001, 0.001]
    )


# --- data --------------------------------------------------------------------------------


class _FixedBatches:
    """Stands in for a WindowSampler: hands out the given batches in order."""

    def __init__(self, batches):
        self.batches = list(batches)

    def sample(self, batch_size):
        x = self.batches.pop(0)
        assert x.shape[0] == batch_size
        return x, torch.zeros(batch_size, dtype=torch.int64)


def test_batch_norm_recalibration_averages_dropout_free_batch_statistics():
    torch.manual_seed(0)
    model = torch.nn.Sequential(
        torch.nn.Linear(4, 6), torch.nn.Dropout(0.5), torch.nn.BatchNorm1d(6)
    )
    model[2].running_var.fill_(50.0)  # as if gathered with dropout's extra variance
    batches = [torch.randn(16, 4) * (1 + i) for i in range(3)]
    with torch.no_grad():
        pre = [model[0](x) for x in batches]  # what BN sees with dropout off
    weights = [p.clone() for p in model.parameters()]
    model.train()
    recalibrate_batch_norm(model, _FixedBatches(batches), batches=3, batch_size=16)
    bn = model[2]
    expected_mean = torch.stack([h.mean(0) for h in pre]).mean(0)
    expected_var = torch.stack([h.var(0, unbiased=True) for h in pre]).mean(0)
    torch.testing.assert_close(bn.running_mean, expected_mean)
    torch.testing.assert_close(bn.running_var, expected_var)
    assert bn.momentum == 0.1 and model.training and model[1].training  # restored
    assert all(torch.equal(a, b) for a, b in zip(weights, model.parameters(), strict=True))


def test_clip_windows_are_non_overlapping_and_extend_short_clips(split):
    _, test = split
    ds = test
    ds_short = type(ds)(**{**ds.__dict__, "clips": [ds.clips[0][:, :7], ds.clips[1]]})
    ds_short.labels = ds.labels[:2]
    windows, labels, owners = clip_windows(ds_short, frames=20)
    n_long = ds.clips[1].shape[1] // 20
    assert windows.shape == (1 + n_long, 1, 20, 25, 3)
    assert owners.tolist() == [0] + [1] * n_long
    torch.testing.assert_close(windows[0, :, :7], ds.clips[0][:, :7])
    torch.testing.assert_close(windows[0, :, 7], ds.clips[0][:, 5])  # ping-pong back
    torch.testing.assert_close(windows[2], ds.clips[1][:, 20:40])


def test_synthetic_split_has_different_clips(split):
    train, test = split
    assert train.class_names == test.class_names and train.persons == test.persons == 1
    assert not torch.equal(train.clips[0][:, :50], test.clips[0][:, :50])
    assert dataset_hash(train) != dataset_hash(test)
    assert dataset_hash(train) == dataset_hash(synthetic_split(1, 8, 1)[0])


def test_split_real_is_disjoint_by_clip():
    labels = np.array([0, 0, 0, 0, 0, 0, 1, 1, 1, 1])
    owners = np.array([0, 0, 1, 2, 3, 4, 5, 6, 7, 8])
    stats, samples = split_real(labels, owners, per_class=100, seed=0)
    assert set(stats).isdisjoint(samples) and len(stats) + len(samples) == 10
    assert set(owners[stats]).isdisjoint(owners[samples])
    assert (labels[samples] == 1).sum() == 2 and (labels[samples] == 0).sum() >= 3


# --- training and files ------------------------------------------------------------------


def test_tiny_recognizer_learns_and_round_trips(split, trained):
    train, test = split
    path, report = trained
    assert report["test_accuracy"] > 0.35  # 10 classes: chance is 0.1
    assert [e["lr"] for e in report["log"]][4:6] == pytest.approx([0.1, 0.01])
    info = json.loads(path.with_suffix(".json").read_text())
    assert info["format"] == "actformer-lab/recognizer" and info["persons"] == 1
    assert info["dataset"] == "synthetic-1p" and info["dataset_hash"] == dataset_hash(train)
    assert info["class_names"] == list(train.class_names)
    assert info["skeleton"]["name"] == "ntu25" and info["test_accuracy"] == report["test_accuracy"]
    loaded = load_recognizer(path)
    assert loaded.skeleton is NTU25 and loaded.persons == 1 and loaded.feature_dim == 32
    windows, labels, _ = clip_windows(test)
    assert (loaded.predict(windows) == labels.numpy()).mean() == pytest.approx(
        report["test_accuracy_overall"]
    )


def test_training_is_deterministic_by_seed(split, tmp_path):
    train, test = split
    cfg = dict(epochs=1, iterations_per_epoch=2, **TINY)
    state = torch.random.get_rng_state()
    a = train_recognizer(train, test, tmp_path / "a.safetensors", RecognitionConfig(seed=3, **cfg))
    assert torch.equal(torch.random.get_rng_state(), state)  # the caller's RNG is untouched
    b = train_recognizer(train, test, tmp_path / "b.safetensors", RecognitionConfig(seed=3, **cfg))
    train_recognizer(train, test, tmp_path / "c.safetensors", RecognitionConfig(seed=4, **cfg))
    wa, wb, wc = (load_recognizer(tmp_path / f"{k}.safetensors").model.state_dict() for k in "abc")
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    untimed = [[{k: v for k, v in e.items() if k != "seconds"} for e in r["log"]] for r in (a, b)]
    assert untimed[0] == untimed[1] and a["test_accuracy"] == b["test_accuracy"]
    assert not all(torch.equal(wa[k], wc[k]) for k in wa)


class _Killed(Exception):
    """Stands for the process dying after an epoch's state was written."""


def _kill_after_epoch(last: int):
    def on_epoch(entry: dict) -> None:
        if entry["epoch"] == last:
            raise _Killed

    return on_epoch


def test_an_interrupted_training_resumes_bit_exactly(split, tmp_path):
    train, test = split
    # dropout on and a milestone after the cut: the RNG and the schedule cross the resume
    config = RecognitionConfig(
        epochs=3, iterations_per_epoch=2, milestones=(2,), dropout=0.5, seed=5, **TINY
    )
    whole = train_recognizer(train, test, tmp_path / "whole.safetensors", config)
    assert not recognizer_state_path(tmp_path / "whole.safetensors").exists()  # removed at the end
    cut = tmp_path / "cut.safetensors"
    with pytest.raises(_Killed):
        train_recognizer(train, test, cut, config, on_epoch=_kill_after_epoch(0))
    state = recognizer_state_path(cut)
    assert state.name == "cut.training_state.safetensors" and state.is_file()
    assert not cut.exists() and not cut.with_suffix(".json").exists()
    left = tmp_path / ".cut.training_state.safetensors.k3j.tmp.safetensors"  # a killed write
    other = tmp_path / ".whole.json.x1.tmp.json"  # another file's: not this run's to remove
    left.write_bytes(b"-"), other.write_bytes(b"-")
    resumed = train_recognizer(train, test, cut, config, resume=True)
    assert not left.exists() and other.exists()
    assert not state.exists()
    wa, wb = (
        load_recognizer(tmp_path / f"{k}.safetensors").model.state_dict() for k in ("whole", "cut")
    )
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    untimed = [[{k: v for k, v in e.items() if k != "seconds"} for e in r["log"]]
               for r in (whole, resumed)]  # fmt: skip
    assert untimed[0] == untimed[1] and [e["lr"] for e in untimed[0]] == pytest.approx(
        [0.1, 0.1, 0.01]
    )
    assert resumed["test_accuracy"] == whole["test_accuracy"]


def test_resuming_with_other_flags_or_data_is_refused(split, tmp_path):
    train, test = split
    config = RecognitionConfig(epochs=2, iterations_per_epoch=1, dropout=0.0, seed=5, **TINY)
    cut = tmp_path / "cut.safetensors"
    with pytest.raises(_Killed):
        train_recognizer(train, test, cut, config, on_epoch=_kill_after_epoch(0))
    other = RecognitionConfig(epochs=2, iterations_per_epoch=1, dropout=0.0, seed=6, **TINY)
    with pytest.raises(CheckpointError, match=r"cut.training_state.safetensors: the training "
                       r"config differs .*'seed': 5.*'seed': 6"):  # fmt: skip
        train_recognizer(train, test, cut, other, resume=True)
    fewer = type(train)(**{**train.__dict__})
    fewer.clips, fewer.labels = train.clips[:-1], train.labels[:-1]
    with pytest.raises(CheckpointError, match="the training data differs"):
        train_recognizer(fewer, test, cut, config, resume=True)
    recognizer_state_path(cut).write_bytes(b"not a state")
    with pytest.raises(CheckpointError, match="cut.training_state.safetensors"):
        train_recognizer(train, test, cut, config, resume=True)
    assert not cut.exists()


def test_cli_train_recognizer_resume_needs_a_state_and_a_state_needs_resume(
    monkeypatch, split, tmp_path, capsys
):
    monkeypatch.setattr(eval_cli, "_real_datasets", lambda data, persons: split)
    out = tmp_path / "rec.safetensors"
    args = _parse(["train-recognizer", "--epochs", "1", "--resume", "--out", str(out)])
    assert run_subcommand(args) == 2
    assert f"--resume: {tmp_path / 'rec.training_state.safetensors'} not found" in (
        capsys.readouterr().err
    )
    (tmp_path / "rec.training_state.safetensors").write_bytes(b"-")
    args = _parse(["train-recognizer", "--epochs", "1", "--out", str(out)])
    assert run_subcommand(args) == 2
    err = capsys.readouterr().err
    assert "holds an unfinished training; pass --resume to continue it" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_load_recognizer_checks_the_format(trained, tmp_path):
    path, _ = trained
    with pytest.raises(CheckpointError, match="not found"):
        load_recognizer(tmp_path / "missing.safetensors")
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(path.read_bytes())
    info = json.loads(path.with_suffix(".json").read_text())
    bad.with_suffix(".json").write_text(json.dumps({**info, "format": "actformer-lab/generator"}))
    with pytest.raises(CheckpointError, match="expected 'actformer-lab/recognizer'"):
        load_recognizer(bad)
    info["recognizer"]["widths"] = [16, 64]
    bad.with_suffix(".json").write_text(json.dumps(info))
    with pytest.raises(CheckpointError, match="does not match its description"):
        load_recognizer(bad)
    with pytest.raises(CheckpointError):
        load_recognizer(recognition.RESOURCES / "actformer_synthetic_1p.safetensors")


# --- evaluation --------------------------------------------------------------------------


class FakeSampler:
    """Sampler-like: 'generates' real windows of the requested class, or of a random class."""

    def __init__(self, dataset, follow_labels=True, class_names=None, persons=None, skeleton=None):
        windows, labels, _ = clip_windows(dataset)
        self.pool = [windows[labels == c] for c in range(dataset.num_classes)]
        self.follow = follow_labels
        self.class_names = class_names or dataset.class_names
        self.persons = persons or dataset.persons
        self.skeleton = skeleton or dataset.skeleton
        self.source = "fake-following" if follow_labels else "fake-ignoring"

    def latents(self, seeds):
        return torch.tensor(seeds)

    def generator(self, z, labels):
        out = []
        for seed, label in zip(z.tolist(), labels.tolist(), strict=True):
            rng = np.random.default_rng(seed)
            c = label if self.follow else int(rng.integers(len(self.pool)))
            out.append(self.pool[c][int(rng.integers(len(self.pool[c])))])
        return torch.stack(out)


def test_generator_ignoring_labels_scores_worse(split, trained):
    train, test = split
    recognizer = load_recognizer(trained[0])
    kw = dict(per_class=8, repeats=3, seed=0, single_person_recognizer=recognizer)
    good = evaluate(FakeSampler(train, True), recognizer, test, **kw)
    bad = evaluate(FakeSampler(train, False), recognizer, test, **kw)
    g, b = good["generated"], bad["generated"]
    assert g["accuracy"] > b["accuracy"] + 0.2
    assert g["fid_m"] > 0 and b["fid_m"] > 1.5 * g["fid_m"]
    assert good["real"] == bad["real"]  # the reference does not depend on the generator
    assert good["sizes"]["generated"] == 80 and good["feature_dim"] == 32
    assert np.isfinite(g["fid_a"]) and np.isfinite(b["fid_a"])  # FID_w-like: marginals agree
    assert good["notes"] and "n ≤ d" in good["notes"][0]
    assert good["separation"] is None  # one person: no pair to measure
    assert json.loads(json.dumps(good)) == good
    again = evaluate(FakeSampler(train, True), recognizer, test, **kw)
    assert again == good
    table = report_markdown(good)
    assert "| Generated |" in table and "| Real (reference) |" in table and "| walk |" in table
    assert "generated most often taken for |" in table
    for part in (good, bad):
        for name, entry in part["generated"]["per_class"].items():
            assert sum(entry["predicted"].values()) == entry["samples"] == 8
            assert entry["predicted"].get(name, 0) / 8 == entry["accuracy"]
            taken = most_taken_for(name, entry)
            others = {k: v for k, v in entry["predicted"].items() if k != name}
            assert taken == (
                None if not others else (max(others, key=others.get), max(others.values()) / 8)
            )


def test_most_taken_for_picks_the_commonest_other_class():
    entry = {"samples": 10, "predicted": {"walk": 5, "run": 2, "jump": 3}}
    assert most_taken_for("walk", entry) == ("jump", 0.3)
    assert most_taken_for("jump", entry) == ("walk", 0.5)
    tie = {"samples": 4, "predicted": {"run": 1, "jump": 1, "walk": 2}}
    assert most_taken_for("walk", tie) == ("run", 0.25)  # the first in the report
    assert most_taken_for("walk", {"samples": 3, "predicted": {"walk": 3}}) is None
    assert most_taken_for("walk", {"samples": 3, "accuracy": 1.0}) is None  # an older report


def test_memorisation_check_tells_a_copying_generator_from_a_novel_one(split, trained):
    train, test = split
    recognizer = load_recognizer(trained[0])
    kw = dict(per_class=6, repeats=2, seed=0, training=train)
    copying = evaluate(FakeSampler(train, True), recognizer, test, **kw)["memorisation"]
    novel = evaluate(FakeSampler(test, True), recognizer, test, **kw)["memorisation"]
    assert copying["generated_median_m"] < 1e-4 and copying["ratio"] < 0.01
    assert novel["ratio"] > 0.5  # held-out clips are as far from training as the reference
    assert copying["real_median_m"] == novel["real_median_m"] > 0.01
    assert copying["generated_queries"] == 60
    assert (
        evaluate(FakeSampler(train, True), recognizer, test, per_class=4, repeats=1)["memorisation"]
        is None
    )


def test_mismatched_recognizer_is_refused_naming_both(split, trained):
    train, _ = split
    recognizer = load_recognizer(trained[0])
    other = FakeSampler(train, class_names=("a", "b"), persons=2, skeleton=SMPL24)
    with pytest.raises(EvaluationError) as err:
        evaluate(other, recognizer, train, per_class=2)
    message = str(err.value)
    assert "recognizer_synthetic_1p" in message and "fake-following" in message
    assert "skeleton ntu25 vs smpl24" in message and "1 vs 2 person(s)" in message
    assert "10 vs 2 classes" in message


# --- command line ------------------------------------------------------------------------


def _parse(argv):
    parser = argparse.ArgumentParser()
    eval_cli.add_evaluation_subcommands(parser.add_subparsers(dest="command"))
    return parser.parse_args(argv)


def test_cli_reports_a_missing_default_recognizer(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(recognition, "RESOURCES", tmp_path)
    args = _parse(["evaluate", "--recognizer", "default", "--out", str(tmp_path / "r.json")])
    assert run_subcommand(args) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no default recogniser for 1 person(s)" in err
    assert "recognizer_synthetic_1p.safetensors" in err
    args = _parse(["evaluate", "--recognizer", "x.safetensors", "--out", str(tmp_path / "r.txt")])
    assert run_subcommand(args) == 2
    assert "must be a .json" in capsys.readouterr().err


def test_cli_evaluate_writes_the_report(monkeypatch, split, trained, tmp_path, capsys):
    train, test = split
    monkeypatch.setattr(eval_cli, "_real_datasets", lambda data, persons, which=None: test)
    out = tmp_path / "report.json"
    args = _parse(
        ["evaluate", "--checkpoint", "default", "--recognizer", str(trained[0]),
         "--per-class", "4", "--repeats", "2", "--no-progress", "--out", str(out)]
    )  # fmt: skip
    assert run_subcommand(args) == 0
    printed = capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["sizes"]["generated"] == 40 and result["real_split"] == "test"
    assert "| Generated |" in printed and f"wrote {out}" in printed
    # the weights the scores came from, so that a retrained recogniser is told apart
    assert result["recognizer_sha256"] == hashlib.sha256(open(trained[0], "rb").read()).hexdigest()
    assert result["single_person_recognizer_sha256"] is None  # 1P: "auto" gives none


def test_cli_train_recognizer_writes_the_default_named_files(monkeypatch, split, tmp_path, capsys):
    small_test = type(split[1])(**{**split[1].__dict__})
    small_test.clips, small_test.labels = split[1].clips[::6], split[1].labels[::6]  # 1 per class
    monkeypatch.setattr(eval_cli, "_real_datasets", lambda data, persons: (split[0], small_test))
    # one small batch-norm recalibration batch: the full-width network is slow on a CPU
    args = _parse(["train-recognizer", "--persons", "1", "--epochs", "0", "--batch", "4",
                   "--bn-recalibration-batches", "1", "--out", str(tmp_path)])  # fmt: skip
    assert run_subcommand(args) == 0
    assert "test accuracy" in capsys.readouterr().out
    loaded = load_recognizer(tmp_path / "recognizer_synthetic_1p.safetensors")
    assert loaded.config.widths == STANDARD_WIDTHS and loaded.info["training"]["epochs"] == 0
    assert loaded.info["training"]["bn_recalibration_batches"] == 1
    assert loaded.info["training"]["batch_size"] == 4
    args = _parse(["train-recognizer", "--data", "ntu", "--out", str(tmp_path)])
    monkeypatch.undo()
    assert run_subcommand(args) == 2
    assert "unknown dataset 'ntu'" in capsys.readouterr().err


@pytest.mark.parametrize("amx, expected", [(True, True), (False, False)])
def test_cli_train_recognizer_precision_auto_follows_the_cpu(
    amx, expected, monkeypatch, split, tmp_path, capsys
):
    import core.hardware as hardware

    cpu = hardware.CpuCapabilities("Test CPU", amx, False, amx, 1)
    monkeypatch.setattr(hardware, "cpu_capabilities", lambda: cpu)
    monkeypatch.setattr(eval_cli, "_real_datasets", lambda data, persons: split)
    configs = []

    def record(train, test, out, config, progress, resume):  # the training is tested above
        configs.append(config)
        return {"test_accuracy": 1.0, "test_windows": 1}

    monkeypatch.setattr(recognition, "train_recognizer", record)
    args = _parse(["train-recognizer", "--persons", "1", "--precision", "auto",
                   "--out", str(tmp_path)])  # fmt: skip
    assert run_subcommand(args) == 0
    printed = capsys.readouterr().out
    name = "bf16" if expected else "fp32"
    assert f"training in precision {name} (auto: the CPU (Test CPU)" in printed
    assert [c.bf16 for c in configs] == [expected]


def test_cli_train_recognizer_refuses_bf16_beside_another_precision(tmp_path, capsys):
    args = _parse(["train-recognizer", "--bf16", "--precision", "fp32", "--out", str(tmp_path)])
    assert run_subcommand(args) == 2
    assert "--bf16 contradicts --precision fp32" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def _synthetic_cache(folder, splits=("train", "test")):
    """A prepared cache of 2 synthetic clips per action, alternating over ``splits``."""
    from core.data.cache import CacheWriter
    from core.data.prepare import limb_clip
    from core.data.synthetic import synthetic_clips

    motions, labels, names = synthetic_clips(1, 2, 0)
    with CacheWriter(folder, dataset="test", name="tiny", skeleton=NTU25,
                     representation="limbs", persons=1, fps=30.0) as writer:  # fmt: skip
        for i, (motion, label) in enumerate(zip(motions, labels, strict=True)):
            writer.add(limb_clip(motion, f"c{i}", splits[i % len(splits)], names[label]))
        writer.commit()
    return motions, labels, names


def test_real_data_from_a_prepared_cache_uses_its_train_and_test_splits(tmp_path):
    motions, labels, names = _synthetic_cache(tmp_path / "c")
    train, test = eval_cli._real_datasets(str(tmp_path / "c"), 1)
    assert train.class_names == test.class_names == tuple(sorted(names))  # the cache sorts
    assert [train.class_names[i] for i in train.labels] == [names[i] for i in labels[0::2]]
    assert [test.class_names[i] for i in test.labels] == [names[i] for i in labels[1::2]]
    assert len(eval_cli._real_datasets(str(tmp_path / "c"), 1, "test")) == len(test)
    _synthetic_cache(tmp_path / "only", splits=("train",))
    with pytest.raises(eval_cli.EvaluationUsageError, match="no 'test' split .*--test-pattern"):
        eval_cli._real_datasets(str(tmp_path / "only"), 1)
    with pytest.raises(eval_cli.EvaluationUsageError, match="give the cache folder alone"):
        eval_cli._real_datasets(f"{tmp_path / 'c'}:train", 1)


def test_training_on_a_cache_describes_its_arrays_by_shape(tmp_path):
    _synthetic_cache(tmp_path / "c")
    train, test = eval_cli._real_datasets(str(tmp_path / "c"), 1)
    config = RecognitionConfig(epochs=1, iterations_per_epoch=1, **TINY)
    train_recognizer(train, test, tmp_path / "r.safetensors", config)
    info = json.loads((tmp_path / "r.json").read_text())
    assert info["dataset_metadata"]["origins"] == {"array_shape": [len(train), 3]}
    assert info["iterations_per_epoch"] == 1 and info["dataset_metadata"]["split"] == "train"
    assert load_recognizer(tmp_path / "r.safetensors").class_names == train.class_names


def test_bf16_training_learns_and_is_recorded(split, tmp_path):
    train, test = split
    # four epochs, not the fixture's six: bf16 is emulated, and slow, on CPUs without it
    config = RecognitionConfig(
        epochs=4, iterations_per_epoch=8, milestones=(3,), dropout=0.0, seed=0, bf16=True, **TINY
    )
    report = train_recognizer(train, test, tmp_path, config)
    losses = [e["loss"] for e in report["log"]]
    assert all(np.isfinite(losses)) and losses[-1] < 0.5 * losses[0]
    assert report["training"]["bf16"] is True
    assert report["test_accuracy"] > 1.5 / len(train.class_names)  # well above chance


# The shipped recognisers meet the 95 % on held-out synthetic clips.
@pytest.mark.parametrize("persons, floor", [(1, 0.95), (2, 0.95), (3, 0.95), (5, 0.95)])
def test_shipped_recognizers_match_the_data_and_recognise_held_out_clips(persons, floor):
    path = recognition.default_recognizer_path(persons)
    assert path.is_file(), f"{path} is missing (resources/README.md has the command)"
    recognizer = load_recognizer(path)
    assert recognizer.persons == persons
    assert recognizer.config.widths == STANDARD_WIDTHS
    train = recognition.synthetic_dataset(persons, seed=0)
    assert recognizer.info["dataset_hash"] == dataset_hash(train)
    assert tuple(recognizer.class_names) == train.class_names
    assert recognizer.info["test_accuracy"] >= floor
    # Fresh held-out clips (seed 2: neither the training nor the reported test split).
    held_out = recognition.synthetic_dataset(persons, seed=2, clips_per_action=2)
    windows, labels, _ = clip_windows(held_out)
    predictions = recognizer.predict(windows)
    assert (predictions == labels.numpy()).mean() >= floor - 0.1


@pytest.mark.parametrize(
    "name, file",
    [
        ("synthetic-1p", "recognizer_synthetic_1p.safetensors"),
        ("bvh-data:train", "recognizer_bvh_data_train.safetensors"),
    ],
)
def test_a_folder_output_gets_a_portable_default_file_name(name, file, tmp_path):
    assert recognizer_output_path(tmp_path, SimpleNamespace(name=name)) == tmp_path / file
    named = tmp_path / "mine.json"
    assert (
        recognizer_output_path(named, SimpleNamespace(name=name)) == tmp_path / "mine.safetensors"
    )


@pytest.mark.parametrize(
    "flag, value, message",
    [
        ("--iterations-per-epoch", "0", "--iterations-per-epoch must be ≥ 1"),
        ("--dropout", "1.5", "--dropout must be in [0, 1), got 1.5"),
        ("--bn-recalibration-batches", "-1", "--bn-recalibration-batches must be ≥ 0"),
    ],
)
def test_cli_refuses_bad_training_options(flag, value, message, tmp_path, capsys):
    args = _parse(["train-recognizer", flag, value, "--out", str(tmp_path)])
    assert run_subcommand(args) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
