"""The quarter-car model: parameters, their units, defaults and bounds, and input validation;
the state matrix (the one copy of the linear model, jitted by the kernels) and the checks of a
solver's step against an explicit method's stability polynomial (``ButcherTableau``).

This module says what the numbers mean and which of them are acceptable; it does not
integrate anything (``kernels/``), defines no metric (``metrics.py``) and writes no files
(``store.py``).  Each road declares its own axes (``road.Road.axes``); ``PARAMETERS`` and
``ROAD_AXES`` collect them.  The equations and force laws are in ``laws.py``.

Equations of motion of the paper's model (its Section 2, with the sign of its b2 term fixed)::

    ms*x1'' = -k1*(x1 - x2) - b1*(x1' - x2')
    mu*x2'' =  k1*(x1 - x2) + b1*(x1' - x2') - k2*(x2 - w) - b2*(x2' - w')

x1 is the body (sprung mass) displacement, x2 the wheel (unsprung mass) displacement and
w the road height, all positive upwards and measured from static equilibrium.  ``laws.py``
generalises them to a tire that can leave the ground, an asymmetric damper and a bump stop.

For a step of height h at t = 0 the engine integrates the deviations from the final
equilibrium, ``y1 = x1 - h`` and ``y2 = x2 - h``.  For t > 0, w = h and w' = 0, so the
system is homogeneous, ``y' = A y``, and y2 is the tire deflection ``x2 - w`` itself.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property

import numpy as np

from qcar_fast.laws import OPTIONAL_LAWS
from qcar_fast.laws import G as G  # re-exported: the model's gravity is the laws' (L1)
from qcar_fast.parameter import Parameter, ParameterError
from qcar_fast.road import ROADS

SETTLING_BAND = 0.02  # settling band, fraction of the step height (the usual 2 % criterion)
RK4_STEPS_PER_PERIOD = 20  # fewest RK4 steps per period of the fastest mode we accept
RESOLUTION_LIMIT = 2.0 * math.pi / RK4_STEPS_PER_PERIOD  # largest dt*|lambda| accepted


# Every parameter a sweep can have, with generous physical bounds: far beyond any road vehicle (a
# bicycle wheel to a mining truck), yet they keep every product in the kernels finite and away
# from subnormals.  Values outside are refused (1e300, 1e-320, mm for m).  The vehicle's and the
# laws' are declared here, each road's by its class (``road.Road.axes``), collected below.
PARAMETERS: dict[str, Parameter] = {
    # vehicle (the paper's)
    "ms": Parameter("kg", "sprung (quarter body) mass", 1e-3, 1e6, "positive", (255.0,), label="sprung mass ms"),
    "mu": Parameter("kg", "unsprung (wheel) mass", 1e-3, 1e6, "positive", (35.0, 45.0), label="unsprung mass mu"),
    "k1": Parameter(
        "N/m", "suspension spring stiffness", 1e-3, 1e9, "positive", (16000.0, 24000.0), label="suspension stiffness k1"
    ),
    "k2": Parameter("N/m", "tire stiffness", 1e-3, 1e9, "positive", (170000.0,), label="tire stiffness k2"),
    "b1": Parameter(
        "N*s/m",
        "suspension damping coefficient (compression)",
        0.0,
        1e9,
        "nonneg",
        (1000.0, 1800.0),
        label="suspension damping b1",
    ),
    "b2": Parameter("N*s/m", "tire damping coefficient", 0.0, 1e9, "nonneg", (0.0,), label="tire damping b2"),
    # force laws (laws.py)
    "rebound_ratio": Parameter(
        "1",
        "damper rebound over compression coefficient r (1: symmetric)",
        0.01,
        100.0,
        "positive",
        (1.0,),
        label="damper rebound ratio r",
    ),
    "stop_gap": Parameter(
        "m", "suspension compression at which the bump stop engages", 0.0, 1.0, "nonneg", (0.0,), label="bump-stop gap"
    ),
    "stop_k": Parameter(
        "N/m", "bump-stop stiffness (0: no stop)", 0.0, 1e9, "nonneg", (0.0,), label="bump-stop stiffness"
    ),
    # optional laws: their axes are columns only of runs that use them (``law_axes``)
    "damper_scale": Parameter(
        "1", "factor on the measured damper curve's force", 0.01, 100.0, "positive", (1.0,), label="damper-curve scale"
    ),
    "c_sky": Parameter(
        "N*s/m", "skyhook gain: the force c_sky*x1' the damper aims at", 0.0, 1e9, "nonneg", (2000.0,),
        label="skyhook gain c_sky",
    ),
    "c_ground": Parameter(
        "N*s/m", "groundhook gain: the force -c_ground*x2' the damper aims at", 0.0, 1e9, "nonneg", (1400.0,),
        label="groundhook gain c_ground",
    ),
    "c_min": Parameter(
        "N*s/m", "least damping the semi-active damper can give", 0.0, 1e9, "nonneg", (300.0,),
        label="semi-active damping c_min",
    ),
    "c_max": Parameter(
        "N*s/m", "greatest damping the semi-active damper can give", 0.0, 1e9, "nonneg", (3000.0,),
        label="semi-active damping c_max",
    ),
}  # fmt: skip
VEHICLE_AXES = ("ms", "mu", "k1", "k2", "b1", "b2")  # in grid order
LAW_AXES = ("rebound_ratio", "stop_gap", "stop_k")  # columns of every grid file
# The damper laws (laws.py (L4), the measured curve, Karnopp's semi-active laws) and the axes each
# adds to a run; "curve" is the passive damper given by --damper-file.  b1 and rebound_ratio are
# the b1-and-r damper's: a run with another damper records b1 = 0 and rebound_ratio = 1.
DAMPER_AXES: dict[str, tuple[str, ...]] = {
    "passive": (),
    "curve": ("damper_scale",),
    "skyhook": ("c_sky", "c_min", "c_max"),
    "groundhook": ("c_ground", "c_min", "c_max"),
}
DAMPER_LAWS = ("passive", "skyhook", "groundhook")  # --damper; a curve is --damper-file
# The optional force laws (``laws.OPTIONAL_LAWS``) declare their axes: collected here, after the
# dampers' in grid order.
for _law in OPTIONAL_LAWS.values():
    PARAMETERS.update(_law.axes)
OPTIONAL_LAW_AXES = (
    "damper_scale", "c_sky", "c_ground", "c_min", "c_max", *(a for law in OPTIONAL_LAWS.values() for a in law.axes)
)  # fmt: skip
KERNEL_LAW_AXES = (*LAW_AXES, *OPTIONAL_LAW_AXES)  # the law rows every sweep kernel reads, in this order
# The value of an optional law axis that a run without the law passes to the kernels: the law is off.
LAW_OFF = {"damper_scale": 1.0, "c_sky": 0.0, "c_ground": 0.0, "c_min": 0.0, "c_max": 0.0}
for _law in OPTIONAL_LAWS.values():
    LAW_OFF.update(_law.off)


# The b1-and-r damper's axes and the values their columns hold where another damper law replaces it
UNFITTED_B1_DAMPER = {"b1": 0.0, "rebound_ratio": 1.0}


def law_refusal(name: str, damper: str) -> str | None:
    """Why axis ``name`` cannot be given with the damper law ``damper`` (``DAMPER_AXES``' keys), or None."""
    if name in UNFITTED_B1_DAMPER and damper != "passive":
        if damper == "curve":
            return f"{name} is the b1-and-r damper's: a measured damper curve replaces it (scale it with damper_scale)"
        gain = "c_sky" if damper == "skyhook" else "c_ground"
        return f"{name} is the b1-and-r damper's: the {damper} damper replaces it (its damping: {gain}, c_min, c_max)"
    owners = [law for law, names in DAMPER_AXES.items() if name in names]
    if owners and damper not in owners:
        needs = " or ".join("--damper-file CSV" if law == "curve" else f"--damper {law}" for law in owners)
        return f"{name} is an axis of another damper law: it needs {needs}"
    return None


def damper_options(name: str) -> str:
    """The option that gives damper axis ``name`` (``DAMPER_AXES``), as help and docs say it:
    "--damper-file", "--damper skyhook", "--damper skyhook or groundhook"."""
    owners = [law for law, names in DAMPER_AXES.items() if name in names]
    return "--damper-file" if owners == ["curve"] else "--damper " + " or ".join(owners)


def check_law_values(damper: str, lo: dict[str, float], hi: dict[str, float]) -> None:
    """Refuse law values no combination of a box (smallest ``lo``, largest ``hi`` of each axis)
    may have: a semi-active damper's c_min above its c_max, or what an optional law refuses
    (``laws.OptionalLaw.check``: a cubic stop term without a stop)."""
    if damper in ("skyhook", "groundhook") and hi["c_min"] > lo["c_max"]:
        raise ParameterError(
            f"c_min = {hi['c_min']:g} N*s/m exceeds c_max = {lo['c_max']:g} N*s/m in some combination: "
            "a semi-active damper gives c_min <= c <= c_max"
        )
    for law in OPTIONAL_LAWS.values():
        why = law.check(lo, hi) if law.check is not None else None
        if why is not None:
            raise ParameterError(why)


def law_axes(damper: str = "passive", optional: tuple[str, ...] = ()) -> tuple[str, ...]:
    """The optional law axes of a run, in grid order: its damper's, then those of the optional
    laws named in ``optional`` (``laws.OPTIONAL_LAWS``' keys)."""
    names = set(DAMPER_AXES[damper])
    for name in optional:
        names.update(OPTIONAL_LAWS[name].axes)
    return tuple(n for n in OPTIONAL_LAW_AXES if n in names)


def optional_laws_of(given: Iterable[str], every: bool = False) -> tuple[str, ...]:
    """The optional laws (``laws.OPTIONAL_LAWS``' keys) that axis names ``given`` switch on: one
    of a law's axes among them, or with ``every`` all of them."""
    names = set(given)
    test = all if every else any
    return tuple(k for k, law in OPTIONAL_LAWS.items() if test(a in names for a in law.axes))


# Road kind -> its axes, each road class's ``axes`` (``road.ROADS``).  A road's axes vary slowest
# in the grid, so that consecutive rows (a kernel block) share one road profile; the vehicle and
# law axes follow, the last fastest.
ROAD_AXES: dict[str, tuple[str, ...]] = {}
ROAD_DEFAULTS: dict[str, dict[str, tuple[float, ...]]] = {}  # where a road's default differs from PARAMETERS'


def add_road(cls: type) -> None:
    """Collect road class ``cls`` (a ``road.Road`` subclass: ``kind``, ``axes``) into ``road.ROADS``,
    ``PARAMETERS``, ``ROAD_AXES`` and ``ROAD_DEFAULTS``.  An axis several roads share (``speed``)
    is one parameter: every road must declare it alike but for its default."""
    for name, spec in cls.axes.items():
        known = PARAMETERS.setdefault(name, spec)
        if known.default != spec.default:
            ROAD_DEFAULTS.setdefault(cls.kind, {})[name] = spec.default
        if (known.unit, known.lo, known.hi, known.rule) != (spec.unit, spec.lo, spec.hi, spec.rule):
            raise ValueError(f"road {cls.kind!r} declares axis {name!r} unlike another road: {spec} vs {known}")
    ROADS[cls.kind] = cls
    ROAD_AXES[cls.kind] = tuple(cls.axes)


for _cls in tuple(ROADS.values()):  # the roads of road.py, in its order
    add_road(_cls)

TIRE_LAWS = ("linear", "contact")  # laws.py (L2), (L3)
STEP_TOLERANCE = 1e-6  # t_end/dt may differ from a whole number of steps by this fraction of a step
MAX_STEPS = 100_000_000  # steps per run accepted (1e8: a day of kernel time for a large grid)
MIN_DT = 1e-9  # [s] smallest step accepted: far below any mode of a road vehicle (kHz at most)


def axis_names(road: str, laws: tuple[str, ...] = ()) -> tuple[str, ...]:
    """Every axis of a grid over road kind ``road`` with the optional law axes ``laws``
    (``law_axes``), in grid order (the last varies fastest)."""
    if road not in ROAD_AXES:
        raise ParameterError(f"unknown road {road!r}; roads: {', '.join(ROAD_AXES)}")
    return (*ROAD_AXES[road], *VEHICLE_AXES, *LAW_AXES, *laws)


def default_values(road: str, name: str) -> tuple[float, ...]:
    """The default value, or the ends of the default range, of axis ``name`` for ``road``."""
    return ROAD_DEFAULTS.get(road, {}).get(name, PARAMETERS[name].default)


# The paper's model: its parameters, in the argument order of exact.py and model.state_matrix.
PAPER_PARAMS = (*VEHICLE_AXES, "step_height")
# The seed paper's 3x3x3 study: k1, b1 and mu are swept, the rest is fixed.
PAPER_AXES: dict[str, tuple[float, ...]] = {name: PARAMETERS[name].default for name in axis_names("step")}
# The paper's middle case: each parameter at the middle of its range (k1 = 20000 N/m, ...).
PAPER_MIDDLE: dict[str, float] = {name: sum(values) / len(values) for name, values in PAPER_AXES.items()}
PAPER_T_END = 5.0  # simulated time [s]
PAPER_DT = 1e-3  # RK4 step [s]


def validate_values(name: str, values: np.ndarray) -> None:
    """Refuse values of parameter ``name`` that are not physical: not finite, breaking the
    parameter's rule (masses > 0, dampings >= 0, ...) or outside its bounds (``PARAMETERS``)."""
    spec = PARAMETERS.get(name)
    if spec is None:
        raise ParameterError(f"unknown parameter {name!r}; known: {', '.join(PARAMETERS)}")
    values = np.asarray(values, dtype=np.float64)
    unit = spec.unit
    if values.size == 0:
        raise ParameterError(f"{name}: no values given")
    bad = values[~np.isfinite(values)]
    if bad.size:
        raise ParameterError(f"{name}: {bad[0]} is not a finite number")
    if spec.rule == "nonneg" and (values < 0).any():
        if name in ("b1", "b2"):
            raise ParameterError(
                f"{name} = {values.min():g} {unit}: damping must be >= 0 "
                "(negative damping feeds energy in and the model diverges)"
            )
        raise ParameterError(f"{name} = {values.min():g} {unit}: must be >= 0")
    if spec.rule == "positive" and (values <= 0).any():
        what = {"step_height": "the step height", "ms": "masses and stiffnesses", "mu": "masses and stiffnesses"}
        what |= {"k1": "masses and stiffnesses", "k2": "masses and stiffnesses"}
        raise ParameterError(f"{name} = {values.min():g} {unit}: {what.get(name, name)} must be > 0")
    if spec.rule == "nonzero" and (values == 0).any():
        raise ParameterError(f"{name} = 0 {unit}: must be non-zero")
    outside = values[(values < spec.lo) | (values > spec.hi)]
    if outside.size:
        raise ParameterError(
            f"{name} = {outside[0]:g} {unit} is outside the physical range qcar-fast accepts, "
            f"{spec.lo:g} to {spec.hi:g} {unit} (a typo or a unit slip?)"
        )


def state_matrix_into(ms, mu, k1, k2, b1, b2, out):
    """Write the state matrix A of ``y' = A y`` for the state ``(y1, v1, y2, v2)`` into ``out``.

    The one copy of the linear model's matrix: plain arithmetic on its arguments, so the kernels
    jit this same function (``kernels/matrix.py``'s step matrices, ``kernels/frequency.py``) and
    ``state_matrix`` calls it from Python.

    Parameters
    ----------
    ms, mu : float
        Sprung and unsprung mass [kg].
    k1, k2 : float
        Suspension and tire stiffness [N/m].
    b1, b2 : float
        Suspension and tire damping [N*s/m].
    out : ndarray, shape (4, 4)
        Overwritten; units [1/s] and [1/s^2] as the state's rows dictate.
    """
    out[0, 0] = 0.0
    out[0, 1] = 1.0
    out[0, 2] = 0.0
    out[0, 3] = 0.0
    out[1, 0] = -k1 / ms
    out[1, 1] = -b1 / ms
    out[1, 2] = k1 / ms
    out[1, 3] = b1 / ms
    out[2, 0] = 0.0
    out[2, 1] = 0.0
    out[2, 2] = 0.0
    out[2, 3] = 1.0
    out[3, 0] = k1 / mu
    out[3, 1] = b1 / mu
    out[3, 2] = -(k1 + k2) / mu
    out[3, 3] = -(b1 + b2) / mu


def state_matrix(ms: float, mu: float, k1: float, k2: float, b1: float, b2: float) -> np.ndarray:
    """State matrix A of ``y' = A y`` for the state ``(y1, v1, y2, v2)`` (``state_matrix_into``).

    Returns
    -------
    a : ndarray, shape (4, 4)
        Units [1/s] and [1/s^2] as the state's rows dictate.
    """
    a = np.empty((4, 4))
    state_matrix_into(ms, mu, k1, k2, b1, b2, a)
    return a


def initial_state(mu: float, b2: float, step_height: float) -> np.ndarray:
    """State ``(y1, v1, y2, v2)`` at t = 0+, just after the ideal step.

    Both masses start at rest at the old road level, so y1 = y2 = -h.  With b2 > 0 the step
    is an impulse ``b2*h*delta(t)`` on the wheel, whose velocity jumps by ``b2*h/mu``.
    """
    return np.array([-step_height, 0.0, -step_height, b2 * step_height / mu])


def _lambda_max_2x2(a: float, b: float, d: float) -> float:
    """Largest eigenvalue of the symmetric matrix [[a, b], [b, d]]."""
    return 0.5 * (a + d) + math.hypot(0.5 * (a - d), b)


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge-Kutta method by its Butcher tableau, entries as exact literals ("1/6").

    Its stability polynomial follows from the tableau alone: for y' = lambda*y one step is
    y <- R(z) y with z = dt*lambda and R(z) = 1 + sum_k (b^T A^(k-1) e) z^k, k = 1..s (A strictly
    lower triangular, so A^s = 0 and R is a polynomial of degree s), computed in exact fractions.

    Parameters
    ----------
    name : str
        As messages name the method ("RK4").
    a : tuple of tuple of str
        Rows of the strictly lower triangle: row i has the i coefficients a_i0 .. a_i,i-1.
    b : tuple of str
        Weights b_0 .. b_(s-1).
    """

    name: str
    a: tuple[tuple[str, ...], ...]
    b: tuple[str, ...]

    def __post_init__(self) -> None:
        if len(self.a) != len(self.b) or any(len(row) != i for i, row in enumerate(self.a)):
            raise ValueError(f"{self.name}: an explicit tableau has rows of 0, 1, .. s - 1 entries and s weights")

    @cached_property
    def stability_coefficients(self) -> tuple[float, ...]:
        """Coefficients of R(z) in ascending powers, 1, b^T e, b^T A e, .. (exact, then rounded)."""
        s = len(self.b)
        a = [[Fraction(x) for x in row] + [Fraction(0)] * (s - len(row)) for row in self.a]
        b = [Fraction(x) for x in self.b]
        v = [Fraction(1)] * s  # A^(k-1) e
        coefficients = [Fraction(1)]
        for _ in range(s):
            coefficients.append(sum((bi * vi for bi, vi in zip(b, v, strict=True)), Fraction(0)))
            v = [sum((a[i][j] * v[j] for j in range(s)), Fraction(0)) for i in range(s)]
        return tuple(float(c) for c in coefficients)

    def amplification(self, z: np.ndarray) -> np.ndarray:
        """|R(z)| at z = dt*lambda (complex array), by Horner."""
        coefficients = self.stability_coefficients
        r = np.full(np.shape(z), coefficients[-1], dtype=complex)
        for c in coefficients[-2::-1]:
            r = r * z + c
        return np.abs(r)


# Classical RK4: its stability polynomial is 1 + z + z^2/2 + z^3/6 + z^4/24.
RK4 = ButcherTableau("RK4", a=((), ("1/2",), ("0", "1/2"), ("0", "0", "1")), b=("1/6", "1/3", "1/3", "1/6"))


@dataclass(frozen=True)
class SpectrumBound:
    """An enclosure of every eigenvalue of A over a box of parameters.

    For ``M y'' + C y' + K y = 0`` with M, C, K symmetric and M > 0, C, K >= 0, every
    eigenvalue solves ``lambda^2 + c*lambda + k = 0`` with c, k the Rayleigh quotients of the
    mass-normalised C and K for its eigenvector, so ``0 <= c <= c_max`` and
    ``0 <= k <= k_max``.  Both maxima grow with k1, k2, b1, b2 and shrink with ms, mu
    (Loewner order), so the worst corner of a box bounds the whole box.
    """

    c_max: float  # largest eigenvalue of M^-1/2 C M^-1/2 [1/s]
    k_max: float  # largest eigenvalue of M^-1/2 K M^-1/2 [1/s^2]

    @classmethod
    def for_box(
        cls, ms_min: float, mu_min: float, k1_max: float, k2_max: float, b1_max: float, b2_max: float
    ) -> SpectrumBound:
        off = -1.0 / math.sqrt(ms_min * mu_min)
        k_max = _lambda_max_2x2(k1_max / ms_min, k1_max * off, (k1_max + k2_max) / mu_min)
        c_max = _lambda_max_2x2(b1_max / ms_min, b1_max * off, (b1_max + b2_max) / mu_min)
        return cls(c_max=c_max, k_max=k_max)

    @property
    def radius(self) -> float:
        """Upper bound on |lambda| [1/s]."""
        return max(math.sqrt(self.k_max), self.c_max)

    def boundary(self, n: int = 4001) -> np.ndarray:
        """Points on the boundary of the enclosure (complex, [1/s]).

        The enclosure is the real segment [-c_max, 0] and the part of the closed left
        half-disc |lambda| <= sqrt(k_max) with Re(lambda) >= -c_max/2.  By the maximum modulus
        principle, |R(dt*lambda)| <= 1 on this boundary implies it inside.
        """
        r = math.sqrt(self.k_max)
        re_min = max(-self.c_max / 2.0, -r)
        theta_end = math.pi - math.acos(min(1.0, -re_min / r)) if r > 0 else math.pi / 2
        theta = np.linspace(math.pi / 2, theta_end, n)
        arc = r * np.exp(1j * theta)
        im_top = math.sqrt(max(r * r - re_min * re_min, 0.0))
        wall = re_min + 1j * np.linspace(-im_top, im_top, n)
        axis = 1j * np.linspace(-r, r, n)
        real = np.linspace(-self.c_max, 0.0, n).astype(complex)
        return np.concatenate([arc, arc.conj(), wall, axis, real])

    def stable(self, dt: float, method: ButcherTableau, boundary: np.ndarray | None = None) -> bool:
        """|R(dt*lambda)| <= 1 on the whole enclosure, R the stability polynomial of ``method``."""
        points = self.boundary() if boundary is None else boundary
        return bool(method.amplification(dt * points).max() <= 1.0 + 1e-12)

    def dt_stability(self, method: ButcherTableau) -> float:
        """Largest dt [s] for which ``method`` is stable on the whole enclosure (bisection)."""
        points = self.boundary()
        lo, hi = 0.0, 3.0 / self.radius
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self.stable(mid, method, points) else (lo, mid)
        return lo

    def dt_resolution(self) -> float:
        """Largest dt [s] giving RK4_STEPS_PER_PERIOD steps per period of the fastest mode."""
        return RESOLUTION_LIMIT / self.radius


def check_solver(
    dt: float, t_end: float, bound: SpectrumBound, worst: str, stability: ButcherTableau | None = RK4
) -> int:
    """Refuse a step or horizon that cannot give trustworthy metrics; return N = round(t_end/dt).

    Parameters
    ----------
    dt : float
        RK4 step [s].
    t_end : float
        Simulated time [s].
    bound : SpectrumBound
        Eigenvalue enclosure of the grid.
    worst : str
        Words naming the grid corner the bound comes from, for the message.
    stability : ButcherTableau or None
        The method whose stability region limits dt; None for a method without a limit (the
        exact exponential).
    """
    for name, value in (("dt", dt), ("t_end", t_end)):
        if not math.isfinite(value) or value <= 0:
            raise ParameterError(f"{name} = {value} s: must be a finite number > 0")
    if dt < MIN_DT:
        raise ParameterError(
            f"dt = {dt:g} s: below {MIN_DT:g} s, shorter than anything the model resolves (and t_k = k*dt loses "
            "its digits); give dt in seconds, e.g. 0.001"
        )
    if t_end < dt:
        raise ParameterError(f"t_end = {t_end:g} s is shorter than one step dt = {dt:g} s")
    steps = t_end / dt  # may be inf (t_end = 1e308): compared before it is rounded
    if not steps <= MAX_STEPS:
        raise ParameterError(
            f"t_end/dt = {steps:.3g} steps: more than 1e8 steps per run; shorten --t-end or lengthen --dt"
        )
    n_steps = round(steps)
    if stability is not None and not bound.stable(dt, stability):  # one check; the bisection only for the message
        dt_stab = bound.dt_stability(stability)
        raise ParameterError(
            f"dt = {dt:g} s is too large: {stability.name} is unstable for the fastest mode "
            f"(|lambda| <= {bound.radius:.4g} 1/s at {worst}); stability needs dt <= {dt_stab:.4g} s"
        )
    dt_res = bound.dt_resolution()
    if dt > dt_res:
        raise ParameterError(
            f"dt = {dt:g} s is too large: the fastest mode (|lambda| <= {bound.radius:.4g} 1/s at "
            f"{worst}) needs {RK4_STEPS_PER_PERIOD} steps per period, dt <= {dt_res:.4g} s"
        )
    if abs(t_end / dt - n_steps) > STEP_TOLERANCE:
        raise ParameterError(
            f"t_end = {t_end:g} s is not a whole number of steps dt = {dt:g} s ({t_end / dt:.6g} steps); "
            f"give a multiple of dt, e.g. t_end = {max(n_steps, 1) * dt:g} s"
        )
    return n_steps
