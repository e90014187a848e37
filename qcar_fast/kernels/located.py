"""Switch-located RK4: a step in which a lane crosses a switch of its force laws (the tire
leaving the ground, the damper's rebound, a stop, a semi-active damper's clip, a curve's knot)
or a road breakpoint is taken again, split at each crossing, so RK4 keeps its order across them.

Between switches the right-hand side is smooth (``laws.mode_slopes``, each switch frozen in its
mode); a crossing is located on the sub-step's cubic Hermite interpolant by Illinois iterations
(``locate_crossing``).  ``cpu.py``'s located entry point calls ``locate_block`` after each
vectorised step for the lanes that switched (row SWITCHED of the block, ``block.py``).
"""

from __future__ import annotations

from numba import njit

from qcar_fast.kernels.block import (
    AIR,
    BLOCK,
    F_ASYM,
    F_CONTACT,
    F_CUBIC,
    F_CURVE,
    F_ROAD,
    F_SEMI,
    F_STOP,
    F_TOPOUT,
    N_SWITCHES,
    NUMBA_OPTS,
    ON_STOP,
    ON_TOP,
    SWITCHED,
    V1,
    V2,
    Y1,
    Y2,
    curve_segment,
    lane_params,
    lane_switches,
    mode_slopes,
    stage_table,
)

MAX_SPLITS = 8  # sub-steps one located step may take (each ends at a switch); the last runs to the step's end
ROOT_ITERATIONS = 60  # Illinois iterations bound for one switch instant (converges in ~10)
ROOT_TOL = 1e-14  # switch instant located to this fraction of the sub-step


@njit(forceinline=True, **NUMBA_OPTS)
def road_at(u, rl, dt, right):
    """Road height [m] and rate [m/s] at t_k + u*dt for the located kernels: ``road_inside`` on
    the step's stage table, or, where a road breakpoint falls inside the step (its fraction
    rl[6] < 1), on the piece before it (``right`` False) or after it, each the quintic Hermite
    interpolant of its own three points: (w1, d1), (wa, da) at its middle and its end's
    one-sided (wl, dl); (wr, dr), (wc, dc) and (w4, d4).  ``rl`` is (w1, d1, w2, d2, w4, d4,
    theta, wa, da, wl, dl, wr, dr, wc, dc) (``located_road``)."""
    th = rl[6]
    if th >= 1.0:
        return road_inside(u, (rl[0], rl[1], rl[2], rl[3], rl[4], rl[5]), dt)
    if not right:
        return road_inside(u / th, (rl[0], rl[1], rl[7], rl[8], rl[9], rl[10]), th * dt)
    return road_inside((u - th) / (1.0 - th), (rl[11], rl[12], rl[13], rl[14], rl[4], rl[5]), (1.0 - th) * dt)


@njit(forceinline=True, **NUMBA_OPTS)
def located_road(rw, rv, k, n_steps, ib, nb, zero, road):
    """The step's located road tuple (``road_at``) and the index of the next breakpoint row:
    the stage table at step k and, if breakpoint row ib of the tables' breakpoint section
    (``road.Road.located_tables``: after the 2*n_steps + 1 stage points, rows of six, step
    number, fraction theta, then the values at theta/2, theta (left), theta (right) and
    (1 + theta)/2) is this step's, its values; theta = 2 (none) otherwise."""
    w1, d1, w2, d2, w4, d4 = stage_table(rw, rv, k, zero, road)
    if road and ib < nb:
        j = 2 * n_steps + 1 + 6 * ib
        if rw[j] == k:
            rl = (w1, d1, w2, d2, w4, d4, rw[j + 1], rw[j + 2], rv[j + 2], rw[j + 3], rv[j + 3], rw[j + 4],
                  rv[j + 4], rw[j + 5], rv[j + 5])  # fmt: skip
            return rl, ib + 1
    two = zero + 2.0
    return (w1, d1, w2, d2, w4, d4, two, zero, zero, zero, zero, zero, zero, zero, zero), ib


