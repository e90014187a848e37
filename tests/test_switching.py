"""Switch-located RK4 (``--method rk4-located``) against the event-located reference.

The reference (tests/reference.py) restarts DOP853 at every switch, located by scipy's event
finder; here the kernels' samples and metrics are held to it: the fitted order of convergence
from dt = 4 to 0.5 ms across the contact tire's lift-off and landing (the paper's 27 cases and a
pothole); plain rk4 is the contrast (order 1-2.6 there).  The new laws, the road's breakpoints and
every metric at dt = 1 ms (within 1e-6 relative, the timing metrics from the located switch
instants) are in tests/test_switching_laws.py, which uses the helpers and cases defined here.
"""

from __future__ import annotations

import itertools
import math
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from force_laws import ForceLaws
from reference import reference, reference_metrics

from qcar_fast import engine
from qcar_fast.damper_curve import DamperCurve
from qcar_fast.engine import Physics, SolverConfig
from qcar_fast.kernels import block, cpu, located
from qcar_fast.metrics import BASIC
from qcar_fast.model import PAPER_AXES, PAPER_PARAMS, G
from qcar_fast.road import BumpRoad, Road, SineRoad, StepRoad

PAPER_CASES = [
    dict(zip(PAPER_PARAMS, row, strict=True))
    for row in itertools.product(
        *[np.linspace(v[0], v[-1], 3) if len(v) > 1 else v for v in (PAPER_AXES[p] for p in PAPER_PARAMS)]
    )
]
CASE_IDS = [f"k1={c['k1']:.0f},b1={c['b1']:.0f},mu={c['mu']:.0f}" for c in PAPER_CASES]
MIDDLE = dict(ms=255.0, mu=40.0, k1=20000.0, k2=170000.0, b1=1400.0, b2=0.0)
# A 5 cm deep, 0.5 m long pothole at 12.5 m/s: the wheel leaves the ground twice.  Its ends (0.1 s
# and 0.14 s) are sample times at every dt of the order test (test_switching_laws.py has them inside steps).
POTHOLE = BumpRoad(-0.05, 0.5, 12.5, 0.1)
DTS = (4e-3, 2e-3, 1e-3, 5e-4)
# a measured damper curve: velocity [m/s], force [N], progressive in compression, digressive in rebound
CURVE = ((-1.0, -0.3, 0.0, 0.3, 1.0), (-1800.0, -900.0, 0.0, 600.0, 1400.0))
T_ORDER = 1.5  # [s] lift-off and landing of every paper case happen well before


def physics_of(road: Road, laws: ForceLaws) -> Physics:
    return Physics(
        road=road.kind,
        tire=laws.tire,
        asym=laws.rebound_ratio != 1.0,
        stop=laws.has_stop,
        damper=laws.damper,
        damper_file=None if laws.damper_curve is None else "curve.csv",  # the kernels only need its table
        road_file="profile.csv" if road.kind == "profile" else None,  # and the road's tables
        optional_laws=(*(("cubic",) if laws.stop_k3 != 0.0 else ()), *(("topout",) if laws.has_topout else ())),
    )


def law_values(laws: ForceLaws) -> dict[str, float]:
    """The kernels' law axes for the laws of the reference (``block.law_array``)."""
    gap, k_stop = laws.stop_terms()
    return dict(
        rebound_ratio=laws.rebound_ratio, stop_gap=gap, stop_k=k_stop, damper_scale=laws.damper_scale,
        c_sky=laws.c_sky, c_ground=laws.c_ground, c_min=laws.c_min, c_max=laws.c_max, stop_k3=laws.stop_k3,
        topout_gap=laws.topout_gap or 0.0, topout_k=laws.topout_k,
    )  # fmt: skip


def curve_of(laws: ForceLaws) -> np.ndarray:
    """The kernels' damper-curve table ``cv`` for the laws."""
    return engine.curve_table(None if laws.damper_curve is None else DamperCurve(*laws.damper_curve))


def trajectory(params: dict, road: Road, laws: ForceLaws, dt: float, n: int, located: bool) -> np.ndarray:
    """States (x1, v1, x2, v2) at t_k = k*dt, k = 0..n, absolute coordinates, from the trajectory kernel."""
    phys = physics_of(road, laws)
    kernel = cpu.trajectory_kernel(phys.kernel_flags(located=located))
    h = road.step_height if isinstance(road, StepRoad) else 0.0
    vehicle = {**params, "b1": params["b1"] if laws.passive_b1 else 0.0}
    lane = [vehicle[k] for k in ("ms", "mu", "k1", "k2", "b1", "b2")] + [
        h,
        *block.law_array(1, **law_values(laws))[:, 0],
    ]
    tables = road.located_tables if located else road.stage_table
    rw, rv = tables(dt, n) if phys.kernel_flags().road else (np.zeros(1), np.zeros(1))
    out = np.empty((n + 1, len(cpu.TRAJECTORY_COLUMNS)))
    kernel(np.array(lane), rw, rv, curve_of(laws), dt, n, G, out)
    states = out[:, :4].copy()
    states[:, [0, 2]] += h
    return states


