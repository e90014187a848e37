"""The step-matrix kernels: linear laws, each combination advanced by its own 4x4 step matrix.

For the linear, autonomous step response RK4 is exactly y <- R(A*dt) y with R RK4's polynomial,
and the exact solution is y <- exp(A*dt) y (``sweep_linear``): 16 multiply-adds a step instead
of four stages.  On a road the input enters through three more 4x2 matrices, one per stage time
(``sweep_linear_road``).  The working block and the metrics' accumulation are ``block.py``'s.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from qcar_fast import model
from qcar_fast.kernels.block import (
    BLOCK,
    CA,
    GAP,
    KA,
    KSA,
    KSB,
    N_WORK,
    NO_STOP_GAP,
    NO_WK,
    NUMBA_OPTS,
    RR,
    TB,
    TC,
    V1,
    V2,
    Y1,
    Y2,
    block_work,
    finish_block,
    init_block,
    record,
)

P0 = N_WORK  # sweep_linear: rows P0 .. P0 + 15 hold the lane's step matrix, row-major
N_WORK_LINEAR = N_WORK + 16
# sweep_linear_road: rows P0 .. P0 + 39 hold the lane's [R | G0 | G1 | G2], shape (4, 10) row-major
N_ROAD_COLS = 10  # 4 state columns, then (w, w') at t_k, t_k + dt/2, t_k + dt
N_WORK_LINEAR_ROAD = N_WORK + 4 * N_ROAD_COLS
state_matrix_into = njit(inline="always", **NUMBA_OPTS)(model.state_matrix_into)  # the step matrices' A


TAYLOR_TERMS = 18  # exp series terms after scaling: 0.5^19/19! ~ 2e-23, below float64 rounding
SCALED_NORM = 0.5  # scale A*dt by 2^-s until its 1-norm is at most this, then square s times


@njit(inline="always", **NUMBA_OPTS)
def matmul4(a, b, out):
    """out = a @ b for 4x4 arrays (out must not be a or b)."""
    for r in range(4):
        for c in range(4):
            acc = 0.0
            for m in range(4):
                acc += a[r, m] * b[m, c]
            out[r, c] = acc


@njit(**NUMBA_OPTS)
def step_matrix(ms, mu, k1, k2, b1, b2, dt, exact, scratch):
    """One combination's step matrix, written to scratch[0] (shape (4, 4)).

    exact False: RK4's amplification matrix R(Z) = I + Z(I + Z/2(I + Z/3(I + Z/4))), Z = A*dt,
    which advances y exactly as the four RK4 stages do.  exact True: exp(Z) by scaling and
    squaring a Taylor series of TAYLOR_TERMS terms (no truncation error in float64).

    scratch : ndarray, shape (3, 4, 4)
        Work space; scratch[0] is the result.
    """
    z = scratch[1]
    state_matrix_into(ms, mu, k1, k2, b1, b2, z)
    z[:, :] *= dt
    squarings = 0
    terms = 4
    if exact:
        norm = 0.0
        for c in range(4):
            col = abs(z[0, c]) + abs(z[1, c]) + abs(z[2, c]) + abs(z[3, c])
            norm = max(norm, col)
        while norm > SCALED_NORM:
            norm *= 0.5
            squarings += 1
        z[:, :] *= 0.5**squarings
        terms = TAYLOR_TERMS
    e = scratch[0]
    tmp = scratch[2]
    # Horner: e = I + Z/terms, then e = I + (Z/m) e for m = terms-1 .. 1
    for r in range(4):
        for c in range(4):
            e[r, c] = z[r, c] / terms + (1.0 if r == c else 0.0)
    for m in range(terms - 1, 0, -1):
        matmul4(z, e, tmp)
        for r in range(4):
            for c in range(4):
                e[r, c] = tmp[r, c] / m + (1.0 if r == c else 0.0)
    for _ in range(squarings):
        matmul4(e, e, tmp)
        e[:, :] = tmp


@njit(inline="always", **NUMBA_OPTS)
def advance_linear(work, jj, k):
    """Lane jj: state <- P @ state with the lane's step matrix (rows P0..), then record sample k."""
    y1 = work[Y1, jj]
    v1 = work[V1, jj]
    y2 = work[Y2, jj]
    v2 = work[V2, jj]
    n1 = work[P0, jj] * y1 + work[P0 + 1, jj] * v1 + work[P0 + 2, jj] * y2 + work[P0 + 3, jj] * v2
    n2 = work[P0 + 4, jj] * y1 + work[P0 + 5, jj] * v1 + work[P0 + 6, jj] * y2 + work[P0 + 7, jj] * v2
    n3 = work[P0 + 8, jj] * y1 + work[P0 + 9, jj] * v1 + work[P0 + 10, jj] * y2 + work[P0 + 11, jj] * v2
    n4 = work[P0 + 12, jj] * y1 + work[P0 + 13, jj] * v1 + work[P0 + 14, jj] * y2 + work[P0 + 15, jj] * v2
    work[Y1, jj] = n1
    work[V1, jj] = n2
    work[Y2, jj] = n3
    work[V2, jj] = n4
    acc = -work[KA, jj] * (n1 - n3) - work[CA, jj] * (n2 - n4)  # body acceleration x1''
    unload = work[TB, jj] * n3 + work[TC, jj] * n4
    dpow = work[CA, jj] * (n2 - n4) * (n2 - n4)  # D*s'/ms, D = b1*s'
    record(work, jj, k, n1, n1 - n3, n3, acc, unload, 0.0, 1.0, 0.0, True, False, False, NO_WK, dpow, 0.0, False)


