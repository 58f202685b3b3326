"""The training precision "auto" resolves to: bf16-mixed where the hardware runs bfloat16 fast.

Under bf16-mixed only the conditioners' products run in bfloat16 (autocast); the invertible
linear maps, their LU factors and log-determinants, the linear dynamics, ActNorm, the prior and
the likelihood stay float32 (`moglow.flows.linear`, `moglow.model.dynamics`). On a CPU without
bfloat16 instructions autocast would emulate them, two orders of magnitude slower than float32
(measured: 0.7 against 71 GFLOP/s for a 1024^3 matmul on an AVX2 core), so "auto" only picks it
where the CPU has AMX-BF16 or AVX512-BF16 (x86) or the BF16 extension (Arm).
"""

from __future__ import annotations

from pathlib import Path

import torch

from moglow.errors import ConfigError

CPU_BF16_FLAGS = {"amx_bf16", "avx512_bf16", "bf16"}  # /proc/cpuinfo: x86 "flags", Arm "Features"


def cpu_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> set[str]:
    """The CPU's feature flags as Linux lists them (empty where /proc/cpuinfo is missing)."""
    try:
        text = cpuinfo.read_text()
    except OSError:
        return set()
    flags: set[str] = set()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("flags", "Features"):
            flags.update(value.split())
    return flags


def fast_cpu_bf16(cpuinfo: Path = Path("/proc/cpuinfo")) -> bool:
    """Whether this CPU multiplies bfloat16 matrices in hardware (AMX, AVX512-BF16, Arm BF16)."""
    return bool(cpu_flags(cpuinfo) & CPU_BF16_FLAGS)


def resolve_precision(precision: str, gpu: bool) -> str:
    """Lightning's precision for a run's `precision` setting: "auto" is bf16-mixed on a CUDA GPU
    that supports it and on a CPU with fast bfloat16 (`fast_cpu_bf16`), else 32-true; any
    other value is returned as it is."""
    if precision != "auto":
        return precision
    fast = torch.cuda.is_bf16_supported() if gpu else fast_cpu_bf16()
    return "bf16-mixed" if fast else "32-true"


def check_precision(precision: str, gpu: bool) -> None:
    """ConfigError for a bfloat16 precision on a CPU without bfloat16 instructions, where
    oneDNN has no bf16 LSTM (it stops with 'could not create a primitive descriptor') and every
    other product is emulated."""
    if not gpu and precision.startswith("bf16") and not fast_cpu_bf16():
        raise ConfigError(
            f"`precision={precision}`: this CPU has no bfloat16 instructions (AMX-BF16, AVX512-BF16 or Arm BF16), "
            "so bf16 training cannot run here; use 32-true or auto"
        )
