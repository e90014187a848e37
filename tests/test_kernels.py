"""The RK4 engine against exact solutions, an independent RK4 and its own Python form."""

from __future__ import annotations

import numpy as np
import pytest

from alternatives import rk4_absolute, to_deviation
from conftest import RANDOM_SETS
from qcar_fast.engine import SolverConfig, compute_metrics
from qcar_fast.exact import exact_metrics, exact_states, metrics_from_states
from qcar_fast.grid import GridSpec
from qcar_fast.kernels import block, matrix
from qcar_fast.kernels import cpu as kernels
from qcar_fast.metrics import BASIC as METRIC_NAMES  # the metrics every run writes
from qcar_fast.metrics import N_OUT
from qcar_fast.model import PAPER_PARAMS as PARAM_NAMES
from qcar_fast.model import SETTLING_BAND, G, ParameterError, initial_state, state_matrix
from qcar_fast.sweep import check as validate

DT = 1e-3  # the paper's step [s]
T_END = 5.0  # the paper's horizon [s]
REL_TOL = 1e-5  # what RK4 at dt = 1 ms must reach on every metric (the engine issue)
# relative errors; not the flag, the sample counts (airborne, on the stop) or settling, a sample time
COUNTS = ("airborne_time", "stop_contact_time", "topout_contact_time")
CONTINUOUS = [m for m in METRIC_NAMES if m not in ("lifts_off", "settling_time", *COUNTS)]


def engine(rows: np.ndarray, dt: float = DT, t_end: float = T_END) -> dict[str, np.ndarray]:
    params = {name: rows[:, i] for i, name in enumerate(PARAM_NAMES)}
    return compute_metrics(params, SolverConfig(dt=dt, t_end=t_end))


def paper_rows() -> np.ndarray:
    cols = GridSpec.paper(3).columns(0, 27)
    return np.column_stack([cols[name] for name in PARAM_NAMES])


def assert_metrics_match(got: dict[str, np.ndarray], rows: np.ndarray, dt: float, n_steps: int) -> None:
    for i, row in enumerate(rows):
        want = exact_metrics(*row, dt, n_steps)
        for name in CONTINUOUS:
            rel = abs(got[name][i] - want[name]) / abs(want[name])
            assert rel <= REL_TOL, f"row {i} {name}: {got[name][i]!r} vs exact {want[name]!r}"
        # a threshold crossing on a discrete sample grid: RK4's error may move it by one sample
        assert abs(got["settling_time"][i] - want["settling_time"]) <= dt * (1 + 1e-9)
        ratio = want["tire_load_ratio_peak"]
        if abs(ratio - 1.0) > 1e-4:
            assert got["lifts_off"][i] == want["lifts_off"]
        # a sample count: each crossing of the threshold may move by one sample
        assert abs(got["airborne_time"][i] - want["airborne_time"]) <= 2 * dt * (1 + 1e-9)
        assert got["stop_contact_time"][i] == want["stop_contact_time"] == 0.0


@pytest.mark.parametrize("which", ["paper", "random"])
def test_metrics_match_matrix_exponential(which: str) -> None:
    rows = paper_rows() if which == "paper" else RANDOM_SETS
    assert_metrics_match(engine(rows), rows, DT, round(T_END / DT))


def test_random_sets_cover_tire_damping() -> None:
    # the impulse at the step only matters with b2 > 0; make sure the sets exercise it
    assert (RANDOM_SETS[:, PARAM_NAMES.index("b2")] > 100.0).sum() >= 6


def trajectory_rk4(ms, mu, k1, k2, b1, b2, h, dt, n_steps, out, py=False):
    """States (y1, v1, y2, v2) of the step response at t = k*dt into out[:, :4], by the engine's
    trajectory kernel with linear laws (``py``: its plain-Python form)."""
    full = np.empty((n_steps + 1, len(kernels.TRAJECTORY_COLUMNS)))
    kernel = kernels.trajectory_kernel()
    fn = kernel.py_func if py else kernel
    lane = np.array([ms, mu, k1, k2, b1, b2, h, *block.law_array(1)[:, 0]])
    fn(lane, np.zeros(1), np.zeros(1), np.zeros(2), dt, n_steps, G, full)
    out[:, :4] = full[:, :4]


