"""Event-located reference solution of the general quarter car, and its metrics, for the tests.

Independent of the engine and of ``qcar_fast.laws``: the equations (issue 8, section 3) are
written out here again, in absolute coordinates from static equilibrium, state (x1, v1, x2, v2)::

    ms*x1'' = -k1*s - D(s') + S(s)
    mu*x2'' =  k1*s + D(s') - S(s) + F - Fs,      s = x1 - x2,  Fs = (ms + mu)*g

Every law is smooth except where a switch flips: the contact tire (the unclipped tire force
crossing zero), the asymmetric damper (s' changing sign, r != 1) and the bump stop (-s = gap);
the road is smooth between its breakpoints.  So the solver integrates with every switch frozen
in a mode (a smooth right-hand side: DOP853 keeps its order), stops at every road breakpoint and
at every switch, located by scipy's event root finder, and restarts in the new mode.  A switch
has a hysteresis of SWITCH_BAND (far below anything measured: the laws are continuous across
every switch, so the only effect is the switch happening that much later) so that a state at
rest on a switching surface (s' = 0 before a bump) cannot fire events at zero progress.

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
# Hysteresis of each switch, in its own unit: tire force [N], suspension velocity [m/s] and stop
# compression [m].  Each is far above the rounding noise of the quantity (1e-12 N, 1e-16 m/s,
# 1e-17 m) and far below any effect: the laws are continuous across their switches.
SWITCH_BAND = {"tire": 1e-7, "damper": 1e-12, "stop": 1e-13}
STEP_ONLY = ("body_overshoot", "settling_time")  # metrics defined for a step only, NaN otherwise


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
    damper_force: np.ndarray  # D(s') [N]
    stop_force: np.ndarray  # S(s) [N]
    airborne: np.ndarray  # bool, F <= 0
    stop_contact: np.ndarray  # bool, -s > gap
    fs: float  # static tire load [N]
    dt: float
    events: list[tuple[float, str]] = field(default_factory=list)  # (time [s], which switch flipped)
    n_segments: int = 0
    n_rhs: int = 0
    pieces: list[tuple[float, float, object]] = field(default_factory=list)  # (t0, t1, dense output)
    switch_values: object = None  # (t, y) -> dict of the switching functions (tire [N], damper, stop)
    breakpoints: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the road's [s]

    def state_at(self, t: np.ndarray) -> np.ndarray:
        """States (x1, v1, x2, v2), shape (len(t), 4), at times 0 < t <= t_end from the pieces' dense outputs."""
        t = np.asarray(t, dtype=np.float64)
        out = np.empty((t.size, 4))
        starts = np.array([a for a, _, _ in self.pieces])
        for i, ti in enumerate(t):
            j = max(int(np.searchsorted(starts, ti, side="left")) - 1, 0)
            out[i] = self.pieces[j][2](ti)
        return out

    def located_time(self, name: str) -> float:
        """Time [s] over (0, t_end] spent airborne (name "tire": F <= 0) or on the stop ("stop"),
        from the located switch instants: the side is constant between consecutive events (and
        road breakpoints), and read at each interval's midpoint."""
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
        Damper compression coefficient and tire damping [N*s/m].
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
    contact = laws.contact
    switches = [name for name, on in (("tire", contact), ("damper", r != 1.0), ("stop", laws.has_stop)) if on]
    is_step = isinstance(road, StepRoad)
    h = float(road.step_height) if is_step else 0.0
    n_rhs = 0

    def road_at(t: float, lo: float, hi: float) -> tuple[float, float]:
        if is_step:
            return h, 0.0
        return float(road.height(t)), float(road.rate_on(t, lo, hi))

    def values(t: float, y: np.ndarray, lo: float, hi: float) -> dict[str, float]:
        """The switching functions: unclipped tire force [N], s' [m/s], -s - gap [m]."""
        w, w_dot = road_at(t, lo, hi)
        return {
            "tire": fs + k2 * (w - y[2]) + b2 * (w_dot - y[3]),
            "damper": y[1] - y[3],
            "stop": -(y[0] - y[2]) - gap,
        }

    def make_rhs(mode: dict[str, bool], lo: float, hi: float):
        """Right-hand side with every switch frozen: mode[name] is True on its positive side."""
        b1_eff = b1 * r if mode["damper"] else b1  # rebound (s' > 0) or compression
        tire_on = mode["tire"] or not contact  # the linear tire always acts
        stop_on = mode["stop"]

        def rhs(t: float, y: np.ndarray) -> list[float]:
            nonlocal n_rhs
            n_rhs += 1
            x1, v1, x2, v2 = y
            w, w_dot = road_at(t, lo, hi)
            s = x1 - x2
            q = k1 * s + b1_eff * (v1 - v2)  # suspension force on the wheel, upwards
            if stop_on:
                q -= k_stop * (-s - gap)
            f = fs + k2 * (w - x2) + b2 * (w_dot - v2) if tire_on else 0.0
            return [v1, -q / ms, v2, (q + f - fs) / mu]

        return rhs

    def make_event(name: str, positive: bool, lo: float, hi: float):
        band = SWITCH_BAND[name]

        def event(t: float, y: np.ndarray) -> float:  # leaves the positive side below -band, and back
            return values(t, y, lo, hi)[name] + (band if positive else -band)

        event.terminal = True
        event.direction = -1.0 if positive else 1.0
        return event

    def make_extremum_event(name: str, mode: dict[str, bool], lo: float, hi: float):
        """Zero of the switching function's rate where it turns back: a minimum on the positive side."""
        rhs = make_rhs(mode, lo, hi)

        def rate(t: float, y: np.ndarray) -> float:
            _, a1, _, a2 = rhs(t, y)
            if name == "damper":
                return a1 - a2  # d/dt (x1' - x2')
            if name == "stop":
                return -(y[1] - y[3])  # d/dt (-s - gap)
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
            band = SWITCH_BAND[name]
            for te in sol.t_events[len(switches) + i]:
                value = values(te, sol.sol(te), lo, hi)[name]
                if (value < -band) if mode[name] else (value > band):
                    found.append((float(te), name))
                    break
        if not found:
            return None
        te, name = min(found)
        offset = SWITCH_BAND[name] if mode[name] else -SWITCH_BAND[name]
        ta = float(sol.t[max(int(np.searchsorted(sol.t, te, side="right")) - 1, 0)])
        if ta >= te:
            ta = float(sol.t[0])
        root = brentq(lambda tt: values(tt, sol.sol(tt), lo, hi)[name] + offset, ta, te, xtol=1e-15, rtol=1e-15)
        return root, name

    def settle_modes(mode: dict[str, bool], t: float, y: np.ndarray, lo: float, hi: float) -> None:
        """Each switch to the side its value is on, unless it is inside its hysteresis band."""
        vals = values(t, y, lo, hi)
        for name in ("tire", "damper", "stop"):
            if vals[name] > SWITCH_BAND[name]:
                mode[name] = True
            elif vals[name] < -SWITCH_BAND[name]:
                mode[name] = False

    y = np.array(road.initial_state(mu, b2), dtype=np.float64)
    mode = {"tire": True, "damper": False, "stop": False}  # in contact, compression, off the stop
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
    s, s_dot = x1 - x2, v1 - v2
    damper = np.where(s_dot > 0, r * b1 * s_dot, b1 * s_dot)
    stop = np.where(-s > gap, k_stop * (-s - gap), 0.0) if laws.has_stop else np.zeros_like(s)
    unclipped = fs + k2 * (w - x2) + b2 * (w_dot - v2)
    tire = np.maximum(unclipped, 0.0) if contact else unclipped
    body_acc = (-k1 * s - damper + stop) / ms
    return ReferenceSolution(
        t=times,
        x1=x1,
        v1=v1,
        x2=x2,
        v2=v2,
        w=w,
        w_dot=w_dot,
        body_acc=body_acc,
        tire_force=tire,
        tire_force_unclipped=unclipped,
        damper_force=damper,
        stop_force=stop,
        airborne=tire <= 0,
        stop_contact=(-s > gap) if laws.has_stop else np.zeros(s.shape, dtype=bool),
        fs=fs,
        dt=dt,
        events=events,
        n_segments=len(pieces),
        n_rhs=n_rhs,
        pieces=pieces,
        switch_values=lambda tt, yy: values(tt, yy, *_piece_of(tt, edges)),
        breakpoints=np.asarray(edges[1:-1], dtype=np.float64),
    )


