"""Road inputs: the road height w(t) [m] and its rate w'(t) [m/s] under the wheel, at any time.

Each kind of road is one small frozen dataclass with the same interface (``Road``): ``height(t)``
and ``rate(t)`` are vectorised over t and exact at any time, so at RK4 stage times t, t + dt/2 and
t + dt as well (``stage_table`` evaluates them on the half-step grid for a kernel);
``breakpoints(t_end)`` lists the times where w or w' is not smooth, for solvers that must restart
there; ``jump`` and ``initial_state`` give the state at t = 0+ (every road starts from rest at
static equilibrium with w = 0 before t = 0); ``describe()`` is a JSON-ready dict for file metadata
from which ``road_from_description`` rebuilds the same road.  Parameters are validated in
``__post_init__`` with one-line ``ParameterError`` messages.  Each kind declares its sweep axes
(``Road.axes``), which ``model.py`` collects into ``PARAMETERS`` and ``ROAD_AXES``: a new road is
one more class here and one entry in ``ROADS``.

Conventions: t is in seconds from the start of the run; for t < 0, w = w' = 0; at a breakpoint
the functions return the right limit (so at t = 0, the values at 0+).

This module is numpy only.  It does not integrate (kernels, tests/reference.py), does not know
the vehicle beyond the impulse of a step (``laws.step_initial_state``), and reads no files except
a measured profile's CSV (``ProfileRoad.from_csv``).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import ClassVar

import numpy as np

from qcar_fast.parameter import Parameter, ParameterError

# ISO 8608:2016, Table 1: the geometric mean of Gd(n0) for road classes A..H [m^3], at the
# reference spatial frequency N0.  Each class spans a factor 4 (class limits are the geometric
# means x/÷ 2: A < 32e-6, B 32e-6..128e-6, ...); some authors quote the upper limits instead.
ISO8608_CLASSES: dict[str, float] = {c: 16.0 * 4.0**k * 1e-6 for k, c in enumerate("ABCDEFGH")}
N0 = 0.1  # ISO 8608 reference spatial frequency n0 [cycles/m]
WAVINESS = 2.0  # ISO 8608 waviness w in Gd(n) = Gd(n0)*(n/n0)^-w [1]
ISO_N_MIN = 0.011  # lowest spatial frequency of the realisation [cycles/m] (ISO 8608's band)
ISO_N_MAX = 2.83  # highest spatial frequency of the realisation [cycles/m]
ISO_COMPONENTS = 256  # sinusoids in a realisation: one per log-spaced band, 2.2 % wide each
MAX_PROFILE_RISE = 10_000.0  # [m] a measured profile's heights stay this close to its first (any road on land)
ISO_PERIOD = 10_000.0  # frequencies are multiples of 1/ISO_PERIOD [cycles/m]: the road repeats every 10 km
# The driving speed, an axis of every road driven over (bump, ISO 8608, profile): one parameter.
SPEED = Parameter("m/s", "driving speed V", 1e-3, 200.0, "positive", (10.0,), label="driving speed V")


def _check_finite(name: str, value: float, unit: str, rule: str = "any") -> float:
    """Refuse a non-finite value, or one breaking ``rule`` ('any', 'positive', 'nonneg', 'nonzero')."""
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name} = {value} {unit}: must be a finite number")
    bad = {"positive": value <= 0, "nonneg": value < 0, "nonzero": value == 0}.get(rule, False)
    if bad:
        words = {"positive": "> 0", "nonneg": ">= 0", "nonzero": "non-zero"}[rule]
        raise ParameterError(f"{name} = {value:g} {unit}: must be {words}")
    return value


def _times(t: np.ndarray | float) -> np.ndarray:
    return np.asarray(t, dtype=np.float64)


def iso8608_gd0(road_class: str) -> float:
    """Gd(n0) [m^3] of ISO 8608 road class ``road_class`` (A..H): 16*4^k*1e-6, k = 0 for A."""
    key = str(road_class).strip().upper()
    if key not in ISO8608_CLASSES:
        raise ParameterError(f"road class {road_class!r} is not an ISO 8608 class; known: A..H")
    return ISO8608_CLASSES[key]


def iso8608_class(gd0: float) -> str | None:
    """The ISO 8608 class A..H whose Gd(n0) (``iso8608_gd0``) is ``gd0`` [m^3] (to 1e-9
    relative), or None if it is no class's geometric mean."""
    for name, value in ISO8608_CLASSES.items():
        if math.isclose(float(gd0), value, rel_tol=1e-9):
            return name
    return None


