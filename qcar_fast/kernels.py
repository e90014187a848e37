"""numba kernels: RK4 for the quarter car, with the metrics accumulated on the fly.

Kernels only: flat float64 arrays and scalars in, preallocated outputs overwritten in place;
no I/O, no validation (``model.py`` does that before a kernel is called) and no allocation
inside the time loop.  The equations are those of ``model.py`` in deviation coordinates
``y1 = x1 - h``, ``y2 = x2 - h`` (so y2 is the tire deflection x2 - w)::

    y1' = v1
    v1' = -(k1/ms)*(y1 - y2) - (b1/ms)*(v1 - v2)                          (body)
    y2' = v2
    v2' =  (k1/mu)*(y1 - y2) + (b1/mu)*(v1 - v2) - (k2/mu)*y2 - (b2/mu)*v2 (wheel)

The sweep kernel integrates BLOCK combinations side by side: the innermost loop runs over
the lanes of a block, inside the time loop, so that LLVM turns it into SIMD instructions.
The block's working set lives in one 2-D array ``work[row, lane]``: a single allocation
lets LLVM prove the rows do not alias, which separate arrays did not (measured: 1e8
combination-steps/s with separate arrays, 6e8-9e8 with one).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

# One place for numba options.  fastmath is limited to the flags that let LLVM turn the
# running max() into vector max and fuse multiply-adds; no reassociation, so each lane's
# arithmetic is evaluated in the order written and results do not depend on the block,
# chunk or thread count.  benchmarks/bench_kernels.py measures what it buys.
FASTMATH = {"nnan", "ninf", "nsz", "contract"}
NUMBA_OPTS = {"nogil": True, "cache": True, "fastmath": FASTMATH, "error_model": "numpy"}

BLOCK = 16  # combinations integrated side by side; 16 and 32 vectorise here, 8 did not

# Rows of the sweep kernel's working array.
Y1, V1, Y2, V2 = 0, 1, 2, 3  # state: body and wheel deviation [m], velocities [m/s]
KA, CA, KB, CB, TB, TC = 4, 5, 6, 7, 8, 9  # k1/ms, b1/ms, k1/mu, b1/mu, k2/mu, b2/mu
BAND = 10  # settling band half-width [m]
ACC_MAX, ACC_SQ, TRAVEL_MAX, DEFL_MAX, DEFL_MIN, DEFL_SQ = 11, 12, 13, 14, 15, 16
LOAD_MAX, Y1_MAX, LAST_OUT = 17, 18, 19
N_WORK = 20

# Rows of the sweep kernel's output, in this order.
OUT_ROWS = (
    "body_acc_peak",  # [m/s^2]
    "body_acc_rms",  # [m/s^2]
    "susp_travel_peak",  # [m]
    "tire_defl_peak",  # [m]
    "tire_defl_rms",  # [m]
    "tire_rebound_peak",  # [m]
    "tire_load_ratio_peak",  # [1]
    "body_overshoot",  # [1]
    "last_outside_step",  # k of the last sample outside the settling band, 0 if none
)
N_OUT = len(OUT_ROWS)


@njit(inline="always", **NUMBA_OPTS)
def accelerations(y1, v1, y2, v2, ka, ca, kb, cb, tb, tc):
    """Body and wheel accelerations [m/s^2] from the equations of motion (module docstring)."""
    s = y1 - y2  # suspension travel x1 - x2
    r = v1 - v2  # suspension velocity
    a1 = -ka * s - ca * r
    a2 = kb * s + cb * r - tb * y2 - tc * v2
    return a1, a2


@njit(inline="always", **NUMBA_OPTS)
def rk4_step(y1, v1, y2, v2, ka, ca, kb, cb, tb, tc, dt):
    """One classical RK4 step of length dt [s]; returns the new (y1, v1, y2, v2)."""
    hdt = 0.5 * dt
    # 1. slope at the start of the step
    a1_1, a2_1 = accelerations(y1, v1, y2, v2, ka, ca, kb, cb, tb, tc)
    # 2. slope at the midpoint, from stage 1
    y1_2 = y1 + hdt * v1
    v1_2 = v1 + hdt * a1_1
    y2_2 = y2 + hdt * v2
    v2_2 = v2 + hdt * a2_1
    a1_2, a2_2 = accelerations(y1_2, v1_2, y2_2, v2_2, ka, ca, kb, cb, tb, tc)
    # 3. slope at the midpoint, from stage 2
    y1_3 = y1 + hdt * v1_2
    v1_3 = v1 + hdt * a1_2
    y2_3 = y2 + hdt * v2_2
    v2_3 = v2 + hdt * a2_2
    a1_3, a2_3 = accelerations(y1_3, v1_3, y2_3, v2_3, ka, ca, kb, cb, tb, tc)
    # 4. slope at the end, from stage 3
    y1_4 = y1 + dt * v1_3
    v1_4 = v1 + dt * a1_3
    y2_4 = y2 + dt * v2_3
    v2_4 = v2 + dt * a2_3
    a1_4, a2_4 = accelerations(y1_4, v1_4, y2_4, v2_4, ka, ca, kb, cb, tb, tc)
    # weighted sum of the slopes, weights (1, 2, 2, 1)/6
    sdt = dt / 6.0
    return (
        y1 + sdt * (v1 + 2.0 * (v1_2 + v1_3) + v1_4),
        v1 + sdt * (a1_1 + 2.0 * (a1_2 + a1_3) + a1_4),
        y2 + sdt * (v2 + 2.0 * (v2_2 + v2_3) + v2_4),
        v2 + sdt * (a2_1 + 2.0 * (a2_2 + a2_3) + a2_4),
    )


@njit(inline="always", **NUMBA_OPTS)
def advance(work, j, k, dt):
    """One RK4 step for lane j of a sweep block, then the metrics at its end, t_k = k*dt.

    The lane's state and accumulators are read into scalars and written back once.  (Taking
    two steps per pass measured 10 % slower here; three or more stopped LLVM vectorising.)

    Parameters
    ----------
    work : ndarray, shape (N_WORK, BLOCK)
        The block's working array (rows named at the top of this module), updated in place.
    j : int
        Lane.
    k : float
        Sample number of the step's end point.
    dt : float
        Step [s].
    """
    y1 = work[Y1, j]
    v1 = work[V1, j]
    y2 = work[Y2, j]
    v2 = work[V2, j]
    ka = work[KA, j]
    ca = work[CA, j]
    kb = work[KB, j]
    cb = work[CB, j]
    tb = work[TB, j]
    tc = work[TC, j]
    band = work[BAND, j]
    acc_max = work[ACC_MAX, j]
    acc_sq = work[ACC_SQ, j]
    travel_max = work[TRAVEL_MAX, j]
    defl_max = work[DEFL_MAX, j]
    defl_min = work[DEFL_MIN, j]
    defl_sq = work[DEFL_SQ, j]
    load_max = work[LOAD_MAX, j]
    y1_max = work[Y1_MAX, j]
    last_out = work[LAST_OUT, j]
    y1, v1, y2, v2 = rk4_step(y1, v1, y2, v2, ka, ca, kb, cb, tb, tc, dt)
    acc, _ = accelerations(y1, v1, y2, v2, ka, ca, kb, cb, tb, tc)  # body x1''
    acc_max = max(acc_max, abs(acc))
    acc_sq += acc * acc
    travel_max = max(travel_max, abs(y1 - y2))  # |x1 - x2|
    defl_max = max(defl_max, y2)  # tire deflection x2 - w = y2
    defl_min = min(defl_min, y2)
    defl_sq += y2 * y2
    load_max = max(load_max, tb * y2 + tc * v2)  # dynamic tire unloading force / mu
    y1_max = max(y1_max, y1)
    last_out = k if abs(y1) > band else last_out  # last sample outside the settling band
    work[Y1, j] = y1
    work[V1, j] = v1
    work[Y2, j] = y2
    work[V2, j] = v2
    work[ACC_MAX, j] = acc_max
    work[ACC_SQ, j] = acc_sq
    work[TRAVEL_MAX, j] = travel_max
    work[DEFL_MAX, j] = defl_max
    work[DEFL_MIN, j] = defl_min
    work[DEFL_SQ, j] = defl_sq
    work[LOAD_MAX, j] = load_max
    work[Y1_MAX, j] = y1_max
    work[LAST_OUT, j] = last_out


@njit(parallel=True, **NUMBA_OPTS)
def sweep_rk4(ms, mu, k1, k2, b1, b2, h, dt, n_steps, settling_band, g, out):
    """RK4 over many combinations, a step input each, metrics only.

    Parameters
    ----------
    ms, mu, k1, k2, b1, b2, h : ndarray, shape (n,)
        Per combination: masses [kg], stiffnesses [N/m], dampings [N*s/m], step height [m].
        n must be a multiple of BLOCK (pad with copies).
    dt : float
        Step [s].
    n_steps : int
        Number of steps N; the metrics use the samples after each step, t_k = k*dt.
    settling_band : float
        Settling band as a fraction of h.
    g : float
        Gravity [m/s^2], for the static tire load.
    out : ndarray, shape (N_OUT, n)
        Overwritten in place, rows as in OUT_ROWS.
    """
    n_blocks = ms.size // BLOCK
    for blk in prange(n_blocks):
        base = blk * BLOCK
        work = np.zeros((N_WORK, BLOCK))
        for j in range(BLOCK):
            i = base + j
            # t = 0+: both masses at the old road level; b2 turns the step into an impulse
            work[Y1, j] = -h[i]
            work[Y2, j] = -h[i]
            work[V2, j] = b2[i] * h[i] / mu[i]
            work[KA, j] = k1[i] / ms[i]
            work[CA, j] = b1[i] / ms[i]
            work[KB, j] = k1[i] / mu[i]
            work[CB, j] = b1[i] / mu[i]
            work[TB, j] = k2[i] / mu[i]
            work[TC, j] = b2[i] / mu[i]
            work[BAND, j] = settling_band * h[i]
            work[DEFL_MAX, j] = -np.inf
            work[DEFL_MIN, j] = np.inf
            work[LOAD_MAX, j] = -np.inf
            work[Y1_MAX, j] = -np.inf
        for k in range(1, n_steps + 1):
            fk = float(k)
            for j in range(BLOCK):  # innermost: LLVM vectorises across the lanes
                advance(work, j, fk, dt)
        for j in range(BLOCK):
            i = base + j
            out[0, i] = work[ACC_MAX, j]
            out[1, i] = np.sqrt(work[ACC_SQ, j] / n_steps)
            out[2, i] = work[TRAVEL_MAX, j]
            out[3, i] = max(work[DEFL_MAX, j], -work[DEFL_MIN, j])
            out[4, i] = np.sqrt(work[DEFL_SQ, j] / n_steps)
            out[5, i] = work[DEFL_MAX, j]
            out[6, i] = work[LOAD_MAX, j] * mu[i] / ((ms[i] + mu[i]) * g)
            out[7, i] = work[Y1_MAX, j] / h[i]  # max(x1)/h - 1 = max(y1)/h
            out[8, i] = work[LAST_OUT, j]


@njit(**NUMBA_OPTS)
def trajectory_rk4(ms, mu, k1, k2, b1, b2, h, dt, n_steps, out):
    """RK4 for one combination, keeping the whole time history.

    Parameters
    ----------
    ms, mu, k1, k2, b1, b2, h : float
        As for ``sweep_rk4``.
    dt : float
        Step [s].
    n_steps : int
        Number of steps N.
    out : ndarray, shape (n_steps + 1, 4)
        Overwritten in place: row k is the state (y1, v1, y2, v2) at t = k*dt, row 0 at t = 0+.
    """
    ka = k1 / ms
    ca = b1 / ms
    kb = k1 / mu
    cb = b1 / mu
    tb = k2 / mu
    tc = b2 / mu
    y1 = -h
    v1 = 0.0
    y2 = -h
    v2 = b2 * h / mu
    out[0, 0] = y1
    out[0, 1] = v1
    out[0, 2] = y2
    out[0, 3] = v2
    for k in range(1, n_steps + 1):
        y1, v1, y2, v2 = rk4_step(y1, v1, y2, v2, ka, ca, kb, cb, tb, tc, dt)
        out[k, 0] = y1
        out[k, 1] = v1
        out[k, 2] = y2
        out[k, 3] = v2
