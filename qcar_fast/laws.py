"""Force laws and equations of motion of the general quarter car, as plain scalar functions.

The equations live here, apart from ``model.py`` (what the parameters are and which values are
acceptable), so that the kernels, the time histories and the tests read one definition of the
physics.  Every function here is plain arithmetic
on its arguments, with no numba import and no branch on array values, so the same function works
on Python floats, on numpy arrays (element-wise) and, jitted by the kernel module, on the lanes of
a SIMD block.  No float literal appears in the arithmetic: float32 arguments give float32 results.

It also declares the optional force laws (``OPTIONAL_LAWS``: each one's axes, words and checks,
which the model, the engine and the CLI read); it is not for validating input (``model.py``),
nor for integration (the kernels) nor for roads (``road.py``).  The force laws with their
parameters, as the tests' reference, are tests/force_laws.py.

Coordinates: x1 body and x2 wheel displacement, w the road, all upwards from
static equilibrium; s = x1 - x2 the suspension travel (negative: compressed)::

    Fs = (ms + mu)*g                                       static tire load        (L1)
    F  = Fs + k2*(w - x2) + b2*(w' - x2')                  tire, linear            (L2)
    F  = max(0, Fs + k2*(w - x2) + b2*(w' - x2'))          tire, contact           (L3)
    D(s') = b1*s'  if s' < 0 (compression),
            r*b1*s' if s' > 0 (rebound)                    damper                  (L4)
    S(s)  = k_stop*(-s - gap) if -s > gap, else 0          bump stop               (L5)
    ms*x1'' = -k1*s - D(s') + S(s)                         body                    (E1)
    mu*x2'' =  k1*s + D(s') - S(s) + F - Fs                wheel                   (E2)

Only differences enter: x2 - w, x1 - x2 and their rates.  So the same functions serve deviation
coordinates (a kernel for a step can pass y1 = x1 - h, y2 = x2 - h and w = w' = 0, as today's).

Two forms.  The force form (``accelerations`` and the laws it calls) is the readable one; the
kernels use ``lane_slopes``, the same equations divided by ms and mu with the ratios (k1/ms, ...)
computed once per combination, in the operation order of the paper's kernel, so that with the
default laws the sweep reproduces the paper's 27 cases bit for bit; the tests hold the two forms
equal.

The tire force F is compression positive; Fs - F is the dynamic unloading.  With the defaults
(linear tire, r = 1, no stop) (E1)-(E2) are ``model.py``'s equations exactly: F - Fs =
-k2*(x2 - w) - b2*(x2' - w').  The bump stop pushes body and wheel apart (S > 0 raises the body
and pushes the wheel down).
"""

from __future__ import annotations

import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from qcar_fast.parameter import Parameter

G = 9.80665  # standard gravity [m/s^2] (ISO 80000-3), for the static tire load (L1)
CUBIC_CHECK_COMPRESSION = 0.1  # [m] the cubic stop's stiffness k + 3*k3*d^2 is checked up to this compression d


@dataclass(frozen=True)
class OptionalLaw:
    """A force law a run has only when one of its axes is given (their columns appear only then).

    The one declaration of the law outside its arithmetic: the model collects its axes into
    ``model.PARAMETERS`` and the optional law axes, ``kernel_flags.KernelFlags`` gets a field
    ``name``, ``engine.Physics`` its kernel flag, metadata, dt check and the frequency domain's
    refusal, the CLI its options, notes and pairing checks, ``docs/columns.md`` its rows.  What is
    left to write for a new one is its arithmetic (here, the lane and mode-frozen forms) and its
    kernel form (``kernels/block.py``: its rows and lane values; ``kernels/located.py``: its
    switch).

    Parameters
    ----------
    name : str
        The ``KernelFlags`` field and the entry of ``engine.Physics.optional_laws``.
    words : str
        The law in words, without article ("top-out stop"), for refusals and columns.
    title : str
        Its key in a file's metadata (``run["laws"]`` and the physics' description).
    axes : dict of str to Parameter
        Its axes, in grid order.
    off : dict of str to float
        The value of each axis with which the law does nothing: what the kernels read in a run
        without it.
    side : str
        "compression" or "extension": the stiffness of the laws of one side adds to the bump
        stop's (compression) or to nothing (extension); the two sides never act together.
    stiffness : callable
        ``stiffness(hi)``: the most the law adds to k1 over a box whose largest values are ``hi``
        [N/m], and the words naming it ("" when it adds nothing), for the dt check.
    check : callable or None
        ``check(lo, hi)``: why no combination of the box may have these values, or None.
    needs : tuple of (str, str)
        (axis, other) pairs: an option of ``axis`` is refused without one of ``other``...
    needs_words : str
        ...with this line.
    notes : dict of str to str
        A note after an axis option's help ("Needs --topout-k.").
    default_words : dict of str to str
        An axis's default said otherwise than as its number in the option's help.
    within_stop : bool
        The law is a term of the bump stop: its kernel flag is on only with the stop.
    """

    name: str
    words: str
    title: str
    axes: dict[str, Parameter]
    off: dict[str, float]
    side: str
    stiffness: Callable[[Mapping[str, float]], tuple[float, str]]
    check: Callable[[Mapping[str, float], Mapping[str, float]], str | None] | None = None
    needs: tuple[tuple[str, str], ...] = ()
    needs_words: str = ""
    notes: dict[str, str] = field(default_factory=dict)
    default_words: dict[str, str] = field(default_factory=dict)
    within_stop: bool = False