def _piece_of(t: float, edges: np.ndarray) -> tuple[float, float]:
    """The road piece [lo, hi] between breakpoints that holds t."""
    i = min(max(int(np.searchsorted(edges, t, side="right")) - 1, 0), len(edges) - 2)
    return float(edges[i]), float(edges[i + 1])


def reference_metrics(sol: ReferenceSolution, road: Road, timing: str = "samples") -> dict[str, float]:
    """The README's metrics (and issue 8's new ones) from the samples k = 1..N, by their definitions.

    ``body_overshoot`` = max(x1)/h - 1 and ``settling_time`` (first sample time from which
    |x1 - h| <= 0.02*h holds to the end; NaN if never) are defined for a step road only and are
    NaN otherwise.  ``airborne_time`` and ``stop_contact_time`` [s] are the sample counts with
    F <= 0 and with -s > gap, times dt (``timing="samples"``, the rk4 methods' definition) or the
    time between the located switch instants (``timing="located"``, rk4-located's, with the
    contact tire; ``ReferenceSolution.located_time``); ``lifts_off`` is airborne_time > 0.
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
    }
    if timing == "located":  # only switches have located instants: the contact tire's, the stop's
        fired = {name for _, name in sol.events}
        if "tire" in fired:
            out["airborne_time"] = sol.located_time("tire")
        if "stop" in fired:
            out["stop_contact_time"] = sol.located_time("stop")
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
