"""What the machine runs natively, and the training precision that follows from it.

bfloat16 is native on CUDA devices that report bf16 support and on CPUs with AMX
(``amx_bf16``) or AVX-512-BF16 (``avx512_bf16``) in their ``/proc/cpuinfo`` flags; elsewhere
bfloat16 autocast is emulated and slower than float32 (``docs/performance.md``). The
``"auto"`` precision is bf16 exactly where it is native.
"""

from __future__ import annotations

import platform
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import torch

Precision = Literal["auto", "fp32", "bf16"]
PRECISIONS: tuple[Precision, ...] = ("auto", "fp32", "bf16")
CPUINFO = Path("/proc/cpuinfo")


@dataclass(frozen=True)
class CpuCapabilities:
    """The CPU's model name, the bf16-related instruction sets, and the threads torch uses."""

    model: str
    amx_bf16: bool
    avx512_bf16: bool
    avx512f: bool
    threads: int

    @property
    def native_bf16(self) -> bool:
        return self.amx_bf16 or self.avx512_bf16

    def to_dict(self) -> dict:
        return asdict(self)


def parse_cpuinfo(text: str) -> tuple[str, set[str]]:
    """``/proc/cpuinfo`` text → (model name of the first processor, its flags)."""
    model, flags = "", set()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and not model:
            model = value.strip()
        elif key in ("flags", "Features") and not flags:  # x86, ARM
            flags = set(value.split())
    return model, flags


def cpu_capabilities(
    cpuinfo: str | None = None, torch_capability: str | None = None
) -> CpuCapabilities:
    """The CPU's capabilities from ``cpuinfo`` text (default: this machine's ``/proc/cpuinfo``)
    and torch's CPU capability string (``torch.backends.cpu.get_cpu_capability()``), which
    fills in AVX-512 where there is no cpuinfo."""
    if cpuinfo is None:
        try:
            cpuinfo = CPUINFO.read_text(encoding="utf-8", errors="replace")
        except OSError:
            cpuinfo = ""
    if torch_capability is None:
        torch_capability = torch.backends.cpu.get_cpu_capability()
    model, flags = parse_cpuinfo(cpuinfo)
    return CpuCapabilities(
        model=model or platform.processor() or platform.machine(),
        amx_bf16="amx_bf16" in flags,
        avx512_bf16="avx512_bf16" in flags,
        avx512f="avx512f" in flags or torch_capability.upper().startswith("AVX512"),
        threads=torch.get_num_threads(),
    )


@dataclass(frozen=True)
class PrecisionChoice:
    """A resolved precision: ``bf16`` autocast or not, and why."""

    requested: str
    bf16: bool
    reason: str
    native: bool  # bf16 runs natively on the device (whether chosen or not)

    @property
    def name(self) -> str:
        return "bf16" if self.bf16 else "fp32"

    @property
    def warning(self) -> str | None:
        """One line when bf16 was asked for on a device that only emulates it."""
        if self.bf16 and not self.native:
            return f"bf16 requested but {self.reason}: expect it to be slower than fp32"
        return None

    def describe(self) -> str:
        return f"precision {self.name} ({self.requested}: {self.reason})"

    def to_dict(self) -> dict:
        return {"requested": self.requested, "precision": self.name, "reason": self.reason,
                "native_bf16": self.native}  # fmt: skip


def native_bf16(device: torch.device, cpu: CpuCapabilities | None = None) -> tuple[bool, str]:
    """Whether ``device`` runs bfloat16 natively, and a few words saying why."""
    if device.type == "cuda":
        if torch.cuda.is_bf16_supported(including_emulation=False):
            return True, f"{torch.cuda.get_device_name(device)} supports bf16"
        return False, f"{torch.cuda.get_device_name(device)} has no native bf16"
    if device.type != "cpu":
        return False, f"no bf16 detection for {device.type} devices"
    cpu = cpu or cpu_capabilities()
    found = [
        name for name, has in (("AMX", cpu.amx_bf16), ("AVX-512-BF16", cpu.avx512_bf16)) if has
    ]
    if found:
        return True, f"the CPU ({cpu.model}) has {' and '.join(found)}"
    return False, f"the CPU ({cpu.model}) has neither AMX nor AVX-512-BF16"


def resolve_precision(
    requested: str, device: torch.device, cpu: CpuCapabilities | None = None
) -> PrecisionChoice:
    """``"auto"`` → bf16 where it is native, else fp32; ``"fp32"``/``"bf16"`` as asked."""
    if requested not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {requested!r}")
    native, reason = native_bf16(device, cpu)
    bf16 = native if requested == "auto" else requested == "bf16"
    return PrecisionChoice(requested, bf16, reason, native)