def sample_errors(params: dict, road: Road, laws: ForceLaws, located: bool) -> np.ndarray:
    """Max relative state error at the samples t = 4 ms * j, for each dt of DTS."""
    coarse = DTS[0]
    n = round(T_ORDER / coarse)
    sol = reference(**params, road=road, dt=coarse, n_steps=n, laws=laws)
    assert sol.events  # it does switch (the tire lifts off, the damper or a stop switches)
    ref = np.column_stack([sol.x1, sol.v1, sol.x2, sol.v2])
    errors = []
    for dt in DTS:
        every = round(coarse / dt)
        got = trajectory(params, road, laws, dt, n * every, located)[::every]
        errors.append((np.abs(got - ref).max(axis=0) / np.abs(ref).max(axis=0)).max())
    return np.array(errors)


def fitted_order(errors: np.ndarray) -> float:
    """Least-squares slope of log(error) against log(dt)."""
    return float(np.polyfit(np.log(DTS), np.log(errors), 1)[0])


@pytest.mark.parametrize("params", [*PAPER_CASES, MIDDLE], ids=[*CASE_IDS, "pothole"])
def test_order_four_across_lift_off(params: dict) -> None:
    road, params = (POTHOLE, MIDDLE) if params is MIDDLE else (StepRoad(params.pop("step_height", 0.1)), params)
    params = {k: v for k, v in params.items() if k != "step_height"}
    laws = ForceLaws(tire="contact")
    located = sample_errors(params, road, laws, located=True)
    assert fitted_order(located) >= 3.5, located  # measured 3.9-4.1
    assert located[2] < 2e-6, located  # dt = 1 ms


def test_plain_rk4_loses_its_order_across_lift_off() -> None:
    # the contrast, and a check that the order test can fail: plain RK4 across the kink
    params = {k: v for k, v in PAPER_CASES[13].items() if k != "step_height"}
    plain = sample_errors(params, StepRoad(0.1), ForceLaws(tire="contact"), located=False)
    assert fitted_order(plain) < 3.0, plain


SWITCHING = [
    ("contact", StepRoad(0.1), ForceLaws(tire="contact"), 0.0),
    ("contact+r3+stop", StepRoad(0.1), ForceLaws(tire="contact", rebound_ratio=3.0, stop_gap=0.03, stop_k=2e5), 100.0),
    ("linear+r2.5+stop", StepRoad(0.08), ForceLaws(rebound_ratio=2.5, stop_gap=0.02, stop_k=1e5), 300.0),
    ("pothole+r2.5", POTHOLE, ForceLaws(tire="contact", rebound_ratio=2.5), 0.0),
    ("sine+all", SineRoad(0.02, 8.0), ForceLaws(tire="contact", rebound_ratio=2.0, stop_gap=0.01, stop_k=1e5), 50.0),
    # the laws engineers use: semi-active (clip and sign switches), a measured curve (its knots are
    # switches), a progressive bump stop and a top-out stop
    (
        "skyhook+contact",
        StepRoad(0.1),
        ForceLaws(tire="contact", damper="skyhook", c_sky=2500.0, c_min=300.0, c_max=3000.0),
        0.0,
    ),
    ("groundhook", StepRoad(0.08), ForceLaws(damper="groundhook", c_ground=1400.0, c_min=300.0, c_max=3000.0), 50.0),
    ("curve+contact", StepRoad(0.1), ForceLaws(tire="contact", damper_curve=CURVE, damper_scale=1.1), 0.0),
    (
        "cubic+topout",
        StepRoad(0.1),
        ForceLaws(tire="contact", stop_gap=0.03, stop_k=5e4, stop_k3=1e7, topout_gap=0.02, topout_k=3e4),
        0.0,
    ),
    ("pothole-off-grid+r2", BumpRoad(-0.05, 0.5, 12.5, 0.1013), ForceLaws(tire="contact", rebound_ratio=2.0), 0.0),
    (
        "sky+stops+bump",
        BumpRoad(0.05, 1.0, 10.0, 0.1),
        ForceLaws(
            tire="contact",
            damper="skyhook",
            c_sky=2000.0,
            c_min=200.0,
            c_max=2500.0,
            stop_gap=0.02,
            stop_k=1e5,
            stop_k3=5e6,
            topout_gap=0.03,
            topout_k=5e4,
        ),
        100.0,
    ),
]


