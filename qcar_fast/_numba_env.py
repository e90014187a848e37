"""Compiler settings that must be in place before numba is first imported.

LLVM prefers 256-bit vectors on AVX-512 CPUs (a guard against the frequency drops of early
AVX-512 parts).  For the sweep kernel 512-bit vectors measured 25-50 % faster on this
project's machines (benchmarks/bench_kernel_options.py), so where the CPU has AVX-512 and the user
has not chosen CPU features themselves, we lift that preference.  Set NUMBA_CPU_FEATURES
yourself to override; it is read once, when numba is imported.

Asking llvmlite for the host's features costs a tenth of a second of every start (it loads
LLVM), so where the operating system lists the CPU's flags (Linux: /proc/cpuinfo) and they
name no AVX-512, llvmlite is not asked: there is nothing to change.
"""

from __future__ import annotations

import os

CPUINFO = "/proc/cpuinfo"  # Linux: one "flags" line per core, the CPU features the kernel enabled


def cpu_may_have_avx512(cpuinfo: str = CPUINFO) -> bool:
    """False when ``cpuinfo``'s first flags line lacks ``avx512f``; True when it has it or there
    is no such file or line to read (then only llvmlite can tell)."""
    try:
        with open(cpuinfo, encoding="ascii", errors="replace") as lines:
            for line in lines:
                if line.startswith("flags"):
                    return "avx512f" in line.split()
    except OSError:
        pass
    return True


def prefer_wide_vectors() -> None:
    if "NUMBA_CPU_FEATURES" in os.environ or os.environ.get("QCAR_FAST_NO_AVX512") == "1":
        return
    if not cpu_may_have_avx512():
        return
    try:
        import llvmlite.binding as llvm

        features = llvm.get_host_cpu_features().flatten()
    except Exception:  # pragma: no cover - llvmlite without host detection
        return
    if "+avx512f" in features.split(","):
        os.environ["NUMBA_CPU_FEATURES"] = features + ",-prefer-256-bit"