@njit(parallel=True, **NUMBA_OPTS)
def sweep_linear(ms, mu, k1, k2, b1, b2, h, dt, exact, n_steps, settling_band, g, out):
    """Advance each combination by its own step matrix, y_k = P y_(k-1); metrics only.

    Step road and linear laws only (the engine checks).

    Parameters
    ----------
    exact : bool
        P = exp(A*dt) (no truncation error) if True, else RK4's R(A*dt) (``step_matrix``).
    ms, mu, k1, k2, b1, b2, h, dt, n_steps, settling_band, g, out
        As for ``sweep_kernel``'s entry point; float64 only.
    """
    for blk in prange(ms.size // BLOCK):
        base = blk * BLOCK
        work, o = block_work(N_WORK_LINEAR, ms.dtype)
        scratch = np.empty((3, 4, 4))
        init_block(work, o, base, ms, mu, k1, k2, b1, b2, h, settling_band, g)
        for j in range(BLOCK):  # the step matrix joins the working array: one allocation, no aliasing
            i = base + j
            jj = o + j
            work[RR, jj] = 1.0
            work[GAP, jj] = NO_STOP_GAP
            work[KSA, jj] = 0.0
            work[KSB, jj] = 0.0
            step_matrix(ms[i], mu[i], k1[i], k2[i], b1[i], b2[i], dt, exact, scratch)
            for e in range(16):
                work[P0 + e, jj] = scratch[0, e // 4, e % 4]
        for k in range(1, n_steps + 1):
            fk = float(k)
            for j in range(BLOCK):
                advance_linear(work, o + j, fk)
        finish_block(work, o, base, ms, mu, h, n_steps, g, out, True, False, False)


@njit(**NUMBA_OPTS)
def road_step_matrices(ms, mu, k1, k2, b1, b2, dt, scratch):
    """One combination's RK4 step in matrix form with a road input, written to scratch[:, :10]:
    y_(k+1) = R y_k + G0 u(t_k) + G1 u(t_k + dt/2) + G2 u(t_k + dt), u = (w, w'), columns
    [R | G0 | G1 | G2].  RK4 on x' = A x + B u is linear in (y, u0, u1, u2), so each column is one
    RK4 step of a unit vector (model.state_matrix's A; B puts k2/mu*w + b2/mu*w' on x2'').

    scratch : ndarray, shape (4, 10)
        Overwritten.
    """
    a = np.empty((4, 4))
    state_matrix_into(ms, mu, k1, k2, b1, b2, a)
    bw = k2 / mu  # x2'' gains k2/mu*w + b2/mu*w'
    bd = b2 / mu
    hdt = 0.5 * dt
    y = np.empty(4)
    st = np.empty(4)
    k = np.empty((4, 4))
    for col in range(N_ROAD_COLS):
        y[:] = 0.0
        u = np.zeros(6)  # (w, w') at the three stage times
        if col < 4:
            y[col] = 1.0
        else:
            u[col - 4] = 1.0
        for stage in range(4):  # 1. start, 2. and 3. midpoint, 4. end
            c = 0.0 if stage == 0 else (hdt if stage < 3 else dt)
            for r in range(4):
                st[r] = y[r] + (c * k[stage - 1, r] if stage > 0 else 0.0)
            iu = 0 if stage == 0 else (2 if stage < 3 else 4)
            for r in range(4):
                acc = 0.0
                for m in range(4):
                    acc += a[r, m] * st[m]
                k[stage, r] = acc
            k[stage, 3] += bw * u[iu] + bd * u[iu + 1]
        for r in range(4):
            scratch[r, col] = y[r] + dt / 6.0 * (k[0, r] + 2.0 * k[1, r] + 2.0 * k[2, r] + k[3, r])


@njit(inline="always", **NUMBA_OPTS)
def road_row(work, jj, q, y1, v1, y2, v2, w0, d0, w1, d1, w2, d2):
    """One row of [R | G0 | G1 | G2] (starting at row q of the working array) times (y, u0, u1, u2)."""
    return (
        work[q, jj] * y1 + work[q + 1, jj] * v1 + work[q + 2, jj] * y2 + work[q + 3, jj] * v2
        + work[q + 4, jj] * w0 + work[q + 5, jj] * d0 + work[q + 6, jj] * w1 + work[q + 7, jj] * d1
        + work[q + 8, jj] * w2 + work[q + 9, jj] * d2
    )  # fmt: skip


@njit(inline="always", **NUMBA_OPTS)
def advance_linear_road(work, jj, k, w0, d0, w1, d1, w2, d2):
    """Lane jj: state <- R state + G0 u0 + G1 u1 + G2 u2 (rows P0 ..), then record sample k with
    the road (w2, d2) at t_k."""
    y1 = work[Y1, jj]
    v1 = work[V1, jj]
    y2 = work[Y2, jj]
    v2 = work[V2, jj]
    n1 = road_row(work, jj, P0, y1, v1, y2, v2, w0, d0, w1, d1, w2, d2)
    n2 = road_row(work, jj, P0 + N_ROAD_COLS, y1, v1, y2, v2, w0, d0, w1, d1, w2, d2)
    n3 = road_row(work, jj, P0 + 2 * N_ROAD_COLS, y1, v1, y2, v2, w0, d0, w1, d1, w2, d2)
    n4 = road_row(work, jj, P0 + 3 * N_ROAD_COLS, y1, v1, y2, v2, w0, d0, w1, d1, w2, d2)
    work[Y1, jj] = n1
    work[V1, jj] = n2
    work[Y2, jj] = n3
    work[V2, jj] = n4
    acc = -work[KA, jj] * (n1 - n3) - work[CA, jj] * (n2 - n4)  # body acceleration x1''
    defl = n3 - w2  # tire deflection x2 - w
    unload = work[TB, jj] * defl + work[TC, jj] * (n4 - d2)  # (Fs - F)/mu, (L2)
    dpow = work[CA, jj] * (n2 - n4) * (n2 - n4)  # D*s'/ms, D = b1*s'
    record(work, jj, k, n1, n1 - n3, defl, acc, unload, 0.0, 1.0, 0.0, False, False, False, NO_WK, dpow, 0.0, False)


@njit(parallel=True, **NUMBA_OPTS)
def sweep_linear_road(ms, mu, k1, k2, b1, b2, h, rw, rv, dt, n_steps, settling_band, g, out):
    """Linear laws on a road given by stage tables: RK4 in matrix form, each combination's own
    [R | G0 | G1 | G2] (``road_step_matrices``); RK4's numbers up to rounding.  Metrics only.

    Parameters
    ----------
    rw, rv : ndarray, shape (2*n_steps + 1,)
        Road height [m] and rate [m/s] at t_j = j*dt/2 (``Road.stage_table``), float64.
    ms, mu, k1, k2, b1, b2, h, dt, n_steps, settling_band, g, out
        As for ``sweep_kernel``'s entry point (h: zeros, the frame's shift of a road); float64 only.
    """
    for blk in prange(ms.size // BLOCK):
        base = blk * BLOCK
        work, o = block_work(N_WORK_LINEAR_ROAD, ms.dtype)
        scratch = np.empty((4, N_ROAD_COLS))
        init_block(work, o, base, ms, mu, k1, k2, b1, b2, h, settling_band, g)
        for j in range(BLOCK):
            i = base + j
            jj = o + j
            work[RR, jj] = 1.0
            work[GAP, jj] = NO_STOP_GAP
            work[KSA, jj] = 0.0
            work[KSB, jj] = 0.0
            road_step_matrices(ms[i], mu[i], k1[i], k2[i], b1[i], b2[i], dt, scratch)
            for e in range(4 * N_ROAD_COLS):
                work[P0 + e, jj] = scratch[e // N_ROAD_COLS, e % N_ROAD_COLS]
        for k in range(n_steps):
            w0, d0 = rw[2 * k], rv[2 * k]
            w1, d1 = rw[2 * k + 1], rv[2 * k + 1]
            w2, d2 = rw[2 * k + 2], rv[2 * k + 2]
            fk = float(k + 1)
            for j in range(BLOCK):
                advance_linear_road(work, o + j, fk, w0, d0, w1, d1, w2, d2)
        finish_block(work, o, base, ms, mu, h, n_steps, g, out, False, False, False)
