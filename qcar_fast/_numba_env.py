"""Compiler settings that must be in place before numba is first imported.

LLVM prefers 256-bit vectors on AVX-512 CPUs (a guard against the frequency drops of early
AVX-512 parts).  For the sweep kernel 512-bit vectors measured 25-50 % faster on this
project's machines (benchmarks/bench_kernel_options.py), so where the CPU has AVX-512 and the user
has not chosen CPU features themselves, we lift that preference.  Set NUMBA_CPU_FEATURES
yourself to override; it is read once, when numba is imported.
"""

from __future__ import annotations

import os


def prefer_wide_vectors() -> None:
    if "NUMBA_CPU_FEATURES" in os.environ or os.environ.get("QCAR_FAST_NO_AVX512") == "1":
        return
    try:
        import llvmlite.binding as llvm

        features = llvm.get_host_cpu_features().flatten()
    except Exception:  # pragma: no cover - llvmlite without host detection
        return
    if "+avx512f" in features.split(","):
        os.environ["NUMBA_CPU_FEATURES"] = features + ",-prefer-256-bit"
