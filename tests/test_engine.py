"""The engine on every road and force law, against the event-located reference (tests/reference.py).

Targets, at dt = 1 ms: linear laws on smooth roads within 1e-5 relative on
every metric; with the contact tire, an asymmetric damper or a bump stop within 1e-3 relative on
the main metrics and within 2 samples on airborne_time and stop_contact_time (plain RK4 steps
across a switch, which cuts it to low order there; the measured errors and orders are printed by
``test_order_as_dt_halves``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from force_laws import ForceLaws
from reference import reference, reference_metrics

from conftest import RANDOM_SETS
from qcar_fast import engine, road
from qcar_fast.engine import Physics, SolverConfig, compute_metrics
from qcar_fast.grid import GridSpec
from qcar_fast.model import ParameterError
from qcar_fast.sweep import check, grid_table

DT = 1e-3
MIDDLE = {"ms": 255.0, "mu": 40.0, "k1": 20000.0, "k2": 170000.0, "b1": 1400.0, "b2": 0.0}
SMOOTH = ("body_acc_peak", "body_acc_rms", "susp_travel_peak", "tire_defl_rms", "tire_rebound_peak")
MAIN = ("body_acc_peak", "body_acc_rms", "susp_travel_peak", "tire_defl_rms")


def _engine(vehicle: dict[str, float], rd: road.Road, t_end: float, tire: str = "linear", **laws: float) -> dict:
    """The engine's metrics for one combination on road ``rd``."""
    names = {"step": ("step_height",), "bump": ("bump_height", "bump_length", "speed", "road_delay")}
    names |= {"sine": ("sine_amplitude", "sine_freq"), "iso8608": ("gd0", "speed"), "profile": ("speed",)}
    params = {k: np.array([v]) for k, v in vehicle.items()}
    params |= {k: np.array([getattr(rd, k)]) for k in names[rd.kind]}
    law_cols = {"rebound_ratio": 1.0, "stop_gap": 0.0, "stop_k": 0.0, **laws}
    params |= {k: np.array([v]) for k, v in law_cols.items()}
    physics = Physics(
        road=rd.kind,
        tire=tire,
        asym=law_cols["rebound_ratio"] != 1.0,
        stop=law_cols["stop_k"] > 0,
        road_seed=getattr(rd, "seed", 0),
        road_file=getattr(rd, "source", None) or None,
    )
    got = compute_metrics(params, SolverConfig(dt=DT, t_end=t_end), physics)
    return {k: v[0] for k, v in got.items()}


def _reference(vehicle: dict[str, float], rd: road.Road, t_end: float, laws: ForceLaws | None = None) -> dict:
    v = vehicle
    sol = reference(v["ms"], v["mu"], v["k1"], v["k2"], v["b1"], v["b2"], rd, DT, round(t_end / DT), laws)
    return reference_metrics(sol, rd)


def _rel(got: float, want: float) -> float:
    return abs(got - want) / abs(want)


@pytest.mark.parametrize(
    "rd",
    [
        road.SineRoad(sine_amplitude=0.01, sine_freq=1.3),
        road.SineRoad(sine_amplitude=0.005, sine_freq=9.0),
        road.BumpRoad(bump_height=0.02, bump_length=1.0, speed=5.0, road_delay=0.1),
        road.BumpRoad(bump_height=-0.01, bump_length=2.0, speed=10.0),
    ],
    ids=["sine-body", "sine-wheel", "bump", "pothole"],
)
@pytest.mark.parametrize("i", [None, 1, 4], ids=["middle", "random1", "random4"])
def test_linear_laws_on_smooth_roads(rd: road.Road, i: int | None) -> None:
    vehicle = MIDDLE if i is None else dict(zip(MIDDLE, RANDOM_SETS[i][:6], strict=True))
    got = _engine(vehicle, rd, 2.0)
    want = _reference(vehicle, rd, 2.0)
    assert not want["lifts_off"]  # small inputs: the linear laws are the whole story
    for name in SMOOTH:
        assert _rel(got[name], want[name]) <= 1e-5, (name, got[name], want[name])
    for name in ("tire_defl_peak", "body_overshoot", "settling_time"):
        assert math.isnan(got[name])  # step-only metrics


PAPER_CASES = [
    {**MIDDLE, "k1": k1, "b1": b1, "mu": mu}
    for mu in (35.0, 40.0, 45.0)
    for k1 in (16000.0, 24000.0)
    for b1 in (1000.0, 1800.0)
]


