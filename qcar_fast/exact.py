"""Exact references: the step response sampled through the matrix exponential, and the metrics
computed from samples by plain numpy.

For t > 0 a step input leaves ``y' = A y`` homogeneous (``model.py``), so
``y(t_k) = expm(A*dt)^k y(0+)`` is exact up to rounding, whatever dt is.  This module is slow,
obvious and independent of ``kernels/``: the tests and benchmarks measure the engine against
it.  scipy is imported when first used, so the grid engine starts without it.
"""

from __future__ import annotations

import numpy as np

from qcar_fast import metrics
from qcar_fast.model import G, initial_state, state_matrix


def transition_matrix(ms: float, mu: float, k1: float, k2: float, b1: float, b2: float, dt: float) -> np.ndarray:
    """expm(A*dt), shape (4, 4): advances the state (y1, v1, y2, v2) by dt [s] exactly."""
    from scipy.linalg import expm

    return expm(state_matrix(ms, mu, k1, k2, b1, b2) * dt)


def exact_states(
    ms: float,
    mu: float,
    k1: float,
    k2: float,
    b1: float,
    b2: float,
    step_height: float,
    dt: float,
    n_steps: int,
) -> np.ndarray:
    """States at t_k = k*dt, k = 0..n_steps (row 0 is t = 0+).

    Returns
    -------
    states : ndarray, shape (n_steps + 1, 4)
        Columns y1 = x1 - h [m], v1 [m/s], y2 = x2 - w [m], v2 [m/s].
    """
    phi = transition_matrix(ms, mu, k1, k2, b1, b2, dt)
    states = np.empty((n_steps + 1, 4))
    states[0] = initial_state(mu, b2, step_height)
    for k in range(n_steps):
        states[k + 1] = phi @ states[k]
    return states


def metrics_from_states(
    states: np.ndarray,
    ms: float,
    mu: float,
    k1: float,
    k2: float,
    b1: float,
    b2: float,
    step_height: float,
    dt: float,
) -> dict[str, float]:
    """Every metric of ``metrics.METRICS`` from sampled states of the step response, by the
    definitions of ``metrics.from_samples`` (linear laws: glued tire, no stop).

    Parameters
    ----------
    states : ndarray, shape (n_steps + 1, 4)
        As returned by ``exact_states``; row 0 (t = 0+) is not a sample.
    """
    y1, v1, y2, v2 = states[1:].T
    acc = (-k1 * (y1 - y2) - b1 * (v1 - v2)) / ms  # x1'' from the equation of motion
    ratio = (k2 * y2 + b2 * v2) / ((ms + mu) * G)  # (Fs - F)/Fs, w' = 0 for t > 0
    samples = {"body_acc": acc, "susp_travel": y1 - y2, "tire_defl": y2, "load_ratio": ratio, "x1": y1 + step_height}
    samples["damper_power"] = b1 * (v1 - v2) ** 2  # D*s' with D = b1*s'
    return metrics.from_samples(samples, dt, step_height)


def exact_metrics(
    ms: float,
    mu: float,
    k1: float,
    k2: float,
    b1: float,
    b2: float,
    step_height: float,
    dt: float,
    n_steps: int,
) -> dict[str, float]:
    """The metrics of one combination from the exact samples."""
    states = exact_states(ms, mu, k1, k2, b1, b2, step_height, dt, n_steps)
    return metrics_from_states(states, ms, mu, k1, k2, b1, b2, step_height, dt)