def iso8608_psd(n: np.ndarray | float, gd0: float) -> np.ndarray:
    """ISO 8608 displacement PSD Gd(n) = Gd(n0)*(n/n0)^-2 [m^3] at spatial frequency n [cycles/m]."""
    return gd0 * (np.asarray(n, dtype=np.float64) / N0) ** -WAVINESS


def iso8608_band_power(n_lo: np.ndarray | float, n_hi: np.ndarray | float, gd0: float) -> np.ndarray:
    """Integral of Gd(n) over [n_lo, n_hi] [m^2]: Gd(n0)*n0^2*(1/n_lo - 1/n_hi), closed form for w = 2."""
    return gd0 * N0**2 * (1.0 / np.asarray(n_lo, dtype=np.float64) - 1.0 / np.asarray(n_hi, dtype=np.float64))


class Road:
    """Interface of every road kind (subclasses are frozen dataclasses).

    A road kind declares its sweep axes in ``axes`` (name -> ``Parameter``: unit, description,
    physical bounds, rule, default, figure label), each also a field of the dataclass; they
    become columns of its grids, CLI options and ``model.PARAMETERS`` entries (``model.add_road``),
    and ``check_axes`` and ``describe`` read them.
    """

    kind: ClassVar[str] = ""
    axes: ClassVar[dict[str, Parameter]] = {}

    def check_axes(self) -> None:
        """Refuse a value of an axis that is not finite or breaks its rule (one-line errors)."""
        for name, spec in self.axes.items():
            _check_finite(name, getattr(self, name), spec.unit, spec.rule)

    def height(self, t: np.ndarray | float) -> np.ndarray:
        """Road height w(t) [m] at times t [s] (any shape); 0 for t < 0, right limit at breakpoints."""
        raise NotImplementedError

    def rate(self, t: np.ndarray | float) -> np.ndarray:
        """Road rate w'(t) [m/s] at times t [s]; 0 for t < 0, right limit at breakpoints."""
        raise NotImplementedError

    def evaluate(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(w(t), w'(t)) together."""
        return self.height(t), self.rate(t)

    def breakpoints(self, t_end: float) -> np.ndarray:
        """Sorted times in (0, t_end) [s] where w or w' (or w'') is not smooth; t = 0 is implied."""
        return np.empty(0)

    def rate_on(self, t: np.ndarray | float, t_lo: float, t_hi: float) -> np.ndarray:
        """w'(t) [m/s] of the smooth piece between consecutive breakpoints t_lo < t_hi, at t in [t_lo, t_hi].

        At the piece's ends this is the one-sided limit from inside the piece, which a solver
        integrating that piece needs (its last stage is at t_hi).  w itself is continuous at every
        breakpoint after t = 0, and so is w' for every road but a measured profile (which overrides
        this); for those, the piece's rate is simply ``rate``.
        """
        return self.rate(t)

    @property
    def jump(self) -> float:
        """w(0+) - w(0-) [m]: non-zero only for a step, whose b2 term is then an impulse."""
        return 0.0

    def initial_state(self, mu: float, b2: float) -> tuple[float, float, float, float]:
        """(x1, v1, x2, v2) at t = 0+ from rest: the wheel velocity jumps by b2*jump/mu."""
        return (0.0, 0.0, 0.0, b2 * self.jump / mu)

    def check_horizon(self, t_end: float) -> None:
        """Refuse a run length the road cannot serve (a measured profile too short); else nothing."""

    def stage_table(self, dt: float, n_steps: int, dtype: type = np.float64) -> tuple[np.ndarray, np.ndarray]:
        """w and w' at every RK4 stage time t_j = j*dt/2, j = 0..2*n_steps (row 0 is t = 0+).

        Stage times of step k (from t_k = k*dt) are rows 2k, 2k + 1 (twice) and 2k + 2; the same
        arrays serve every lane of a block.

        Returns
        -------
        w, w_dot : ndarray, shape (2*n_steps + 1,)
            Road height [m] and rate [m/s], of ``dtype``.
        """
        t = np.arange(2 * n_steps + 1) * (0.5 * dt)
        w, w_dot = self.evaluate(t)
        return w.astype(dtype), w_dot.astype(dtype)

    def located_tables(self, dt: float, n_steps: int, dtype: type = np.float64) -> tuple[np.ndarray, np.ndarray]:
        """``stage_table`` with a breakpoint section appended, for the switch-located kernels
        (``kernels.located.located_road``): one row of six values in each table per step that a
        breakpoint falls strictly inside, in step order.  w: step number k, the fraction theta of
        the step, then the height at theta/2, theta (twice) and (1 + theta)/2 of the step; w': k,
        theta, the rate at theta/2 and the left limit at theta (the piece before), the right limit
        at theta and the rate at (1 + theta)/2 (the piece after).  A breakpoint on the sample grid
        needs no row; a step holding two or more keeps plain RK4 there (none of them is split).
        """
        w, w_dot = self.stage_table(dt, n_steps, dtype)
        t_b = self.breakpoints(n_steps * dt)
        k = np.floor(t_b / dt)
        theta = t_b / dt - k
        inside = (theta > 1e-9) & (theta < 1.0 - 1e-9)
        k, theta, t_b = k[inside], theta[inside], t_b[inside]
        steps, counts = np.unique(k, return_counts=True)
        alone = np.isin(k, steps[counts == 1])
        k, theta, t_b = k[alone], theta[alone], t_b[alone]
        if k.size == 0:
            return w, w_dot
        t0, t1 = k * dt, (k + 1) * dt
        ta, tc = 0.5 * (t0 + t_b), 0.5 * (t_b + t1)
        hw = np.column_stack([k, theta, self.height(ta), self.height(t_b), self.height(t_b), self.height(tc)])
        hv = np.column_stack(
            [k, theta, self.rate_on(ta, t0, t_b), self.rate_on(t_b, t0, t_b), self.rate_on(t_b, t_b, t1),
             self.rate_on(tc, t_b, t1)]
        )  # fmt: skip
        return np.concatenate([w, hw.ravel().astype(dtype)]), np.concatenate([w_dot, hv.ravel().astype(dtype)])

    def describe(self) -> dict[str, object]:
        """JSON-ready description of the road (``road_from_description`` rebuilds it): its kind
        and axis values."""
        return {"kind": self.kind, **{name: getattr(self, name) for name in self.axes}}


@dataclass(frozen=True)
class StepRoad(Road):
    """Ideal step: w = h for t > 0 (the paper's input).

    With tire damping b2 > 0, the step's w' is h*delta(t): the wheel velocity is b2*h/mu at 0+
    (``initial_state``) and w' = 0 after.

    Parameters
    ----------
    step_height : float
        h [m], > 0.
    """

    kind: ClassVar[str] = "step"
    axes: ClassVar[dict[str, Parameter]] = {
        "step_height": Parameter(
            "m", "height h of the ideal road step at t = 0", 1e-6, 1.0, "positive", (0.1,), label="step height h"
        ),
    }
    step_height: float = 0.1

    def __post_init__(self) -> None:
        self.check_axes()

    def height(self, t: np.ndarray | float) -> np.ndarray:
        return np.where(_times(t) >= 0, self.step_height, 0.0)

    def rate(self, t: np.ndarray | float) -> np.ndarray:
        return np.zeros_like(_times(t))

    @property
    def jump(self) -> float:
        return float(self.step_height)


@dataclass(frozen=True)
class BumpRoad(Road):
    """1 - cos bump: w = (H/2)*(1 - cos(2*pi*V*(t - t0)/L)) for 0 <= V*(t - t0) <= L, else 0.

    H < 0 is a pothole.  w and w' are continuous everywhere; w'' jumps at the
    bump's start t0 and end t0 + L/V, the breakpoints.

    Parameters
    ----------
    bump_height : float
        H [m], non-zero (negative: pothole).
    bump_length : float
        L [m], > 0.
    speed : float
        V [m/s], > 0.
    road_delay : float
        t0 [s], >= 0: when the wheel reaches the bump.
    """

    kind: ClassVar[str] = "bump"
    axes: ClassVar[dict[str, Parameter]] = {
        "bump_height": Parameter(
            "m", "height H of the 1 - cos bump (negative: pothole)", -1.0, 1.0, "nonzero", (0.05,), "bump height H"
        ),
        "bump_length": Parameter(
            "m", "length L of the bump along the road", 1e-3, 1e3, "positive", (0.5,), label="bump length L"
        ),
        "speed": SPEED,
        "road_delay": Parameter(
            "s", "time t0 at which the wheel reaches the bump", 0.0, 1e4, "nonneg", (0.0,), label="bump arrival time t0"
        ),
    }
    bump_height: float = 0.05
    bump_length: float = 0.5
    speed: float = 10.0
    road_delay: float = 0.0

    def __post_init__(self) -> None:
        self.check_axes()

    @property
    def duration(self) -> float:
        """Time the wheel spends on the bump, L/V [s]."""
        return self.bump_length / self.speed

    def _phase(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        tau = _times(t) - self.road_delay
        on = (tau >= 0) & (tau <= self.duration)
        return 2.0 * np.pi * self.speed * tau / self.bump_length, on

    def height(self, t: np.ndarray | float) -> np.ndarray:
        phase, on = self._phase(t)
        return np.where(on, 0.5 * self.bump_height * (1.0 - np.cos(phase)), 0.0)

    def rate(self, t: np.ndarray | float) -> np.ndarray:
        phase, on = self._phase(t)
        omega = 2.0 * np.pi * self.speed / self.bump_length
        return np.where(on, 0.5 * self.bump_height * omega * np.sin(phase), 0.0)

    def breakpoints(self, t_end: float) -> np.ndarray:
        times = np.array([self.road_delay, self.road_delay + self.duration])
        return times[(times > 0) & (times < t_end)]


@dataclass(frozen=True)
class SineRoad(Road):
    """Sine: w = A*sin(2*pi*f*t) for t >= 0.

    w is continuous at t = 0 (no impulse); w' jumps from 0 to 2*pi*f*A there.

    Parameters
    ----------
    sine_amplitude : float
        A [m], > 0.
    sine_freq : float
        f [Hz], > 0.
    """

    kind: ClassVar[str] = "sine"
    axes: ClassVar[dict[str, Parameter]] = {
        "sine_amplitude": Parameter(
            "m", "amplitude A of the sine road", 1e-6, 1.0, "positive", (0.01,), label="sine road amplitude A"
        ),
        "sine_freq": Parameter(
            "Hz", "frequency f of the sine road", 1e-3, 1e3, "positive", (1.0,), label="sine road frequency f"
        ),
    }
    sine_amplitude: float = 0.01
    sine_freq: float = 1.0

    def __post_init__(self) -> None:
        self.check_axes()

    def height(self, t: np.ndarray | float) -> np.ndarray:
        t = _times(t)
        return np.where(t >= 0, self.sine_amplitude * np.sin(2.0 * np.pi * self.sine_freq * t), 0.0)

    def rate(self, t: np.ndarray | float) -> np.ndarray:
        t = _times(t)
        omega = 2.0 * np.pi * self.sine_freq
        return np.where(t >= 0, self.sine_amplitude * omega * np.cos(omega * t), 0.0)


@dataclass(frozen=True)
class Iso8608Road(Road):
    """Random road of ISO 8608 roughness Gd(n0) [m^3], driven at speed V, as a sum of sinusoids.

    Elevation along the road (ISO 8608:2016, Annex; the usual harmonic superposition)::

        z(x) = sum_i A_i*cos(2*pi*n_i*x + phi_i),   A_i = sqrt(2*integral of Gd(n) over band i)
        w(t) = z(V*t) - z(0),  w'(t) = V*z'(V*t)          (t >= 0; the road starts at w = 0)

    The band [n_min, n_max] = [0.011, 2.83] cycles/m is cut into ``n_components`` = 256 bands of
    equal width in log(n) (2.2 % each); component i sits at the geometric centre of band i,
    rounded to a multiple of 1/ISO_PERIOD (so the road repeats every 10 km, and over one period
    its variance is exactly the integral of Gd over the band; for w = 2 the geometric centre gives
    Gd(n_i)*dn_i = the band integral exactly, before the rounding, which moves n_i by < 0.5e-4
    cycles/m and never out of its band).  The phases phi_i are
    ``numpy.random.default_rng(seed).uniform(0, 2*pi, n_components)``.  The spatial profile z(x)
    depends only on (gd0, seed, n_components, n_min, n_max), not on the speed: every combination
    of a sweep, at every speed, drives over the same road.

    Parameters
    ----------
    gd0 : float
        Gd(n0) [m^3] at n0 = 0.1 cycles/m, > 0 (``from_class`` sets it from a class A..H).
    speed : float
        V [m/s], > 0.
    seed : int
        Seed of the phases, >= 0.
    n_components, n_min, n_max
        Number of sinusoids and the spatial band [cycles/m]; the defaults are ISO 8608's band.
    road_class : str or None
        The class gd0 came from, for the metadata; must match gd0 if given.
    """

    kind: ClassVar[str] = "iso8608"
    axes: ClassVar[dict[str, Parameter]] = {
        "gd0": Parameter(
            "m^3",
            "ISO 8608 displacement PSD Gd(n0) at n0 = 0.1 cycles/m",
            1e-9,
            1.0,
            "positive",
            (256e-6,),
            label="road roughness Gd(n0)",
        ),
        "speed": replace(SPEED, default=(20.0,)),
    }
    gd0: float = ISO8608_CLASSES["C"]
    speed: float = 20.0
    seed: int = 0
    n_components: int = ISO_COMPONENTS
    n_min: float = ISO_N_MIN
    n_max: float = ISO_N_MAX
    road_class: str | None = None
    frequencies: np.ndarray = field(init=False, repr=False, compare=False)  # n_i [cycles/m]
    band_edges: np.ndarray = field(init=False, repr=False, compare=False)  # n_components + 1 [cycles/m]
    amplitudes: np.ndarray = field(init=False, repr=False, compare=False)  # A_i [m]
    phases: np.ndarray = field(init=False, repr=False, compare=False)  # phi_i [rad]

    def __post_init__(self) -> None:
        self.check_axes()
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool) or self.seed < 0:
            raise ParameterError(f"road_seed = {self.seed!r}: must be an integer >= 0")
        if not isinstance(self.n_components, (int, np.integer)) or not 1 <= self.n_components <= 100_000:
            raise ParameterError(f"n_components = {self.n_components!r}: must be an integer in 1..100000")
        _check_finite("n_min", self.n_min, "cycles/m", "positive")
        _check_finite("n_max", self.n_max, "cycles/m", "positive")
        if self.n_max <= self.n_min:
            raise ParameterError(f"n_max = {self.n_max:g} cycles/m must exceed n_min = {self.n_min:g} cycles/m")
        if self.road_class is not None and iso8608_gd0(self.road_class) != self.gd0:
            raise ParameterError(
                f"gd0 = {self.gd0:g} m^3 does not match road class {self.road_class} "
                f"({iso8608_gd0(self.road_class):g} m^3); give one or the other"
            )
        edges = np.geomspace(self.n_min, self.n_max, self.n_components + 1)
        centres = np.sqrt(edges[:-1] * edges[1:])
        freqs = np.round(centres * ISO_PERIOD) / ISO_PERIOD
        if np.any(np.diff(freqs) <= 0) or freqs[0] <= 0:
            raise ParameterError(
                f"n_components = {self.n_components}: bands narrower than 1/{ISO_PERIOD:g} cycles/m; use fewer"
            )
        amplitudes = np.sqrt(2.0 * iso8608_band_power(edges[:-1], edges[1:], self.gd0))
        phases = np.random.default_rng(int(self.seed)).uniform(0.0, 2.0 * np.pi, int(self.n_components))
        for name, value in (("frequencies", freqs), ("band_edges", edges), ("amplitudes", amplitudes)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "phases", phases)

    @classmethod
    def from_class(cls, road_class: str, speed: float, seed: int = 0, **kwargs: object) -> Iso8608Road:
        """The road of ISO 8608 class A..H (Gd(n0) = 16*4^k*1e-6 m^3, k = 0 for A)."""
        key = str(road_class).strip().upper()
        return cls(gd0=iso8608_gd0(key), speed=speed, seed=seed, road_class=key, **kwargs)

    @property
    def variance(self) -> float:
        """Variance of z over one period [m^2]: sum A_i^2/2 = integral of Gd over [n_min, n_max]."""
        return float(np.sum(self.amplitudes**2) / 2.0)

    def elevation(self, x: np.ndarray | float, chunk: int = 4096) -> np.ndarray:
        """Spatial profile z(x) [m] at positions x [m] along the road (any shape)."""
        return self._sum(np.asarray(x, dtype=np.float64), np.cos, chunk)

    def elevation_slope(self, x: np.ndarray | float, chunk: int = 4096) -> np.ndarray:
        """dz/dx [1] at positions x [m]."""
        return self._sum(np.asarray(x, dtype=np.float64), _minus_sin, chunk, derivative=True)

    def _sum(self, x: np.ndarray, fn, chunk: int, derivative: bool = False) -> np.ndarray:
        flat = x.ravel()
        out = np.empty_like(flat)
        coef = self.amplitudes * (2.0 * np.pi * self.frequencies if derivative else 1.0)
        omega = 2.0 * np.pi * self.frequencies
        for start in range(0, flat.size, chunk):  # bounded memory: chunk x n_components at a time
            xs = flat[start : start + chunk]
            out[start : start + chunk] = fn(np.outer(xs, omega) + self.phases) @ coef
        return out.reshape(x.shape)

    def height(self, t: np.ndarray | float) -> np.ndarray:
        t = _times(t)
        z0 = float(self.elevation(np.zeros(1))[0])
        return np.where(t >= 0, self.elevation(self.speed * np.maximum(t, 0.0)) - z0, 0.0)

    def rate(self, t: np.ndarray | float) -> np.ndarray:
        t = _times(t)
        return np.where(t >= 0, self.speed * self.elevation_slope(self.speed * np.maximum(t, 0.0)), 0.0)

    def describe(self) -> dict[str, object]:
        return {
            "kind": self.kind,
            "gd0": self.gd0,
            "road_class": self.road_class,
            "speed": self.speed,
            "seed": int(self.seed),
            "n_components": int(self.n_components),
            "n_min": self.n_min,
            "n_max": self.n_max,
            "n0": N0,
            "waviness": WAVINESS,
            "period_m": ISO_PERIOD,
            "spacing": "geometric band centres, rounded to multiples of 1/period_m",
            "phases": "numpy.random.default_rng(seed).uniform(0, 2*pi, n_components)",
        }


def _minus_sin(a: np.ndarray) -> np.ndarray:
    return -np.sin(a)


@dataclass(frozen=True, eq=False)
class ProfileRoad(Road):
    """Measured road: elevation z [m] at positions x [m], driven at speed V, linear interpolation.

    The wheel is at x[0] at t = 0 and at x[0] + V*t later; w(t) = z(x[0] + V*t) - z[0], so the
    road starts at w = 0.  w' is piecewise constant, V times the segment's slope; the knots are
    the breakpoints.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Positions [m], strictly increasing, n >= 2.
    z : ndarray, shape (n,)
        Elevations [m], finite.
    speed : float
        V [m/s], > 0.
    source : str
        Where the data came from (a path), for the metadata.
    """

    kind: ClassVar[str] = "profile"
    axes: ClassVar[dict[str, Parameter]] = {"speed": SPEED}
    x: np.ndarray = field(repr=False)
    z: np.ndarray = field(repr=False)
    speed: float = 10.0
    source: str = ""

    def __post_init__(self) -> None:
        x = np.array(self.x, dtype=np.float64).ravel()
        z = np.array(self.z, dtype=np.float64).ravel()
        name = f"profile {self.source}" if self.source else "profile"
        if x.size != z.size:
            raise ParameterError(f"{name}: {x.size} positions but {z.size} elevations")
        if x.size < 2:
            raise ParameterError(f"{name}: needs at least 2 points, has {x.size}")
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise ParameterError(f"{name}: x[{bad[0]}] = {x[bad[0]]} is not a finite number")
        bad = np.flatnonzero(~np.isfinite(z))
        if bad.size:
            raise ParameterError(f"{name}: z[{bad[0]}] = {z[bad[0]]} is not a finite number")
        bad = np.flatnonzero(np.abs(z - z[0]) > MAX_PROFILE_RISE)
        if bad.size:
            raise ParameterError(
                f"{name}: z[{bad[0]}] = {z[bad[0]]:g} m is {abs(z[bad[0]] - z[0]):g} m from z[0] = {z[0]:g} m; a road "
                f"profile stays within {MAX_PROFILE_RISE:g} m of its start (are the units metres?)"
            )
        bad = np.flatnonzero(np.diff(x) <= 0)
        if bad.size:
            i = bad[0] + 1
            raise ParameterError(
                f"{name}: x must increase strictly, but x[{i}] = {x[i]:g} m follows x[{i - 1}] = {x[i - 1]:g} m"
            )
        self.check_axes()
        x.flags.writeable = False
        z.flags.writeable = False
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "z", z)

    @classmethod
    def from_csv(cls, path: str | Path, speed: float) -> ProfileRoad:
        """Read a profile from a CSV file of two columns x [m], z [m]; one header line is allowed."""
        from qcar_fast import untrusted

        path = Path(path)
        lines = untrusted.read_text(path, "profile").splitlines()
        rows = [line for line in lines if line.strip() and not line.lstrip().startswith("#")]
        if rows and not _is_number(rows[0].split(",")[0]):
            rows = rows[1:]  # a header
        x, z = [], []
        for number, row in enumerate(rows, start=1):
            cells = row.split(",")
            if len(cells) != 2 or not _is_number(cells[0]) or not _is_number(cells[1]):
                what = f"has {len(cells)} columns, not" if len(cells) > 2 else "is not"
                raise ParameterError(
                    f"profile {path}: data row {number} {what} two numbers x, z (plain decimals: ASCII digits, no "
                    f"1_000 groups): {row.strip()[:80]!r}"
                )
            x.append(float(cells[0]))
            z.append(float(cells[1]))
        return cls(x=np.array(x), z=np.array(z), speed=speed, source=str(path))

    @property
    def length(self) -> float:
        """Length of road the profile covers, x[-1] - x[0] [m]."""
        return float(self.x[-1] - self.x[0])

    def check_horizon(self, t_end: float) -> None:
        needed = self.speed * t_end
        if needed > self.length * (1.0 + 1e-12):
            name = f"profile {self.source}" if self.source else "profile"
            raise ParameterError(
                f"{name}: covers {self.length:g} m of road, but speed*t_end = "
                f"{self.speed:g} m/s * {t_end:g} s = {needed:g} m"
            )

    def _segment(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pos = self.x[0] + self.speed * np.maximum(t, 0.0)
        seg = np.clip(np.searchsorted(self.x, pos, side="right") - 1, 0, self.x.size - 2)
        return pos, seg

    def height(self, t: np.ndarray | float) -> np.ndarray:
        t = _times(t)
        pos, seg = self._segment(t)
        slope = (self.z[seg + 1] - self.z[seg]) / (self.x[seg + 1] - self.x[seg])
        return np.where(t >= 0, self.z[seg] + slope * (pos - self.x[seg]) - self.z[0], 0.0)

    def rate(self, t: np.ndarray | float) -> np.ndarray:
        t = _times(t)
        _, seg = self._segment(t)
        slope = (self.z[seg + 1] - self.z[seg]) / (self.x[seg + 1] - self.x[seg])
        return np.where(t >= 0, self.speed * slope, 0.0)

    def breakpoints(self, t_end: float) -> np.ndarray:
        times = (self.x[1:-1] - self.x[0]) / self.speed
        return times[(times > 0) & (times < t_end)]

    def rate_on(self, t: np.ndarray | float, t_lo: float, t_hi: float) -> np.ndarray:
        # w' is constant on a piece: the slope of the segment under the piece's midpoint
        return np.broadcast_to(self.rate(0.5 * (t_lo + t_hi)), np.shape(t)).copy()

    def checksum(self) -> str:
        """sha256 of the float64 bytes of x then z, to recognise the data when it is read again."""
        return hashlib.sha256(self.x.tobytes() + self.z.tobytes()).hexdigest()

    def describe(self) -> dict[str, object]:
        return {
            "kind": self.kind,
            "speed": self.speed,
            "source": self.source,
            "n_points": int(self.x.size),
            "x_first": float(self.x[0]),
            "x_last": float(self.x[-1]),
            "sha256": self.checksum(),
        }


def _is_number(text: str) -> bool:
    """A plain decimal number: what float() reads, less its digit groups (1_000) and non-ASCII
    digits (fullwidth 1); nan and inf are read, and refused as not finite with their row."""
    text = text.strip()
    if not text.isascii() or "_" in text:
        return False
    try:
        float(text)
    except ValueError:
        return False
    return True


ROADS: dict[str, type[Road]] = {
    cls.kind: cls for cls in (StepRoad, BumpRoad, SineRoad, Iso8608Road, ProfileRoad)
}  # kind -> class: a new road is one class above (with its axes) and one entry here


def road_from_description(description: dict[str, object]) -> Road:
    """Rebuild a road from ``Road.describe()`` (a profile re-reads its file and checks its sha256)."""
    d = dict(description)
    kind = d.pop("kind", None)
    if kind not in ROADS:
        raise ParameterError(f"road kind {kind!r} is unknown; known: {', '.join(ROADS)}")
    if kind == "profile":
        road = ProfileRoad.from_csv(str(d["source"]), float(d["speed"]))  # type: ignore[arg-type]
        if road.checksum() != d.get("sha256"):
            raise ParameterError(f"profile {d['source']}: the file has changed since the run (sha256 differs)")
        return road
    if kind == "iso8608":
        keep = ("gd0", "road_class", "speed", "seed", "n_components", "n_min", "n_max")
        return Iso8608Road(**{k: d[k] for k in keep if k in d})  # type: ignore[arg-type]
    return ROADS[kind](**d)  # type: ignore[arg-type]