def _cubic_stiffness(hi: Mapping[str, float]) -> tuple[float, str]:
    k3 = hi.get("stop_k3", 0.0)
    words = f"stop_k3={k3:g} N/m^3 at {CUBIC_CHECK_COMPRESSION:g} m" if k3 > 0 else ""
    return 3.0 * k3 * CUBIC_CHECK_COMPRESSION**2, words


def _cubic_check(lo: Mapping[str, float], hi: Mapping[str, float]) -> str | None:
    if hi.get("stop_k3", 0.0) > 0 and hi.get("stop_k", 0.0) == 0:
        return "stop_k3 > 0 with stop_k = 0 N/m: the cubic term belongs to a bump stop (--stop-gap, --stop-k)"
    return None


def _topout_stiffness(hi: Mapping[str, float]) -> tuple[float, str]:
    k = hi.get("topout_k", 0.0)
    return k, f"topout_k={k:g} N/m" if k > 0 else ""


# The optional force laws, in the order of their axes in a grid and of their KernelFlags fields.
OPTIONAL_LAWS: dict[str, OptionalLaw] = {
    law.name: law
    for law in (
        OptionalLaw(
            name="cubic",
            words="progressive bump stop",
            title="progressive_bump_stop",
            axes={
                "stop_k3": Parameter(
                    "N/m^3", "cubic bump-stop stiffness: adds stop_k3*d^3, d the stop's compression", 0.0, 1e15,
                    "nonneg", (0.0,), label="bump-stop cubic stiffness",
                ),
            },
            off={"stop_k3": 0.0},
            side="compression",
            stiffness=_cubic_stiffness,
            check=_cubic_check,
            needs=(("stop_k3", "stop_k"),),
            needs_words="--stop-k3 is the bump stop's cubic term: it needs --stop-gap [m] and --stop-k [N/m]",
            notes={"stop_k3": "Needs --stop-gap and --stop-k."},
            within_stop=True,
        ),
        OptionalLaw(
            name="topout",
            words="top-out stop",
            title="topout_stop",
            axes={
                "topout_gap": Parameter(
                    "m", "suspension extension at which the top-out (rebound) stop engages", 0.0, 1.0, "nonneg",
                    (0.05,), label="top-out gap",
                ),
                "topout_k": Parameter(
                    "N/m", "top-out stop stiffness (0: no top-out stop)", 0.0, 1e9, "nonneg", (0.0,),
                    label="top-out stiffness",
                ),
            },
            off={"topout_gap": 0.0, "topout_k": 0.0},
            side="extension",
            stiffness=_topout_stiffness,
            needs=(("topout_gap", "topout_k"),),
            needs_words="a top-out stop needs --topout-k [N/m] (and --topout-gap [m], default 0.05)",
            notes={"topout_gap": "Needs --topout-k.", "topout_k": "With --topout-gap."},
            default_words={"topout_k": "no top-out stop"},
        ),
    )
}  # fmt: skip

