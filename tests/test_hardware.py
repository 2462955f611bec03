"""windowcount.hardware: CPU flags and what trainer.precision=auto stands for."""
from __future__ import annotations

import logging

import pytest
import torch

from windowcount import hardware
from windowcount.hardware import cpu_flags, has_native_bf16_cpu, resolve_precision

XEON = "processor\t: 0\nflags\t\t: fpu sse avx2 fma avx512f avx512_bf16 amx_bf16 amx_tile\n"
EPYC = "processor\t: 0\nflags\t\t: fpu sse avx2 fma f16c\n"


def test_cpu_flags_reads_the_vector_flags_of_a_cpuinfo_text() -> None:
    assert cpu_flags(XEON) == ["avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile"]
    assert cpu_flags(EPYC) == ["avx2", "fma"]
    assert cpu_flags("no flags line here\n") == []
    assert has_native_bf16_cpu(cpu_flags(XEON)) and not has_native_bf16_cpu(cpu_flags(EPYC))
    assert has_native_bf16_cpu(["amx_bf16"]) and not has_native_bf16_cpu([])


@pytest.mark.parametrize("accelerator", ["cpu", "auto"])
def test_auto_picks_bf16_only_on_a_cpu_that_has_it(accelerator: str, monkeypatch) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_precision("auto", accelerator, flags=cpu_flags(XEON)) == "bf16-mixed"
    assert resolve_precision("auto", accelerator, flags=cpu_flags(EPYC)) == "32-true"
    assert resolve_precision("auto", accelerator, flags=[]) == "32-true"  # unknown CPU: the safe choice


def test_auto_on_a_gpu_follows_its_bf16_support(monkeypatch) -> None:
    def native_only(native: bool):
        # emulated bf16 (compute capability < 8) must not count: it runs, slowly
        def is_bf16_supported(including_emulation: bool = True) -> bool:
            return native or including_emulation
        return is_bf16_supported

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", native_only(True))
    assert resolve_precision("auto", "auto", flags=cpu_flags(EPYC)) == "bf16-mixed"
    assert resolve_precision("auto", "gpu", flags=cpu_flags(EPYC)) == "bf16-mixed"
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", native_only(False))
    assert resolve_precision("auto", "cuda", flags=cpu_flags(EPYC)) == "16-mixed"
    assert resolve_precision("16-mixed", "gpu", flags=cpu_flags(EPYC)) == "16-mixed"
    # an explicit CPU run on a GPU machine still decides by the CPU
    assert resolve_precision("auto", "cpu", flags=cpu_flags(EPYC)) == "32-true"


def test_other_values_pass_through_and_emulated_bf16_is_warned(monkeypatch, caplog) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    for p in ("32-true", "16-mixed", 32):
        assert resolve_precision(p, "cpu", flags=cpu_flags(EPYC)) == p
    with caplog.at_level(logging.WARNING, logger=hardware.__name__):
        assert resolve_precision("bf16-mixed", "cpu", flags=cpu_flags(XEON)) == "bf16-mixed"
        assert not caplog.records
        assert resolve_precision("bf16-mixed", "cpu", flags=cpu_flags(EPYC)) == "bf16-mixed"
    assert len(caplog.records) == 1 and "emulates bf16" in caplog.records[0].getMessage()
    assert "precision=auto" in caplog.records[0].getMessage()