@pytest.mark.parametrize("vehicle", PAPER_CASES, ids=lambda v: f"k1={v['k1']:.0f},b1={v['b1']:.0f},mu={v['mu']:.0f}")
def test_contact_tire_on_the_papers_step(vehicle: dict[str, float]) -> None:
    # the seed's 0.1 m step lifts every wheel off: the contact tire's metrics against the reference
    rd = road.StepRoad(0.1)
    got = _engine(vehicle, rd, 2.0, tire="contact")
    want = _reference(vehicle, rd, 2.0, ForceLaws(tire="contact"))
    assert want["airborne_time"] > 0.01
    for name in (*MAIN, "body_overshoot"):
        assert _rel(got[name], want[name]) <= 1e-3, (name, got[name], want[name])
    assert abs(got["airborne_time"] - want["airborne_time"]) <= 2 * DT + 1e-12
    assert got["tire_load_ratio_peak"] <= 1.0 and got["lifts_off"]


@pytest.mark.parametrize("i", range(6))
def test_asymmetric_damper_and_bump_stop(i: int) -> None:
    # random vehicles (b2 > 0 in most), rebound 3x compression, a stop 2 cm into compression,
    # over a bump that drives the suspension onto it; contact tire on the odd ones
    vehicle = dict(zip(MIDDLE, RANDOM_SETS[i][:6], strict=True))
    rd = road.BumpRoad(bump_height=0.06, bump_length=0.8, speed=8.0, road_delay=0.05)
    tire = "contact" if i % 2 else "linear"
    got = _engine(vehicle, rd, 1.5, tire=tire, rebound_ratio=3.0, stop_gap=0.02, stop_k=80000.0)
    want = _reference(vehicle, rd, 1.5, ForceLaws(tire=tire, rebound_ratio=3.0, stop_gap=0.02, stop_k=80000.0))
    assert want["stop_contact_time"] > 0.005  # the stop is really hit
    for name in MAIN:
        assert _rel(got[name], want[name]) <= 1e-3, (name, got[name], want[name])
    assert abs(got["stop_contact_time"] - want["stop_contact_time"]) <= 2 * DT + 1e-12
    assert abs(got["airborne_time"] - want["airborne_time"]) <= 2 * DT + 1e-12


def _same(a: np.ndarray, b: np.ndarray, rtol: float = 0.0) -> bool:
    return (
        bool(np.allclose(a, b, rtol=rtol, atol=0.0, equal_nan=True)) if rtol else np.array_equal(a, b, equal_nan=True)
    )


def test_contact_equals_linear_on_a_small_step() -> None:
    # a 0.02 m step keeps every wheel of the paper's grid on the ground: the two tire laws agree,
    # the clipping never active.  To rounding, not bit for bit: the two entry points are compiled
    # apart, and fastmath lets LLVM contract their (identical) arithmetic into FMAs differently.
    spec = GridSpec.from_strings({"step_height": "0.02"}, 3)
    contact = GridSpec.from_strings({"step_height": "0.02"}, 3, Physics(tire="contact"))
    a = grid_table(spec, SolverConfig(t_end=2.0))
    b = grid_table(contact, SolverConfig(t_end=2.0))
    assert not any(a["lifts_off"].to_pylist()) and not any(b["lifts_off"].to_pylist())
    for name in a.column_names:
        assert _same(a[name].to_numpy(), b[name].to_numpy(), rtol=1e-12), name


def test_pothole_lift_off_threshold_speed() -> None:
    # the reference's threshold for a 5 cm deep, 0.5 m long pothole on the paper's middle case
    # (contact tire, b2 = 0) is 3.3747 m/s (tests/test_reference.py); the engine agrees to 1 %
    v_star = 3.37469

    def airborne(speed: float) -> float:
        rd = road.BumpRoad(bump_height=-0.05, bump_length=0.5, speed=speed)
        return _engine(MIDDLE, rd, 1.0, tire="contact")["airborne_time"]

    assert airborne(0.99 * v_star) == 0.0
    assert airborne(1.01 * v_star) > 0.0