def final_state_error(row: np.ndarray, dt: float, t_end: float) -> float:
    n = round(t_end / dt)
    out = np.empty((n + 1, 4))
    trajectory_rk4(*row, dt, n, out)
    exact = exact_states(*row, t_end, 1)[-1]  # one exact step of length t_end
    return float(np.linalg.norm(out[-1] - exact) / np.linalg.norm(exact))


@pytest.mark.parametrize("i", [0, 3, 7])
def test_rk4_order_of_convergence_is_four(i: int) -> None:
    row = RANDOM_SETS[i]
    dts = np.array([8e-3, 4e-3, 2e-3, 1e-3])
    errors = np.array([final_state_error(row, dt, 0.4) for dt in dts])
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert 3.8 < slope < 4.3, (slope, errors)


def test_metric_errors_shrink_as_dt_to_the_fourth() -> None:
    # the sweep kernel's metrics, each against the exact samples at the same dt
    row = RANDOM_SETS[2][None, :]
    errs = []
    for dt in (4e-3, 2e-3, 1e-3):
        n = round(0.5 / dt)
        got = engine(row, dt=dt, t_end=0.5)["tire_defl_rms"][0]
        want = exact_metrics(*row[0], dt, n)["tire_defl_rms"]
        errs.append(abs(got - want))
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 12) & (ratios < 20)), ratios  # 2^4 = 16


def test_sweep_and_trajectory_agree_with_independent_rk4() -> None:
    # same method, different code and coordinates: agreement to rounding
    for row in RANDOM_SETS[:4]:
        n = 800
        ours = np.empty((n + 1, 4))
        trajectory_rk4(*row, DT, n, ours)
        theirs = to_deviation(rk4_absolute(*row, DT, n), row[6])
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12 * row[6])
        metrics = engine(row[None, :], t_end=n * DT)
        want = metrics_from_states(theirs, *row, DT)
        for name in CONTINUOUS:
            np.testing.assert_allclose(metrics[name][0], want[name], rtol=1e-10)


@pytest.mark.slow
def test_jitted_sweep_matches_its_python_form() -> None:
    rows = RANDOM_SETS[: block.BLOCK]
    args = [np.ascontiguousarray(rows[:, i]) for i in range(7)]
    n_steps = 60
    jit_out = np.empty((N_OUT, block.BLOCK))
    py_out = np.empty_like(jit_out)
    rows16 = np.resize(rows, (block.BLOCK, 7))
    args = (
        [np.ascontiguousarray(rows16[:, i]) for i in range(7)]
        + [block.law_array(block.BLOCK)]
        + [np.zeros(1), np.zeros(1), np.zeros(2), np.zeros(block.N_WK)]
    )
    sweep = kernels.sweep_kernel()
    sweep(*args, DT, DT / 2, DT / 6, n_steps, SETTLING_BAND, G, jit_out)
    sweep.py_func(*args, DT, DT / 2, DT / 6, n_steps, SETTLING_BAND, G, py_out)
    np.testing.assert_allclose(jit_out, py_out, rtol=1e-12, atol=0)


def test_trajectory_kernel_python_form() -> None:
    row = RANDOM_SETS[5]
    a = np.empty((51, 4))
    b = np.empty((51, 4))
    trajectory_rk4(*row, DT, 50, a)
    trajectory_rk4(*row, DT, 50, b, py=True)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)


def test_no_step_means_rest_forever() -> None:
    row = RANDOM_SETS[1].copy()
    row[6] = 0.0  # h = 0: nothing moves (the CLI refuses h = 0; the kernel must still be sane)
    out = np.empty((201, 4))
    trajectory_rk4(*row, DT, 200, out)
    assert np.all(out == 0.0)


@pytest.mark.parametrize("i", range(4))
def test_step_settles_at_the_new_road_level(i: int) -> None:
    # x1 = x2 = h in the end: the deviations y1, y2 decay to zero
    row = RANDOM_SETS[i]
    out = np.empty((20001, 4))
    trajectory_rk4(*row, DT, 20000, out)
    assert np.all(np.abs(out[-1]) < 1e-9 * row[6])


@pytest.mark.parametrize("i", range(4))
def test_energy_never_grows(i: int) -> None:
    ms, mu, k1, k2, b1, b2, h = RANDOM_SETS[i]
    out = np.empty((3001, 4))
    trajectory_rk4(ms, mu, k1, k2, b1, b2, h, DT, 3000, out)
    y1, v1, y2, v2 = out.T
    energy = 0.5 * (ms * v1**2 + mu * v2**2 + k1 * (y1 - y2) ** 2 + k2 * y2**2)
    assert np.all(np.diff(energy) <= 1e-12 * energy[0])
    assert energy[-1] < 1e-3 * energy[0]


