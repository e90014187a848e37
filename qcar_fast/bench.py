"""Benchmarks: the engine beside the ways a user would otherwise compute the same metrics.

Every method solves the same problem (the paper's model, step input, T = 5 s, dt = 1 ms, the
engine's metrics) in the same process, so rates can be compared as ratios on a noisy shared
machine.  The first call of a method is timed apart (compilation for numba, warm-up for the
rest); the run time is the best of several repeats.  Each method's metrics are checked
against the exact matrix-exponential reference on a sample of its combinations, and its
peak resident memory is read from the kernel after resetting the high-water mark.  Slow
peers run on few combinations and are compared as rates (combination-steps/s).

The engine's rate is also measured in several fresh processes (the spread check): a rate
that depends on the process, as an unaligned working array once made it, shows up as a wide
min-max range, and each process also times the one-combination-per-iteration numba kernel
so that the engine's lead over it is a ratio within one process (CI fails when the median of
those ratios is below ``RATIO_FLOOR``).

Plain functions returning plain records; ``benchmarks/`` and ``qcar-fast bench`` print and
save them.
"""

from __future__ import annotations

import json
import math
import os
import re
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from numba import njit, prange

from qcar_fast.baselines import (
    ENGINE,
    METHODS,
    PARAM_NAMES,
    PHYSICS_VARIANTS,
    Metrics,
    Params,
    paper_like_params,
)
from qcar_fast.engine import SolverConfig, compute_metrics
from qcar_fast.kernels import block
from qcar_fast.kernels import cpu as kernels
from qcar_fast.metrics import BASIC  # the metrics every run writes
from qcar_fast.sweep import set_threads

# metrics compared as relative errors (not the flag, the sample counts or settling, a sample time)
TIMES = ("lifts_off", "settling_time", "airborne_time", "stop_contact_time", "topout_contact_time")
CONTINUOUS = tuple(m for m in BASIC if m not in TIMES)
ERROR_SAMPLE = 6  # combinations per method checked against the exact reference

# Arithmetic per combination-step (add, sub, mul = 1 flop, FMA = 2), counted from the kernel
# source; comparisons, abs, max and min are not counted.
FLOPS_RK4_STEP = 110  # stage 1: 12, stages 2-4: 3 x 20, weighted sum: 24, metric sums and airborne count: 6,
# the damper power D*s' and its square: 8 as written (D/ms in each of the four stages, 4; LLVM drops
# the three unused ones and shares the first with the stage's c*s', so 3 are executed)
FMA_CHAIN = 8  # dependent multiply-adds per load in the peak-FLOP kernel
FLOPS_MATRIX_STEP = 48  # 4x4 matrix-vector: 28, body acceleration and tire force: 8, metric sums and
# airborne count: 6, the damper power b1*s'^2/ms and its square: 6 as written (s' shared: 5 executed)
SPREAD_PROCESSES = {True: 3, False: 5}  # fresh processes for the spread check, quick and full mode
SPREAD_REPEATS = 3  # best of this many runs in each of them
# CI: engine-rk4 / numba-naive, median over the run's processes, must reach this on a CPU with
# 8 doubles a vector (AVX-512).  Measured 8.1-18.5 there (8.1-12 in CI runs after the full suite);
# a lane loop that stopped vectorising is 5-10x slower, i.e. 1-2.5x: 5 tells the two apart without
# failing a sound run on a busy machine.  The floor scales with the vector width (``ratio_floor``):
# on an AVX2 machine (AMD EPYC, 4 doubles) the sound kernel measured 3.5-3.7x, so 2.5 there.
RATIO_FLOOR = 5.0
FLOOR_LANES = 8  # the vector width RATIO_FLOOR was set for


def vector_lanes(flags: str | None = None) -> int:
    """Doubles per SIMD vector the kernels use here: 8 with AVX-512 (unless QCAR_FAST_NO_AVX512=1),
    4 with AVX2, else 2; ``flags`` are /proc/cpuinfo's (read when None)."""
    if flags is None:
        try:
            with open("/proc/cpuinfo") as f:
                found = re.search(r"flags\s*:\s*(.*)", f.read())
            flags = found.group(1) if found else ""
        except OSError:
            flags = ""
    words = flags.split()
    if "avx512f" in words and os.environ.get("QCAR_FAST_NO_AVX512") != "1":
        return 8
    return 4 if "avx2" in words else 2