@pytest.mark.slow
def test_iso8608_and_profile_roads_against_the_reference(tmp_path: Path) -> None:
    iso = road.Iso8608Road.from_class("C", speed=20.0, seed=3)
    got = _engine(MIDDLE, iso, 3.0)
    want = _reference(MIDDLE, iso, 3.0)
    for name in SMOOTH:  # 256 sinusoids up to 57 Hz at 20 m/s: RK4 at 1 ms still within 1e-5
        assert _rel(got[name], want[name]) <= 1e-5, (name, got[name], want[name])
    x = np.linspace(0.0, 60.0, 301)
    z = 0.01 * np.sin(x) + 0.004 * np.sin(3.7 * x)
    csv = tmp_path / "road.csv"
    csv.write_text("x,z\n" + "\n".join(f"{a:.6f},{b:.6f}" for a, b in zip(x, z, strict=True)) + "\n")
    prof = road.ProfileRoad.from_csv(csv, speed=12.0)
    got = _engine(MIDDLE, prof, 2.0)
    want = _reference(MIDDLE, prof, 2.0)
    # w' jumps at every knot (piecewise-linear profile): RK4 across a kink is first order there
    for name in SMOOTH:
        assert _rel(got[name], want[name]) <= 1e-3, (name, got[name], want[name])


def test_rows_sharing_a_road_are_grouped_and_order_is_kept() -> None:
    # speed varies slowest, so each kernel call sees one road; the result does not depend on how
    # rows are cut into calls
    spec = GridSpec.from_strings(
        {"speed": "5,10,15", "bump_height": "0.02", "k1": "16000:24000:5", "b1": "1000,1800"}, 3, Physics(road="bump")
    )
    table = grid_table(spec, SolverConfig(t_end=1.0), chunk_rows=7)
    whole = grid_table(spec, SolverConfig(t_end=1.0))
    for name in table.column_names:
        assert _same(table[name].to_numpy(), whole[name].to_numpy()), name
    assert table["speed"].to_pylist() == [5.0] * 30 + [10.0] * 30 + [15.0] * 30


@pytest.mark.parametrize(
    ("physics", "texts", "method", "words"),
    [
        (Physics(road="sine"), {}, "exact", "integrates the step road only"),  # rk4-matrix takes roads
        (Physics(tire="contact"), {}, "exact", "needs linear laws"),
        (Physics(), {"rebound_ratio": "2"}, "rk4-matrix", "needs linear laws"),
        (Physics(), {"stop_gap": "0.02", "stop_k": "1e5"}, "exact", "needs linear laws"),
    ],
)
def test_step_matrix_methods_refuse_what_they_cannot_do(physics: Physics, texts: dict, method: str, words: str) -> None:
    spec = GridSpec.from_strings(texts, 2, physics)
    with pytest.raises(ParameterError, match=words):
        check(spec, SolverConfig(method=method))


def test_dt_check_covers_the_bump_stop() -> None:
    # a stiff stop raises the fastest mode: a dt fine for the vehicle alone is refused with it
    plain = GridSpec.from_strings({}, 2)
    stiff = GridSpec.from_strings({"stop_gap": "0.02", "stop_k": "5e6"}, 2)
    solver = SolverConfig(dt=2e-3)
    check(plain, solver)
    with pytest.raises(ParameterError, match="stop_k=5e"):
        check(stiff, solver)
    bound, _ = engine.spectrum_bound(*stiff.bounds())
    assert bound.k_max > engine.spectrum_bound(*plain.bounds())[0].k_max * 10


@pytest.mark.slow
def test_order_as_dt_halves(capsys: pytest.CaptureFixture[str]) -> None:
    # observed order of the engine's error against the reference: 4 on a smooth road with linear
    # laws; lower across switches (contact tire), where a plain RK4 step straddles the switch
    cases = {
        "sine, linear": (road.SineRoad(0.01, 1.3), "linear", None),
        "step 0.1 m, contact": (road.StepRoad(0.1), "contact", ForceLaws(tire="contact")),
    }
    global DT
    saved = DT
    try:
        for name, (rd, tire, laws) in cases.items():
            errs = []
            for dt in (4e-3, 2e-3, 1e-3, 5e-4):
                DT = dt
                got = _engine(MIDDLE, rd, 1.0, tire=tire)
                want = _reference(MIDDLE, rd, 1.0, laws)
                errs.append(max(_rel(got[m], want[m]) for m in MAIN))
            orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
            with capsys.disabled():
                print(f"\n{name}: errors {[f'{e:.2e}' for e in errs]}, orders {np.round(orders, 2)}")
            if tire == "linear":
                assert orders[-1] > 3.5
    finally:
        DT = saved
