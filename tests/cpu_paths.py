"""The test environment's CPU code paths: the same kernels on every x86-64 machine with AVX2.

OpenBLAS and numpy choose their kernels by the CPU they start on: OpenBLAS its SkylakeX kernels
where there is AVX-512 and its Haswell ones where there is not, numpy its X86_V4 loops likewise.
The kernels round differently, and the stored results (``tests/data/results``, compared to
1e-12) moved between two machines of this project's kind, one of them without AVX-512
(2026-12-25): 1,233 numbers of ``paper.json``, most at rounding (values of 1e-16 that are 0
in exact arithmetic), a few by more (YT picked another of its equally good gains, a campaign's
worst case another of its equally damped modes). :func:`pin` makes every machine that has AVX2
and FMA run the Haswell kernels and numpy's X86_V3 loops, so the numbers are those of one
machine wherever the tests run. The package itself pins nothing: a user's machine runs its own
kernels (its numbers differ from these at rounding).

``tests/conftest.py`` pins its process before numpy is imported (the subprocesses the tests
start inherit it), and ``tests/data/results/regenerate.py`` pins the runs it stores.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

PINS = {
    # OpenBLAS (numpy's, scipy's and slycot's copies): the AVX2 + FMA kernels
    "OPENBLAS_CORETYPE": "Haswell",
    # numpy's dispatched loops: none above X86_V3 (AVX2, FMA)
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
}


def _cpu_flags() -> set[str]:
    """The CPU's feature flags (Linux), empty where unknown."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    for line in text.splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


def pin() -> dict[str, str]:
    """Set :data:`PINS` in this process's environment (where not set already) on an x86-64
    machine with AVX2 and FMA, before numpy is imported; returns what was set (nothing on
    another machine: the kernels cannot be those, and the stored numbers may differ there)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return {}
    if not {"avx2", "fma"} <= _cpu_flags():
        return {}
    for key, value in PINS.items():
        os.environ.setdefault(key, value)
    return {key: os.environ[key] for key in PINS}
