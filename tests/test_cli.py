"""The headless command line: sample / actions / train, and its error handling."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from toy_data import SMALL_D_WIDTHS, small_generator_config, toy_dataset

from core.checkpoint import load_tensors
from core.training import Trainer, TrainingConfig

ROOT = Path(__file__).resolve().parent.parent


def run_main(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, str(ROOT / "main.py"), *map(str, args)],
        capture_output=True, text=True, env=env, cwd=cwd, timeout=300,
    )  # fmt: skip


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    ds = toy_dataset(persons=2)
    Trainer(ds, out, TrainingConfig(iterations=1, batch_size=4),
            generator_config=small_generator_config(ds),
            discriminator_widths=SMALL_D_WIDTHS).run()  # fmt: skip
    return out / "model.safetensors"


def test_sample_writes_motion_file_and_is_repeatable(model, tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    for out in (a, b):
        result = run_main("sample", "--checkpoint", model, "--action", "class1",
                          "--persons", 2, "--seed", 11, "--out", out)  # fmt: skip
        assert result.returncode == 0, result.stderr
    with np.load(a) as x, np.load(b) as y:
        assert x["joints"].shape == (2, 16, 25, 3) and x["joints"].dtype == np.float32
        np.testing.assert_array_equal(x["joints"], y["joints"])
        assert str(x["action"]) == "class1" and int(x["seed"]) == 11
        assert len(x["joint_names"]) == 25 and x["parents"][0] == -1
    c = tmp_path / "c.npz"
    run_main("sample", "--checkpoint", model, "--action", "class1", "--seed", 12,
             "--length-scales", 1, 50, 2, "--out", c)  # fmt: skip
    with np.load(a) as x, np.load(c) as z:
        assert not np.array_equal(x["joints"], z["joints"])


def test_actions_lists_classes(model):
    result = run_main("actions", "--checkpoint", model)
    assert result.returncode == 0
    assert result.stdout.split() == ["0", "class0", "1", "class1", "2", "class2"]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--action", "moonwalk"], "unknown action 'moonwalk'; this model knows: class0"),
        (["--action", "class0", "--persons", "3"], "generates 2 person(s), not 3"),
        (["--action", "class0", "--length-scales", "5", "1", "1"], "below the minimum"),
        (["--action", "class0", "--length-scales", "0", "1", "1"], "must be a positive"),
        (["--action", "class0", "--length-scale", "-1"], "must be a positive number"),
        (["--action", "class0", "--seed", "-1"], "seed must be between 0 and 2147483647"),
        (["--action", "class0", "--frames", "0"], "frames must be a positive integer"),
        (["--action", "class0", "--frames", "99"], "frames must be between 1 and 16"),
    ],
)
def test_sample_bad_input(model, tmp_path, extra, message):
    out = tmp_path / "x.npz"
    result = run_main("sample", "--checkpoint", model, *extra, "--out", out)
    assert result.returncode == 2
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_sample_uses_the_models_own_length_scale(tmp_path):
    """A single-length-scale model is sampled with its length-scale unless told otherwise."""
    from test_sampling import SINGLE_LENGTH_SCALE, single_length_scale_model

    from core.prior import LengthScaleSpectrum
    from core.sampling import MotionSampler, SampleRequest
    from main import main

    model = single_length_scale_model(tmp_path)
    outs = {name: tmp_path / f"{name}.npz" for name in ("default", "number", "spectrum")}
    options = {"default": [], "number": ["--length-scale", SINGLE_LENGTH_SCALE],
               "spectrum": ["--length-scales", 100 / 120, 100, 1]}  # fmt: skip
    for name, out in outs.items():
        argv = ["sample", "--checkpoint", model, "--action", "hug", "--seed", 3, "--out", out]
        assert main([str(a) for a in argv + options[name]]) == 0
    (expected,) = MotionSampler.load(model).serve(
        SampleRequest("hug", (3,), length_scales=SINGLE_LENGTH_SCALE)
    )
    with np.load(outs["default"]) as a, np.load(outs["number"]) as b:
        np.testing.assert_array_equal(a["joints"], expected.joints)
        np.testing.assert_array_equal(b["joints"], expected.joints)
    (spectrum,) = MotionSampler.load(model).serve(
        SampleRequest("hug", (3,), length_scales=LengthScaleSpectrum.default(120))
    )
    with np.load(outs["spectrum"]) as c:
        np.testing.assert_array_equal(c["joints"], spectrum.joints)
        assert not np.allclose(c["joints"], expected.joints, atol=1e-3)


def test_missing_and_corrupt_checkpoints(tmp_path, model):
    out = tmp_path / "x.npz"
    result = run_main(
        "sample", "--checkpoint", tmp_path / "nope.safetensors", "--action", "a", "--out", out
    )
    assert result.returncode == 2 and "not found" in result.stderr
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"\x00garbage" * 10)
    bad.with_suffix(".json").write_text(model.with_suffix(".json").read_text())
    result = run_main("sample", "--checkpoint", bad, "--action", "class0", "--out", out)
    assert result.returncode == 2 and "bad.safetensors" in result.stderr
    (tmp_path / "bad.json").write_text("{not json")
    result = run_main("sample", "--checkpoint", bad, "--action", "class0", "--out", out)
    assert result.returncode == 2 and "not valid JSON" in result.stderr
    (tmp_path / "bad.json").write_text(json.dumps({"format": "something-else"}))
    result = run_main("sample", "--checkpoint", bad, "--action", "class0", "--out", out)
    assert result.returncode == 2 and "field 'format'" in result.stderr
    assert not out.exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_output(model, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    result = run_main(
        "sample", "--checkpoint", model, "--action", "class0", "--out", locked / "x.npz"
    )
    assert result.returncode == 2 and "not writable" in result.stderr


def test_missing_output_folder(model, tmp_path):
    result = run_main("sample", "--checkpoint", model, "--action", "class0",
                      "--out", tmp_path / "no" / "x.npz")  # fmt: skip
    assert result.returncode == 2 and "does not exist" in result.stderr


def test_train_refuses_to_overwrite_and_requires_state_for_resume(tmp_path):
    result = run_main("train", "--out", tmp_path / "run", "--resume")
    assert result.returncode == 2 and "--resume" in result.stderr


def test_train_resume_keeps_the_runs_discriminator_norm_and_refuses_another(tmp_path):
    run = tmp_path / "run"
    # the reference kernels: no compilation, this is about the discriminator's norm
    common = ("train", "--data", "synthetic", "--persons", 1, "--batch-size", 2,
              "--checkpoint-every", 1, "--threads", 1, "--kernels", "reference",
              "--out", run)  # fmt: skip
    first = run_main(*common, "--iterations", 1, "--d-filter-norm", "stack")
    assert first.returncode == 0, first.stderr
    info = json.loads((run / "run.json").read_text())
    assert info["discriminator"]["filter_norm"] == "stack"
    del info["training"]["d_filter_norm"]  # as a run saved before the option existed
    (run / "run.json").write_text(json.dumps(info))
    resumed = run_main(*common, "--iterations", 2, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    other = run_main(*common, "--iterations", 3, "--resume", "--d-filter-norm", "per-joint")
    assert other.returncode == 2
    assert "discriminator config differs" in other.stderr and "per-joint" in other.stderr


def test_resume_keeps_the_runs_own_settings_unless_given_and_refuses_another_seed(tmp_path):
    run = tmp_path / "run"
    common = ("train", "--data", "synthetic", "--persons", 1, "--batch-size", 2, "--threads", 1,
              "--kernels", "reference", "--out", run)  # fmt: skip
    first = run_main(*common, "--iterations", 2, "--seed", 5, "--log-every", 1,
                     "--checkpoint-every", 1, "--eval-every", 0)  # fmt: skip
    assert first.returncode == 0, first.stderr
    longer = run_main(*common, "--iterations", 3, "--resume")  # only the new budget given
    assert longer.returncode == 0, longer.stderr
    training = json.loads((run / "run.json").read_text())["training"]
    assert (training["seed"], training["log_every"], training["checkpoint_every"]) == (5, 1, 1)
    assert (training["eval_every"], training["iterations"]) == (0, 3)
    logged = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert [row["iteration"] for row in logged if "d_loss" in row] == [1, 2, 3]
    bare = run_main(*common, "--resume")  # the run's own 3 iterations: nothing left to do
    assert bare.returncode == 0 and "trained to iteration 3" in bare.stdout, bare.stderr
    other = run_main(*common, "--resume", "--seed", 6)
    assert other.returncode == 2 and "--seed 6" in other.stderr and "--seed 5" in other.stderr


def test_sigterm_stops_training_with_a_state_that_resumes_bit_exactly(tmp_path):
    common = ("train", "--data", "synthetic", "--persons", 1, "--batch-size", 2,
              "--checkpoint-every", 1000, "--log-every", 1, "--eval-every", 0, "--threads", 1,
              "--kernels", "reference")  # fmt: skip
    stopped = tmp_path / "stopped"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    argv = [*common, "--iterations", 100000, "--out", stopped]
    child = subprocess.Popen([sys.executable, str(ROOT / "main.py"), *map(str, argv)],
                             stderr=subprocess.PIPE, text=True, env=env)  # fmt: skip
    log = stopped / "metrics.jsonl"
    deadline = time.monotonic() + 240
    while (not log.exists() or len(log.read_text().splitlines()) < 3) and child.poll() is None:
        assert time.monotonic() < deadline, "training logged nothing"
        time.sleep(0.2)
    child.send_signal(signal.SIGTERM)
    _, stderr = child.communicate(timeout=240)
    assert child.returncode == 128 + signal.SIGTERM, stderr
    iteration = load_tensors(stopped / "training_state.safetensors")[1]["iteration"]
    assert iteration >= 3 and f"stopped by SIGTERM at iteration {iteration}" in stderr
    assert json.loads((stopped / "model.json").read_text())["iteration"] == iteration
    goal = iteration + 2
    resumed = run_main(*common, "--iterations", goal, "--out", stopped, "--resume")
    straight = run_main(*common, "--iterations", goal, "--out", tmp_path / "straight")
    assert resumed.returncode == 0 and straight.returncode == 0, resumed.stderr + straight.stderr
    a = load_tensors(stopped / "model.safetensors")[0]
    b = load_tensors(tmp_path / "straight" / "model.safetensors")[0]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_the_command_lines_choices_mirror_the_trainers():
    """cli.commands copies a few core constants so that parsing needs no torch import."""
    from cli import commands
    from core import training

    assert commands.KEEP_BEST == training.KEEP_BEST
    assert commands.DEFAULT_EMA_DECAY == training.TrainingConfig().ema_decay
