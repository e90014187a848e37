"""numba kernels for the CPU: RK4 for the quarter car, with the metrics accumulated on the fly.

The entry points: ``sweep_kernel`` (a sweep, BLOCK combinations side by side on the working
block of ``block.py``), its switch-located form (``located.py`` takes a step again at each
switch) and ``trajectory_kernel`` (one combination's time history, the same arithmetic).
``advance_rk4`` is the one RK4 step all of them take.

Frame.  The kernels integrate z = x - c, a frame shifted by a constant c per combination: for
the step road c = h, so that for t > 0 the road is at 0 in that frame and the system is
homogeneous (z1 = x1 - h, z2 = x2 - h is then the tire deflection itself, as in the paper's
model since the beginning); for every other road c = 0 and the road's height and rate come in
as tables at the RK4 stage times, ``road.Road.stage_table``: rows 2k, 2k + 1 and 2k + 2 serve
step k, the same arrays for every lane of a call (the engine groups combinations by road).

Force laws are compile-time constants: ``sweep_kernel(KernelFlags(contact, asym, stop, road, ...))``
returns the jitted entry point for that combination (cached on disk like every kernel), so a law that is
off costs nothing; with every flag off the arithmetic is, operation for operation, the paper's
linear kernel, whose results it reproduces bit for bit.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit, prange

from qcar_fast.kernel_flags import PAPER_LAWS, KernelFlags
from qcar_fast.kernels.block import (
    BLOCK,
    F_ISO,
    F_ROAD,
    F_STOP,
    F_TOPOUT,
    N_WORK,
    N_WORK_LOCATED,
    NO_WK,
    NUMBA_OPTS,
    SWITCHED,
    V1,
    V2,
    Y1,
    Y2,
    B,
    block_work,
    finish_block,
    init_block,
    init_laws,
    lane_params,
    law_flags_of,
    mode_code,
    record,
    slopes,
    stage_table,
)
from qcar_fast.kernels.located import locate_block, locate_step, located_road


@njit(inline="always", **NUMBA_OPTS)
def advance_rk4(
    work, jj, k, rt, dt, hdt, sdt, one, zero, flags, wq, cv, with_record, with_step, with_located=False, src=0, dst=0
):
    """Lane jj: record sample k (when with_record) from the first RK4 stage, then take the step
    (when with_step).  The state is read from rows src + (Y1, V1, Y2, V2) and written to rows
    dst + (...) (constants: 0 and 0 but in the located kernels).  With ``with_located``
    (compile-time, like the other two) the step marks in row SWITCHED whether any of its stages or
    its end lies on another side of a switch than its start: ``locate_step`` then takes it again.

    Parameters
    ----------
    work : ndarray, shape (N_WORK, stride)
        The block's working array (rows named at the top of this module), updated in place.
    k : float
        Sample number of the state the step starts from, t_k = k*dt.
    rt : tuple of float
        (w1, d1, w2, d2, w4, d4): road height [m] and rate [m/s] (shifted frame) at t_k,
        t_k + dt/2 and t_k + dt.
    flags : tuple of bool
        The laws' flags (contact, asym, stop, road, iso, curve, semi, cubic, topout) of
        ``KernelFlags``: compile-time constants, like with_record and with_step.
    wq : tuple of float
        The Wk filter's coefficients (``N_WK`` of them), used when iso.
    cv : ndarray
        The measured damper curve in hinge form (``laws.curve_lane``), used when curve.
    """
    stop, road, iso, topout = flags[F_STOP], flags[F_ROAD], flags[F_ISO], flags[F_TOPOUT]
    w1, d1, w2, d2, w4, d4 = rt
    z1 = work[Y1 + src, jj]
    v1 = work[V1 + src, jj]
    z2 = work[Y2 + src, jj]
    v2 = work[V2 + src, jj]
    p, q = lane_params(work, jj)
    # 1. slope at the start of the step: the accelerations at sample k
    a1_1, a2_1, unload, defl, comp, dmp, ext = slopes(z1, v1, z2, v2, w1, d1, p, q, cv, zero, flags)
    if with_record:
        record(work, jj, k, z1, z1 - z2, defl, a1_1, unload, comp, one, zero, not road, stop, iso, wq,
               dmp * (v1 - v2), ext, topout)  # fmt: skip
    if not with_step:
        return
    # 2. slope at the midpoint, from stage 1
    z1_2 = z1 + hdt * v1
    v1_2 = v1 + hdt * a1_1
    z2_2 = z2 + hdt * v2
    v2_2 = v2 + hdt * a2_1
    a1_2, a2_2, _, _, _, _, _ = slopes(z1_2, v1_2, z2_2, v2_2, w2, d2, p, q, cv, zero, flags)
    # 3. slope at the midpoint, from stage 2
    z1_3 = z1 + hdt * v1_2
    v1_3 = v1 + hdt * a1_2
    z2_3 = z2 + hdt * v2_2
    v2_3 = v2 + hdt * a2_2
    a1_3, a2_3, _, _, _, _, _ = slopes(z1_3, v1_3, z2_3, v2_3, w2, d2, p, q, cv, zero, flags)
    # 4. slope at the end, from stage 3
    z1_4 = z1 + dt * v1_3
    v1_4 = v1 + dt * a1_3
    z2_4 = z2 + dt * v2_3
    v2_4 = v2 + dt * a2_3
    a1_4, a2_4, _, _, _, _, _ = slopes(z1_4, v1_4, z2_4, v2_4, w4, d4, p, q, cv, zero, flags)
    # weighted sum of the slopes, weights (1, 2, 2, 1)/6
    m_z1 = v1_2 + v1_3
    m_v1 = a1_2 + a1_3
    m_z2 = v2_2 + v2_3
    m_v2 = a2_2 + a2_3
    n_z1 = z1 + sdt * (v1 + (m_z1 + m_z1) + v1_4)
    n_v1 = v1 + sdt * (a1_1 + (m_v1 + m_v1) + a1_4)
    n_z2 = z2 + sdt * (v2 + (m_z2 + m_z2) + v2_4)
    n_v2 = v2 + sdt * (a2_1 + (m_v2 + m_v2) + a2_4)
    work[Y1 + dst, jj] = n_z1
    work[V1 + dst, jj] = n_v1
    work[Y2 + dst, jj] = n_z2
    work[V2 + dst, jj] = n_v2
    if with_located:  # which side of each switch: stages 1-4 and the end (branch-free, vectorised)
        c1 = mode_code(z1, v1, z2, v2, w1, d1, p, q, cv, one, zero, flags)
        c2 = mode_code(z1_2, v1_2, z2_2, v2_2, w2, d2, p, q, cv, one, zero, flags)
        c3 = mode_code(z1_3, v1_3, z2_3, v2_3, w2, d2, p, q, cv, one, zero, flags)
        c4 = mode_code(z1_4, v1_4, z2_4, v2_4, w4, d4, p, q, cv, one, zero, flags)
        c5 = mode_code(n_z1, n_v1, n_z2, n_v2, w4, d4, p, q, cv, one, zero, flags)
        work[SWITCHED, jj] = abs(c2 - c1) + abs(c3 - c1) + abs(c4 - c1) + abs(c5 - c1)


def sweep_kernel(flags: KernelFlags = PAPER_LAWS):
    """The RK4 sweep entry point for one combination of force laws, compiled on first use.

    Parameters
    ----------
    flags : KernelFlags
        contact, asym, stop, road: tire that can leave the ground (L3), damper with rebound
        ratio != 1 (L4), bump stop (L5), a road given by stage tables instead of the step; iso:
        also the ISO 2631-1 weighted metrics (the Wk filter on the body acceleration); located:
        switch-located RK4 (``locate_block``), every step in which some lane crosses a switch of
        its laws taken again for that lane, split at the crossing, float64 only (False is the
        plain RK4 kernel, its arithmetic unchanged); damper, cubic, topout: a measured curve or
        a semi-active damper, the bump stop's cubic term, the top-out stop.

    Returns
    -------
    sweep : numba dispatcher
        ``sweep(ms, mu, k1, k2, b1, b2, h, law, rw, rv, cv, wk, dt, hdt, sdt, n_steps,
        settling_band, g, out)``:

        ms, mu, k1, k2, b1, b2 : ndarray, shape (n,)
            Per combination: masses [kg], stiffnesses [N/m], dampings [N*s/m]; float64 or
            float32 (the arithmetic follows).  n must be a multiple of BLOCK.
        h : ndarray, shape (n,)
            Step height [m] (the frame's shift c); zeros for a road given by tables.
        law : ndarray, shape (N_LAW, n)
            The law axes in ``LAW_COLUMNS`` order, of the same dtype.
        rw, rv : ndarray, shape (2*n_steps + 1,)
            Road height [m] and rate [m/s] at t_j = j*dt/2 (``Road.stage_table``); any length-1
            arrays for the step road.
        cv : ndarray
            With a measured damper curve, its hinge form (``laws.curve_lane``); any length-2
            array otherwise.
        wk : ndarray, shape (N_WK,)
            With iso: the Wk sections' (b0, b1, b2, a1, a2) x 4 for this dt, then
            exp(-dt/tau) and 1 - exp(-dt/tau); any length-N_WK array otherwise.
        dt, hdt, sdt : float
            Step [s], dt/2 and dt/6, of the inputs' type.
        n_steps : int
            Number of steps N >= 1; the metrics use the samples after each step, t_k = k*dt.
        settling_band : float
            Settling band as a fraction of h.
        g : float
            Gravity [m/s^2], for the static tire load.
        out : ndarray, shape (N_OUT, n), float64
            Overwritten in place, rows as in metrics.KERNEL_ROWS.
    """
    return _sweep_kernel(KernelFlags(*flags).canonical())


@functools.cache
def _sweep_kernel(flags: KernelFlags):
    """``sweep_kernel``'s entry point, one per combination of flags however they were passed
    (one dispatcher, so a process loads each kernel from numba's cache once).

    The named flags are unpacked here into plain booleans, the closure's compile-time constants;
    the stage functions get the laws' as the tuple ``law_flags`` (``law_flags_of``)."""
    if flags.located:
        return _located_sweep(flags)
    contact, road, iso = flags.contact, flags.road, flags.iso
    law_flags = law_flags_of(flags)

    @njit(parallel=True, **NUMBA_OPTS)
    def sweep(ms, mu, k1, k2, b1, b2, h, law, rw, rv, cv, wk, dt, hdt, sdt, n_steps, settling_band, g, out):
        zero = hdt - hdt
        one = dt / dt
        wq = (wk[0], wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7], wk[8], wk[9], wk[10],
              wk[11], wk[12], wk[13], wk[14], wk[15], wk[16], wk[17], wk[18], wk[19], wk[20], wk[21])  # fmt: skip
        for blk in prange(ms.size // BLOCK):
            base = blk * BLOCK
            work, o = block_work(N_WORK, ms.dtype)
            init_block(work, o, base, ms, mu, k1, k2, b1, b2, h, settling_band, g)
            init_laws(work, o, base, ms, mu, law)
            rt = stage_table(rw, rv, 0, zero, road)
            for j in range(BLOCK):  # step 1 starts at t = 0+, which is not a sample
                advance_rk4(work, o + j, 0.0, rt, dt, hdt, sdt, one, zero, law_flags, wq, cv, False, True)
            for k in range(1, n_steps):
                fk = float(k)
                rt = stage_table(rw, rv, k, zero, road)
                for j in range(BLOCK):  # innermost: LLVM vectorises across the lanes
                    advance_rk4(work, o + j, fk, rt, dt, hdt, sdt, one, zero, law_flags, wq, cv, True, True)
            w1 = d1 = zero
            if road:
                w1, d1 = rw[2 * n_steps], rv[2 * n_steps]
            rt = (w1, d1, w1, d1, w1, d1)
            for j in range(BLOCK):  # the last sample: record only
                advance_rk4(work, o + j, float(n_steps), rt, dt, hdt, sdt, one, zero, law_flags, wq, cv, True, False)
            finish_block(work, o, base, ms, mu, h, n_steps, g, out, not road, contact, iso)

    return sweep


@njit(inline="always", **NUMBA_OPTS)
def located_block_step(
    work, o, k, rw, rv, cv, dt, hdt, sdt, one, zero, law_flags, wq, with_record, src, dst, n_steps, ib, nb
):
    """Step k of a block in the located kernel: every lane's RK4 step from rows src to rows dst
    (vectorised), recording sample k when with_record, then the lanes that switched again, or
    every lane where a road breakpoint falls inside the step (breakpoint row ib of nb, see
    ``located_road``); returns the next breakpoint row.  ``law_flags`` as for ``advance_rk4``."""
    rt = stage_table(rw, rv, k, zero, law_flags[F_ROAD])
    fk = float(k)
    for j in range(BLOCK):  # innermost: LLVM vectorises across the lanes
        advance_rk4(work, o + j, fk, rt, dt, hdt, sdt, one, zero, law_flags, wq, cv, with_record, True, True, src, dst)
    rl, nxt = located_road(rw, rv, k, n_steps, ib, nb, zero, law_flags[F_ROAD])
    # the few lanes that switched, or every lane where the road's w' or w'' jumps inside the step
    locate_block(work, o, rl, dt, law_flags, cv, src, dst, nxt != ib)
    return nxt


def _located_sweep(flags: KernelFlags):
    """``sweep_kernel(..., located=True)``: the same entry point, switch-located (float64).

    The two state copies alternate (A: rows Y1 .. V2, B: rows B ..): step 0 and every even step
    read A and write B, odd steps read B and write A, so the loop runs two steps at a time, each
    with its rows as constants (LLVM then proves they do not overlap and vectorises, as in the
    plain kernel)."""
    contact, road, iso = flags.contact, flags.road, flags.iso
    law_flags = law_flags_of(flags)

    @njit(parallel=True, **NUMBA_OPTS)
    def sweep(ms, mu, k1, k2, b1, b2, h, law, rw, rv, cv, wk, dt, hdt, sdt, n_steps, settling_band, g, out):
        zero = hdt - hdt
        one = dt / dt
        wq = (wk[0], wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7], wk[8], wk[9], wk[10],
              wk[11], wk[12], wk[13], wk[14], wk[15], wk[16], wk[17], wk[18], wk[19], wk[20], wk[21])  # fmt: skip
        nb = (rw.size - (2 * n_steps + 1)) // 6 if road else 0  # rows of the breakpoint section
        for blk in prange(ms.size // BLOCK):
            base = blk * BLOCK
            work, o = block_work(N_WORK_LOCATED, ms.dtype)
            init_block(work, o, base, ms, mu, k1, k2, b1, b2, h, settling_band, g)
            init_laws(work, o, base, ms, mu, law)
            # step 0 (from t = 0+, not a sample) A -> B; then odd steps B -> A, even steps A -> B
            ib = located_block_step(work, o, 0, rw, rv, cv, dt, hdt, sdt, one, zero, law_flags, wq, False, 0, B,
                                    n_steps, 0, nb)  # fmt: skip
            k = 1
            while k + 1 < n_steps:
                ib = located_block_step(work, o, k, rw, rv, cv, dt, hdt, sdt, one, zero, law_flags, wq, True, B, 0,
                                        n_steps, ib, nb)  # fmt: skip
                ib = located_block_step(work, o, k + 1, rw, rv, cv, dt, hdt, sdt, one, zero, law_flags, wq, True, 0,
                                        B, n_steps, ib, nb)  # fmt: skip
                k += 2
            if k < n_steps:
                ib = located_block_step(work, o, k, rw, rv, cv, dt, hdt, sdt, one, zero, law_flags, wq, True, B, 0,
                                        n_steps, ib, nb)  # fmt: skip
            w1 = d1 = zero
            if road:
                w1, d1 = rw[2 * n_steps], rv[2 * n_steps]
            rt = (w1, d1, w1, d1, w1, d1)
            fn = float(n_steps)
            if n_steps % 2 == 0:  # the last sample, in A (n even) or B: record only
                for j in range(BLOCK):
                    advance_rk4(work, o + j, fn, rt, dt, hdt, sdt, one, zero, law_flags, wq, cv, True, False, False,
                                0, 0)  # fmt: skip
            else:
                for j in range(BLOCK):
                    advance_rk4(work, o + j, fn, rt, dt, hdt, sdt, one, zero, law_flags, wq, cv, True, False, False,
                                B, B)  # fmt: skip
            finish_block(work, o, base, ms, mu, h, n_steps, g, out, not road, contact, iso)

    return sweep


TRAJECTORY_COLUMNS = ("z1", "v1", "z2", "v2", "body_acc", "unload", "tire_defl", "stop_compression", "damper_per_ms",
                      "topout_extension")  # fmt: skip


@functools.cache
def trajectory_kernel(flags: KernelFlags = PAPER_LAWS):
    """RK4 for one combination (float64), keeping the whole time history; laws (and ``located``)
    as for ``sweep_kernel``, the same arithmetic (``flags.iso`` is ignored: no metrics here).

    Returns
    -------
    trajectory : numba dispatcher
        ``trajectory(params, rw, rv, cv, dt, n_steps, g, out)`` with ``params`` the combination's
        (ms, mu, k1, k2, b1, b2, h, then the law axes in LAW_COLUMNS order), shape (7 + N_LAW,),
        road tables and damper curve as for ``sweep_kernel``, and ``out`` of shape
        (n_steps + 1, len(TRAJECTORY_COLUMNS)), overwritten: row k at t = k*dt (row 0 at t = 0+),
        columns as in TRAJECTORY_COLUMNS (shifted frame; damper_per_ms is D/ms [m/s^2]).
    """
    flags = KernelFlags(*flags).canonical()
    road, located = flags.road, flags.located
    law_flags = law_flags_of(flags._replace(iso=False))
    n_rows = N_WORK_LOCATED if located else N_WORK

    @njit(**NUMBA_OPTS)
    def trajectory(params, rw, rv, cv, dt, n_steps, g, out):
        lanes = np.empty((params.size, BLOCK))  # the combination in every lane of one block
        for q in range(params.size):
            lanes[q, :] = params[q]
        work, o = block_work(n_rows, lanes.dtype)
        init_block(work, o, 0, lanes[0], lanes[1], lanes[2], lanes[3], lanes[4], lanes[5], lanes[6], 0.0, g)
        init_laws(work, o, 0, lanes[0], lanes[1], lanes[7:])
        hdt = 0.5 * dt
        sdt = dt / 6.0
        nb = (rw.size - (2 * n_steps + 1)) // 6 if road else 0  # rows of the breakpoint section
        ib = 0
        for k in range(n_steps + 1):
            w1 = d1 = w2 = d2 = w4 = d4 = 0.0
            if road:
                w1, d1 = rw[2 * k], rv[2 * k]
                if k < n_steps:
                    w2, d2, w4, d4 = rw[2 * k + 1], rv[2 * k + 1], rw[2 * k + 2], rv[2 * k + 2]
            rt = (w1, d1, w2, d2, w4, d4)
            z1 = work[Y1, o]
            v1 = work[V1, o]
            z2 = work[Y2, o]
            v2 = work[V2, o]
            p, q = lane_params(work, o)
            a1, _, unload, defl, comp, dmp, ext = slopes(z1, v1, z2, v2, w1, d1, p, q, cv, 0.0, law_flags)
            out[k, 0] = z1
            out[k, 1] = v1
            out[k, 2] = z2
            out[k, 3] = v2
            out[k, 4] = a1
            out[k, 5] = unload
            out[k, 6] = defl
            out[k, 7] = comp
            out[k, 8] = dmp
            out[k, 9] = ext
            if k < n_steps:
                advance_rk4(work, o, float(k), rt, dt, hdt, sdt, 1.0, 0.0, law_flags, NO_WK, cv, False, True, located)
                if located:
                    rl, nxt = located_road(rw, rv, k, n_steps, ib, nb, 0.0, road)
                    if work[SWITCHED, o] > 0.0 or nxt != ib:
                        for c in range(4):  # the step's start state, for locate_step (one lane: no alternation)
                            work[B + c, o] = out[k, c]
                        locate_step(work, o, rl, dt, law_flags, cv, B, 0)
                    ib = nxt

    return trajectory
