"""The ways of computing the paper's sweep that ``bench`` measures: the peers a user would write
instead (scipy one combination at a time, numpy RK4 vectorised, a naive numba kernel) and the
engine itself, with its roads, force laws and weighted metrics, all behind one call
``method(params, solver) -> metrics`` (``METHODS``).
"""

from __future__ import annotations

import atexit
import tempfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
from numba import njit, prange

from qcar_fast import metrics as metrics_mod
from qcar_fast.engine import Physics, SolverConfig, compute_metrics
from qcar_fast.kernels import block
from qcar_fast.metrics import BASIC  # the metrics every run writes
from qcar_fast.model import SETTLING_BAND, G, initial_state, state_matrix

PARAM_NAMES = ("ms", "mu", "k1", "k2", "b1", "b2", "step_height")  # the paper's model, in exact.py's order

Params = dict[str, np.ndarray]
Metrics = dict[str, np.ndarray]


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
        "rebound_ratio": np.ones(n),
        "stop_gap": np.zeros(n),
        "stop_k": np.zeros(n),
    }


# ---------------------------------------------------------------------------------------------
# The peers: what a user would write instead.


def _rows(params: Params) -> list[tuple[float, ...]]:
    return list(zip(*(np.asarray(params[p], dtype=float) for p in PARAM_NAMES), strict=True))


def scipy_solve_ivp(params: Params, solver: SolverConfig) -> Metrics:
    """scipy.integrate.solve_ivp (RK45, rtol 1e-8, atol 1e-10), one combination at a time,
    dense output at the samples."""
    from scipy.integrate import solve_ivp

    from qcar_fast.exact import metrics_from_states

    t = np.arange(solver.n_steps + 1) * solver.dt
    out: dict[str, list] = {m: [] for m in BASIC}
    for row in _rows(params):
        a = state_matrix(*row[:6])
        sol = solve_ivp(
            lambda _t, y, a=a: a @ y,
            (0.0, t[-1]),
            initial_state(row[1], row[5], row[6]),
            method="RK45",
            t_eval=t,
            rtol=1e-8,
            atol=1e-10,
        )
        for k, v in metrics_from_states(sol.y.T, *row, solver.dt).items():
            out[k].append(v)
    return {k: np.array(v) for k, v in out.items()}


def scipy_lsim(params: Params, solver: SolverConfig) -> Metrics:
    """scipy.signal.lsim on the state-space model, one combination at a time (it discretises
    with the matrix exponential, so its error is rounding only)."""
    from scipy.signal import lsim

    from qcar_fast.exact import metrics_from_states

    t = np.arange(solver.n_steps + 1) * solver.dt
    u = np.zeros_like(t)
    out: dict[str, list] = {m: [] for m in BASIC}
    for row in _rows(params):
        a = state_matrix(*row[:6])
        system = (a, np.zeros((4, 1)), np.eye(4), np.zeros((4, 1)))
        _, _, x = lsim(system, u, t, X0=initial_state(row[1], row[5], row[6]))
        for k, v in metrics_from_states(x, *row, solver.dt).items():
            out[k].append(v)
    return {k: np.array(v) for k, v in out.items()}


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
    airborne = np.zeros_like(h)
    power_sq = np.zeros_like(h)  # (D*s')^2 = (b1*s'^2)^2, the damper's dissipated power squared
    band = SETTLING_BAND * h
    fsm = (ms + mu) * G / mu  # static tire load / mu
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
        power_sq += (b1 * (v1 - v2) ** 2) ** 2
        np.maximum(travel_max, np.abs(y1 - y2), out=travel_max)
        np.maximum(defl_max, y2, out=defl_max)
        np.minimum(defl_min, y2, out=defl_min)
        defl_sq += y2 * y2
        unload = tb * y2 + tc * v2
        np.maximum(load_max, unload, out=load_max)
        airborne += unload >= fsm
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
        "lifts_off": airborne > 0,
        "airborne_time": airborne * dt,
        "stop_contact_time": np.zeros_like(h),
        "topout_contact_time": np.zeros_like(h),
        "damper_power_rms": np.sqrt(power_sq / n_steps),
        "body_overshoot": y1_max / h,
        "settling_time": np.where(last_out >= n_steps, np.nan, (last_out + 1.0) * dt),
    }


@njit(inline="always", nogil=True, fastmath=block.FASTMATH, error_model="numpy", cache=True)
def _slopes(y1, v1, y2, v2, ka, ca, kb, cb, tb, tc):
    # the paper's equations per unit mass: body and wheel accelerations
    s = y1 - y2
    r = v1 - v2
    return -ka * s - ca * r, kb * s + cb * r - (tb * y2 + tc * v2)


