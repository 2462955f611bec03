"""What this machine's CPU and GPU can do fast: the vector flags that decide fp32 / bf16 speed,
and the training precision that ``trainer.precision=auto`` stands for.

bf16 autocast pays only where the hardware has it: on a CPU with avx512_bf16 or AMX the paper's
network trains 2.6x faster than in fp32 (docs/detector.md); on an AVX2-only CPU torch emulates
bf16 and the same run is several times slower than fp32.
"""
from __future__ import annotations

import logging
from pathlib import Path

import torch

log = logging.getLogger(__name__)

VECTOR_FLAGS = ("avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile")  # what decides fp32 / bf16 speed
NATIVE_BF16_FLAGS = ("avx512_bf16", "amx_bf16")
AUTO = "auto"


def cpu_flags(cpuinfo: str | None = None) -> list[str]:
    """The CPU's flags among ``VECTOR_FLAGS``, from ``/proc/cpuinfo`` (or the text given); [] where
    it cannot be read (not Linux)."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            return []
    for line in cpuinfo.splitlines():
        if line.startswith("flags"):
            have = set(line.split(":", 1)[1].split())
            return [f for f in VECTOR_FLAGS if f in have]
    return []


def has_native_bf16_cpu(flags: list[str] | None = None) -> bool:
    flags = cpu_flags() if flags is None else flags
    return any(f in flags for f in NATIVE_BF16_FLAGS)


def _uses_cuda(accelerator: str) -> bool:
    a = str(accelerator).lower()
    return a in ("gpu", "cuda") or (a == "auto" and torch.cuda.is_available())


def resolve_precision(precision: str | int, accelerator: str = "auto", flags: list[str] | None = None) -> str | int:
    """``precision`` as Lightning's Trainer takes it. ``"auto"``: on CUDA ``bf16-mixed`` where the
    GPU has bf16 natively (Ampere and newer), else ``16-mixed``; on the CPU ``bf16-mixed`` with
    avx512_bf16 / AMX, else ``32-true``. Any other value is returned as given, with a warning when
    it asks for bf16 on a CPU that only emulates it.

    On CUDA this initialises the driver in this process (``current_device``): fine for the
    ``ddp`` strategy (fresh processes), not for ``ddp_fork``."""
    uses_cuda = _uses_cuda(accelerator)
    if str(precision) == AUTO and uses_cuda:
        # including_emulation=False: below compute capability 8 bf16 runs, emulated and slow
        chosen = "bf16-mixed" if torch.cuda.is_bf16_supported(including_emulation=False) else "16-mixed"
        log.info("trainer.precision=auto: %s (CUDA)", chosen)
        return chosen
    if uses_cuda:
        return precision
    flags = cpu_flags() if flags is None else flags
    if str(precision) == AUTO:
        chosen = "bf16-mixed" if has_native_bf16_cpu(flags) else "32-true"
        log.info("trainer.precision=auto: %s (CPU flags: %s)", chosen, " ".join(flags) or "unknown")
        return chosen
    if str(precision).startswith("bf16") and flags and not has_native_bf16_cpu(flags):
        log.warning("trainer.precision=%s on a CPU without %s: torch emulates bf16, several times "
                    "slower than 32-true; trainer.precision=auto chooses by the CPU",
                    precision, " / ".join(NATIVE_BF16_FLAGS))
    return precision