@njit(forceinline=True, **NUMBA_OPTS)
def road_inside(u, rt, dt):
    """Road height [m] and rate [m/s] at t_k + u*dt inside a step, 0 <= u <= 1: the quintic
    Hermite interpolant of the step's three stage-table points (heights and rates at u = 0,
    1/2, 1; ``rt`` = (w1, d1, w2, d2, w4, d4)), by confluent divided differences.  Exact for a
    polynomial road of degree <= 5, error O(dt^6) on a smooth one (a breakpoint inside the
    step is not resolved)."""
    w1, d1, w2, d2, w4, d4 = rt
    p1 = d1 * dt  # dw/du at the nodes
    p2 = d2 * dt
    p4 = d4 * dt
    f01 = (w2 - w1) * 2.0
    f12 = (w4 - w2) * 2.0
    f001 = (f01 - p1) * 2.0
    f011 = (p2 - f01) * 2.0
    f112 = (f12 - p2) * 2.0
    f122 = (p4 - f12) * 2.0
    f0011 = (f011 - f001) * 2.0
    f0112 = f112 - f011
    f1122 = (f122 - f112) * 2.0
    c4 = f0112 - f0011
    c5 = (f1122 - f0112) - c4
    e = u - 0.5
    q3 = c4 + (u - 1.0) * c5  # p(u) = w1 + u*(p1 + u*(f001 + e*(f0011 + e*q3)))
    q2 = f0011 + e * q3
    dq2 = q3 + e * c5
    q1 = f001 + e * q2
    dq1 = q2 + e * dq2
    q0 = p1 + u * q1
    dq0 = q1 + u * dq1
    return w1 + u * q0, (q0 + u * dq0) / dt


@njit(forceinline=True, **NUMBA_OPTS)
def frozen_slopes(z1, v1, z2, v2, w, d, p, q, cv, mode, flags):
    """``laws.mode_slopes``: the accelerations with every switch frozen in ``mode``
    (air, reb, on, top, pa, pb, seg), for the lane values p, q and the law flags of ``slopes``."""
    road, curve, semi, cubic = flags[F_ROAD], flags[F_CURVE], flags[F_SEMI], flags[F_CUBIC]
    ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm = p
    return mode_slopes(z1, v1, z2, v2, w, d, ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm, q, cv, mode, road,
                       curve, semi, cubic)  # fmt: skip


@njit(forceinline=True, **NUMBA_OPTS)
def frozen_rk4(z1, v1, z2, v2, ta, h, p, q, cv, rt, dt, mode, flags):
    """One RK4 step of length h [s] from t_k + ta with every switch frozen in ``mode``
    (``frozen_slopes``); returns the new state and the slopes (x1'', x2'') at the start."""
    road = flags[F_ROAD]
    wa = da = wm = dm = we = de = 0.0
    if road:
        right = ta + 0.5 * h > rt[6] * dt  # the piece of a step split at a road breakpoint
        wa, da = road_at(ta / dt, rt, dt, right)
        wm, dm = road_at((ta + 0.5 * h) / dt, rt, dt, right)
        we, de = road_at((ta + h) / dt, rt, dt, right)
    hh = 0.5 * h
    # 1. slope at the start
    a1_1, a2_1 = frozen_slopes(z1, v1, z2, v2, wa, da, p, q, cv, mode, flags)
    # 2. midpoint, from stage 1
    z1_2, v1_2, z2_2, v2_2 = z1 + hh * v1, v1 + hh * a1_1, z2 + hh * v2, v2 + hh * a2_1
    a1_2, a2_2 = frozen_slopes(z1_2, v1_2, z2_2, v2_2, wm, dm, p, q, cv, mode, flags)
    # 3. midpoint, from stage 2
    z1_3, v1_3, z2_3, v2_3 = z1 + hh * v1_2, v1 + hh * a1_2, z2 + hh * v2_2, v2 + hh * a2_2
    a1_3, a2_3 = frozen_slopes(z1_3, v1_3, z2_3, v2_3, wm, dm, p, q, cv, mode, flags)
    # 4. end, from stage 3
    z1_4, v1_4, z2_4, v2_4 = z1 + h * v1_3, v1 + h * a1_3, z2 + h * v2_3, v2 + h * a2_3
    a1_4, a2_4 = frozen_slopes(z1_4, v1_4, z2_4, v2_4, we, de, p, q, cv, mode, flags)
    sh = h / 6.0
    return (
        z1 + sh * (v1 + 2.0 * (v1_2 + v1_3) + v1_4),
        v1 + sh * (a1_1 + 2.0 * (a1_2 + a1_3) + a1_4),
        z2 + sh * (v2 + 2.0 * (v2_2 + v2_3) + v2_4),
        v2 + sh * (a2_1 + 2.0 * (a2_2 + a2_3) + a2_4),
        a1_1,
        a2_1,
    )