def ratio_floor() -> float:
    """The CI floor of the engine/numba-naive ratio on this machine: RATIO_FLOOR scaled by the
    vector width (the engine's advantage is its SIMD lanes; numba-naive's scalar loop is not)."""
    return RATIO_FLOOR * vector_lanes() / FLOOR_LANES


@dataclass
class Record:
    """One benchmark result; ``combination_steps_per_s`` counts time steps of one combination."""

    method: str
    n: int
    n_steps: int
    combination_steps_per_s: float
    run_s: float
    compile_s: float
    max_rel_error: float
    peak_rss_mib: float
    ratio_to_engine: float = math.nan
    note: str = ""

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def max_rel_error(params: Params, metrics: Metrics, solver: SolverConfig, sample: int = ERROR_SAMPLE) -> float:
    """Largest relative error over the continuous metrics of ``sample`` combinations, against
    the exact matrix-exponential samples."""
    from qcar_fast.exact import exact_metrics

    n = len(params["ms"])
    worst = 0.0
    for i in np.linspace(0, n - 1, min(sample, n)).astype(int):
        want = exact_metrics(*(float(params[p][i]) for p in PARAM_NAMES), solver.dt, solver.n_steps)
        for name in CONTINUOUS:
            worst = max(worst, abs(float(metrics[name][i]) - want[name]) / abs(want[name]))
    return worst


