"""The force laws of the general quarter car in force form, with their parameters: a reference for the tests.

``ForceLaws`` says which tire, damper and stops a run uses and evaluates each law as its
definition reads (plain numpy, element-wise, a branch per case where the definition has one).
The package does not use it: the kernels' lane form is ``qcar_fast.laws``; the event-located
solver (tests/reference.py) takes its parameters from here and writes its own mode-frozen form
of the laws, and tests/test_reference_laws.py holds the two forms equal.

The laws, forces in [N], s = x1 - x2 the suspension travel (negative: compressed), s' its rate::

    D(s')  = b1*s' (s' < 0), r*b1*s' (s' > 0)                      passive damper
    D(s')  = damper_scale * C(s'), C piecewise linear through the   measured damper curve
             knots (v_i, f_i), the end segments continued
    D      = c*s', c = clip(c_sky*x1'/s', c_min, c_max)             skyhook
             if x1'*s' > 0, else c_min
    D      = c*s', c = clip(-c_ground*x2'/s', c_min, c_max)         groundhook
             if x2'*s' < 0, else c_min
    S(s)   = k_stop*d + k3*d^3, d = -s - gap > 0, else 0            bump stop (pushes apart)
    T(s)   = k_top*(s - top_gap) if s > top_gap, else 0             top-out stop (pulls together)
    ms*x1'' = -k1*s - D + S - T
    mu*x2'' =  k1*s + D - S + T + F - Fs

and the tire F as in ``qcar_fast.laws`` (L2), (L3).  Not for user input (``qcar_fast.model``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qcar_fast.model import ParameterError

TIRE_LAWS = ("linear", "contact")  # the glued tire (L2) and the tire that can leave the ground (L3)
DAMPER_LAWS = ("passive", "skyhook", "groundhook")  # b1 and r (or a measured curve), and the two semi-active laws
SEMI_ACTIVE_GAINS = ("c_sky", "c_ground", "c_min", "c_max")  # [N*s/m], used by the semi-active laws only


def _finite(name: str, value: float, unit: str, lowest: float = 0.0) -> None:
    if not (math.isfinite(value) and value >= lowest):
        raise ParameterError(f"{name} = {value} {unit}: must be a finite number >= {lowest:g}")


@dataclass(frozen=True)
class ForceLaws:
    """Which tire, damper and stop laws a run uses, with their parameters.

    The defaults are the paper's laws; every law added after them is off by default.

    Parameters
    ----------
    tire : str
        ``"linear"`` (L2, default, the paper's) or ``"contact"`` (L3).
    rebound_ratio : float
        Passive damper rebound ratio r [1], (L4); 1 is the paper's symmetric damper.
    stop_gap : float or None
        Bump-stop gap [m], (L5); None (default): no stop.
    stop_k : float
        Bump-stop stiffness [N/m]; must be > 0 when a gap is given.
    damper : str
        ``"passive"`` (default: b1 and r, or ``damper_curve``), ``"skyhook"`` or ``"groundhook"``.
    c_sky, c_ground : float
        Skyhook and groundhook gains [N*s/m], >= 0, each for its own law only.
    c_min, c_max : float
        The least and greatest damping a semi-active damper can give [N*s/m], 0 <= c_min <= c_max.
    damper_curve : tuple or None
        ``(velocities, forces)`` of a measured curve's knots ([m/s], [N]; velocity strictly
        increasing through (0, 0), force nondecreasing), or a ``qcar_fast.damper_curve.DamperCurve``;
        None (default): b1 and r.
    damper_scale : float
        Multiplies the measured curve's force [-], > 0; 1 without a curve.
    stop_k3 : float
        Cubic bump-stop stiffness [N/m^3], >= 0: adds k3*d^3 to the stop force (needs a stop).
    topout_gap : float or None
        Extension s [m] beyond which the top-out (rebound) stop pulls; None (default): none.
    topout_k : float
        Top-out stop stiffness [N/m]; must be > 0 when a top-out gap is given.
    """

    tire: str = "linear"
    rebound_ratio: float = 1.0
    stop_gap: float | None = None
    stop_k: float = 0.0
    damper: str = "passive"
    c_sky: float = 0.0
    c_ground: float = 0.0
    c_min: float = 0.0
    c_max: float = 0.0
    damper_curve: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    damper_scale: float = 1.0
    stop_k3: float = 0.0
    topout_gap: float | None = None
    topout_k: float = 0.0

    def __post_init__(self) -> None:
        if self.tire not in TIRE_LAWS:
            raise ParameterError(f"tire law {self.tire!r} is unknown; known: {', '.join(TIRE_LAWS)}")
        r = self.rebound_ratio
        if not (math.isfinite(r) and r > 0):
            raise ParameterError(f"rebound_ratio = {r}: must be a finite number > 0")
        self._check_damper()
        self._check_stops()

    def _check_damper(self) -> None:
        if self.damper not in DAMPER_LAWS:
            raise ParameterError(f"damper law {self.damper!r} is unknown; known: {', '.join(DAMPER_LAWS)}")
        for name in SEMI_ACTIVE_GAINS:
            _finite(name, getattr(self, name), "N*s/m")
        gains = {"skyhook": ("c_sky",), "groundhook": ("c_ground",)}.get(self.damper, ())
        if self.damper == "passive":
            given = [name for name in SEMI_ACTIVE_GAINS if getattr(self, name) != 0.0]
        else:
            given = [name for name in ("c_sky", "c_ground") if name not in gains and getattr(self, name) != 0.0]
            if self.c_min > self.c_max:
                raise ParameterError(f"c_min = {self.c_min:g} N*s/m exceeds c_max = {self.c_max:g} N*s/m")
        if given:
            raise ParameterError(f"{', '.join(given)} given without the damper law that uses it")
        if self.damper_curve is None:
            if self.damper_scale != 1.0:
                raise ParameterError(f"damper_scale = {self.damper_scale:g} given without a damper curve")
        else:
            velocity, force = self._curve_knots(self.damper_curve)
            object.__setattr__(self, "damper_curve", (velocity, force))
            if self.damper != "passive":
                raise ParameterError(f"a damper curve with the {self.damper} law: choose one")
            if not (math.isfinite(self.damper_scale) and self.damper_scale > 0):
                raise ParameterError(f"damper_scale = {self.damper_scale}: must be a finite number > 0")
        if self.rebound_ratio != 1.0 and not self.passive_b1:
            raise ParameterError(f"rebound_ratio = {self.rebound_ratio:g} with a damper that does not use b1")

    @staticmethod
    def _curve_knots(curve: object) -> tuple[tuple[float, ...], tuple[float, ...]]:
        velocity, force = (curve.velocity, curve.force) if hasattr(curve, "velocity") else curve  # type: ignore[attr-defined]
        v, f = tuple(float(x) for x in velocity), tuple(float(x) for x in force)
        if len(v) != len(f) or len(v) < 2 or not all(math.isfinite(x) for x in v + f):
            raise ParameterError("damper curve: needs >= 2 knots of two finite numbers each")
        if any(b <= a for a, b in zip(v, v[1:], strict=False)) or any(b < a for a, b in zip(f, f[1:], strict=False)):
            raise ParameterError("damper curve: velocity must increase strictly and force must not decrease")
        if 0.0 not in v or f[v.index(0.0)] != 0.0:
            raise ParameterError("damper curve: must pass through the knot (0 m/s, 0 N)")
        return v, f

    def _check_stops(self) -> None:
        _finite("stop_k3", self.stop_k3, "N/m^3")
        if self.stop_gap is None:
            if self.stop_k != 0.0:
                raise ParameterError(f"stop_k = {self.stop_k:g} N/m given without a stop_gap")
            if self.stop_k3 != 0.0:
                raise ParameterError(f"stop_k3 = {self.stop_k3:g} N/m^3 given without a stop_gap")
        else:
            if not (math.isfinite(self.stop_gap) and self.stop_gap >= 0):
                raise ParameterError(f"stop_gap = {self.stop_gap} m: must be a finite number >= 0")
            if not (math.isfinite(self.stop_k) and self.stop_k > 0):
                raise ParameterError(f"stop_k = {self.stop_k} N/m: must be a finite number > 0 with a stop")
        if self.topout_gap is None:
            if self.topout_k != 0.0:
                raise ParameterError(f"topout_k = {self.topout_k:g} N/m given without a topout_gap")
        else:
            _finite("topout_gap", self.topout_gap, "m")
            if not (math.isfinite(self.topout_k) and self.topout_k > 0):
                raise ParameterError(f"topout_k = {self.topout_k} N/m: must be a finite number > 0 with a top-out stop")

    @property
    def contact(self) -> bool:
        """True for the contact tire (L3)."""
        return self.tire == "contact"

    @property
    def has_stop(self) -> bool:
        """True if a bump stop is fitted."""
        return self.stop_gap is not None

    @property
    def has_topout(self) -> bool:
        """True if a top-out (rebound) stop is fitted."""
        return self.topout_gap is not None

    @property
    def passive_b1(self) -> bool:
        """True if the damper is b1 and r (L4): passive, no measured curve."""
        return self.damper == "passive" and self.damper_curve is None

    @property
    def is_linear(self) -> bool:
        """True if (E1)-(E2) are linear: the paper's laws (linear tire, r = 1, b1, no stops)."""
        return (
            self.tire == "linear"
            and self.rebound_ratio == 1.0
            and self.passive_b1
            and not self.has_stop
            and not self.has_topout
        )

    def stop_terms(self) -> tuple[float, float]:
        """(stop_gap [m], stop_k [N/m]) to pass to ``qcar_fast.laws.stop_force``: (0, 0) when there is no stop."""
        return (0.0, 0.0) if self.stop_gap is None else (float(self.stop_gap), float(self.stop_k))

    def describe(self) -> dict[str, object]:
        """The laws as a JSON-ready dict, for file metadata; a law that is off is not listed
        beyond the paper's four keys."""
        out: dict[str, object] = {
            "tire": self.tire,
            "rebound_ratio": self.rebound_ratio,
            "stop_gap": self.stop_gap,
            "stop_k": self.stop_k,
        }
        if self.damper != "passive":
            out |= {"damper": self.damper, **{name: getattr(self, name) for name in SEMI_ACTIVE_GAINS}}
        if self.damper_curve is not None:
            out |= {"damper_curve": [list(self.damper_curve[0]), list(self.damper_curve[1])]}
            out["damper_scale"] = self.damper_scale
        if self.stop_k3 != 0.0:
            out["stop_k3"] = self.stop_k3
        if self.has_topout:
            out |= {"topout_gap": self.topout_gap, "topout_k": self.topout_k}
        return out

    # -- the laws as their definitions read ------------------------------------------------

    def damper_force(self, s_dot, v1, v2, b1: float = 0.0) -> np.ndarray:
        """Damper force D [N], positive in rebound (pulls body and wheel together as s' > 0).

        Parameters
        ----------
        s_dot : float or ndarray
            Suspension velocity x1' - x2' [m/s].
        v1, v2 : float or ndarray
            Body and wheel velocity x1', x2' [m/s] (the semi-active laws read them).
        b1 : float
            Passive compression coefficient [N*s/m], used by the b1-and-r damper only.
        """
        s_dot, v1, v2 = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (s_dot, v1, v2)))
        if self.damper_curve is not None:
            return self.damper_scale * self._curve(s_dot)
        if self.damper == "passive":
            return np.where(s_dot > 0, self.rebound_ratio * b1 * s_dot, b1 * s_dot)
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.damper == "skyhook":
                active = v1 * s_dot > 0
                c = np.where(active, np.clip(self.c_sky * v1 / s_dot, self.c_min, self.c_max), self.c_min)
            else:
                active = v2 * s_dot < 0
                c = np.where(active, np.clip(-self.c_ground * v2 / s_dot, self.c_min, self.c_max), self.c_min)
        return c * s_dot

    def _curve(self, s_dot: np.ndarray) -> np.ndarray:
        """The curve's force [N] unscaled: np.interp between the knots, the end segments continued."""
        v, f = (np.array(a) for a in self.damper_curve)  # type: ignore[arg-type]
        inside = np.interp(s_dot, v, f)
        below = f[0] + (f[1] - f[0]) / (v[1] - v[0]) * (s_dot - v[0])
        above = f[-1] + (f[-1] - f[-2]) / (v[-1] - v[-2]) * (s_dot - v[-1])
        return np.where(s_dot < v[0], below, np.where(s_dot > v[-1], above, inside))

    def stop_force(self, s) -> np.ndarray:
        """Bump-stop force S [N], k_stop*d + k3*d^3 with d = -s - gap > 0, else 0; pushes apart."""
        s = np.asarray(s, dtype=np.float64)
        if not self.has_stop:
            return np.zeros_like(s)
        d = -s - self.stop_gap
        return np.where(d > 0, self.stop_k * d + self.stop_k3 * d**3, 0.0)

    def topout_force(self, s) -> np.ndarray:
        """Top-out force T [N], k_top*(s - top_gap) when s > top_gap, else 0; pulls together."""
        s = np.asarray(s, dtype=np.float64)
        if not self.has_topout:
            return np.zeros_like(s)
        e = s - self.topout_gap
        return np.where(e > 0, self.topout_k * e, 0.0)

    def stop_energy(self, s) -> np.ndarray:
        """Potential energy [J] of the bump and top-out stops: the integrals of S and T over the travel."""
        s = np.asarray(s, dtype=np.float64)
        energy = np.zeros_like(s)
        if self.has_stop:
            d = np.maximum(-s - self.stop_gap, 0.0)
            energy = energy + 0.5 * self.stop_k * d**2 + 0.25 * self.stop_k3 * d**4
        if self.has_topout:
            energy = energy + 0.5 * self.topout_k * np.maximum(s - self.topout_gap, 0.0) ** 2
        return energy

    def tire_force(self, x2, v2, w, w_dot, k2: float, b2: float, fs: float) -> np.ndarray:
        """Tire force F [N], compression positive: Fs + k2*(w - x2) + b2*(w' - x2'), clipped at 0 if contact."""
        f = fs + k2 * (np.asarray(w) - x2) + b2 * (np.asarray(w_dot) - v2)
        return np.maximum(f, 0.0) if self.contact else f

    def accelerations(self, x1, v1, x2, v2, w, w_dot, ms, mu, k1, k2, b1, b2, fs) -> tuple[np.ndarray, np.ndarray]:
        """Body and wheel accelerations (x1'', x2'') [m/s^2] from the equations in the module docstring.

        Parameters
        ----------
        x1, v1, x2, v2 : float or ndarray
            Body and wheel displacement [m] and velocity [m/s] from static equilibrium.
        w, w_dot : float or ndarray
            Road height [m] and rate [m/s].
        ms, mu, k1, k2, b1, b2 : float
            Masses [kg], stiffnesses [N/m], damper compression coefficient and tire damping [N*s/m].
        fs : float
            Static tire load [N].
        """
        s = np.asarray(x1) - x2
        q = k1 * s + self.damper_force(v1 - np.asarray(v2), v1, v2, b1) - self.stop_force(s) + self.topout_force(s)
        return -q / ms, (q + self.tire_force(x2, v2, w, w_dot, k2, b2, fs) - fs) / mu
