"""Slow, obvious versions of what the engine does, for cross-checks (after emg3d's
tests/alternatives.py).  Nothing here is shared with qcar_fast.kernels."""

from __future__ import annotations

import numpy as np


def rk4_absolute(ms, mu, k1, k2, b1, b2, h, dt, n_steps):
    """Classical RK4 on the paper's equations in absolute coordinates (x1, x1', x2, x2'),
    road w = h and w' = 0 for t > 0, wheel velocity b2*h/mu at t = 0+ (the step's impulse).

    Returns the states at t_k = k*dt, k = 0..n_steps, shape (n_steps + 1, 4).
    """
    w, dw = h, 0.0

    def f(x):
        x1, dx1, x2, dx2 = x
        f_susp = k1 * (x1 - x2) + b1 * (dx1 - dx2)
        f_tire = k2 * (x2 - w) + b2 * (dx2 - dw)
        return np.array([dx1, -f_susp / ms, dx2, (f_susp - f_tire) / mu])

    x = np.array([0.0, 0.0, 0.0, b2 * h / mu])
    out = np.empty((n_steps + 1, 4))
    out[0] = x
    for k in range(n_steps):
        s1 = f(x)
        s2 = f(x + 0.5 * dt * s1)
        s3 = f(x + 0.5 * dt * s2)
        s4 = f(x + dt * s3)
        x = x + dt / 6.0 * (s1 + 2.0 * s2 + 2.0 * s3 + s4)
        out[k + 1] = x
    return out


def to_deviation(states, h):
    """Absolute (x1, x1', x2, x2') to the engine's (y1, v1, y2, v2) = (x1 - h, x1', x2 - h, x2')."""
    y = states.copy()
    y[:, 0] -= h
    y[:, 2] -= h
    return y