def reset_peak_rss() -> bool:
    """Reset this process's resident-memory high-water mark (Linux >= 4.0); False if not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def peak_rss_mib() -> float:
    """Peak resident memory [MiB] since the last reset (the process's lifetime peak if the
    reset is not available)."""
    try:
        with open("/proc/self/status") as f:
            match = re.search(r"VmHWM:\s+(\d+) kB", f.read())
        if match:
            return int(match.group(1)) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure_all(
    sizes: dict[str, int], solver: SolverConfig, repeats: int = 3, progress: Callable[[str], None] | None = None
) -> list[Record]:
    """Run each method in ``sizes`` on that many paper-like combinations: the first call apart,
    then ``repeats`` rounds in which every method runs once, keeping each method's best.
    Round-robin, so a slow spell of a shared machine hits every method alike."""
    params = {name: paper_like_params(n) for name, n in sizes.items()}
    compile_s = {}
    for name in sizes:
        if progress:
            progress(f"first call: {name}")
        small = {k: v[: min(sizes[name], block.BLOCK)] for k, v in params[name].items()}
        t0 = time.perf_counter()
        METHODS[name][0](small, SolverConfig(dt=solver.dt, t_end=10 * solver.dt))  # compile / warm up
        compile_s[name] = time.perf_counter() - t0
    best = dict.fromkeys(sizes, math.inf)
    peak = dict.fromkeys(sizes, 0.0)
    results: dict[str, Metrics] = {}
    for r in range(repeats):
        for name in sizes:
            if progress:
                progress(f"round {r + 1}/{repeats}: {name}")
            reset_peak_rss()
            t0 = time.perf_counter()
            results[name] = METHODS[name][0](params[name], solver)
            best[name] = min(best[name], time.perf_counter() - t0)
            peak[name] = max(peak[name], peak_rss_mib())
    return [
        Record(
            method=name,
            n=n,
            n_steps=solver.n_steps,
            combination_steps_per_s=n * solver.n_steps / best[name],
            run_s=best[name],
            compile_s=compile_s[name],
            max_rel_error=math.nan if name in PHYSICS_VARIANTS else max_rel_error(params[name], results[name], solver),
            peak_rss_mib=peak[name],
            note=METHODS[name][1],
        )
        for name, n in sizes.items()
    ]


# ---------------------------------------------------------------------------------------------
# The spread check: the engine (and numba-naive beside it) in fresh processes.

SPREAD_METHODS = (ENGINE, "numba-naive")


def process_rates(sizes: dict[str, int], t_end: float, repeats: int = SPREAD_REPEATS) -> dict[str, float]:
    """Rates [combination-steps/s] of the methods in ``sizes`` in this process: first call apart,
    then the best of ``repeats`` round-robin rounds (what ``spread`` runs in each child)."""
    solver = SolverConfig(dt=1e-3, t_end=t_end)
    params = {name: paper_like_params(n) for name, n in sizes.items()}
    for name in sizes:
        small = {k: v[: block.BLOCK] for k, v in params[name].items()}
        METHODS[name][0](small, SolverConfig(dt=solver.dt, t_end=10 * solver.dt))
    best = dict.fromkeys(sizes, math.inf)
    for _ in range(repeats):
        for name in sizes:
            t0 = time.perf_counter()
            METHODS[name][0](params[name], solver)
            best[name] = min(best[name], time.perf_counter() - t0)
    return {name: n * solver.n_steps / best[name] for name, n in sizes.items()}


def spread(
    sizes: dict[str, int], t_end: float, processes: int, progress: Callable[[str], None] | None = None
) -> list[dict[str, float]]:
    """``process_rates`` in ``processes`` fresh Python processes, one after another.

    Each child imports this same qcar_fast (its parent folder goes first on PYTHONPATH), so
    that the package's start-up settings (``_numba_env``) apply as in a user's process.
    """
    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
    code = (
        "import json, sys; from qcar_fast import bench; "
        "print(json.dumps(bench.process_rates(json.loads(sys.argv[1]), float(sys.argv[2]))))"
    )
    out = []
    for i in range(processes):
        if progress:
            progress(f"spread: process {i + 1}/{processes}")
        child = subprocess.run(
            [sys.executable, "-c", code, json.dumps(sizes), repr(t_end)],
            env=env,
            capture_output=True,
            text=True,
            check=False,
        )
        if child.returncode != 0:
            raise RuntimeError(f"spread-check process failed: {child.stderr.strip().splitlines()[-1:]}")
        out.append(json.loads(child.stdout.strip().splitlines()[-1]))
    return out


def summarise_spread(rates: list[dict[str, float]], in_process: dict[str, float]) -> dict[str, object]:
    """Min, median and max of the engine's rate over the processes, and of the engine's ratio to
    numba-naive in each process (this one included)."""
    engine = [r[ENGINE] for r in rates]
    ratios = [r[ENGINE] / r["numba-naive"] for r in [*rates, in_process]]
    return {
        "processes": len(rates),
        "engine_rates": engine,
        "min": min(engine),
        "median": statistics.median(engine),
        "max": max(engine),
        "ratio_to_naive_min": min(ratios),
        "ratio_to_naive_median": statistics.median(ratios),
        "ratio_to_naive_max": max(ratios),
    }


def ratio_failure(result: dict[str, object], floor: float | None = None) -> str | None:
    """One line saying why the run fails the ratio check, or None if the engine's ratio to
    numba-naive, median over the run's processes, is at least ``floor`` (default RATIO_FLOOR).

    The median, not the minimum: one process caught by a neighbour's burst must not fail CI,
    while what the check is for (a kernel that no longer vectorises: 5-10x slower) moves every
    process."""
    floor = ratio_floor() if floor is None else floor
    s: dict = result["spread"]  # type: ignore[assignment]
    if s["ratio_to_naive_median"] >= floor:
        return None
    return (
        f"{ENGINE} is only {s['ratio_to_naive_median']:.1f}x numba-naive (median of {s['processes'] + 1} processes, "
        f"{s['ratio_to_naive_min']:.1f}x-{s['ratio_to_naive_max']:.1f}x; floor {floor:g}x): "
        "a kernel regression (lost vectorisation?), not noise"
    )


# ---------------------------------------------------------------------------------------------
# The machine's limit.


# no reassociation here: it would let LLVM fold a chain of multiply-adds into fewer
@njit(parallel=True, nogil=True, fastmath={"nnan", "ninf", "nsz", "contract"}, error_model="numpy", cache=True)
def _fma_peak_kernel(x, a, b, n_rep):
    # Multiply-add chains across SIMD lanes: four independent chains per lane, several vectors
    # per pass, FMA_CHAIN multiply-adds per chain between a load and a store: what the cores do
    # when nothing else is in the way.
    for blk in prange(x.shape[1]):
        for _ in range(n_rep):
            for j in range(x.shape[2]):
                u = x[0, blk, j]
                v = x[1, blk, j]
                p = x[2, blk, j]
                q = x[3, blk, j]
                for _m in range(FMA_CHAIN):
                    u = u * a + b
                    v = v * a + b
                    p = p * a + b
                    q = q * a + b
                x[0, blk, j] = u
                x[1, blk, j] = v
                x[2, blk, j] = p
                x[3, blk, j] = q


@dataclass
class MachineLimit:
    """The FLOP bound of this machine: nominal from the CPU's description, and measured."""

    cores: int
    ghz: float
    vector_doubles: int
    fma_units_assumed: int
    nominal_gflops: float
    measured_gflops: float
    rk4_bound_nominal: float = field(init=False)  # combination-steps/s at FLOPS_RK4_STEP
    rk4_bound_measured: float = field(init=False)
    matrix_bound_measured: float = field(init=False)  # at FLOPS_MATRIX_STEP

    def __post_init__(self) -> None:
        self.rk4_bound_nominal = self.nominal_gflops * 1e9 / FLOPS_RK4_STEP
        self.rk4_bound_measured = self.measured_gflops * 1e9 / FLOPS_RK4_STEP
        self.matrix_bound_measured = self.measured_gflops * 1e9 / FLOPS_MATRIX_STEP


