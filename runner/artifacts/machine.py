"""Where a result was made: the CPU, its flags that change float results, torch's build
and the BLAS kernels in use.

Runs are bit-identical only on the same CPU kind: the same CPU model with the same
vector units, torch's build and the kernels it and numpy dispatch to (an AVX-512 and an
AVX2 machine sum in other orders). Every run records `record` in its summary.json,
every study and benchmark in its study.json; `kind` names the CPU kind of a record and
`mixed` finds the kinds a study joins, so that a study joining cells of more than one
kind says so (`warning`).

The kernels are read from torch's and numpy's own configuration (threadpoolctl is not
a dependency): torch's CPU capability (the kernels its dispatcher picked, e.g.
``AVX2``), the BLAS and LAPACK torch was built with, and numpy's BLAS and the SIMD
extensions numpy found on this CPU.
"""

from __future__ import annotations

import os
import platform
import re
from collections.abc import Iterable, Mapping
from typing import Any

#: CPU flags that change which kernels run, and so the order of float operations.
FLOAT_FLAGS = (
    "sse4_1",
    "sse4_2",
    "avx",
    "avx2",
    "fma",
    "f16c",
    "avx512f",
    "avx512dq",
    "avx512bw",
    "avx512vl",
    "avx512_vnni",
    "avx512_bf16",
    "amx_bf16",
    "asimd",
    "sve",
)


def cpu(cpuinfo: str | None = None) -> dict[str, Any]:
    """The CPU model and its `FLOAT_FLAGS` (from ``/proc/cpuinfo``, or ``cpuinfo``
    given as text; the platform's processor name where there is no such file)."""
    if cpuinfo is None:
        try:
            with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
                cpuinfo = fh.read()
        except OSError:
            cpuinfo = ""
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        key, sep, value = line.partition(":")
        if sep and key.strip() not in fields:
            fields[key.strip()] = value.strip()
    model = fields.get("model name") or fields.get("Hardware") or platform.processor()
    flags = set((fields.get("flags") or fields.get("Features") or "").split())
    return {
        "model": model or platform.machine() or None,
        "flags": [f for f in FLOAT_FLAGS if f in flags],
    }


def torch_build() -> dict[str, Any]:
    """torch's version, the kernels its dispatcher uses here and the BLAS it was built
    with (from ``torch.__config__.show()``)."""
    import torch

    shown = torch.__config__.show()
    keys = r"\b(BLAS_INFO|LAPACK_INFO|USE_MKL|USE_MKLDNN|USE_OPENMP)=(\w+)"
    found = dict(re.findall(keys, shown))
    return {
        "version": torch.__version__,
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "blas": found.get("BLAS_INFO"),
        "lapack": found.get("LAPACK_INFO"),
        "mkl": found.get("USE_MKL"),
        "mkldnn": found.get("USE_MKLDNN"),
        "openmp": found.get("USE_OPENMP"),
    }


def numpy_build() -> dict[str, Any]:
    """numpy's version, its BLAS and the SIMD extensions it found on this CPU."""
    import numpy as np

    try:
        config: Any = np.show_config(mode="dicts")
    except TypeError:  # numpy before 1.26 prints only
        config = {}
    blas = config.get("Build Dependencies", {}).get("blas", {})
    simd = config.get("SIMD Extensions", {})
    return {
        "version": np.__version__,
        "blas": blas.get("name"),
        "blas_version": blas.get("version"),
        "simd": sorted(simd.get("found", []) or []),
    }


def record() -> dict[str, Any]:
    """What this process computes on: platform, CPU, torch's and numpy's builds."""
    return {
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "cpu": cpu(),
        "torch": torch_build(),
        "numpy": numpy_build(),
    }


def kind(machine: Mapping[str, Any] | None) -> str | None:
    """The CPU kind of a `record` as one line (None for a record without its CPU: one
    written before CPUs were recorded)."""
    if not machine or not isinstance(machine.get("cpu"), Mapping):
        return None
    torch: Mapping[str, Any] = machine["torch"] if isinstance(machine.get("torch"), Mapping) else {}
    numpy: Mapping[str, Any] = machine["numpy"] if isinstance(machine.get("numpy"), Mapping) else {}
    c = machine["cpu"]
    return (
        f"{c.get('model')} ({' '.join(c.get('flags', []))}); torch {torch.get('version')} "
        f"{torch.get('cpu_capability')} kernels, BLAS {torch.get('blas')}; "
        f"numpy BLAS {numpy.get('blas')}"
    )


def mixed(records: Iterable[Mapping[str, Any] | None]) -> dict[str, int]:
    """``{kind: count}`` of ``records`` when they hold more than one CPU kind (records
    without a kind are counted as ``"not recorded"``); ``{}`` when they are one kind."""
    counts: dict[str, int] = {}
    for rec in records:
        name = kind(rec) or "not recorded"
        counts[name] = counts.get(name, 0) + 1
    return counts if len(counts) > 1 else {}


def warning(kinds: Mapping[str, int], what: str = "cells") -> str | None:
    """The sentence saying a result joins ``kinds`` (from `mixed`), or None."""
    if not kinds:
        return None
    listed = "; ".join(f"{n} {what} on {k}" for k, n in kinds.items())
    return (
        f"these results join {what} made on {len(kinds)} CPU kinds ({listed}): runs are "
        "bit-identical only on one CPU kind, across kinds only statistically equivalent"
    )


def line(machine: Mapping[str, Any]) -> str:
    """A Markdown sentence naming the machine of a record (old records too)."""
    torch = machine.get("torch")
    version = torch.get("version") if isinstance(torch, Mapping) else torch
    text = f"Machine: {machine.get('platform')}, {machine.get('cpus')} CPUs"
    if (name := kind(machine)) is not None:
        text += f", {name}"
    return text + f", Python {machine.get('python')}, torch {version}."