@njit(forceinline=True, **NUMBA_OPTS)
def switches(z1, v1, z2, v2, w, d, p, q, cv, seg, road):
    """``laws.lane_switches`` for the lane values p, q: the N_SWITCHES switching functions."""
    return lane_switches(z1, v1, z2, v2, w, d, p[4], p[5], p[7], p[10], q, cv, seg, road)


@njit(forceinline=True, **NUMBA_OPTS)
def switch_on_hermite(th, which, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road):
    """sign * the switching function ``which`` (``laws.lane_switches``' order) at the fraction th
    of a sub-step [ta, ta + h], on the cubic Hermite interpolant of its end states y0, y1 and
    their slopes f0, f1 (each (z1, v1, z2, v2) and (v1, a1, v2, a2))."""
    t2 = th * th
    t3 = t2 * th
    h00 = 2.0 * t3 - 3.0 * t2 + 1.0
    h10 = (t3 - 2.0 * t2 + th) * h
    h01 = -2.0 * t3 + 3.0 * t2
    h11 = (t3 - t2) * h
    z1 = h00 * y0[0] + h10 * f0[0] + h01 * y1[0] + h11 * f1[0]
    v1 = h00 * y0[1] + h10 * f0[1] + h01 * y1[1] + h11 * f1[1]
    z2 = h00 * y0[2] + h10 * f0[2] + h01 * y1[2] + h11 * f1[2]
    v2 = h00 * y0[3] + h10 * f0[3] + h01 * y1[3] + h11 * f1[3]
    w = wd = 0.0
    if road:
        w, wd = road_at((ta + th * h) / dt, rt, dt, ta + 0.5 * h > rt[6] * dt)
    return sign * switches(z1, v1, z2, v2, w, wd, p, q, cv, seg, road)[which]


@njit(forceinline=True, **NUMBA_OPTS)
def locate_crossing(which, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road):
    """The first fraction th of the sub-step where sign * switching function ``which`` turns
    positive (it is <= 0 at th = 0 by the mode, > 0 at th = 1 or at the midpoint): regula falsi
    with the Illinois modification on the Hermite interpolant (``switch_on_hermite``)."""
    fa = switch_on_hermite(0.0, which, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road)
    if fa >= 0.0:
        return 0.0  # already across (a state on the switching surface): switch at once
    a = 0.0
    b = 1.0
    fb = switch_on_hermite(0.5, which, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road)
    if fb > 0.0:  # across at the midpoint: the first crossing is before it
        b = 0.5
    else:
        a = 0.5
        fa = fb
        fb = switch_on_hermite(1.0, which, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road)
    kept = 0
    for _ in range(ROOT_ITERATIONS):
        c = (a * fb - b * fa) / (fb - fa)
        c = min(max(c, a), b)
        fc = switch_on_hermite(c, which, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road)
        if fc > 0.0:
            b = c
            fb = fc
            if kept == -1:
                fa *= 0.5
            kept = -1
        else:
            a = c
            fa = fc
            if kept == 1:
                fb *= 0.5
            kept = 1
        if b - a <= ROOT_TOL:
            break
    return b


