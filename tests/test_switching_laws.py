"""Switch-located RK4 against the event-located reference, continued: the laws engineers use
(measured damper curve, skyhook and groundhook, progressive and top-out stops), the road's own
breakpoints, and every metric at dt = 1 ms on every switching case.

A file apart from tests/test_switching.py (whose helpers it uses) so that the suite's workers,
which take a file each (``--dist loadfile``), share the reference solves.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from force_laws import ForceLaws
from reference import reference, reference_metrics
from test_switching import CURVE, MIDDLE, SWITCHING, T_ORDER, fitted_order, run_metrics, sample_errors

from qcar_fast.metrics import BASIC, STEP_ONLY
from qcar_fast.road import BumpRoad, ProfileRoad, Road, StepRoad

LAW_ORDER = [
    ("skyhook", ForceLaws(tire="contact", damper="skyhook", c_sky=2500.0, c_min=300.0, c_max=3000.0)),
    ("groundhook", ForceLaws(tire="contact", damper="groundhook", c_ground=1400.0, c_min=300.0, c_max=3000.0)),
    ("curve", ForceLaws(tire="contact", damper_curve=CURVE, damper_scale=1.1)),
    ("cubic+topout", ForceLaws(tire="contact", stop_gap=0.03, stop_k=5e4, stop_k3=1e7, topout_gap=0.02, topout_k=3e4)),
]


@pytest.mark.parametrize("laws", [law for _, law in LAW_ORDER], ids=[name for name, _ in LAW_ORDER])
def test_order_four_across_law_switches(laws: ForceLaws) -> None:
    # the new laws' own switches (clip limits and sign changes of the semi-active damper, the
    # curve's knots, the stops' engagement) are located too: order 4 again on the middle case
    params = {**MIDDLE}
    if not laws.passive_b1:
        params["b1"] = 0.0
    located = sample_errors(params, StepRoad(0.1), laws, located=True)
    assert fitted_order(located) >= 3.5, located
    assert located[2] < 2e-6, located  # dt = 1 ms


# The same pothole reached at 0.1013 s: its ends (0.1013 s, 0.1413 s) fall inside a step at every
# dt of the order test, where the road's w'' jumps; the located kernels split the step there.
POTHOLE_OFF_GRID = BumpRoad(-0.05, 0.5, 12.5, 0.1013)


# A measured profile whose knots (w' jumps) fall inside steps at every dt: 0.10337 s, ... at 10 m/s.
PROFILE_OFF_GRID = ProfileRoad(
    x=np.array([0.0, 1.0337, 2.1713, 3.2891, 4.4129, 5.5347, 30.0]),
    z=np.array([0.0, 0.0, 0.04, 0.01, -0.02, 0.0, 0.0]),
    speed=10.0,
)
BREAKPOINT_CASES = [
    (POTHOLE_OFF_GRID, "linear"),  # measured order 4.05 (plain rk4 2.10)
    (POTHOLE_OFF_GRID, "contact"),  # 3.99 (rk4 2.34)
    (PROFILE_OFF_GRID, "linear"),  # 4.01 (rk4 3.08, 8.2e-4 at 4 ms against 5.7e-5)
]


@pytest.mark.parametrize(("road", "tire"), BREAKPOINT_CASES, ids=["pothole-linear", "pothole-contact", "profile"])
def test_order_four_across_road_breakpoints(road: Road, tire: str) -> None:
    # the road's own kinks inside a step (w'' of a bump, w' of a profile) are split at, as the
    # laws' switches are: the step is taken in two pieces, each with its own road interpolant
    assert all(t / 5e-4 % 1 > 1e-6 for t in road.breakpoints(T_ORDER))  # none on the sample grid
    located = sample_errors(MIDDLE, road, ForceLaws(tire=tire, rebound_ratio=2.0), located=True)
    assert fitted_order(located) >= 3.5, located
    assert located[2] < 2e-6, located


# the cases whose reference takes over 20 s (many switches) run in the full suite only
SLOW_CASES = ("groundhook", "curve+contact", "sky+stops+bump")
SWITCHING_CASES = [
    pytest.param(*case, id=case[0], marks=[pytest.mark.slow] if case[0] in SLOW_CASES else []) for case in SWITCHING
]


@pytest.mark.parametrize(("name", "road", "laws", "b2"), SWITCHING_CASES)
def test_every_metric_within_1e6_at_1ms(name: str, road: Road, laws: ForceLaws, b2: float) -> None:
    params = {**MIDDLE, "b2": b2}
    if not laws.passive_b1:
        params["b1"] = 0.0
    dt, t_end = 1e-3, 2.0
    sol = reference(**params, road=road, dt=dt, n_steps=round(t_end / dt), laws=laws)
    ref = reference_metrics(sol, road, timing="located")
    if laws.tire == "linear":  # the glued tire's F <= 0 is not a switch: its time is a sample count
        ref["airborne_time"] = reference_metrics(sol, road)["airborne_time"]
    got = run_metrics(params, road, laws, dt, t_end, "rk4-located")
    wrong = []
    for metric in BASIC:
        r, g = ref[metric], got[metric]
        if metric in ("airborne_time", "stop_contact_time", "topout_contact_time"):
            # 0.1 sample asked; measured <= 3.6e-4 samples (a grazing lift-off of the cubic+topout
            # case, shorter than the crossing test sees), <= 3e-5 samples elsewhere
            ok = abs(g - r) <= 1e-3 * dt
        elif metric == "settling_time":
            ok = g == r or (math.isnan(g) and math.isnan(r))  # a sample time
        elif isinstance(r, bool):
            ok = bool(g) == r
        elif math.isnan(r) or (metric in STEP_ONLY and not isinstance(road, StepRoad)):
            ok = math.isnan(g)
        elif metric == "damper_power_rms":  # D*s', a product of two velocities: twice their relative error
            ok = g == pytest.approx(r, rel=2e-6, abs=1e-9)  # measured <= 1.5e-6, order 3.9 (2 -> 0.5 ms)
        else:
            ok = g == pytest.approx(r, rel=1e-6, abs=1e-12)  # measured <= 5.3e-7
        if not ok:
            wrong.append((metric, g, r))
    assert not wrong, wrong
