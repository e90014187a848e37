"""Force laws and equations of motion of the general quarter car, as plain scalar functions.

The equations live here, apart from ``model.py`` (what the parameters are and which values are
acceptable), so that the kernels, the time histories and the tests read one definition of the
physics.  Every function here is plain arithmetic
on its arguments, with no numba import and no branch on array values, so the same function works
on Python floats, on numpy arrays (element-wise) and, jitted by the kernel module, on the lanes of
a SIMD block.  No float literal appears in the arithmetic: float32 arguments give float32 results.

It is not for validation of user input (``model.py``), nor for integration (the kernels) nor for
roads (``road.py``).  The force laws with their parameters, as the tests' reference, are
tests/force_laws.py.

Coordinates (issue 8, section 3): x1 body and x2 wheel displacement, w the road, all upwards from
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
from collections.abc import Callable

from qcar_fast.model import G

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


def lane_slopes(
    z1, v1, z2, v2, wt, wd, ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm, zero, contact, asym, stop, road
):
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
    zero : float
        0 of the arithmetic's type (no float literal may promote float32).
    contact, asym, stop, road : bool
        Compile-time constants in a kernel: tire law (L3) instead of (L2), damper (L4) with
        r != 1, bump stop (L5), a road that is not a step.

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
    if asym:
        r = r * rr if r > zero else r  # rebound r*b1*s', compression b1*s': (L4)
    a1 = -ka * s - ca * r  # (E1) / ms
    a2 = kb * s + cb * r - unload  # (E2) / mu
    comp = zero
    if stop:
        comp = -s - gap
        push = comp if comp > zero else zero  # (L5): k_stop*(-s - gap) when -s > gap
        a1 = a1 + ksa * push
        a2 = a2 - ksb * push
    return a1, a2, unload, defl, comp


def lane_mode(z1, v1, z2, v2, wt, wd, tb, tc, rr, gap, fsm, one, zero, contact, asym, stop, road):
    """Which side of each switch a lane is on, as one number: 1 airborne + 2 rebound + 4 on the stop.

    The sides are those ``lane_slopes`` and the kernels' sample counts use: airborne when the
    unclipped (Fs - F)/mu >= Fs/mu (F <= 0, (L3)), rebound when s' > 0 (L4), on the stop when
    -s - gap > 0 (L5).  A law that is off (compile-time flag false) adds nothing, nor does the
    damper of a lane with r = 1 (no kink there).  Two stages of an RK4 step with different codes
    mean a switch inside the step.

    Parameters
    ----------
    z1, v1, z2, v2, wt, wd, tb, tc, rr, gap, fsm, zero, contact, asym, stop, road
        As for ``lane_slopes``.
    one : float
        1 of the arithmetic's type.
    """
    code = zero
    if contact:
        unload = tb * (z2 - wt) + tc * (v2 - wd) if road else tb * z2 + tc * v2
        code = code + (one if unload >= fsm else zero)
    if asym:
        code = code + (one + one if (v1 - v2 > zero and rr != one) else zero)
    if stop:
        code = code + (4 * one if -(z1 - z2) - gap > zero else zero)
    return code


def lane_switches(z1, v1, z2, v2, wt, wd, tb, tc, gap, fsm, road):
    """The three switching functions of a lane, each positive on the side ``lane_mode`` counts.

    Returns
    -------
    g_tire : float
        (Fs - F_unclipped)/mu - Fs/mu = -F_unclipped/mu [m/s^2]: >= 0 airborne, (L3).
    g_damper : float
        s' = x1' - x2' [m/s]: > 0 rebound, (L4).
    g_stop : float
        -s - gap [m]: > 0 on the bump stop, (L5).
    """
    unload = tb * (z2 - wt) + tc * (v2 - wd) if road else tb * z2 + tc * v2
    return unload - fsm, v1 - v2, -(z1 - z2) - gap


def mode_slopes(z1, v1, z2, v2, wt, wd, ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm, air, reb, on, road):
    """Accelerations (x1'', x2'') [m/s^2] with every switch frozen in a mode, (E1)-(E2) / ms, mu.

    Each law is one of its smooth branches, continued beyond its switch: ``air`` the airborne
    tire (F = 0) instead of (L2), ``reb`` the rebound branch r*b1*s' instead of b1*s', ``on`` the
    stop's spring k_stop*(-s - gap) (negative beyond the gap) instead of nothing.  This is the
    right-hand side a switch-located integrator advances between switches; with each mode set
    to the side the state is on it equals ``lane_slopes``.  Runtime flags: meant for the few
    lanes that switch, not for the vectorised lane loop.

    Parameters
    ----------
    z1, v1, z2, v2, wt, wd, ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm, road
        As for ``lane_slopes``.
    air, reb, on : bool
        The mode of the tire, the damper and the stop.
    """
    s = z1 - z2
    r = v1 - v2
    unload = tb * (z2 - wt) + tc * (v2 - wd) if road else tb * z2 + tc * v2
    if air:
        unload = fsm  # F = 0: (Fs - F)/mu = Fs/mu
    if reb:
        r = r * rr
    a1 = -ka * s - ca * r  # (E1) / ms
    a2 = kb * s + cb * r - unload  # (E2) / mu
    if on:
        comp = -s - gap
        a1 = a1 + ksa * comp
        a2 = a2 - ksb * comp
    return a1, a2


def compile_with(jit: Callable) -> types.SimpleNamespace:
    """Every function of LAW_FUNCTIONS wrapped by the decorator ``jit``, each calling the others' wrapped forms.

    A jitted function can only call jitted functions, so jitting ``accelerations`` alone would
    fail on its call of ``suspension_force``.  This clones each function with a shared globals
    dict in which every name of LAW_FUNCTIONS is the wrapped clone; this module stays plain Python.

    Parameters
    ----------
    jit : callable
        A decorator, e.g. ``numba.njit(inline="always", **NUMBA_OPTS)`` in the kernel module.

    Returns
    -------
    SimpleNamespace
        Attributes named as in LAW_FUNCTIONS.
    """
    namespace = dict(globals())
    for name in LAW_FUNCTIONS:
        plain = namespace[name]
        clone = types.FunctionType(plain.__code__, namespace, name, plain.__defaults__, plain.__closure__)
        clone.__doc__ = plain.__doc__
        namespace[name] = jit(clone)
    return types.SimpleNamespace(**{name: namespace[name] for name in LAW_FUNCTIONS})