@njit(inline="always", nogil=True, fastmath=block.FASTMATH, error_model="numpy", cache=True)
def _rk4(y1, v1, y2, v2, ka, ca, kb, cb, tb, tc, dt):
    # one classical RK4 step, stage by stage
    h = 0.5 * dt
    a1, a2 = _slopes(y1, v1, y2, v2, ka, ca, kb, cb, tb, tc)
    b1, b2 = _slopes(y1 + h * v1, v1 + h * a1, y2 + h * v2, v2 + h * a2, ka, ca, kb, cb, tb, tc)
    v1b, v2b = v1 + h * a1, v2 + h * a2
    c1, c2 = _slopes(y1 + h * v1b, v1 + h * b1, y2 + h * v2b, v2 + h * b2, ka, ca, kb, cb, tb, tc)
    v1c, v2c = v1 + h * b1, v2 + h * b2
    d1, d2 = _slopes(y1 + dt * v1c, v1 + dt * c1, y2 + dt * v2c, v2 + dt * c2, ka, ca, kb, cb, tb, tc)
    v1d, v2d = v1 + dt * c1, v2 + dt * c2
    s = dt / 6.0
    return (
        y1 + s * (v1 + 2.0 * (v1b + v1c) + v1d),
        v1 + s * (a1 + 2.0 * (b1 + c1) + d1),
        y2 + s * (v2 + 2.0 * (v2b + v2c) + v2d),
        v2 + s * (a2 + 2.0 * (b2 + c2) + d2),
    )


@njit(parallel=True, nogil=True, fastmath=block.FASTMATH, error_model="numpy", cache=True)
def _numba_naive_kernel(ms, mu, k1, k2, b1, b2, h, dt, n_steps, out):
    # The obvious kernel: one combination per prange iteration, state in scalars.
    for i in prange(ms.size):
        ka, ca, kb, cb, tb, tc = (
            k1[i] / ms[i],
            b1[i] / ms[i],
            k1[i] / mu[i],
            b1[i] / mu[i],
            k2[i] / mu[i],
            b2[i] / mu[i],
        )
        fsm = (ms[i] + mu[i]) * G / mu[i]
        y1, v1, y2, v2 = -h[i], 0.0, -h[i], b2[i] * h[i] / mu[i]
        acc_max = acc_sq = travel_max = defl_sq = last_out = airborne = power_sq = 0.0
        defl_max = load_max = y1_max = -np.inf
        defl_min = np.inf
        for k in range(1, n_steps + 1):
            y1, v1, y2, v2 = _rk4(y1, v1, y2, v2, ka, ca, kb, cb, tb, tc, dt)
            acc = -ka * (y1 - y2) - ca * (v1 - v2)
            acc_max = max(acc_max, abs(acc))
            acc_sq += acc * acc
            power = b1[i] * (v1 - v2) * (v1 - v2)  # D*s', the damper's dissipated power
            power_sq += power * power
            travel_max = max(travel_max, abs(y1 - y2))
            defl_max = max(defl_max, y2)
            defl_min = min(defl_min, y2)
            defl_sq += y2 * y2
            unload = tb * y2 + tc * v2
            load_max = max(load_max, unload)
            if unload >= fsm:
                airborne += 1.0
            y1_max = max(y1_max, y1)
            if abs(y1) > SETTLING_BAND * h[i]:
                last_out = k
        out[0, i] = acc_max
        out[1, i] = np.sqrt(acc_sq / n_steps)
        out[2, i] = travel_max
        out[3, i] = max(defl_max, -defl_min)
        out[4, i] = np.sqrt(defl_sq / n_steps)
        out[5, i] = defl_max
        out[6, i] = load_max * mu[i] / ((ms[i] + mu[i]) * G)
        out[7, i] = y1_max / h[i]
        out[8, i] = last_out
        out[9, i] = airborne
        out[10, i] = 0.0  # no bump stop
        out[block.O_TOP, i] = 0.0  # no top-out stop
        out[block.O_DPOW, i] = np.sqrt(power_sq / n_steps)


def numba_naive(params: Params, solver: SolverConfig) -> Metrics:
    """numba, one combination per prange iteration (latency-bound: no SIMD across combinations)."""
    cols = [np.ascontiguousarray(params[p], dtype=np.float64) for p in PARAM_NAMES]
    out = np.empty((metrics_mod.N_OUT, len(cols[0])))
    _numba_naive_kernel(*cols, solver.dt, solver.n_steps, out)
    return metrics_mod.finish(out, solver.n_steps, solver.dt, step=True)


def engine(method: str) -> Callable[[Params, SolverConfig], Metrics]:
    def run(params: Params, solver: SolverConfig) -> Metrics:
        return compute_metrics(params, SolverConfig(dt=solver.dt, t_end=solver.t_end, method=method))

    return run


def engine_physics(physics: Physics, extra: dict[str, float]) -> Callable[[Params, SolverConfig], Metrics]:
    """The default engine method on other roads or force laws: ``extra`` gives the value of every
    road or law axis the paper-like combinations lack (the step height stays, and is ignored by
    other roads)."""

    def run(params: Params, solver: SolverConfig) -> Metrics:
        n = len(params["ms"])
        cols = {**params, **{k: np.full(n, v) for k, v in extra.items()}}
        if physics.road == "profile":
            return compute_metrics(cols, solver, replace(physics, road_file=str(_profile_csv())))
        return compute_metrics(cols, solver, physics)

    return run