def machine_limit() -> MachineLimit:
    """Cores and clock from the OS, vector width from the CPU flags (AVX-512: 8 doubles, AVX2: 4),
    two FMA units per core assumed (server Xeons); and the FMA throughput measured."""
    cores = len(os.sched_getaffinity(0))
    ghz, flags = 0.0, ""
    try:
        with open("/proc/cpuinfo") as f:
            text = f.read()
        mhz = re.search(r"cpu MHz\s*:\s*([\d.]+)", text)
        ghz = float(mhz.group(1)) / 1000 if mhz else 0.0
        found = re.search(r"flags\s*:\s*(.*)", text)
        flags = found.group(1) if found else ""
    except OSError:
        pass
    lanes = vector_lanes(flags)
    fma_units = 2
    nominal = cores * ghz * lanes * fma_units * 2
    x = np.random.default_rng(0).random((4, 32 * cores, block.BLOCK))
    n_rep = 20000
    _fma_peak_kernel(x.copy(), 0.999999, 1e-7, 10)
    best = math.inf
    for _ in range(7):  # best of seven: a shared machine's slow spells only ever lower it
        y = x.copy()
        t0 = time.perf_counter()
        _fma_peak_kernel(y, 0.999999, 1e-7, n_rep)
        best = min(best, time.perf_counter() - t0)
    measured = x.size * n_rep * FMA_CHAIN * 2 / best / 1e9
    return MachineLimit(cores, ghz, lanes, fma_units, nominal, measured)


def thread_scaling(n: int, solver: SolverConfig, threads: tuple[int, ...]) -> list[dict[str, float]]:
    """Engine rate (rk4) at each thread count, same combinations."""
    params = paper_like_params(n)
    out = []
    try:
        for t in threads:
            set_threads(t)
            compute_metrics({k: v[:32] for k, v in params.items()}, SolverConfig(dt=solver.dt, t_end=solver.dt))
            best = math.inf
            for _ in range(3):
                t0 = time.perf_counter()
                compute_metrics(params, solver)
                best = min(best, time.perf_counter() - t0)
            out.append({"threads": t, "combination_steps_per_s": n * solver.n_steps / best})
    finally:
        set_threads(None)
    return out


def cold_compile_s() -> float:
    """Compile the default sweep kernel from scratch, bypassing numba's on-disk cache, and run it
    on one block for one step."""
    import numba

    opts = {k: v for k, v in block.NUMBA_OPTS.items() if k != "cache"}
    fresh = numba.njit(parallel=True, **opts)(kernels.sweep_kernel().py_func)
    params = paper_like_params(block.BLOCK)
    t0 = time.perf_counter()
    compute_metrics(params, SolverConfig(dt=1e-3, t_end=1e-3), kernel=fresh)
    return time.perf_counter() - t0


def frequency_rate(n: int, repeats: int = 3) -> dict[str, float]:
    """The frequency-domain sweep (``qcar-fast frequency``: modes, transmissibility peaks and the
    ISO 8608 class C RMS values in closed form) on n paper-like combinations: combinations/s,
    best of ``repeats`` after a first call (its compile or cache load, reported apart)."""
    from qcar_fast import frequency

    params = paper_like_params(n)
    params |= {"gd0": np.full(n, 256e-6), "speed": np.full(n, 20.0)}
    t0 = time.perf_counter()
    frequency.columns({k: v[:64] for k, v in params.items()}, True)
    first = time.perf_counter() - t0
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        frequency.columns(params, True)
        best = min(best, time.perf_counter() - t0)
    return {"n": n, "combinations_per_s": n / best, "run_s": best, "compile_s": first}


