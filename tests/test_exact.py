"""The exact reference itself, checked against an independent solver and published numbers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from conftest import RANDOM_SETS
from qcar_fast.exact import exact_states
from qcar_fast.model import state_matrix

RTOL, ATOL = 1e-10, 1e-12  # DOP853 tolerances


def dop853(row: np.ndarray, t_eval: np.ndarray) -> np.ndarray:
    ms, mu, k1, k2, b1, b2, h = row
    a = state_matrix(ms, mu, k1, k2, b1, b2)
    y0 = np.array([-h, 0.0, -h, b2 * h / mu])
    sol = solve_ivp(lambda t, y: a @ y, (0.0, t_eval[-1]), y0, method="DOP853", t_eval=t_eval, rtol=RTOL, atol=ATOL)
    assert sol.success
    return sol.y.T


@pytest.mark.parametrize("i", [0, 4, 9])
def test_matrix_exponential_agrees_with_dop853(i: int) -> None:
    row = RANDOM_SETS[i]
    dt, n = 1e-3, 2000
    exact = exact_states(*row, dt, n)
    ref = dop853(row, np.arange(n + 1) * dt)
    # DOP853's global error is a few hundred tolerance units here; RK4 at 1 ms is ~1e-6
    err = np.abs(exact - ref).max(axis=0) / np.abs(ref).max(axis=0)
    assert err.max() < 1e-8, err


def test_tire_damping_step_is_an_impulse() -> None:
    # Replace the ideal step by a ramp of duration eps, integrate through it with DOP853 in
    # absolute coordinates; the wheel velocity after the ramp tends to b2*h/mu as eps -> 0.
    ms, mu, k1, k2, b1, b2, h = 255.0, 40.0, 20000.0, 170000.0, 1400.0, 600.0, 0.1

    def velocity_after_ramp(eps: float) -> float:
        def f(t, x):
            w, dw = (h * t / eps, h / eps) if t < eps else (h, 0.0)
            f_s = k1 * (x[0] - x[2]) + b1 * (x[1] - x[3])
            f_t = k2 * (x[2] - w) + b2 * (x[3] - dw)
            return [x[1], -f_s / ms, x[3], (f_s - f_t) / mu]

        sol = solve_ivp(f, (0.0, eps), [0, 0, 0, 0], method="DOP853", rtol=1e-12, atol=1e-14)
        return sol.y[3, -1]

    jump = b2 * h / mu
    errors = [abs(velocity_after_ramp(eps) - jump) / jump for eps in (1e-4, 1e-5, 1e-6)]
    assert errors[-1] < 1e-3
    assert errors[0] > errors[1] > errors[2]  # converges as the ramp shortens


def test_matlab_bus_suspension_example() -> None:
    # MATLAB Control Tutorials, "Suspension: System Modeling / open-loop response" (bus):
    # M1 2500 kg, M2 320 kg, K1 80000 N/m, K2 500000 N/m, b1 350, b2 15020 N*s/m, 0.1 m step.
    # Published plot: suspension travel x1 - x2 dips to about -0.110 m near 0.05 s, then
    # peaks near +0.082 m around 0.59 s.
    row = np.array([2500.0, 320.0, 80000.0, 500000.0, 350.0, 15020.0, 0.1])
    dt, n = 1e-4, 10000
    states = exact_states(*row, dt, n)
    travel = states[:, 0] - states[:, 2]
    t = np.arange(n + 1) * dt
    i_min = travel.argmin()
    assert travel[i_min] == pytest.approx(-0.110, abs=0.0015)
    assert t[i_min] == pytest.approx(0.05, abs=0.005)
    late = t > 0.3
    i_max = np.flatnonzero(late)[travel[late].argmax()]
    assert travel[i_max] == pytest.approx(0.082, abs=0.0015)
    assert t[i_max] == pytest.approx(0.59, abs=0.02)
    # and DOP853 agrees with the exact samples on this stiff, heavily tire-damped case
    ref = dop853(row, t[:6001])
    np.testing.assert_allclose(states[:6001], ref, rtol=0, atol=1e-9)