# The functions a kernel jits (``compile_with``); the later ones call the earlier ones.
LAW_FUNCTIONS = (
    "static_tire_load",
    "tire_force_unclipped",
    "tire_force",
    "tire_force_dynamic",
    "damper_force",
    "stop_force",
    "suspension_force",
    "accelerations",
    "step_initial_state",
)
# The kernels' per-mass lane forms (``kernels.cpu`` jits them with ``compile_with``).
LANE_FUNCTIONS = (
    "curve_lane",
    "curve_frozen",
    "curve_segment",
    "semi_active",
    "semi_frozen",
    "lane_slopes",
    "lane_mode",
    "lane_switches",
    "mode_slopes",
)


def static_tire_load(ms, mu, g=G):
    """Static tire load Fs = (ms + mu)*g [N], equation (L1).

    Parameters
    ----------
    ms, mu : float or ndarray
        Sprung and unsprung mass [kg].
    g : float
        Gravity [m/s^2].
    """
    return (ms + mu) * g


def tire_force_unclipped(x2, v2, w, w_dot, k2, b2, fs):
    """Tire force of the glued (linear) tire, F = Fs + k2*(w - x2) + b2*(w' - x2') [N], (L2).

    Compression positive; it goes negative when the glued tire pulls the wheel down.  Its sign
    change is the contact switch of (L3).

    Parameters
    ----------
    x2, v2 : float or ndarray
        Wheel displacement [m] and velocity [m/s] from static equilibrium.
    w, w_dot : float or ndarray
        Road height [m] and its rate [m/s].
    k2, b2 : float or ndarray
        Tire stiffness [N/m] and damping [N*s/m].
    fs : float or ndarray
        Static tire load [N], (L1).
    """
    return fs + k2 * (w - x2) + b2 * (w_dot - v2)


def tire_force(x2, v2, w, w_dot, k2, b2, fs, contact):
    """Tire force F [N]: (L2) if ``contact`` is false, (L3) if it is true.

    ``contact`` is meant to be a compile-time constant in a kernel (one entry point per law);
    the clipping itself is branch-free, ``f*(f > 0)``, which keeps the argument's dtype.

    Parameters
    ----------
    x2, v2, w, w_dot, k2, b2, fs
        As for ``tire_force_unclipped``.
    contact : bool
        True: the tire cannot pull, the wheel leaves the ground when F would be negative.
    """
    f = tire_force_unclipped(x2, v2, w, w_dot, k2, b2, fs)
    if contact:
        return f * (f > 0)
    return f


def tire_force_dynamic(x2, v2, w, w_dot, k2, b2, fs, contact):
    """F - Fs [N], the tire force less its static load, as (E2) needs it: (L2) or (L3) minus (L1).

    Computed without adding and subtracting Fs, so nothing cancels (in float32 Fs - Fs would
    cost ~1e-4 N): linear, k2*(w - x2) + b2*(w' - x2'); contact, the same clipped at -Fs
    (branch-free: ``d - (d + fs)*(d < -fs)``, which keeps the argument's dtype).

    Parameters
    ----------
    x2, v2, w, w_dot, k2, b2, fs, contact
        As for ``tire_force``.
    """
    d = k2 * (w - x2) + b2 * (w_dot - v2)
    if contact:
        return d - (d + fs) * (d < -fs)
    return d


def damper_force(s_dot, b1, rebound_ratio):
    """Damper force D(s') [N], equation (L4): b1*s' in compression (s' < 0), r*b1*s' in rebound.

    D is continuous at s' = 0 (only its slope jumps); r = 1 is the paper's symmetric damper.

    Parameters
    ----------
    s_dot : float or ndarray
        Suspension velocity x1' - x2' [m/s].
    b1 : float or ndarray
        Damping coefficient in compression [N*s/m].
    rebound_ratio : float or ndarray
        r, the rebound coefficient over the compression one [1].
    """
    return s_dot * (b1 + (rebound_ratio * b1 - b1) * (s_dot > 0))


def stop_force(s, stop_gap, stop_k):
    """Bump-stop force S(s) [N], equation (L5): k_stop*(-s - gap) when -s > gap, else 0.

    S >= 0 pushes body and wheel apart.  ``stop_gap`` must be finite: "no stop" is
    ``stop_k = 0``.

    Parameters
    ----------
    s : float or ndarray
        Suspension travel x1 - x2 [m] (negative: compressed).
    stop_gap : float or ndarray
        Compression at which the stop engages [m], >= 0.
    stop_k : float or ndarray
        Stop stiffness [N/m].
    """
    c = -s - stop_gap
    return stop_k * c * (c > 0)