def run_suite(quick: bool, progress: Callable[[str], None] | None = None) -> dict[str, object]:
    """All methods side by side (and, in full mode, thread scaling); JSON-ready."""
    solver = SolverConfig(dt=1e-3, t_end=5.0)
    sizes = {name: (spec[2] if quick else spec[3]) for name, spec in METHODS.items()}
    records = measure_all(sizes, solver, repeats=2 if quick else 3, progress=progress)
    engine_rate = next(r.combination_steps_per_s for r in records if r.method == ENGINE)
    for r in records:
        r.ratio_to_engine = r.combination_steps_per_s / engine_rate
    spread_sizes = {name: METHODS[name][2] for name in SPREAD_METHODS}  # quick sizes in either mode
    here = {r.method: r.combination_steps_per_s for r in records if r.method in SPREAD_METHODS}
    spread_rates = spread(spread_sizes, solver.t_end, SPREAD_PROCESSES[quick], progress)
    if progress:
        progress("machine limit")
    limit = machine_limit()
    result: dict[str, object] = {
        "mode": "quick" if quick else "full",
        "problem": "paper model, step 0.1 m, T = 5 s, dt = 1 ms, all engine metrics",
        "records": [r.as_dict() for r in records],
        "machine": asdict(limit),
        "engine_fraction_of_rk4_bound_nominal": engine_rate / limit.rk4_bound_nominal,
        "engine_fraction_of_rk4_bound_measured": engine_rate / limit.rk4_bound_measured,
        "engine_cold_compile_s": cold_compile_s(),
        "spread": {**summarise_spread(spread_rates, here), "n": spread_sizes},
        "frequency": frequency_rate(65536 if quick else 1_000_000),
    }
    if not quick:
        if progress:
            progress("thread scaling")
        result["thread_scaling"] = thread_scaling(262144, solver, (1, 2))
    return result


def to_records(result: dict[str, object]) -> list[dict[str, object]]:
    """The suite as a flat list of records (what ``--json`` writes): one per method, then the
    machine's FLOP bounds and, in full mode, the thread scaling, each with at least method, n,
    combination_steps_per_s, max_rel_error, compile_s and peak_rss_mib (None where a field
    has no meaning)."""
    records = [dict(r) for r in result["records"]]  # type: ignore[union-attr]
    for r in records:
        if r["method"] == ENGINE:
            r["cold_compile_s"] = result["engine_cold_compile_s"]
    records += _bound_records(result)
    records.append(_spread_record(result))
    records.append(_frequency_record(result))
    records += _thread_records(result)
    return records


def _bound_records(result: dict[str, object]) -> list[dict[str, object]]:
    """The machine's nominal and measured FLOP bounds of RK4, as records."""
    m: dict = result["machine"]  # type: ignore[assignment]
    machine = (
        f"{m['cores']} cores, {m['ghz']:.2f} GHz, {m['vector_doubles']} doubles/vector, "
        f"{m['nominal_gflops']:.0f} GFLOP/s nominal, {m['measured_gflops']:.0f} measured, {FLOPS_RK4_STEP} flops/step"
    )
    out = []
    for kind in ("nominal", "measured"):
        out.append(
            {
                "method": f"bound-rk4-flops-{kind}",
                "n": 0,
                "n_steps": 0,
                "combination_steps_per_s": m[f"rk4_bound_{kind}"],
                "max_rel_error": None,
                "compile_s": None,
                "peak_rss_mib": None,
                "ratio_to_engine": m[f"rk4_bound_{kind}"] / _engine_rate(result),
                "note": f"FLOP bound of RK4 on this machine: {machine}",
            }
        )
    return out


def _spread_record(result: dict[str, object]) -> dict[str, object]:
    """The engine's rate over fresh processes, and its ratios to the naive kernel, as a record."""
    s: dict = result["spread"]  # type: ignore[assignment]
    return {
        "method": f"{ENGINE}-spread",
        "n": s["n"][ENGINE],
        "n_steps": next(r["n_steps"] for r in result["records"] if r["method"] == ENGINE),  # type: ignore
        "combination_steps_per_s": s["median"],
        "min": s["min"],
        "median": s["median"],
        "max": s["max"],
        "processes": s["processes"],
        "rates": s["engine_rates"],
        "ratio_to_naive_min": s["ratio_to_naive_min"],
        "ratio_to_naive_median": s["ratio_to_naive_median"],
        "ratio_to_naive_max": s["ratio_to_naive_max"],
        "ratio_floor": ratio_floor(),
        "max_rel_error": None,
        "compile_s": None,
        "peak_rss_mib": None,
        "ratio_to_engine": s["median"] / _engine_rate(result),
        "note": f"{ENGINE} in {s['processes']} fresh processes, best of {SPREAD_REPEATS} in each: "
        "combination_steps_per_s is the median; ratio_to_naive_* are the engine/numba-naive ratios "
        "over those processes and this one (the median must reach ratio_floor)",
    }