def engine_weighted(params: Params, solver: SolverConfig) -> Metrics:
    """The default engine method with the ISO 2631-1 weighted metrics on."""
    weighted = SolverConfig(dt=solver.dt, t_end=solver.t_end, metrics=metrics_mod.select("iso2631"))
    return compute_metrics(params, weighted)


_TEMP: list[tempfile.TemporaryDirectory[str]] = []  # removed when the interpreter exits


def _profile_csv() -> Path:
    """A synthetic measured road, 1 km at 5 cm spacing, written once per process to a temporary
    folder that is removed at exit."""
    if not _TEMP:
        _TEMP.append(tempfile.TemporaryDirectory(prefix="qcar-fast-bench-"))
        atexit.register(_TEMP[0].cleanup)
        x = np.linspace(0.0, 1000.0, 20001)
        z = 0.01 * np.sin(0.7 * x) + 0.003 * np.sin(4.1 * x)
        text = "x,z\n" + "\n".join(f"{a:.4f},{b:.6f}" for a, b in zip(x, z, strict=True)) + "\n"
        (Path(_TEMP[0].name) / "profile.csv").write_text(text)
    return Path(_TEMP[0].name) / "profile.csv"


# Roads and force laws beside the default (speed targets: contact, asymmetric damper
# and stops >= 0.8x the default, the other roads >= 0.5x); errors are against the exact step
# response only, so these report none (tests/test_engine.py checks them against the
# event-located reference).
PHYSICS_VARIANTS: dict[str, tuple[Physics, dict[str, float], str]] = {
    "engine-rk4-contact": (Physics(tire="contact"), {}, "engine rk4, contact tire (the wheel can leave the road)"),
    "engine-rk4-asym": (Physics(asym=True), {"rebound_ratio": 3.0}, "engine rk4, damper rebound 3x compression"),
    "engine-rk4-stop": (
        Physics(stop=True),
        {"stop_gap": 0.05, "stop_k": 1e5},
        "engine rk4, bump stop 5 cm into compression, 1e5 N/m",
    ),
    "engine-rk4-bump": (
        Physics(road="bump"),
        {"bump_height": 0.05, "bump_length": 1.0, "speed": 10.0, "road_delay": 0.0},
        "engine rk4, 1 - cos bump 5 cm x 1 m at 10 m/s",
    ),
    "engine-rk4-sine": (
        Physics(road="sine"),
        {"sine_amplitude": 0.01, "sine_freq": 1.5},
        "engine rk4, sine road 1 cm at 1.5 Hz",
    ),
    "engine-rk4-iso8608": (
        Physics(road="iso8608", road_class="C"),
        {"gd0": 256e-6, "speed": 20.0},
        "engine rk4, ISO 8608 class C road at 20 m/s (256 sinusoids, table built in the timing)",
    ),
    "engine-rk4-profile": (
        Physics(road="profile", road_file="profile.csv"),
        {"speed": 20.0},
        "engine rk4, measured profile (synthetic CSV, 20001 points) at 20 m/s",
    ),
}

Method = Callable[[Params, SolverConfig], Metrics]
# name -> (function, description, combinations in quick mode, in full mode)
METHODS: dict[str, tuple[Method, str, int, int]] = {
    "scipy-solve_ivp-rk45": (scipy_solve_ivp, "scipy solve_ivp RK45 rtol 1e-8, one combination at a time", 2, 8),
    "scipy-lsim": (scipy_lsim, "scipy.signal.lsim (matrix exponential), one combination at a time", 8, 64),
    "numpy-rk4": (numpy_rk4, "numpy RK4 vectorised across combinations, one core", 2048, 16384),
    "numba-naive": (numba_naive, "numba, one combination per prange iteration, all cores", 8192, 65536),
    "engine-rk4": (engine("rk4"), "engine: RK4 stages, blocks of 32 lanes in SIMD, float64 (default)", 65536, 262144),
    "engine-rk4-f32": (engine("rk4-f32"), "engine: RK4 stages in float32", 65536, 262144),
    "engine-rk4-matrix": (engine("rk4-matrix"), "engine: RK4 as its step matrix, float64", 65536, 262144),
    "engine-exact": (engine("exact"), "engine: exp(A*dt) step matrix, float64, no truncation error", 65536, 262144),
    **{
        name: (engine_physics(physics, extra), note, 32768, 262144)
        for name, (physics, extra, note) in PHYSICS_VARIANTS.items()
    },
    "engine-rk4-iso2631": (
        engine_weighted,
        "engine rk4 with --metrics iso2631 (the Wk filter and the weighted metrics; target >= 0.5x)",
        32768,
        262144,
    ),
}
ENGINE = "engine-rk4"