def suspension_force(s, s_dot, k1, b1, rebound_ratio, stop_gap, stop_k):
    """Q = k1*s + D(s') - S(s) [N]: the suspension's force on the wheel (upwards), -Q on the body.

    With it (E1) is ms*x1'' = -Q and (E2) is mu*x2'' = Q + F - Fs.

    Parameters
    ----------
    s, s_dot : float or ndarray
        Suspension travel x1 - x2 [m] and its rate [m/s].
    k1 : float or ndarray
        Suspension spring stiffness [N/m].
    b1, rebound_ratio : float or ndarray
        As for ``damper_force``.
    stop_gap, stop_k : float or ndarray
        As for ``stop_force``.
    """
    return k1 * s + damper_force(s_dot, b1, rebound_ratio) - stop_force(s, stop_gap, stop_k)


def accelerations(x1, v1, x2, v2, w, w_dot, ms, mu, k1, k2, b1, b2, rebound_ratio, stop_gap, stop_k, fs, contact):
    """Body and wheel accelerations (x1'', x2'') [m/s^2], equations (E1) and (E2).

    Parameters
    ----------
    x1, v1, x2, v2 : float or ndarray
        Body and wheel displacement [m] and velocity [m/s] from static equilibrium.
    w, w_dot : float or ndarray
        Road height [m] and rate [m/s] at the same time.
    ms, mu : float or ndarray
        Sprung and unsprung mass [kg].
    k1, k2 : float or ndarray
        Suspension and tire stiffness [N/m].
    b1, b2 : float or ndarray
        Damper compression coefficient and tire damping [N*s/m].
    rebound_ratio : float or ndarray
        Damper rebound ratio r [1], (L4).
    stop_gap, stop_k : float or ndarray
        Bump-stop gap [m] and stiffness [N/m], (L5); stop_k = 0 for none.
    fs : float or ndarray
        Static tire load [N], (L1).
    contact : bool
        Tire law: (L3) if true, (L2) if false.

    Returns
    -------
    a1, a2 : float or ndarray
        x1'' and x2''.
    """
    q = suspension_force(x1 - x2, v1 - v2, k1, b1, rebound_ratio, stop_gap, stop_k)
    return -q / ms, (q + tire_force_dynamic(x2, v2, w, w_dot, k2, b2, fs, contact)) / mu


def step_initial_state(mu, b2, jump):
    """State (x1, v1, x2, v2) at t = 0+ after a road jump of ``jump`` [m] at t = 0, from rest.

    Positions are continuous; with b2 > 0 the jump is an impulse b2*jump*delta(t) on the wheel,
    whose velocity becomes b2*jump/mu (the README's step; the tests check it against a shrinking
    ramp).  The impulse is compressive for jump > 0, so it is the same with the contact tire.
    """
    return 0 * jump, 0 * jump, 0 * jump, b2 * jump / mu


