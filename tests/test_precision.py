"""Precision resolution from the machine's capabilities (fake cpuinfo flag sets)."""

import pytest
import torch

from core.hardware import CpuCapabilities, cpu_capabilities, parse_cpuinfo, resolve_precision

CPU = torch.device("cpu")


def _cpuinfo(flags: str, model: str = "Test CPU") -> str:
    return (
        f"processor\t: 0\nmodel name\t: {model}\nflags\t\t: fpu sse2 {flags}\n\n"
        f"processor\t: 1\nmodel name\t: {model}\nflags\t\t: fpu sse2 {flags}\n"
    )


SAPPHIRE_RAPIDS = "avx2 avx512f avx512_bf16 amx_bf16 amx_tile"
COOPER_LAKE = "avx2 avx512f avx512_bf16"
SKYLAKE = "avx2 avx512f avx512bw"
ZEN3 = "avx2 fma"


@pytest.mark.parametrize(
    "flags, amx, avx512_bf16, avx512f",
    [
        (SAPPHIRE_RAPIDS, True, True, True),
        (COOPER_LAKE, False, True, True),
        (SKYLAKE, False, False, True),
        (ZEN3, False, False, False),
    ],
)
def test_cpu_capabilities_from_cpuinfo_flags(flags, amx, avx512_bf16, avx512f):
    caps = cpu_capabilities(_cpuinfo(flags), torch_capability="DEFAULT")
    assert (caps.amx_bf16, caps.avx512_bf16, caps.avx512f) == (amx, avx512_bf16, avx512f)
    assert caps.model == "Test CPU" and caps.threads == torch.get_num_threads()
    assert caps.native_bf16 == (amx or avx512_bf16)
    assert set(caps.to_dict()) == {"model", "amx_bf16", "avx512_bf16", "avx512f", "threads"}


def test_torch_capability_fills_in_avx512_without_cpuinfo():
    assert cpu_capabilities("", torch_capability="AVX512").avx512f
    assert not cpu_capabilities("", torch_capability="AVX2").avx512f
    assert parse_cpuinfo("") == ("", set())


@pytest.mark.parametrize(
    "flags, expected", [(SAPPHIRE_RAPIDS, "bf16"), (COOPER_LAKE, "bf16"), (SKYLAKE, "fp32"),
                        (ZEN3, "fp32")],
)  # fmt: skip
def test_auto_is_bf16_exactly_where_the_cpu_runs_it_natively(flags, expected):
    caps = cpu_capabilities(_cpuinfo(flags, "Xeon"), torch_capability="DEFAULT")
    choice = resolve_precision("auto", CPU, caps)
    assert choice.name == expected and choice.warning is None
    assert "Xeon" in choice.reason and choice.describe().startswith(f"precision {expected} (auto:")
    assert choice.to_dict()["precision"] == expected


def test_explicit_choices_are_kept_and_emulated_bf16_is_warned():
    skylake = cpu_capabilities(_cpuinfo(SKYLAKE), torch_capability="AVX512")
    amx = cpu_capabilities(_cpuinfo(SAPPHIRE_RAPIDS), torch_capability="AVX512")
    assert resolve_precision("fp32", CPU, amx).name == "fp32"
    assert resolve_precision("bf16", CPU, amx).warning is None
    emulated = resolve_precision("bf16", CPU, skylake)
    assert emulated.bf16 and "neither AMX nor AVX-512-BF16" in emulated.warning
    assert "\n" not in emulated.warning
    with pytest.raises(ValueError, match="precision must be one of auto, fp32, bf16"):
        resolve_precision("fp16", CPU, amx)


def test_capabilities_are_a_plain_record():
    caps = CpuCapabilities("x", amx_bf16=False, avx512_bf16=True, avx512f=True, threads=2)
    assert caps.native_bf16 and caps.to_dict()["model"] == "x"


def _main(*args):
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    return subprocess.run(
        [sys.executable, str(root / "main.py"), *map(str, args)],
        capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=str(root)), timeout=300,
    )  # fmt: skip


@pytest.mark.parametrize("option", ["--kernels", "--precision"])
def test_train_rejects_an_unknown_kernels_or_precision_in_one_line(tmp_path, option):
    result = _main("train", "--out", tmp_path / "run", option, "quick")
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "invalid choice: 'quick'" in result.stderr


def test_train_records_kernels_and_precision_and_resume_keeps_them(tmp_path):
    import json

    run = tmp_path / "run"
    common = ("train", "--data", "synthetic", "--batch-size", 2, "--checkpoint-every", 1,
              "--threads", 1, "--out", run)  # fmt: skip
    first = _main(*common, "--iterations", 1, "--kernels", "reference", "--bf16")
    assert first.returncode == 0, first.stderr
    assert "kernels reference, precision bf16 (bf16:" in first.stderr
    training = json.loads((run / "run.json").read_text())["training"]
    assert (training["kernels"], training["precision"]) == ("reference", "bf16")
    resumed = _main(*common, "--iterations", 2, "--resume", "--precision", "fp32")
    assert resumed.returncode == 0, resumed.stderr
    training = json.loads((run / "run.json").read_text())["training"]
    assert (training["kernels"], training["precision"]) == ("reference", "fp32")
