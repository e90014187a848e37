"""Benchmarks: the engine beside the ways a user would otherwise compute the same metrics.

Every method solves the same problem (the paper's model, step input, the engine's metrics)
in the same process, so rates can be compared as ratios on a noisy shared machine.  The first
call of a method is timed apart (compilation for numba, warm-up for the rest) and the run
time is the best of several repeats.  Each method's metrics are checked against the exact
matrix-exponential reference on a sample of its combinations.  Plain functions returning
plain records; ``benchmarks/`` and ``qcar-fast bench`` print and save them.
"""

from __future__ import annotations

import math
import resource
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from qcar_fast.grid import SolverConfig, compute_metrics
from qcar_fast.model import METRIC_NAMES, PARAM_NAMES, SETTLING_BAND, G

Params = dict[str, np.ndarray]
Metrics = dict[str, np.ndarray]
CONTINUOUS = tuple(m for m in METRIC_NAMES if m not in ("lifts_off", "settling_time"))
ERROR_SAMPLE = 8  # combinations per method checked against the exact reference


@dataclass
class Record:
    """One benchmark result; ``combination_steps_per_s`` counts RK4 (or exact) steps."""

    method: str
    n: int
    n_steps: int
    combination_steps_per_s: float
    run_s: float
    compile_s: float
    max_rel_error: float
    peak_rss_mib: float
    note: str = ""

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def paper_like_params(n: int, seed: int = 0) -> Params:
    """n combinations drawn uniformly from the paper's box (k1, b1, mu swept), fixed seed."""
    rng = np.random.default_rng(seed)
    return {
        "ms": np.full(n, 255.0),
        "mu": rng.uniform(35.0, 45.0, n),
        "k1": rng.uniform(16000.0, 24000.0, n),
        "k2": np.full(n, 170000.0),
        "b1": rng.uniform(1000.0, 1800.0, n),
        "b2": np.zeros(n),
        "step_height": np.full(n, 0.1),
    }


def engine_rk4(params: Params, solver: SolverConfig) -> Metrics:
    """The engine: numba block kernel, float64 RK4."""
    return compute_metrics(params, solver)


def compute_metrics_with(kernel: Callable[..., None], params: Params) -> Metrics:
    """``compute_metrics`` with another compiled copy of the sweep kernel (one short step)."""
    return compute_metrics(params, SolverConfig(dt=1e-3, t_end=1e-3), kernel=kernel)


def numpy_rk4(params: Params, solver: SolverConfig) -> Metrics:
    """RK4 vectorised across combinations with numpy: one array operation per term per step."""
    ms, mu, k1, k2, b1, b2, h = (np.asarray(params[p], dtype=np.float64) for p in PARAM_NAMES)
    dt, n_steps = solver.dt, solver.n_steps
    ka, ca, kb, cb, tb, tc = k1 / ms, b1 / ms, k1 / mu, b1 / mu, k2 / mu, b2 / mu

    def f(y1, v1, y2, v2):
        s = y1 - y2
        r = v1 - v2
        return v1, -ka * s - ca * r, v2, kb * s + cb * r - tb * y2 - tc * v2

    y1, v1, y2, v2 = -h, np.zeros_like(h), -h, b2 * h / mu
    acc_max = np.zeros_like(h)
    acc_sq = np.zeros_like(h)
    travel_max = np.zeros_like(h)
    defl_max = np.full_like(h, -np.inf)
    defl_min = np.full_like(h, np.inf)
    defl_sq = np.zeros_like(h)
    load_max = np.full_like(h, -np.inf)
    y1_max = np.full_like(h, -np.inf)
    last_out = np.zeros_like(h)
    band = SETTLING_BAND * h
    for k in range(1, n_steps + 1):
        d1 = f(y1, v1, y2, v2)
        d2 = f(*(x + 0.5 * dt * d for x, d in zip((y1, v1, y2, v2), d1, strict=True)))
        d3 = f(*(x + 0.5 * dt * d for x, d in zip((y1, v1, y2, v2), d2, strict=True)))
        d4 = f(*(x + dt * d for x, d in zip((y1, v1, y2, v2), d3, strict=True)))
        y1, v1, y2, v2 = (
            x + dt / 6.0 * (a + 2.0 * (b + c) + e)
            for x, a, b, c, e in zip((y1, v1, y2, v2), d1, d2, d3, d4, strict=True)
        )
        acc = -ka * (y1 - y2) - ca * (v1 - v2)
        np.maximum(acc_max, np.abs(acc), out=acc_max)
        acc_sq += acc * acc
        np.maximum(travel_max, np.abs(y1 - y2), out=travel_max)
        np.maximum(defl_max, y2, out=defl_max)
        np.minimum(defl_min, y2, out=defl_min)
        defl_sq += y2 * y2
        np.maximum(load_max, tb * y2 + tc * v2, out=load_max)
        np.maximum(y1_max, y1, out=y1_max)
        last_out[np.abs(y1) > band] = k
    ratio = load_max * mu / ((ms + mu) * G)
    return {
        "body_acc_peak": acc_max,
        "body_acc_rms": np.sqrt(acc_sq / n_steps),
        "susp_travel_peak": travel_max,
        "tire_defl_peak": np.maximum(defl_max, -defl_min),
        "tire_defl_rms": np.sqrt(defl_sq / n_steps),
        "tire_rebound_peak": defl_max,
        "tire_load_ratio_peak": ratio,
        "lifts_off": ratio >= 1.0,
        "body_overshoot": y1_max / h,
        "settling_time": np.where(last_out >= n_steps, np.nan, (last_out + 1.0) * dt),
    }


Method = Callable[[Params, SolverConfig], Metrics]
METHODS: dict[str, tuple[Method, str]] = {
    "engine-rk4-f64": (engine_rk4, "numba, blocks of 16 combinations vectorised, all cores"),
    "numpy-rk4": (numpy_rk4, "numpy arrays across combinations, one core"),
}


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


def peak_rss_mib() -> float:
    """Peak resident memory of this process so far [MiB] (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure(name: str, n: int, solver: SolverConfig, repeats: int = 3, seed: int = 0) -> Record:
    """Run method ``name`` on n paper-like combinations: first call apart, best of ``repeats``."""
    method, note = METHODS[name]
    params = paper_like_params(n, seed)
    small = {k: v[: min(n, 16)] for k, v in params.items()}
    t0 = time.perf_counter()
    method(small, SolverConfig(dt=solver.dt, t_end=solver.dt))  # compile / warm up
    compile_s = time.perf_counter() - t0
    best = math.inf
    metrics: Metrics = {}
    for _ in range(repeats):
        t0 = time.perf_counter()
        metrics = method(params, solver)
        best = min(best, time.perf_counter() - t0)
    return Record(
        method=name,
        n=n,
        n_steps=solver.n_steps,
        combination_steps_per_s=n * solver.n_steps / best,
        run_s=best,
        compile_s=compile_s,
        max_rel_error=max_rel_error(params, metrics, solver),
        peak_rss_mib=peak_rss_mib(),
        note=note,
    )