@njit(forceinline=True, **NUMBA_OPTS)
def first_switch(y0, f0, y1, f1, h, ta, p, q, cv, mode, rt, dt, flags):
    """The earliest switch inside a sub-step [ta, ta + h] advanced in ``mode`` from y0 (slopes
    f0) to y1 (slopes f1): (fraction of the sub-step, which switch), or (2, -1) if none.  A
    switch is checked at the sub-step's end and midpoint (a brief excursion across it inside the
    sub-step) and then located (``locate_crossing``)."""
    contact, asym, stop, road = flags[F_CONTACT], flags[F_ASYM], flags[F_STOP], flags[F_ROAD]
    curve, semi, topout = flags[F_CURVE], flags[F_SEMI], flags[F_TOPOUT]
    air, reb, on, top, pa, pb, seg = mode
    we = de = 0.0
    if road:
        we, de = road_at((ta + h) / dt, rt, dt, ta + 0.5 * h > rt[6] * dt)
    damper = (asym and p[6] != 1.0) or semi
    active = (contact, damper, stop, topout, semi, semi, curve, curve)
    sides = (air, reb, on, top, pa, pb, False, False)  # the knots' functions are <= 0 inside the segment
    ends = switches(y1[0], y1[1], y1[2], y1[3], we, de, p, q, cv, seg, road)
    best = 2.0
    which = -1
    for sw in range(N_SWITCHES):
        if not active[sw]:
            continue
        sign = -1.0 if sides[sw] else 1.0
        end = sign * ends[sw]
        mid = switch_on_hermite(0.5, sw, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road)
        crossed = end >= 0.0 if (sw == 0 and not sides[sw]) else end > 0.0  # airborne at F <= 0
        if crossed or mid > 0.0:
            th = locate_crossing(sw, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road)
            if th < best:
                best = th
                which = sw
    return best, which


@njit(forceinline=True, **NUMBA_OPTS)
def flipped(mode, which):
    """The mode after switch ``which`` (``laws.lane_switches``' order) is crossed."""
    air, reb, on, top, pa, pb, seg = mode
    if which == 0:
        air = not air
    elif which == 1:
        reb = not reb
    elif which == 2:
        on = not on
    elif which == 3:
        top = not top
    elif which == 4:
        pa = not pa
    elif which == 5:
        pb = not pb
    elif which == 6:
        seg -= 1
    else:
        seg += 1
    return (air, reb, on, top, pa, pb, seg)


@njit(forceinline=True, **NUMBA_OPTS)
def start_mode(z1, v1, z2, v2, w, d, p, q, cv, flags):
    """The mode (air, reb, on, top, pa, pb, seg) of a state: the sides ``laws.lane_mode`` counts."""
    contact, asym, stop, road = flags[F_CONTACT], flags[F_ASYM], flags[F_STOP], flags[F_ROAD]
    curve, semi, topout = flags[F_CURVE], flags[F_SEMI], flags[F_TOPOUT]
    seg = curve_segment(v1 - v2, cv, 0.0) if curve else 0
    g = switches(z1, v1, z2, v2, w, d, p, q, cv, seg, road)
    return (
        contact and g[0] >= 0.0,
        ((asym and p[6] != 1.0) or semi) and g[1] > 0.0,
        stop and g[2] > 0.0,
        topout and g[3] > 0.0,
        semi and g[4] > 0.0,
        semi and g[5] > 0.0,
        seg,
    )