def run_metrics(params: dict, road: Road, laws: ForceLaws, dt: float, t_end: float, method: str) -> dict:
    cols = {k: np.array([v]) for k, v in params.items()}
    if not laws.passive_b1:
        cols["b1"] = np.array([0.0])
    cols |= {name: np.array([value]) for name, value in law_values(laws).items()}
    for name, value in road.describe().items():
        if name != "kind":
            cols[name] = np.array([value])
    if isinstance(road, StepRoad):
        cols["step_height"] = np.array([road.step_height])
    physics = physics_of(road, laws)
    if laws.damper_curve is not None:  # the engine reads the curve from its file
        path = Path(tempfile.mkdtemp()) / "curve.csv"
        knots = zip(*laws.damper_curve, strict=True)
        path.write_text("velocity [m/s],force [N]\n" + "".join(f"{v!r},{f!r}\n" for v, f in knots))
        physics = replace(physics, damper_file=str(path))
    out = engine.compute_metrics(cols, SolverConfig(dt=dt, t_end=t_end, method=method), physics)
    return {k: float(v[0]) for k, v in out.items()}


def test_located_times_are_the_reference_measure() -> None:
    # the reference's own check: the located time differs from the sample count by less than one
    # sample per switch, and both agree with the switch instants themselves
    params = {**MIDDLE, "b2": 100.0}
    laws = ForceLaws(tire="contact", rebound_ratio=3.0, stop_gap=0.03, stop_k=2e5)
    sol = reference(**params, road=StepRoad(0.1), dt=1e-3, n_steps=2000, laws=laws)
    located, sampled = reference_metrics(sol, StepRoad(0.1), "located"), reference_metrics(sol, StepRoad(0.1))
    for metric, switch in (("airborne_time", "tire"), ("stop_contact_time", "stop")):
        instants = [t for t, name in sol.events if name == switch]
        assert len(instants) % 2 == 0 and instants  # on and off again
        assert located[metric] == pytest.approx(sum(np.diff(instants)[::2]), rel=1e-12)
        assert abs(located[metric] - sampled[metric]) <= len(instants) * 1e-3


@pytest.mark.parametrize("laws", [ForceLaws(), ForceLaws(tire="contact")], ids=["linear", "contact-no-lift"])
def test_located_equals_rk4_where_nothing_switches(laws: ForceLaws) -> None:
    # no lane crosses a switch (a 2 cm step keeps every wheel down): the located kernel takes the
    # plain kernel's steps, bit for bit
    for params in PAPER_CASES[::5]:
        p = {k: v for k, v in params.items() if k != "step_height"}
        a = run_metrics(p, StepRoad(0.02), laws, 1e-3, 1.0, "rk4")
        b = run_metrics(p, StepRoad(0.02), laws, 1e-3, 1.0, "rk4-located")
        assert a == b or all(a[k] == b[k] or (math.isnan(a[k]) and math.isnan(b[k])) for k in a)


def test_road_inside_is_exact_for_quintics() -> None:
    coef = np.array([0.3, -1.1, 0.7, 2.0, -0.4, 0.05])  # w(t) = sum c_i (t/dt)^i on one step
    dt = 1e-3

    def w(u: float) -> tuple[float, float]:
        return float(np.polyval(coef[::-1], u)), float(np.polyval(np.polyder(coef[::-1]), u)) / dt

    rt = (*w(0.0), *w(0.5), *w(1.0))
    for u in (0.0, 0.13, 0.5, 0.77, 1.0):
        got = located.road_inside.py_func(u, rt, dt)
        assert got == pytest.approx(w(u), rel=1e-12, abs=1e-12)


def test_many_lanes_of_a_block_switching_at_once() -> None:
    # 64 combinations (two blocks) of mixed laws, switching at different steps: each lane's
    # metrics equal the same combination run alone (lanes do not disturb each other)
    rng = np.random.default_rng(19)
    n = 64
    cols = {
        "ms": rng.uniform(200, 400, n),
        "mu": rng.uniform(30, 50, n),
        "k1": rng.uniform(15000, 30000, n),
        "k2": rng.uniform(150000, 250000, n),
        "b1": rng.uniform(800, 2500, n),
        "b2": rng.uniform(0, 300, n),
        "step_height": rng.uniform(0.05, 0.12, n),
        "rebound_ratio": rng.uniform(1.0, 3.0, n),
        "stop_gap": rng.uniform(0.01, 0.04, n),
        "stop_k": rng.uniform(5e4, 2e5, n),
    }
    solver = SolverConfig(dt=1e-3, t_end=1.0, method="rk4-located")
    phys = Physics(tire="contact", asym=True, stop=True)
    together = engine.compute_metrics(cols, solver, phys)
    for i in (0, 17, 40, 63):
        alone = engine.compute_metrics({k: v[i : i + 1] for k, v in cols.items()}, solver, phys)
        for metric in BASIC:
            np.testing.assert_array_equal(together[metric][i], alone[metric][0], err_msg=metric)
