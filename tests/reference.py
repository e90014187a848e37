"""Event-located reference solution of the general quarter car, and its metrics, for the tests.

Independent of the engine and of ``qcar_fast.laws``: the equations (those of ``qcar_fast.laws``
and the new laws of tests/force_laws.py) are written out here again, in absolute coordinates
from static equilibrium, state (x1, v1, x2, v2)::

    ms*x1'' = -k1*s - D + S(s) - T(s)
    mu*x2'' =  k1*s + D - S(s) + T(s) + F - Fs,      s = x1 - x2,  Fs = (ms + mu)*g

with D the damper (passive b1 and r, a measured curve, skyhook or groundhook), S the bump stop
(linear plus cubic), T the top-out stop and F the tire.  Every law is smooth except where a
switch flips: the contact tire (the unclipped tire force crossing zero), the asymmetric damper
(s' changing sign, r != 1), each interior knot of a measured curve (s' = v_i), the semi-active
damper's three branches, the bump stop (-s = gap) and the top-out stop (s = top-out gap); the
road is smooth between its breakpoints.  So the solver integrates with every switch frozen in a
mode (a smooth right-hand side: DOP853 keeps its order), stops at every road breakpoint and at
every switch, located by scipy's event root finder, and restarts in the new mode.  A switch has
a hysteresis of SWITCH_BAND (far below anything measured: every law is continuous across every
switch, so the only effect is the switch happening that much later) so that a state at rest on
a switching surface (s' = 0 before a bump) cannot fire events at zero progress.

The semi-active laws (Karnopp's skyhook, D = c*s' with c = clip(c_sky*x1'/s', c_min, c_max) when
x1'*s' > 0, else c_min; groundhook the same with -c_ground*x2' and x2'*s' < 0) are, for
0 <= c_min <= c_max and a gain >= 0, the median of three linear forces::

    D = median(c_min*s', h, c_max*s'),    h = c_sky*x1' (skyhook) or -c_ground*x2' (groundhook)

(for s' > 0 the clip of h/s' times s' is the clip of h to [c_min*s', c_max*s'], and h <= 0 gives
c_min*s' as the definition's "else"; s' < 0 mirrors it).  So D is continuous everywhere, also
where x1'*s' (x2'*s') changes sign, which is no switch at all (there h is 0 and D = c_min*s' on
both sides); only its slope jumps, where two of the three tie: h = c_min*s' ("clip_min"),
h = c_max*s' ("clip_max") and s' = 0 ("damper", where c_min*s' and c_max*s' tie).  The mode is
the three signs; the median is h when h lies between the two, else c_max*s' or c_min*s' by the
sign of s'.

scipy finds an event only where the switching function has different signs at the ends of a
step, so a brief excursion inside one step (a wheel that only just leaves the ground: the
threshold of lift-off) would be missed.  So each switching function's extremum towards the
other side is an event too (a zero of its time derivative, not terminal); where the function is
beyond the band there, the crossing before it is located on the dense output and the piece is
cut there.  (Two extrema of one function inside one step would still hide a crossing; the steps
are far shorter than the oscillation periods.)

Samples are t_k = k*dt, k = 0..N, from the dense output (row 0 is t = 0+).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from force_laws import ForceLaws
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from qcar_fast.model import SETTLING_BAND, G
from qcar_fast.road import Road, StepRoad

RTOL = 1e-10  # DOP853 relative tolerance
ATOL = 1e-13  # DOP853 absolute tolerance [m] and [m/s]
# Hysteresis of each kind of switch, in its own unit: tire force [N], suspension velocity [m/s]
# (the asymmetric damper's s' = 0 and the damper curve's knots s' = v_i), semi-active branch
# force h - c*s' [N], bump-stop compression and top-out extension [m].  Each is far above the
# rounding noise of the quantity (1e-12 N, 1e-16 m/s, 1e-17 m) and far below any effect: the laws
# are continuous across their switches.
SWITCH_BAND = {"tire": 1e-7, "damper": 1e-12, "knot": 1e-12, "clip": 1e-8, "stop": 1e-13, "topout": 1e-13}
STEP_ONLY = ("body_overshoot", "settling_time")  # metrics defined for a step only, NaN otherwise
GAUSS_NODES = 8  # Gauss-Legendre nodes per solver step in ReferenceSolution.quadrature


def band_of(name: str) -> float:
    """The hysteresis of switch ``name`` (``knot3`` is a knot, ``clip_min`` a semi-active branch)."""
    return SWITCH_BAND["knot" if name.startswith("knot") else "clip" if name.startswith("clip") else name]


@dataclass
class ReferenceSolution:
    """Sampled reference solution.  Arrays have shape (N + 1,), row k at t_k = k*dt (row 0: t = 0+)."""

    t: np.ndarray  # [s]
    x1: np.ndarray  # body displacement from static equilibrium [m]
    v1: np.ndarray  # [m/s]
    x2: np.ndarray  # wheel displacement [m]
    v2: np.ndarray  # [m/s]
    w: np.ndarray  # road height [m]
    w_dot: np.ndarray  # road rate [m/s]
    body_acc: np.ndarray  # x1'' [m/s^2]
    tire_force: np.ndarray  # F, the model's own (clipped for the contact tire) [N]
    tire_force_unclipped: np.ndarray  # Fs + k2*(w - x2) + b2*(w' - x2') [N]
    damper_force: np.ndarray  # D [N], positive in rebound
    stop_force: np.ndarray  # S(s) [N], bump stop, pushes apart
    airborne: np.ndarray  # bool, F <= 0
    stop_contact: np.ndarray  # bool, -s > gap
    fs: float  # static tire load [N]
    dt: float
    topout_force: np.ndarray = field(default_factory=lambda: np.zeros(0))  # T(s) [N], pulls together
    topout_contact: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # bool, s > top-out gap
    events: list[tuple[float, str]] = field(default_factory=list)  # (time [s], which switch flipped)
    n_segments: int = 0
    n_rhs: int = 0
    pieces: list[tuple[float, float, object]] = field(default_factory=list)  # (t0, t1, dense output)
    switch_values: object = None  # (t, y) -> dict of the switching functions (tire [N], damper, stop, ...)
    breakpoints: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the road's [s]
    forces: object = None  # (t, states (n, 4)) -> dict of the laws' forces [N] there: damper, stop, topout, tire

    def state_at(self, t: np.ndarray) -> np.ndarray:
        """States (x1, v1, x2, v2), shape (len(t), 4), at times 0 < t <= t_end from the pieces' dense outputs."""
        t = np.asarray(t, dtype=np.float64)
        out = np.empty((t.size, 4))
        starts = np.array([a for a, _, _ in self.pieces])
        for i, ti in enumerate(t):
            j = max(int(np.searchsorted(starts, ti, side="left")) - 1, 0)
            out[i] = self.pieces[j][2](ti)
        return out

    def quadrature(self, t_stop: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gauss-Legendre nodes over (0, t_stop] (default t_end): GAUSS_NODES on every solver step of every piece.

        Each piece is one mode on one smooth piece of road and each solver step one polynomial of
        the dense output, so an integrand smooth in (t, state) within a mode is integrated far
        below the solver's tolerance: ``sum(weights * f(t, states))``.

        Returns
        -------
        t, weights : ndarray, shape (n,)
            Nodes [s] and weights [s].
        states : ndarray, shape (n, 4)
            (x1, v1, x2, v2) at the nodes, from the dense output of the step holding each node.
        """
        t_stop = self.t[-1] if t_stop is None else t_stop
        x, wx = np.polynomial.legendre.leggauss(GAUSS_NODES)
        ts, ws, ys = [], [], []
        for a, b, dense in self.pieces:
            b = min(b, t_stop)
            if b <= a:
                continue
            steps = np.asarray(dense.ts)
            edges = np.unique(np.clip(np.concatenate([[a, b], steps]), a, b))
            for lo, hi in zip(edges[:-1], edges[1:], strict=True):
                nodes = 0.5 * (lo + hi) + 0.5 * (hi - lo) * x
                ts.append(nodes)
                ws.append(0.5 * (hi - lo) * wx)
                ys.append(dense(nodes).T)
        return np.concatenate(ts), np.concatenate(ws), np.concatenate(ys)

    def located_time(self, name: str) -> float:
        """Time [s] over (0, t_end] spent airborne (name "tire": F <= 0), on the bump stop ("stop") or
        on the top-out stop ("topout"), from the located switch instants: the side is constant
        between consecutive events (and road breakpoints), and read at each interval's midpoint."""
        t_end = self.t[-1]
        edges = np.unique(np.concatenate([[0.0, t_end], [te for te, _ in self.events], self.breakpoints]))
        edges = edges[(edges >= 0.0) & (edges <= t_end)]
        mids = 0.5 * (edges[:-1] + edges[1:])
        total = 0.0
        for (a, b), tm, y in zip(zip(edges[:-1], edges[1:], strict=True), mids, self.state_at(mids), strict=True):
            value = self.switch_values(tm, y)[name]
            if (value <= 0.0) if name == "tire" else (value > 0.0):
                total += b - a
        return total


def reference(
    ms: float,
    mu: float,
    k1: float,
    k2: float,
    b1: float,
    b2: float,
    road: Road,
    dt: float,
    n_steps: int,
    laws: ForceLaws | None = None,
    g: float = G,
    rtol: float = RTOL,
    atol: float = ATOL,
    max_segments: int = 100_000,
) -> ReferenceSolution:
    """Integrate the quarter car over [0, n_steps*dt] with every switch located, sampled at k*dt.

    Parameters
    ----------
    ms, mu : float
        Sprung and unsprung mass [kg].
    k1, k2 : float
        Suspension and tire stiffness [N/m].
    b1, b2 : float
        Damper compression coefficient and tire damping [N*s/m]; b1 is not used by a damper
        that is a measured curve or semi-active (``laws``).
    road : Road
        The road input (``qcar_fast.road``).
    dt : float
        Sample spacing [s].
    n_steps : int
        Number of samples after t = 0.
    laws : ForceLaws
        Tire, damper and stop laws (default: the paper's linear ones).
    """
    laws = ForceLaws() if laws is None else laws
    t_end = n_steps * dt
    road.check_horizon(t_end)
    fs = (ms + mu) * g
    r = laws.rebound_ratio
    gap = laws.stop_gap if laws.has_stop else math.inf
    k_stop = laws.stop_k if laws.has_stop else 0.0
    k3 = laws.stop_k3
    top_gap = laws.topout_gap if laws.has_topout else math.inf
    k_top = laws.topout_k
    contact = laws.contact
    semi = laws.damper != "passive"
    curve = laws.damper_curve is not None
    if curve:  # knots (V, F), segment j from V[j] to V[j + 1] with slope M[j], the end ones continued
        kv, kf = (np.array(a, dtype=np.float64) for a in laws.damper_curve)
        slopes = np.diff(kf) / np.diff(kv)
        scale = laws.damper_scale
    knots = [f"knot{i}" for i in range(1, len(kv) - 1)] if curve else []
    # h, the semi-active damper's third force, = hv1*x1' + hv2*x2'
    hv1, hv2 = (laws.c_sky, 0.0) if laws.damper == "skyhook" else (0.0, -laws.c_ground)
    c_min, c_max = laws.c_min, laws.c_max
    # The switches that are not the tire are linear in the state: value = c . (x1, v1, x2, v2) + c0,
    # so their rate is c . (v1, a1, v2, a2).
    linear: dict[str, tuple[tuple[float, float, float, float], float]] = {
        "damper": ((0.0, 1.0, 0.0, -1.0), 0.0),  # s' [m/s]
        "stop": ((-1.0, 0.0, 1.0, 0.0), -gap),  # -s - gap [m]
        "topout": ((1.0, 0.0, -1.0, 0.0), -top_gap),  # s - top-out gap [m]
        "clip_min": ((0.0, hv1 - c_min, 0.0, hv2 + c_min), 0.0),  # h - c_min*s' [N]
        "clip_max": ((0.0, hv1 - c_max, 0.0, hv2 + c_max), 0.0),  # h - c_max*s' [N]
    }
    for i, name in enumerate(knots, start=1):
        linear[name] = ((0.0, 1.0, 0.0, -1.0), -float(kv[i]))  # s' - v_i [m/s]
    on = {
        "tire": contact,
        "damper": (r != 1.0 and laws.passive_b1) or semi,
        "clip_min": semi,
        "clip_max": semi,
        "stop": laws.has_stop,
        "topout": laws.has_topout,
    } | dict.fromkeys(knots, True)
    switches = [name for name, used in on.items() if used]
    is_step = isinstance(road, StepRoad)
    h = float(road.step_height) if is_step else 0.0
    n_rhs = 0

    def road_at(t: float, lo: float, hi: float) -> tuple[float, float]:
        if is_step:
            return h, 0.0
        return float(road.height(t)), float(road.rate_on(t, lo, hi))

    def value(name: str, t: float, y: np.ndarray, lo: float, hi: float) -> float:
        """Switching function ``name``: unclipped tire force [N], or a linear one (``linear``)."""
        if name == "tire":
            w, w_dot = road_at(t, lo, hi)
            return fs + k2 * (w - y[2]) + b2 * (w_dot - y[3])
        c, c0 = linear[name]
        return c[0] * y[0] + c[1] * y[1] + c[2] * y[2] + c[3] * y[3] + c0

    def values(t: float, y: np.ndarray, lo: float, hi: float) -> dict[str, float]:
        """Every switching function, also those of the laws not fitted (their modes stay off)."""
        return {name: value(name, t, y, lo, hi) for name in on}

    def damper_of(mode: dict[str, bool]):
        """The damper force D(v1, v2) [N] of the mode, linear in the velocities."""
        if curve:
            j = sum(mode[name] for name in knots)  # the segment: how many interior knots s' is above
            f0, m0, v0 = float(kf[j]), float(slopes[j]), float(kv[j])
            return lambda v1, v2: scale * (f0 + m0 * ((v1 - v2) - v0))
        if semi:  # median(c_min*s', h, c_max*s'): h between the two, else by the sign of s'
            above_min, above_max, rebound = mode["clip_min"], mode["clip_max"], mode["damper"]
            if above_min != above_max:
                return lambda v1, v2: hv1 * v1 + hv2 * v2
            c = c_max if above_min == rebound else c_min
            return lambda v1, v2: c * (v1 - v2)
        b1_eff = b1 * r if mode["damper"] else b1  # rebound (s' > 0) or compression
        return lambda v1, v2: b1_eff * (v1 - v2)

    def make_rhs(mode: dict[str, bool], lo: float, hi: float):
        """Right-hand side with every switch frozen: mode[name] is True on its positive side."""
        damper = damper_of(mode)
        tire_on = mode["tire"] or not contact  # the linear tire always acts
        stop_on = mode["stop"]
        top_on = mode["topout"]

        def rhs(t: float, y: np.ndarray) -> list[float]:
            nonlocal n_rhs
            n_rhs += 1
            x1, v1, x2, v2 = y
            w, w_dot = road_at(t, lo, hi)
            s = x1 - x2
            q = k1 * s + damper(v1, v2)  # suspension force on the wheel, upwards
            if stop_on:
                d = -s - gap
                q -= k_stop * d + k3 * d**3 if k3 else k_stop * d
            if top_on:
                q += k_top * (s - top_gap)
            f = fs + k2 * (w - x2) + b2 * (w_dot - v2) if tire_on else 0.0
            return [v1, -q / ms, v2, (q + f - fs) / mu]

        return rhs

    def make_event(name: str, positive: bool, lo: float, hi: float):
        band = band_of(name)

        def event(t: float, y: np.ndarray) -> float:  # leaves the positive side below -band, and back
            return value(name, t, y, lo, hi) + (band if positive else -band)

        event.terminal = True
        event.direction = -1.0 if positive else 1.0
        return event

    def make_extremum_event(name: str, mode: dict[str, bool], lo: float, hi: float):
        """Zero of the switching function's rate where it turns back: a minimum on the positive side."""
        rhs = make_rhs(mode, lo, hi)

        def rate(t: float, y: np.ndarray) -> float:
            _, a1, _, a2 = rhs(t, y)
            if name != "tire":
                c, _ = linear[name]
                return c[0] * y[1] + c[1] * a1 + c[2] * y[3] + c[3] * a2
            w_dot = road_at(t, lo, hi)[1]
            w_acc = 0.0
            if b2 != 0.0 and not is_step:  # w'' by central differences inside the piece
                e = 1e-7 * max(hi - lo, 1e-3)
                ta, tb = max(t - e, lo), min(t + e, hi)
                w_acc = (road_at(tb, lo, hi)[1] - road_at(ta, lo, hi)[1]) / (tb - ta)
            return k2 * (w_dot - y[3]) + b2 * (w_acc - a2)  # d/dt of the unclipped tire force

        rate.terminal = False
        rate.direction = 1.0 if mode[name] else -1.0
        return rate

    def hidden_crossing(sol, mode: dict[str, bool], lo: float, hi: float) -> tuple[float, str] | None:
        """The first crossing hidden inside a step (found from the extremum events), if any."""
        found = []
        for i, name in enumerate(switches):
            band = band_of(name)
            for te in sol.t_events[len(switches) + i]:
                v = value(name, te, sol.sol(te), lo, hi)
                if (v < -band) if mode[name] else (v > band):
                    found.append((float(te), name))
                    break
        if not found:
            return None
        te, name = min(found)
        offset = band_of(name) if mode[name] else -band_of(name)
        ta = float(sol.t[max(int(np.searchsorted(sol.t, te, side="right")) - 1, 0)])
        if ta >= te:
            ta = float(sol.t[0])
        root = brentq(lambda tt: value(name, tt, sol.sol(tt), lo, hi) + offset, ta, te, xtol=1e-15, rtol=1e-15)
        return root, name

    def settle_modes(mode: dict[str, bool], t: float, y: np.ndarray, lo: float, hi: float) -> None:
        """Each switch to the side its value is on, unless it is inside its hysteresis band."""
        for name, v in values(t, y, lo, hi).items():
            if v > band_of(name):
                mode[name] = True
            elif v < -band_of(name):
                mode[name] = False

    y = np.array(road.initial_state(mu, b2), dtype=np.float64)
    # in contact, compression, off the stops, below every knot and semi-active branch until settled
    mode = dict.fromkeys(on, False) | {"tire": True}
    edges = np.concatenate([[0.0], road.breakpoints(t_end), [t_end]])
    pieces: list[tuple[float, float, object]] = []
    events: list[tuple[float, str]] = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        t = float(lo)
        settle_modes(mode, t, y, lo, hi)
        stalled = 0
        while t < hi:
            if len(pieces) >= max_segments:
                raise RuntimeError(f"more than {max_segments} segments; stuck at t = {t}")
            evs = [make_event(name, mode[name], lo, hi) for name in switches]
            evs += [make_extremum_event(name, mode, lo, hi) for name in switches]
            sol = solve_ivp(
                make_rhs(mode, lo, hi),
                (t, float(hi)),
                y,
                method="DOP853",
                rtol=rtol,
                atol=atol,
                events=evs or None,
                dense_output=True,
            )
            if sol.status < 0:
                raise RuntimeError(f"DOP853 failed at t = {t}: {sol.message}")
            hidden = hidden_crossing(sol, mode, lo, hi) if switches else None
            t_stop = hidden[0] if hidden else float(sol.t[-1])
            pieces.append((t, t_stop, sol.sol))
            stalled = stalled + 1 if t_stop <= t else 0
            if stalled > 4:
                raise RuntimeError(f"no progress at t = {t}")
            t = t_stop
            y = sol.sol(t_stop).copy() if hidden else sol.y[:, -1].copy()
            if hidden or sol.status == 1:  # a switch fired: flip it, put the others where their values say
                if hidden:
                    fired = [hidden[1]]
                else:
                    fired = [switches[i] for i, te in enumerate(sol.t_events[: len(switches)]) if te.size]
                for name in fired:
                    mode[name] = not mode[name]
                    events.append((t, name))
                rest = dict(mode)
                settle_modes(rest, t, y, lo, hi)
                for name in switches:
                    if name not in fired:
                        mode[name] = rest[name]

    def forces(t: np.ndarray, states: np.ndarray) -> dict[str, np.ndarray]:
        """The laws' forces [N] at times t and states (n, 4), each switch on the side the state is on."""
        t = np.asarray(t, dtype=np.float64)
        x1, v1, x2, v2 = np.asarray(states, dtype=np.float64).T
        w, w_dot = (np.asarray(a, dtype=np.float64) for a in road.evaluate(t))
        if is_step:
            w_dot = np.zeros_like(t)  # the step's impulse is in the state at 0+
        s, s_dot = x1 - x2, v1 - v2
        if curve:
            j = np.searchsorted(kv[1:-1], s_dot, side="left")  # the segment: interior knots below s'
            damper = scale * (kf[j] + slopes[j] * (s_dot - kv[j]))
        elif semi:
            lo_, hi_ = np.minimum(c_min * s_dot, c_max * s_dot), np.maximum(c_min * s_dot, c_max * s_dot)
            damper = np.minimum(np.maximum(hv1 * v1 + hv2 * v2, lo_), hi_)  # the median of the three
        else:
            damper = np.where(s_dot > 0, r * b1 * s_dot, b1 * s_dot)
        d = -s - gap
        stop = np.where(d > 0, k_stop * d + k3 * d**3, 0.0) if laws.has_stop else np.zeros_like(s)
        e = s - top_gap
        top = np.where(e > 0, k_top * e, 0.0) if laws.has_topout else np.zeros_like(s)
        unclipped = fs + k2 * (w - x2) + b2 * (w_dot - v2)
        tire = np.maximum(unclipped, 0.0) if contact else unclipped
        return {"damper": damper, "stop": stop, "topout": top, "tire": tire, "tire_unclipped": unclipped}

    times = np.arange(n_steps + 1) * dt
    states = np.empty((n_steps + 1, 4))
    states[0] = road.initial_state(mu, b2)
    for a, b, dense in pieces:
        i0 = max(int(np.searchsorted(times, a, side="left")), 1)
        i1 = int(np.searchsorted(times, b, side="right"))
        if i1 > i0 and dense is not None:
            states[i0:i1] = dense(times[i0:i1]).T
    last_piece = pieces[-1]
    if times[-1] > last_piece[1]:  # t_end = n*dt rounding beyond the last piece
        states[-1] = last_piece[2](last_piece[1]).T
    x1, v1, x2, v2 = states.T
    w, w_dot = (np.asarray(a, dtype=np.float64) for a in road.evaluate(times))
    if is_step:
        w_dot = np.zeros_like(times)  # the step's impulse is in the state at 0+
    at = forces(times, states)
    s = x1 - x2
    body_acc = (-k1 * s - at["damper"] + at["stop"] - at["topout"]) / ms
    return ReferenceSolution(
        t=times,
        x1=x1,
        v1=v1,
        x2=x2,
        v2=v2,
        w=w,
        w_dot=w_dot,
        body_acc=body_acc,
        tire_force=at["tire"],
        tire_force_unclipped=at["tire_unclipped"],
        damper_force=at["damper"],
        stop_force=at["stop"],
        airborne=at["tire"] <= 0,
        stop_contact=(-s > gap) if laws.has_stop else np.zeros(s.shape, dtype=bool),
        fs=fs,
        dt=dt,
        topout_force=at["topout"],
        topout_contact=(s > top_gap) if laws.has_topout else np.zeros(s.shape, dtype=bool),
        events=events,
        n_segments=len(pieces),
        n_rhs=n_rhs,
        pieces=pieces,
        switch_values=lambda tt, yy: values(tt, yy, *_piece_of(tt, edges)),
        breakpoints=np.asarray(edges[1:-1], dtype=np.float64),
        forces=forces,
    )


def _piece_of(t: float, edges: np.ndarray) -> tuple[float, float]:
    """The road piece [lo, hi] between breakpoints that holds t."""
    i = min(max(int(np.searchsorted(edges, t, side="right")) - 1, 0), len(edges) - 2)
    return float(edges[i]), float(edges[i + 1])


def reference_metrics(sol: ReferenceSolution, road: Road, timing: str = "samples") -> dict[str, float]:
    """The README's metrics and those of the switching laws, from the samples k = 1..N, by their definitions.

    ``body_overshoot`` = max(x1)/h - 1 and ``settling_time`` (first sample time from which
    |x1 - h| <= 0.02*h holds to the end; NaN if never) are defined for a step road only and are
    NaN otherwise.  ``airborne_time``, ``stop_contact_time`` and ``topout_contact_time`` [s] are
    the sample counts with F <= 0, with -s > gap and with s > top-out gap, times dt
    (``timing="samples"``, the rk4 methods' definition) or the time between the located switch
    instants (``timing="located"``, rk4-located's; ``ReferenceSolution.located_time``);
    ``lifts_off`` is airborne_time > 0.  ``damper_power_rms`` [W] is the RMS of D*s' over the
    samples, as ``body_acc_rms`` is of x1''.
    """
    k = slice(1, None)
    x1, x2 = sol.x1[k], sol.x2[k]
    acc = sol.body_acc[k]
    defl = x2 - sol.w[k]  # tire deflection x2 - w (positive: unloading)
    travel = x1 - x2
    ratio = (sol.fs - sol.tire_force[k]) / sol.fs
    dt = sol.dt
    n = x1.size
    out = {
        "body_acc_peak": float(np.max(np.abs(acc))),
        "body_acc_rms": float(np.sqrt(np.mean(acc**2))),
        "susp_travel_peak": float(np.max(np.abs(travel))),
        "susp_travel_range": float(np.max(travel) - np.min(travel)),
        "tire_defl_peak": float(np.max(np.abs(defl))),
        "tire_defl_rms": float(np.sqrt(np.mean(defl**2))),
        "tire_rebound_peak": float(np.max(defl)),
        "tire_load_ratio_peak": float(np.max(ratio)),
        "airborne_time": float(np.count_nonzero(sol.airborne[k]) * dt),
        "stop_contact_time": float(np.count_nonzero(sol.stop_contact[k]) * dt),
        "topout_contact_time": float(np.count_nonzero(sol.topout_contact[k]) * dt),
        "damper_power_rms": float(np.sqrt(np.mean((sol.damper_force[k] * (sol.v1[k] - sol.v2[k])) ** 2))),
    }
    if timing == "located":  # only switches have located instants: the contact tire's, the stops'
        fired = {name for _, name in sol.events}
        timed = (("airborne_time", "tire"), ("stop_contact_time", "stop"), ("topout_contact_time", "topout"))
        for metric, name in timed:
            if name in fired:
                out[metric] = sol.located_time(name)
    out["lifts_off"] = bool(out["airborne_time"] > 0)
    if isinstance(road, StepRoad):
        h = float(road.step_height)
        outside = np.flatnonzero(np.abs(x1 - h) > SETTLING_BAND * h)
        if outside.size == 0:
            settling = dt
        elif outside[-1] == n - 1:
            settling = math.nan
        else:
            settling = (outside[-1] + 2) * dt  # the first sample after the last one outside
        out["body_overshoot"] = float(np.max(x1) / h - 1.0)
        out["settling_time"] = float(settling)
    else:
        out.update({name: math.nan for name in STEP_ONLY})
    return out