@njit(forceinline=True, **NUMBA_OPTS)
def locate_step(work, jj, rt, dt, flags, cv, src, dst):
    """Lane jj: take the step from the state in rows src + (Y1 ..) again, split at every switch,
    writing the state it ends in to rows dst + (Y1 ..).

    Between switches the right-hand side is smooth (``laws.mode_slopes``, each switch frozen in
    its mode), so RK4 keeps its order there.  A sub-step runs to the step's end in the current
    mode; if a switching function (``laws.lane_switches``) is then on the other side of its
    mode, or at the sub-step's midpoint, its crossing is located on the sub-step's cubic Hermite
    interpolant (``first_switch``), the sub-step is taken again up to the earliest crossing,
    that switch flips and the next sub-step starts there; at most MAX_SPLITS sub-steps.  The
    time spent airborne, on the stop and on the top-out stop inside the step replaces the end
    sample's count (rows AIR, ON_STOP, ON_TOP), so those metrics integrate the switch instants
    instead of counting samples.

    Parameters
    ----------
    rt : tuple of float
        The step's located road tuple (``located_road``): the stage table (w1, d1, w2, d2, w4,
        d4), zeros for the step road, then a road breakpoint's fraction of the step (2: none)
        and the values of the pieces before and after it; a sub-step ends at the breakpoint.
    flags : tuple of bool
        The law flags of ``advance_rk4``, compile-time constants.
    """
    contact, stop, road, topout = flags[F_CONTACT], flags[F_STOP], flags[F_ROAD], flags[F_TOPOUT]
    p, q = lane_params(work, jj)
    z1 = work[Y1 + src, jj]
    v1 = work[V1 + src, jj]
    z2 = work[Y2 + src, jj]
    v2 = work[V2 + src, jj]
    mode = start_mode(z1, v1, z2, v2, rt[0], rt[1], p, q, cv, flags)
    ta = 0.0
    t_air = 0.0
    t_stop = 0.0
    t_top = 0.0
    tb = rt[6] * dt if road and rt[6] < 1.0 else dt  # a road breakpoint inside the step: a sub-step ends there
    for split in range(MAX_SPLITS):
        end = tb if ta < tb and split < MAX_SPLITS - 1 else dt
        h = end - ta
        e1, e2, e3, e4, a1, a2 = frozen_rk4(z1, v1, z2, v2, ta, h, p, q, cv, rt, dt, mode, flags)
        best = 2.0
        which = -1
        if split < MAX_SPLITS - 1 and h > 0.0:
            we = de = 0.0
            if road:
                we, de = road_at(end / dt, rt, dt, ta + 0.5 * h > rt[6] * dt)
            b1e, b2e = frozen_slopes(e1, e2, e3, e4, we, de, p, q, cv, mode, flags)
            best, which = first_switch(
                (z1, v1, z2, v2), (v1, a1, v2, a2), (e1, e2, e3, e4), (e2, b1e, e4, b2e), h, ta, p, q, cv, mode, rt,
                dt, flags,
            )  # fmt: skip
        if which < 0:  # no switch in the rest of the step (or the last sub-step), or up to the breakpoint
            z1, v1, z2, v2 = e1, e2, e3, e4
            t_air += h if mode[0] else 0.0
            t_stop += h if mode[2] else 0.0
            t_top += h if mode[3] else 0.0
            if end < dt:
                ta = end
                continue
            break
        hs = best * h
        if hs > 0.0:  # up to the switch, in the old mode
            z1, v1, z2, v2, _, _ = frozen_rk4(z1, v1, z2, v2, ta, hs, p, q, cv, rt, dt, mode, flags)
            t_air += hs if mode[0] else 0.0
            t_stop += hs if mode[2] else 0.0
            t_top += hs if mode[3] else 0.0
        ta += hs
        mode = flipped(mode, which)
    work[Y1 + dst, jj] = z1
    work[V1 + dst, jj] = v1
    work[Y2 + dst, jj] = z2
    work[V2 + dst, jj] = v2
    # the end sample will be counted by record: replace its count by the located times
    # (the glued tire's F <= 0 is not a switch, its time stays a sample count)
    g = switches(z1, v1, z2, v2, rt[4], rt[5], p, q, cv, 0, road)
    if contact:
        work[AIR, jj] += t_air / dt - (1.0 if g[0] >= 0.0 else 0.0)
    if stop:
        work[ON_STOP, jj] += t_stop / dt - (1.0 if g[2] > 0.0 else 0.0)
    if topout:
        work[ON_TOP, jj] += t_top / dt - (1.0 if g[3] > 0.0 else 0.0)


@njit(forceinline=True, **NUMBA_OPTS)
def locate_block(work, o, rt, dt, flags, cv, src, dst, every):
    """Take again, switch-located, the steps of the lanes o .. o + BLOCK - 1 that switched
    (row SWITCHED), or of every lane when ``every`` (a road breakpoint inside the step), from
    rows src + (Y1 ..) to dst + (Y1 ..); a vectorised sum first, so a block without a switch
    pays one pass.  One call site of ``locate_step`` (inlined): each copy costs compile time."""
    total = 1.0 if every else 0.0
    for j in range(BLOCK):
        total += work[SWITCHED, o + j]
    if total > 0.0:
        for j in range(BLOCK):
            if every or work[SWITCHED, o + j] > 0.0:
                locate_step(work, o + j, rt, dt, flags, cv, src, dst)