def test_initial_state_carries_the_impulse() -> None:
    y0 = initial_state(40.0, 500.0, 0.1)
    assert y0.tolist() == [-0.1, 0.0, -0.1, 500.0 * 0.1 / 40.0]


def test_state_matrix_is_the_equations_of_motion() -> None:
    ms, mu, k1, k2, b1, b2 = 255.0, 40.0, 20000.0, 170000.0, 1400.0, 300.0
    y = np.array([0.01, -0.2, 0.003, 0.5])
    d = state_matrix(ms, mu, k1, k2, b1, b2) @ y
    w, dw = 0.0, 0.0  # deviation coordinates: the road is at y = 0 after the step
    f_s = k1 * (y[0] - y[2]) + b1 * (y[1] - y[3])
    f_t = k2 * (y[2] - w) + b2 * (y[3] - dw)
    np.testing.assert_allclose(d, [y[1], -f_s / ms, y[3], (f_s - f_t) / mu], rtol=1e-15)


@pytest.mark.parametrize("method", ["rk4-matrix", "exact", "rk4-f32"])
def test_faster_methods_against_the_exact_reference(method: str) -> None:
    # accuracy each method promises: rk4-matrix is RK4 (same 1e-5 bound, and equal to the
    # staged RK4 to rounding); exact has no truncation error; float32 stays within 1e-4
    rows = np.vstack([paper_rows(), RANDOM_SETS])
    params = {name: rows[:, i] for i, name in enumerate(PARAM_NAMES)}
    got = compute_metrics(params, SolverConfig(dt=DT, t_end=T_END, method=method))
    tol = {"rk4-matrix": REL_TOL, "exact": 1e-10, "rk4-f32": 1e-4}[method]
    staged = engine(rows)
    for i, row in enumerate(rows):
        want = exact_metrics(*row, DT, round(T_END / DT))
        for name in CONTINUOUS:
            rel = abs(got[name][i] - want[name]) / abs(want[name])
            assert rel <= tol, f"{method} row {i} {name}: {got[name][i]!r} vs {want[name]!r}"
            if method == "rk4-matrix":
                assert got[name][i] == pytest.approx(staged[name][i], rel=1e-11)


@pytest.mark.parametrize("i", [0, 5, 11])
def test_step_matrices_are_rk4_and_the_exponential(i: int) -> None:
    from scipy.linalg import expm

    ms, mu, k1, k2, b1, b2, _ = RANDOM_SETS[i]
    a = state_matrix(ms, mu, k1, k2, b1, b2)
    scratch = np.empty((3, 4, 4))
    for dt in (1e-4, 1e-3, 2e-2):
        matrix.step_matrix(ms, mu, k1, k2, b1, b2, dt, True, scratch)
        np.testing.assert_allclose(scratch[0], expm(a * dt), rtol=1e-13, atol=1e-15)
        matrix.step_matrix(ms, mu, k1, k2, b1, b2, dt, False, scratch)
        z = a * dt
        z2 = z @ z
        poly = np.eye(4) + z + z2 / 2 + z2 @ z / 6 + z2 @ z2 / 24
        np.testing.assert_allclose(scratch[0], poly, rtol=1e-13, atol=1e-15)
        # and one step of the staged RK4 kernel is that matrix applied to the state
        out = np.empty((2, 4))
        h = 0.05
        trajectory_rk4(ms, mu, k1, k2, b1, b2, h, dt, 1, out)
        np.testing.assert_allclose(out[1], poly @ np.array([-h, 0.0, -h, b2 * h / mu]), rtol=1e-12, atol=1e-15)


def test_exact_method_needs_no_stability_bound() -> None:
    # the exponential is stable at any dt; only the sampling bound applies
    spec = GridSpec.paper(3)

    with pytest.raises(ParameterError, match="unstable"):
        validate(spec, SolverConfig(dt=0.05, t_end=5.0, method="rk4"))
    with pytest.raises(ParameterError, match="steps per period"):
        validate(spec, SolverConfig(dt=0.05, t_end=5.0, method="exact"))
