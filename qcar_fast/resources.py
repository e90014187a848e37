"""What this machine can give a run now: the cores this process may use and the memory available,
so that a run that cannot fit (too many Dask worker processes, a ``memory://`` dataset larger than
the memory) is refused before it starts instead of growing until the OOM killer ends it.

It measures nothing about speed (``bench.py``, ``sweep.estimate_seconds``) and decides nothing
itself: callers say what they need and get one line naming it when it does not fit.
"""

from __future__ import annotations

import os

from qcar_fast.model import ParameterError

MEMINFO = "/proc/meminfo"  # Linux: MemAvailable, the kernel's estimate of memory a new process can use
MEMORY_RESERVE = 512 << 20  # [bytes] left for this process, the page cache and everything else


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS tells it, else the CPU count)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation now, or None where the OS does not say."""
    try:
        with open(MEMINFO, encoding="ascii") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        return None


def check_memory(need: float, what: str, advice: str) -> None:
    """Refuse ``what`` (the words before "needs") when ``need`` bytes and ``MEMORY_RESERVE`` do not
    fit in the memory available; ``advice`` says what to do instead.  Nothing is refused where
    the OS gives no figure."""
    free = available_memory()
    if free is not None and need + MEMORY_RESERVE > free:
        raise ParameterError(
            f"{what} needs about {need / 1e6:,.0f} MB of memory but {free / 1e6:,.0f} MB are available; {advice}"
        )
