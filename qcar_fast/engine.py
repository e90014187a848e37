"""The engine: solver settings, the integration methods, the physics a run uses, and the checks
that refuse a run before it starts; it turns columns of parameters into columns of metrics.

``METHODS`` maps each method's name to a ``Method`` object that owns its behaviour: what it
computes, in which precision, which roads and laws it takes (``refusal``), how it runs (its
kernel), its stability polynomial (a Butcher tableau) and when ``--method auto`` chooses it
(``auto_rank``, ``suits``); a new method is one object here (a new subclass if it needs a new
kernel) and its kernel.  ``Physics`` is what a run simulates beyond the
parameter values: road kind, tire law, and which of the optional laws are on (compile-time
flags of the kernels).  This module knows no grid (``grid.py``), writes nothing (``sweep.py``,
``store.py``) and contains no kernel (``kernels/``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from qcar_fast import damper_curve, metrics, road
from qcar_fast.kernel_flags import KernelFlags
from qcar_fast.laws import OPTIONAL_LAWS, OptionalLaw
from qcar_fast.model import (
    DAMPER_LAWS,
    KERNEL_LAW_AXES,
    LAW_AXES,
    LAW_OFF,
    PAPER_DT,
    PAPER_T_END,
    PARAMETERS,
    RK4,
    ROAD_AXES,
    SETTLING_BAND,
    TIRE_LAWS,
    VEHICLE_AXES,
    ButcherTableau,
    G,
    ParameterError,
    SpectrumBound,
    check_solver,
    law_axes,
    optional_laws_of,
)

F32_MAX_STEPS = 1 << 24  # float32 counts samples exactly up to here
KERNEL_AXES = (*VEHICLE_AXES, "step_height", *KERNEL_LAW_AXES)  # columns a sweep kernel reads, in its order


def _kernels():  # -> the package qcar_fast.kernels, its modules block, cpu and matrix loaded
    """The numba kernels, imported when a run needs them: the settings, physics and checks of
    this module load without the compiler, so that commands that only read files never import
    numba."""
    import qcar_fast.kernels
    from qcar_fast.kernels import block, cpu, matrix  # noqa: F401

    return qcar_fast.kernels


@dataclass(frozen=True)
class SolverConfig:
    """How each combination is integrated: from t = 0+ to ``t_end`` with step ``dt``."""

    dt: float = PAPER_DT  # [s]
    t_end: float = PAPER_T_END  # [s]
    method: str = "rk4"
    metrics: tuple[str, ...] = metrics.BASIC  # the metric columns to compute (metrics.select)

    @property
    def weighted(self) -> bool:
        """Some ISO 2631-1 metric is wanted: the kernels run the Wk filter."""
        return any(name in metrics.ISO2631 for name in self.metrics)

    @property
    def n_steps(self) -> int:
        """N = round(t_end/dt); ``check`` refuses a t_end that is not a whole number of steps."""
        return round(self.t_end / self.dt)


@dataclass(frozen=True)
class Physics:
    """What a run simulates besides the parameter values.

    Parameters
    ----------
    road : str
        Road kind, a key of ``road.ROADS``; its axes are ``model.ROAD_AXES[road]``.
    tire : str
        ``"linear"`` (the paper's glued tire) or ``"contact"`` (the wheel can leave the ground).
    asym : bool
        Some combination has a rebound ratio != 1 (the asymmetric damper's kernel).
    stop : bool
        Some combination has a bump stop (stop_k > 0).
    road_seed : int
        Seed of an ISO 8608 road's phases.
    road_class : str or None
        ISO 8608 class A..H the gd0 axis came from (for the metadata).
    road_file : str or None
        CSV of a measured profile (x [m], z [m]).
    damper : str
        ``"passive"`` (b1 and the rebound ratio, or the curve of ``damper_file``), ``"skyhook"``
        or ``"groundhook"`` (``model.DAMPER_LAWS``).
    damper_file : str or None
        CSV of a measured damper curve (velocity [m/s], force [N]; ``damper_curve.py``).
    optional_laws : tuple of str
        The optional force laws the run has (``laws.OPTIONAL_LAWS``' keys, kept in its order):
        "cubic", the bump stop's cubic term (the stop_k3 axis); "topout", a top-out (rebound)
        stop (the topout_gap and topout_k axes).
    """

    road: str = "step"
    tire: str = "linear"
    asym: bool = False
    stop: bool = False
    road_seed: int = 0
    road_class: str | None = None
    road_file: str | None = None
    damper: str = "passive"
    damper_file: str | None = None
    optional_laws: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.road not in road.ROADS:
            raise ParameterError(f"unknown road {self.road!r}; roads: {', '.join(road.ROADS)}")
        if self.tire not in TIRE_LAWS:
            raise ParameterError(f"unknown tire law {self.tire!r}; laws: {', '.join(TIRE_LAWS)}")
        if self.road == "profile" and not self.road_file:
            raise ParameterError("--road profile needs --road-file CSV (columns x [m], z [m])")
        if self.damper not in DAMPER_LAWS:
            raise ParameterError(f"unknown damper law {self.damper!r}; laws: {', '.join(DAMPER_LAWS)}")
        if self.damper_file is not None and self.damper != "passive":
            raise ParameterError(f"--damper-file gives a passive damper's curve: it cannot be the {self.damper} law")
        unknown = set(self.optional_laws) - set(OPTIONAL_LAWS)
        if unknown:
            raise ParameterError(f"unknown optional law {sorted(unknown)[0]!r}; laws: {', '.join(OPTIONAL_LAWS)}")
        object.__setattr__(self, "optional_laws", tuple(k for k in OPTIONAL_LAWS if k in self.optional_laws))

    @property
    def extra_laws(self) -> tuple[OptionalLaw, ...]:
        """The optional force laws of the run, as their declarations (``laws.OPTIONAL_LAWS``)."""
        return tuple(OPTIONAL_LAWS[k] for k in self.optional_laws)

    def acts(self, law: OptionalLaw) -> bool:
        """Optional law ``law`` is in the kernels: the run has it (and a bump stop, for a term of the stop)."""
        return law.name in self.optional_laws and (self.stop or not law.within_stop)

    @property
    def step(self) -> bool:
        return self.road == "step"

    @property
    def damper_kind(self) -> str:
        """The damper law as the kernels know it: passive, curve, skyhook or groundhook."""
        return "curve" if self.damper_file is not None else self.damper

    @property
    def law_axes(self) -> tuple[str, ...]:
        """The optional law axes of a run with this physics (``model.law_axes``)."""
        return law_axes(self.damper_kind, self.optional_laws)

    def kernel_flags(self, iso: bool = False, located: bool = False) -> KernelFlags:
        """The compile-time switches of the kernel entry point for this physics, with the ISO
        2631-1 filter (``iso``) and switch location (``located``) as the run asks."""
        return KernelFlags(
            self.tire == "contact", self.asym, self.stop, not self.step, iso, located, self.damper_kind,
            *(self.acts(law) for law in OPTIONAL_LAWS.values()),
        )  # fmt: skip

    @property
    def linear(self) -> bool:
        """Linear laws: glued tire, symmetric b1 damper, no stops."""
        return (
            self.tire == "linear" and not self.asym and not self.stop and self.damper_kind == "passive"
            and not any(self.acts(law) for law in self.extra_laws)
        )  # fmt: skip

    def with_given_axes(self, given: Iterable[str]) -> Physics:
        """This physics with each optional law on when one of its axes is among ``given`` (the
        axes a user set)."""
        return replace(self, optional_laws=(*self.optional_laws, *optional_laws_of(given)))

    def nonlinear_law_words(self) -> str | None:
        """The damper or optional force law of the run that has no transfer function, in words
        ("a skyhook damper", "a top-out stop"), or None (the tire, r and the bump stop are
        checked by the callers, on the physics or on the values)."""
        if self.damper_kind != "passive":
            return self.damper_words
        return f"a {self.extra_laws[0].words}" if self.extra_laws else None

    @property
    def damper_words(self) -> str:
        """The damper law as a sentence's subject: "a measured damper curve", "a skyhook damper"."""
        return "a measured damper curve" if self.damper_kind == "curve" else f"a {self.damper_kind} damper"

    def law_words(self) -> dict[str, str]:
        """The laws in words, for the file's metadata (``run["laws"]``)."""
        damper = {
            "passive": "asymmetric (rebound_ratio column)" if self.asym else "symmetric",
            "curve": "measured curve (damper_scale column)",
            "skyhook": "skyhook, clipped (c_sky, c_min, c_max columns)",
            "groundhook": "groundhook, clipped (c_ground, c_min, c_max columns)",
        }[self.damper_kind]
        out = {"tire": self.tire, "damper": damper, "bump_stop": "stop_gap, stop_k columns" if self.stop else "none"}
        for law in self.extra_laws:
            if self.acts(law):
                out[law.title] = ", ".join(law.axes) + (" column" if len(law.axes) == 1 else " columns")
        return out

    def curve(self) -> damper_curve.DamperCurve | None:
        """The measured damper curve, read (and checked) once per process."""
        return None if self.damper_file is None else _damper_curve(self.damper_file)

    def curve_table(self) -> np.ndarray:
        """The kernels' ``cv``: the curve's hinge form (``laws.curve_lane``), or two zeros."""
        return curve_table(self.curve())

    def make_road(self, values: Mapping[str, float]) -> road.Road:
        """The road with the given values of this kind's axes."""
        kwargs = {name: float(values[name]) for name in ROAD_AXES[self.road]}
        if self.road == "iso8608":
            return road.Iso8608Road(seed=self.road_seed, road_class=self.road_class, **kwargs)
        if self.road == "profile":
            assert self.road_file is not None
            return replace(_profile(self.road_file), speed=kwargs["speed"])
        return road.ROADS[self.road](**kwargs)

    def describe(self) -> dict[str, object]:
        out: dict[str, object] = {"road": self.road, "tire": self.tire, "asymmetric_damper": self.asym}
        out["bump_stop"] = self.stop
        if self.damper_kind != "passive":
            out["damper"] = self.damper_kind
        if self.damper_file is not None:
            out |= self.curve().describe()  # type: ignore[union-attr]
        out |= {law.title: True for law in self.extra_laws}
        if self.road == "iso8608":
            out |= {"road_seed": self.road_seed, "road_class": self.road_class}
        if self.road == "profile":
            out["road_file"] = self.road_file
            out["road_file_sha256"] = _profile(str(self.road_file)).checksum()
        return out


def curve_table(curve: damper_curve.DamperCurve | None) -> np.ndarray:
    """A damper curve in the kernels' hinge form ``cv`` (``laws.curve_lane``): (f_0 - m_0*v_0,
    m_0, v_1, m_1 - m_0, ...); two zeros without a curve."""
    if curve is None:
        return np.zeros(2)
    knots, jumps, intercept, slope0 = curve.hinges()
    return np.concatenate([[intercept, slope0], np.column_stack([knots, jumps]).ravel()])


@functools.lru_cache(maxsize=4)
def _profile(path: str) -> road.ProfileRoad:
    return road.ProfileRoad.from_csv(Path(path), speed=1.0)


@functools.lru_cache(maxsize=4)
def _damper_curve(path: str) -> damper_curve.DamperCurve:
    return damper_curve.DamperCurve.from_csv(Path(path))


@dataclass(frozen=True)
class Method:
    """An integration method of the engine: what it computes and how it runs (its kernel), which
    runs it can take, and its stability polynomial.  Subclasses are the kinds of kernel
    (``StagedRK``, ``StepMatrix``, ``AutoMethod``); ``METHODS`` holds the instances by name.

    Parameters
    ----------
    name, description : str
        As the CLI lists them.
    dtype : numpy dtype
        Arithmetic precision.
    tableau : model.ButcherTableau or None
        The explicit RK method whose stability region limits dt (its polynomial,
        ``ButcherTableau.amplification``); None: no limit (the exact exponential).
    auto_rank : int or None
        Preference of ``--method auto`` (lowest first) among the methods that suit a run
        (``suits``); None: auto never chooses it.
    """

    name: str
    description: str
    dtype: type = np.float64
    tableau: ButcherTableau | None = RK4
    auto_rank: int | None = None

    def resolve(self, physics: Physics, weighted: bool = False) -> Method:
        """The method that actually runs for this physics: itself (``AutoMethod`` chooses)."""
        return self

    def refusal(self, physics: Physics, weighted: bool = False) -> str | None:
        """Why this method cannot simulate the physics (or the weighted metrics), or None."""
        return None

    def suits(self, physics: Physics, weighted: bool = False) -> bool:
        """``--method auto`` may choose this method for the run (it can simulate it)."""
        return self.refusal(physics, weighted) is None

    def check(self, physics: Physics, weighted: bool = False) -> None:
        """Refuse physics (or weighted metrics) this method cannot simulate, with the reason."""
        reason = self.refusal(physics, weighted)
        if reason is not None:
            raise ParameterError(reason)

    def check_solver(self, dt: float, t_end: float, bound: SpectrumBound, worst: str) -> int:
        """``model.check_solver`` with this method's stability polynomial; N steps."""
        n_steps = check_solver(dt, t_end, bound, worst, stability=self.tableau)
        if self.dtype is np.float32 and n_steps >= F32_MAX_STEPS:
            raise ParameterError(f"{n_steps:,} steps: {self.name} counts samples exactly only below {F32_MAX_STEPS:,}")
        return n_steps

    def run(self, cols: Mapping[str, np.ndarray], tables: tuple[np.ndarray, np.ndarray] | None, solver: SolverConfig,
            physics: Physics, out: np.ndarray, kernel: Callable[..., None] | None = None) -> None:  # fmt: skip
        """Fill ``out`` (shape (metrics.N_OUT, n), n a multiple of BLOCK) for the padded columns
        ``cols`` (``KERNEL_AXES``), the road's stage tables (None for the step); ``kernel``
        replaces the compiled entry point (benchmarks pass a fresh copy)."""
        raise NotImplementedError


@dataclass(frozen=True)
class StagedRK(Method):
    """RK4 by its four stages (``kernels.cpu.sweep_kernel``): every road and force law.

    Parameters
    ----------
    located : bool
        Every switch of the force laws located inside its step (``kernels.located.locate_step``);
        auto chooses it only where there are switches (a law that is not linear).
    """

    located: bool = False

    def suits(self, physics: Physics, weighted: bool = False) -> bool:
        return not self.located or not physics.linear

    def run(self, cols: Mapping[str, np.ndarray], tables: tuple[np.ndarray, np.ndarray] | None, solver: SolverConfig,
            physics: Physics, out: np.ndarray, kernel: Callable[..., None] | None = None) -> None:  # fmt: skip
        t = self.dtype
        rw, rv = tables if tables is not None else (np.zeros(1, t), np.zeros(1, t))
        kernels = _kernels()
        sweep = kernel or kernels.cpu.sweep_kernel(physics.kernel_flags(solver.weighted, self.located))
        args = [np.ascontiguousarray(cols[name], dtype=t) for name in (*VEHICLE_AXES, "step_height")]
        law = np.array([cols[name] for name in KERNEL_LAW_AXES], dtype=t)
        wk = _wk_coefficients(solver.dt).astype(t) if solver.weighted else np.zeros(kernels.block.N_WK, t)
        dts = (t(solver.dt), t(solver.dt / 2), t(solver.dt / 6))
        cv = physics.curve_table().astype(t)
        sweep(*args, law, rw, rv, cv, wk, *dts, solver.n_steps, t(SETTLING_BAND), t(G), out)


@dataclass(frozen=True)
class StepMatrix(Method):
    """Each combination advanced by its own step matrix (``kernels.matrix.sweep_linear``): linear
    laws only, basic metrics only.

    Parameters
    ----------
    exponential : bool
        The matrix is exp(A*dt) (no truncation error) instead of RK4's R(A*dt).
    any_road : bool
        Also roads other than the step (RK4's matrix form with the road's stage values as
        input, ``kernels.matrix.sweep_linear_road``).
    """

    exponential: bool = False
    any_road: bool = False

    def refusal(self, physics: Physics, weighted: bool = False) -> str | None:
        if weighted:
            return f"--method {self.name} computes the basic metrics only; use rk4 or rk4-f32 for --metrics iso2631"
        if not physics.step and not self.any_road:
            return (
                f"--method {self.name} integrates the step road only (its step matrix is exact for a constant "
                f"road); use rk4 or rk4-f32 for the {physics.road} road"
            )
        if not physics.linear:
            return (
                f"--method {self.name} needs linear laws (linear tire, the b1 damper with rebound ratio 1, no "
                "stops): a step matrix describes a linear system only; use rk4 or rk4-f32"
            )
        return None

    def run(self, cols: Mapping[str, np.ndarray], tables: tuple[np.ndarray, np.ndarray] | None, solver: SolverConfig,
            physics: Physics, out: np.ndarray, kernel: Callable[..., None] | None = None) -> None:  # fmt: skip
        args = [cols[name] for name in (*VEHICLE_AXES, "step_height")]
        matrix = _kernels().matrix
        if tables is None:
            matrix.sweep_linear(*args, solver.dt, self.exponential, solver.n_steps, SETTLING_BAND, G, out)
        else:  # any_road: RK4's matrix form with the road's stage tables as input
            matrix.sweep_linear_road(*args, *tables, solver.dt, solver.n_steps, SETTLING_BAND, G, out)


@dataclass(frozen=True)
class AutoMethod(Method):
    """The fastest method at least as accurate as RK4 for the laws and road: of the methods with
    an ``auto_rank``, the first that ``suits`` the run.

    With the ranks of ``METHODS``: linear laws on the step road, ``exact`` (no truncation error at
    the samples, and the fastest); linear laws on another road, ``rk4-matrix`` (RK4's numbers to
    rounding, in matrix form); with the weighted metrics, which the step-matrix kernels do not
    compute, ``rk4``; any switching law (contact tire, rebound ratio, bump stop), ``rk4-located``
    (order 4 across the switches, where plain RK4 drops to 1-2.7).  Files record the method that
    ran (``resolve``).
    """

    def resolve(self, physics: Physics, weighted: bool = False) -> Method:
        ranked = sorted((m for m in METHODS.values() if m.auto_rank is not None), key=lambda m: m.auto_rank)
        return next(m for m in ranked if m.suits(physics, weighted))

    def refusal(self, physics: Physics, weighted: bool = False) -> str | None:
        return self.resolve(physics, weighted).refusal(physics, weighted)

    def check_solver(self, dt: float, t_end: float, bound: SpectrumBound, worst: str) -> int:
        raise TypeError("resolve auto first: the method it chooses checks the solver")

    def run(self, cols: Mapping[str, np.ndarray], tables: tuple[np.ndarray, np.ndarray] | None, solver: SolverConfig,
            physics: Physics, out: np.ndarray, kernel: Callable[..., None] | None = None) -> None:  # fmt: skip
        self.resolve(physics, solver.weighted).run(cols, tables, solver, physics, out, kernel)


@functools.lru_cache(maxsize=4)
def _wk_coefficients(dt: float) -> np.ndarray:
    """The kernels' Wk tuple for step dt: ``iso2631.wk_sos`` as (b0, b1, b2, a1, a2) per
    section, then alpha = exp(-dt/tau) and 1 - alpha of the MTVV's running mean square."""
    from qcar_fast import iso2631  # scipy.signal: only runs that ask for the weighted metrics pay

    sos = iso2631.wk_sos(dt)
    alpha = np.exp(-dt / iso2631.MTVV_TAU)
    out = np.concatenate([sos[:, [0, 1, 2, 4, 5]].ravel(), [alpha, 1.0 - alpha]])
    out.flags.writeable = False
    return out


# Integration methods: name -> Method.  "auto" is the CLI's default (it picks one of the others
# by their auto_rank, ``AutoMethod``); "rk4" is the library's default and the reference method.
METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        AutoMethod(
            "auto",
            "the fastest method at least as accurate as rk4: exact for linear laws on the step road, rk4-matrix "
            "on other roads, rk4-located for switching laws (contact tire, rebound ratio, bump stop), rk4 for "
            "--metrics iso2631 with linear laws; files record the one used",
        ),
        StagedRK("rk4", "classical RK4, four stages per step, float64", auto_rank=3),
        StagedRK("rk4-f32", "classical RK4, four stages per step, float32 (relative error about 1e-5)", np.float32),
        StagedRK(
            "rk4-located",
            "classical RK4, float64, each step split where a switch of the force laws (tire contact, rebound, "
            "bump stop) falls inside it: order 4 across switches, airborne and stop times from the located instants",
            auto_rank=2,
            located=True,
        ),
        StepMatrix(
            "rk4-matrix",
            "RK4 as its exact step matrix R(A*dt) per combination, float64 (same method, 16 FMAs a step; "
            "on other roads 40, with the road's stage values as input; linear laws)",
            auto_rank=1,
            any_road=True,
        ),
        StepMatrix(
            "exact",
            "exp(A*dt) per combination, float64: no truncation error at any dt (step road, linear laws)",
            tableau=None,
            auto_rank=0,
            exponential=True,
        ),
    )
}


def method(name: str) -> Method:
    """The method called ``name``; a one-line error naming the others otherwise."""
    if name not in METHODS:
        raise ParameterError(f"unknown method {name!r}; available: {', '.join(METHODS)}")
    return METHODS[name]


def check(
    solver: SolverConfig,
    physics: Physics,
    lo: Mapping[str, float],
    hi: Mapping[str, float],
    roads: Callable[[], list[road.Road]] | None = None,
) -> int:
    """Check the solver and physics against a whole sweep before any work; return N steps.

    Parameters
    ----------
    lo, hi : mapping
        Smallest and largest value of every axis over the sweep.
    roads : callable, optional
        Gives the sweep's distinct roads, each checked to cover t_end (a measured profile).
    """
    m = method(solver.method).resolve(physics, solver.weighted)
    m.check(physics, solver.weighted)
    unknown = [name for name in solver.metrics if name not in metrics.METRICS]
    if unknown:
        raise ParameterError(f"unknown metric {unknown[0]!r}; metrics: {', '.join(metrics.METRIC_NAMES)}")
    bound, worst = spectrum_bound(lo, hi, physics)
    n_steps = m.check_solver(solver.dt, solver.t_end, bound, worst)
    if solver.weighted:
        from qcar_fast import iso2631  # scipy.signal: only runs that ask for the weighted metrics pay

        try:  # a coarse dt would silently spoil every weighted column
            iso2631.check_dt(solver.dt)
        except ValueError as err:
            raise ParameterError(str(err)) from None
    if roads is not None:
        for r in roads():
            r.check_horizon(solver.t_end)
    return n_steps


def spectrum_bound(
    lo: Mapping[str, float], hi: Mapping[str, float], physics: Physics | None = None
) -> tuple[SpectrumBound, str]:
    """Eigenvalue enclosure for every combination of a box of parameters and every mode of its
    piecewise-linear laws, and words naming the worst corner.

    The stiffest law is the bump stop's (k1 + k_stop) with the optional laws of its side
    (``laws.OptionalLaw.stiffness``: a cubic term adds 3*k3*d^2 up to d =
    ``laws.CUBIC_CHECK_COMPRESSION``) or the extension side's (k1 + topout_k: the two sides never
    act together), the most damped the rebound branch (b1*max(1, r)), the measured curve's
    steepest segment times damper_scale or the semi-active damper's c_max (every branch of the
    median is a damping between c_min and c_max, or the gain times a velocity: the enclosure
    takes the larger of c_max and the gain); an airborne wheel only loses k2 and b2, so the
    corner with every law at its stiffest encloses every mode.
    """
    physics = physics or Physics()
    side = {"compression": hi.get("stop_k", 0.0), "extension": 0.0}
    law_words = []
    for law in physics.extra_laws:
        k, words = law.stiffness(hi)
        side[law.side] += k
        law_words += [words] if words else []
    k1 = hi["k1"] + max(side.values())
    b1 = hi["b1"] * max(1.0, hi.get("rebound_ratio", 1.0))
    kind = physics.damper_kind
    if kind == "curve":
        b1 = physics.curve().max_slope() * hi.get("damper_scale", 1.0)  # type: ignore[union-attr]
    elif kind != "passive":
        b1 = max(hi["c_max"], hi["c_sky" if kind == "skyhook" else "c_ground"])
    bound = SpectrumBound.for_box(lo["ms"], lo["mu"], k1, hi["k2"], b1, hi["b2"])
    worst = (
        f"ms={lo['ms']:g} kg, mu={lo['mu']:g} kg, k1={hi['k1']:g} N/m, k2={hi['k2']:g} N/m, "
        f"b1={hi['b1']:g} N*s/m, b2={hi['b2']:g} N*s/m"
    )
    if hi.get("stop_k", 0.0) > 0:
        worst += f", stop_k={hi['stop_k']:g} N/m"
    worst += "".join(f", {w}" for w in law_words)
    if hi.get("rebound_ratio", 1.0) > 1:
        worst += f", rebound_ratio={hi['rebound_ratio']:g}"
    if kind != "passive":
        worst += f", {kind} damping up to {b1:g} N*s/m"
    return bound, worst


def _segments(params: Mapping[str, np.ndarray], names: tuple[str, ...]) -> list[tuple[int, int]]:
    """Runs [start, stop) of consecutive rows with equal values of every axis in ``names``."""
    n = len(next(iter(params.values())))
    change = np.zeros(n, dtype=bool)
    change[0] = True
    for name in names:
        col = np.asarray(params[name])
        change[1:] |= col[1:] != col[:-1]
    starts = np.flatnonzero(change)
    return list(zip(starts.tolist(), [*starts[1:].tolist(), n], strict=True))


def _padded(params: Mapping[str, np.ndarray], start: int, stop: int, physics: Physics) -> dict[str, np.ndarray]:
    """Kernel columns of rows start .. stop - 1, padded to a whole number of blocks with the
    last row; the step height column is the frame's shift (0 for a road given by tables)."""
    n = stop - start
    block = _kernels().block.BLOCK
    n_pad = -(-n // block) * block
    cols = {}
    for name in KERNEL_AXES:
        if name == "step_height" and not physics.step:
            col = np.zeros(n)
        elif name not in params and name in LAW_AXES:  # the paper's laws unless given
            col = np.full(n, PARAMETERS[name].default[0])
        elif name not in params:  # an optional law the run does not use: off
            col = np.full(n, LAW_OFF[name])
        else:
            col = np.asarray(params[name][start:stop], dtype=np.float64)
        if n_pad != n:
            col = np.concatenate([col, np.full(n_pad - n, col[-1])])
        cols[name] = col
    return cols


@functools.lru_cache(maxsize=8)
def _stage_table(
    physics: Physics, values: tuple[float, ...], dt: float, n_steps: int, dtype: type, located: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """A road's stage tables, kept for the next chunk of the same road (an ISO 8608 road's 256
    sinusoids at 2N + 1 times cost about as much as 30000 combinations of the sweep); for the
    located kernels with their breakpoint section (``road.Road.located_tables``)."""
    road_values = dict(zip(ROAD_AXES[physics.road], values, strict=True))
    r = physics.make_road(road_values)
    w, w_dot = r.located_tables(dt, n_steps, dtype) if located else r.stage_table(dt, n_steps, dtype)
    w.flags.writeable = False
    w_dot.flags.writeable = False
    return w, w_dot


def compute_metrics(
    params: Mapping[str, np.ndarray],
    solver: SolverConfig,
    physics: Physics | None = None,
    kernel: Callable[..., None] | None = None,
) -> dict[str, np.ndarray]:
    """Metric columns for the combinations in ``params`` (arrays of equal length, SI units, one
    per axis of the physics' road, vehicle and laws; absent law axes take the paper's laws).

    The caller has checked the sweep (``check``).  Rows are grouped into runs that share one
    road (the road's axes vary slowest in a grid, so a chunk has few), each run padded to a
    whole number of kernel blocks; the padding is dropped from the result.  ``kernel`` replaces
    the sweep entry point (benchmarks pass a freshly compiled copy).
    """
    physics = physics or Physics()
    m = method(solver.method).resolve(physics, solver.weighted)
    n = len(params["ms"])
    out_all = np.empty((metrics.N_OUT, n))
    segments = [(0, n)] if physics.step else _segments(params, ROAD_AXES[physics.road])
    for start, stop in segments:
        cols = _padded(params, start, stop, physics)
        tables = None
        if not physics.step:
            values = tuple(float(params[name][start]) for name in ROAD_AXES[physics.road])
            located = isinstance(m, StagedRK) and m.located
            tables = _stage_table(physics, values, solver.dt, solver.n_steps, m.dtype, located)
        out = np.empty((metrics.N_OUT, len(cols["ms"])))
        m.run(cols, tables, solver, physics, out, kernel)
        out_all[:, start:stop] = out[:, : stop - start]
    return metrics.finish(out_all, solver.n_steps, solver.dt, physics.step, solver.metrics)