def _frequency_record(result: dict[str, object]) -> dict[str, object]:
    """The closed-form frequency columns' rate, as a record."""
    f: dict = result["frequency"]  # type: ignore[assignment]
    return {
        "method": "frequency-closed-form",
        "n": f["n"],
        "n_steps": 0,
        "combination_steps_per_s": None,
        "combinations_per_s": f["combinations_per_s"],
        "run_s": f["run_s"],
        "max_rel_error": None,
        "compile_s": f["compile_s"],
        "peak_rss_mib": None,
        "ratio_to_engine": None,
        "note": "qcar-fast frequency's columns (modes, transmissibility, ISO 8608 class C stationary RMS by "
        "Lyapunov), in memory, no file: combinations/s; a time-domain RMS needs a long simulation instead",
    }


def _thread_records(result: dict[str, object]) -> list[dict[str, object]]:
    """The engine's rate at each thread count (full mode only), as records."""
    out = []
    for t in result.get("thread_scaling", []):  # type: ignore[union-attr]
        out.append(
            {
                "method": f"{ENGINE}-threads-{t['threads']}",
                "n": 262144,
                "n_steps": 5000,
                "combination_steps_per_s": t["combination_steps_per_s"],
                "max_rel_error": None,
                "compile_s": None,
                "peak_rss_mib": None,
                "ratio_to_engine": t["combination_steps_per_s"] / _engine_rate(result),
                "note": "engine rk4 kernel at this thread count",
            }
        )
    return out


def _engine_rate(result: dict[str, object]) -> float:
    return next(r["combination_steps_per_s"] for r in result["records"] if r["method"] == ENGINE)  # type: ignore


def format_table(result: dict[str, object]) -> str:
    """The side-by-side table as Markdown."""
    lines = [
        "| method | n | combination-steps/s | vs engine | max rel. error | first call [s] | peak RSS [MiB] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in result["records"]:  # type: ignore[union-attr]
        lines.append(
            f"| {r['method']} | {r['n']:,} | {r['combination_steps_per_s']:.3g} | {r['ratio_to_engine']:.3g}x | "
            f"{r['max_rel_error']:.1e} | {r['compile_s']:.2f} | {r['peak_rss_mib']:.0f} |"
        )
    s: dict = result["spread"]  # type: ignore[assignment]
    lines.append(
        f"| {ENGINE}, {s['processes']} fresh processes: min / median / max | {s['n'][ENGINE]:,} | "
        f"{s['min']:.3g} / {s['median']:.3g} / {s['max']:.3g} | {s['median'] / _engine_rate(result):.3g}x | | | |"
    )
    f: dict = result["frequency"]  # type: ignore[assignment]
    lines.append(
        f"| frequency-closed-form (qcar-fast frequency, ISO 8608 class C) | {f['n']:,} | "
        f"{f['combinations_per_s']:.3g} combinations/s | | | {f['compile_s']:.2f} | |"
    )
    m: dict = result["machine"]  # type: ignore[assignment]
    lines.append("")
    lines.append(
        f"Spread check: {ENGINE} is {s['ratio_to_naive_min']:.1f}x to {s['ratio_to_naive_max']:.1f}x numba-naive "
        f"in the {s['processes'] + 1} processes of this run, median {s['ratio_to_naive_median']:.1f}x "
        f"(floor {ratio_floor():g}x for {vector_lanes()} doubles a vector)."
    )
    lines.append("")
    lines.append(
        f"Machine: {m['cores']} cores at {m['ghz']:.2f} GHz, {m['vector_doubles']} doubles per vector; "
        f"{m['nominal_gflops']:.0f} GFLOP/s nominal ({m['fma_units_assumed']} FMA units assumed), "
        f"{m['measured_gflops']:.0f} GFLOP/s measured (FMA chains in registers). "
        f"RK4 bound at {FLOPS_RK4_STEP} flops/step: {m['rk4_bound_nominal']:.3g} combination-steps/s nominal, "
        f"{m['rk4_bound_measured']:.3g} measured; engine-rk4 reaches "
        f"{result['engine_fraction_of_rk4_bound_nominal']:.0%} and "
        f"{result['engine_fraction_of_rk4_bound_measured']:.0%} of them. "
        f"Engine cold compile (no cache): {result['engine_cold_compile_s']:.2f} s."
    )
    return "\n".join(lines)