def curve_lane(r, cv, zero):
    """Force of a measured damper curve per unit scale [N] at suspension velocity r [m/s], in the
    hinge form of ``damper_curve.DamperCurve.hinges`` packed as ``cv`` = (f_0 - m_0*v_0, m_0,
    v_1, m_1 - m_0, v_2, m_2 - m_1, ...): no search, one select per interior knot."""
    d = cv[0] + cv[1] * r
    for i in range((len(cv) - 2) // 2):
        x = r - cv[2 + 2 * i]
        d = d + cv[3 + 2 * i] * (x if x > zero else zero)
    return d


def curve_frozen(r, cv, seg):
    """``curve_lane`` with the segment frozen: the first ``seg`` hinges on, the others off,
    continued beyond the knots (the right-hand side between two switches)."""
    d = cv[0] + cv[1] * r
    for i in range(seg):
        d = d + cv[3 + 2 * i] * (r - cv[2 + 2 * i])
    return d


def curve_segment(r, cv, zero):
    """The segment of the measured curve velocity r [m/s] is on: how many interior knots lie below it."""
    seg = 0
    for i in range((len(cv) - 2) // 2):
        seg += 1 if r > cv[2 + 2 * i] else 0
    return seg


def semi_active(v1, v2, r, q):
    """Karnopp's semi-active damper force [N] as the median of c_min*s', h and c_max*s', h =
    hv1*x1' + hv2*x2' (skyhook: hv1 = c_sky, hv2 = 0; groundhook: hv1 = 0, hv2 = -c_ground), the
    clip of the definition's c to [c_min, c_max] times s' (docs/switching.md).  ``q`` as for
    ``lane_slopes``."""
    h = q[5] * v1 + q[6] * v2
    lo = q[3] * r
    hi = q[4] * r
    low = lo if lo < hi else hi
    high = hi if lo < hi else lo
    d = h if h > low else low
    return d if d < high else high


def semi_frozen(v1, v2, r, q, reb, pa, pb):
    """``semi_active`` with its branch frozen by the signs of s' (``reb``), h - c_min*s' (``pa``)
    and h - c_max*s' (``pb``): c_min*s', h or c_max*s', continued beyond the switches."""
    h = q[5] * v1 + q[6] * v2
    if reb:  # s' > 0: c_min*s' <= c_max*s'
        return q[3] * r if not pa else (q[4] * r if pb else h)
    return q[4] * r if not pb else (q[3] * r if pa else h)  # s' < 0: c_max*s' <= c_min*s'


def lane_slopes(
    z1, v1, z2, v2, wt, wd, ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm, q, cv, zero, contact, asym, stop, road,
    curve, semi, cubic, topout,
):  # fmt: skip
    """Accelerations of one lane in the kernel's per-mass form, equations (E1)-(E2) divided by
    ms and mu, in a frame shifted by a constant c (z = x - c, road wt = w - c).

    Parameters
    ----------
    z1, v1, z2, v2 : float
        Body and wheel displacement [m] (shifted frame) and velocity [m/s].
    wt, wd : float
        Road height in the shifted frame [m] and its rate [m/s]; ignored (taken as 0) unless
        ``road``.
    ka, ca, kb, cb, tb, tc : float
        k1/ms, b1/ms, k1/mu, b1/mu, k2/mu, b2/mu [1/s^2 and 1/s].
    rr : float
        Damper rebound ratio r [1] (used if ``asym``).
    gap, ksa, ksb : float
        Bump-stop gap [m], k_stop/ms and k_stop/mu [1/s^2] (used if ``stop``).
    fsm : float
        Static tire load over mu, Fs/mu [m/s^2] (used if ``contact``).
    q : tuple of float
        The optional laws' lane values: 1/ms, 1/mu [1/kg], damper_scale [1], c_min, c_max [N*s/m],
        hv1, hv2 [N*s/m] (``semi_active``), stop_k3 [N/m^3], top-out gap [m] and stiffness [N/m].
    cv : array of float
        The measured curve in hinge form (``curve_lane``), used if ``curve``.
    zero : float
        0 of the arithmetic's type (no float literal may promote float32).
    contact, asym, stop, road, curve, semi, cubic, topout : bool
        Compile-time constants in a kernel: tire law (L3) instead of (L2), damper (L4) with
        r != 1, bump stop (L5), a road that is not a step; a measured damper curve or a
        semi-active damper instead of b1 (whose terms are then 0), the stop's cubic term, the
        top-out stop.

    Returns
    -------
    a1, a2 : float
        x1'' and x2'' [m/s^2].
    unload : float
        (Fs - F)/mu [m/s^2], the dynamic tire unloading per wheel mass with the model's own F
        (<= Fs/mu with the contact tire).
    defl : float
        Tire deflection x2 - w [m].
    comp : float
        Stop compression -s - gap [m] (> 0: on the stop); zero without a stop.
    dmp : float
        Damper force over ms, D/ms [m/s^2] (for the damper's power).
    ext : float
        Top-out extension s - top-out gap [m] (> 0: on the top-out stop); zero without one.
    """
    s = z1 - z2  # suspension travel x1 - x2
    r = v1 - v2  # its rate s'
    if road:
        defl = z2 - wt
        unload = tb * defl + tc * (v2 - wd)  # (Fs - F)/mu, (L2)
    else:
        defl = z2
        unload = tb * z2 + tc * v2
    if contact:
        unload = unload if unload < fsm else fsm  # F = max(0, ...): (L3)
    rd = r
    if asym:
        r = r * rr if r > zero else r  # rebound r*b1*s', compression b1*s': (L4)
    a1 = -ka * s - ca * r  # (E1) / ms
    a2 = kb * s + cb * r - unload  # (E2) / mu
    dmp = r * ca
    comp = zero
    if stop:
        comp = -s - gap
        push = comp if comp > zero else zero  # (L5): k_stop*(-s - gap) when -s > gap
        a1 = a1 + ksa * push
        a2 = a2 - ksb * push
        if cubic:
            f3 = q[7] * (push * push * push)  # stop_k3*d^3 [N]
            a1 = a1 + q[0] * f3
            a2 = a2 - q[1] * f3
    ext = zero
    if topout:
        ext = s - q[8]
        pull = q[9] * (ext if ext > zero else zero)  # top-out force [N], pulls body and wheel together
        a1 = a1 - q[0] * pull
        a2 = a2 + q[1] * pull
    if curve or semi:
        d = q[2] * curve_lane(rd, cv, zero) if curve else semi_active(v1, v2, rd, q)
        a1 = a1 - q[0] * d
        a2 = a2 + q[1] * d
        dmp = q[0] * d
    return a1, a2, unload, defl, comp, dmp, ext


def lane_mode(
    z1, v1, z2, v2, wt, wd, tb, tc, rr, gap, fsm, q, cv, one, zero, contact, asym, stop, road, curve, semi, topout
):
    """Which side of each switch a lane is on, as one number: 1 airborne + 2 rebound + 4 on the
    stop + 8 on the top-out stop + 16 above c_min + 32 above c_max + 64 * the curve's segment.

    The sides are those ``lane_slopes`` and the kernels' sample counts use: airborne when the
    unclipped (Fs - F)/mu >= Fs/mu (F <= 0, (L3)), rebound when s' > 0 (L4, and the semi-active
    damper), on the stop when -s - gap > 0 (L5), on the top-out stop when s > its gap, the
    semi-active damper's h - c_min*s' > 0 and h - c_max*s' > 0, the curve's knots below s'.  A law
    that is off (compile-time flag false) adds nothing, nor does the damper of a lane with r = 1
    (no kink there).  Two stages of an RK4 step with different codes mean a switch inside the step.

    Parameters
    ----------
    z1, v1, z2, v2, wt, wd, tb, tc, rr, gap, fsm, q, cv, zero, contact, asym, stop, road, curve, semi, topout
        As for ``lane_slopes``.
    one : float
        1 of the arithmetic's type.
    """
    code = zero
    r = v1 - v2
    if contact:
        unload = tb * (z2 - wt) + tc * (v2 - wd) if road else tb * z2 + tc * v2
        code = code + (one if unload >= fsm else zero)
    if asym:
        code = code + (one + one if (r > zero and rr != one) else zero)
    if stop:
        code = code + (4 * one if -(z1 - z2) - gap > zero else zero)
    if topout:
        code = code + (8 * one if (z1 - z2) - q[8] > zero else zero)
    if semi:
        h = q[5] * v1 + q[6] * v2
        code = code + (one + one if r > zero else zero)
        code = code + (16 * one if h - q[3] * r > zero else zero)
        code = code + (32 * one if h - q[4] * r > zero else zero)
    if curve:
        code = code + 64 * one * curve_segment(r, cv, zero)
    return code


N_SWITCHES = 8  # lane_switches: tire, damper, stop, top-out, c_min, c_max, knot below, knot above


def lane_switches(z1, v1, z2, v2, wt, wd, tb, tc, gap, fsm, q, cv, seg, road):
    """The switching functions of a lane, each positive on the side ``lane_mode`` counts.

    Returns
    -------
    g_tire : float
        (Fs - F_unclipped)/mu - Fs/mu = -F_unclipped/mu [m/s^2]: >= 0 airborne, (L3).
    g_damper : float
        s' = x1' - x2' [m/s]: > 0 rebound, (L4).
    g_stop : float
        -s - gap [m]: > 0 on the bump stop, (L5).
    g_topout : float
        s - top-out gap [m]: > 0 on the top-out stop.
    g_min, g_max : float
        h - c_min*s', h - c_max*s' [N]: the semi-active damper's branches.
    g_below, g_above : float
        The measured curve in segment ``seg``: v_(seg-1) - s' and s' - v_seg [m/s], each > 0 once
        s' has left the segment that way (-1 where the segment has no knot on that side).
    """
    unload = tb * (z2 - wt) + tc * (v2 - wd) if road else tb * z2 + tc * v2
    r = v1 - v2
    h = q[5] * v1 + q[6] * v2
    m = (len(cv) - 2) // 2
    below = cv[2 * seg] - r if seg > 0 else -1.0  # knot seg - 1 is cv[2 + 2*(seg - 1)]
    above = r - cv[2 + 2 * seg] if seg < m else -1.0
    return unload - fsm, r, -(z1 - z2) - gap, (z1 - z2) - q[8], h - q[3] * r, h - q[4] * r, below, above


def mode_slopes(
    z1, v1, z2, v2, wt, wd, ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm, q, cv, mode, road, curve, semi, cubic
):
    """Accelerations (x1'', x2'') [m/s^2] with every switch frozen in a mode, (E1)-(E2) / ms, mu.

    Each law is one of its smooth branches, continued beyond its switch: the airborne tire
    (F = 0) instead of (L2), the rebound branch r*b1*s' instead of b1*s', the stop's spring
    (negative beyond the gap) instead of nothing, the top-out's likewise, the semi-active
    damper's branch and the measured curve's segment.  This is the right-hand side a
    switch-located integrator advances between switches; with each mode set to the side the
    state is on it equals ``lane_slopes``.  Runtime modes: meant for the few lanes that switch,
    not for the vectorised lane loop.

    Parameters
    ----------
    z1, v1, z2, v2, wt, wd, ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm, q, cv, road, curve, semi, cubic
        As for ``lane_slopes``.
    mode : tuple
        (air, reb, on, top, pa, pb, seg): the tire airborne, the damper in rebound (s' > 0), on
        the stop, on the top-out stop, the semi-active damper above c_min*s' and above c_max*s',
        the curve's segment (``lane_mode``'s sides).
    """
    air, reb, on, top, pa, pb, seg = mode
    s = z1 - z2
    r = v1 - v2
    rd = r
    unload = tb * (z2 - wt) + tc * (v2 - wd) if road else tb * z2 + tc * v2
    if air:
        unload = fsm  # F = 0: (Fs - F)/mu = Fs/mu
    if reb:
        r = r * rr  # rr is 1 for every damper but b1 and r
    a1 = -ka * s - ca * r  # (E1) / ms
    a2 = kb * s + cb * r - unload  # (E2) / mu
    if on:
        comp = -s - gap
        a1 = a1 + ksa * comp
        a2 = a2 - ksb * comp
        if cubic:
            f3 = q[7] * (comp * comp * comp)
            a1 = a1 + q[0] * f3
            a2 = a2 - q[1] * f3
    if top:
        pull = q[9] * (s - q[8])
        a1 = a1 - q[0] * pull
        a2 = a2 + q[1] * pull
    if curve or semi:
        d = q[2] * curve_frozen(rd, cv, seg) if curve else semi_frozen(v1, v2, rd, q, reb, pa, pb)
        a1 = a1 - q[0] * d
        a2 = a2 + q[1] * d
    return a1, a2


def compile_with(jit: Callable, names: tuple[str, ...] = LAW_FUNCTIONS) -> types.SimpleNamespace:
    """Every function of ``names`` (LAW_FUNCTIONS or LANE_FUNCTIONS) wrapped by the decorator
    ``jit``, each calling the others' wrapped forms.

    A jitted function can only call jitted functions, so jitting ``accelerations`` alone would
    fail on its call of ``suspension_force``.  This clones each function with a shared globals
    dict in which every name of ``names`` is the wrapped clone; this module stays plain Python.

    Parameters
    ----------
    jit : callable
        A decorator, e.g. ``numba.njit(inline="always", **NUMBA_OPTS)`` in the kernel module.

    Returns
    -------
    SimpleNamespace
        Attributes named as in ``names``.
    """
    namespace = dict(globals())
    for name in names:
        plain = namespace[name]
        clone = types.FunctionType(plain.__code__, namespace, name, plain.__defaults__, plain.__closure__)
        clone.__doc__ = plain.__doc__
        namespace[name] = jit(clone)
    return types.SimpleNamespace(**{name: namespace[name] for name in names})
