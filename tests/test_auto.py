"""``--method auto`` picks a method per physics and records it; rk4-matrix on roads equals rk4."""

from __future__ import annotations

import json

import numpy as np
import pytest

from qcar_fast import engine, sweep
from qcar_fast.engine import Physics, SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.metrics import BASIC

ROAD_TEXTS = {
    "bump": {"bump_height": "-0.05", "speed": "3:20"},
    "sine": {"sine_amplitude": "0.02", "sine_freq": "2:12"},
    "iso8608": {"gd0": "6.4e-5", "speed": "20"},
}


@pytest.mark.parametrize(
    ("physics", "weighted", "expected"),
    [
        (Physics(), False, "exact"),
        (Physics(), True, "rk4"),
        (Physics(road="sine"), False, "rk4-matrix"),
        (Physics(tire="contact"), False, "rk4-located"),
        (Physics(asym=True), True, "rk4-located"),
        (Physics(road="bump", stop=True), False, "rk4-located"),
    ],
)
def test_auto_resolves_per_physics(physics: Physics, weighted: bool, expected: str) -> None:
    assert engine.method("auto").resolve(physics, weighted).name == expected


def test_auto_is_recorded_as_the_method_used() -> None:
    spec = GridSpec.from_strings({}, 2, Physics(tire="contact"))
    run = sweep.run_description(spec, SolverConfig(method="auto"), None)
    assert run["solver"]["method"] == "rk4-located" and run["solver"]["method_requested"] == "auto"
    plain = sweep.run_description(spec, SolverConfig(method="rk4"), None)
    assert plain["solver"]["method"] == "rk4" and "method_requested" not in plain["solver"]
    json.dumps(run)


@pytest.mark.parametrize("road", sorted(ROAD_TEXTS))
def test_rk4_matrix_on_roads_equals_rk4(road: str) -> None:
    # the same method in matrix form: RK4's numbers up to rounding (the road's stage values as input)
    physics = Physics(road=road)
    spec = GridSpec.from_strings({**ROAD_TEXTS[road], "b2": "0:400"}, 3, physics)
    cols = spec.columns(0, spec.size)
    solver = dict(dt=1e-3, t_end=2.0)
    a = engine.compute_metrics(cols, SolverConfig(**solver, method="rk4"), physics)
    b = engine.compute_metrics(cols, SolverConfig(**solver, method="rk4-matrix"), physics)
    c = engine.compute_metrics(cols, SolverConfig(**solver, method="auto"), physics)
    for name in BASIC:
        x, y = np.asarray(a[name], float), np.asarray(b[name], float)
        if name in ("airborne_time", "lifts_off"):
            np.testing.assert_array_equal(x, y, err_msg=name)  # sample counts: no rounding flips a sign here
        else:
            np.testing.assert_allclose(y, x, rtol=1e-10, atol=1e-15, err_msg=name)  # measured <= 8e-15
        np.testing.assert_array_equal(np.asarray(c[name], float), y, err_msg=name)


def test_step_matrix_methods_refuse_what_they_cannot_do() -> None:
    with pytest.raises(engine.ParameterError, match="needs linear laws"):
        engine.method("rk4-matrix").check(Physics(road="sine", tire="contact"))
    with pytest.raises(engine.ParameterError, match="step road only"):
        engine.method("exact").check(Physics(road="sine"))
    with pytest.raises(engine.ParameterError, match="basic metrics only"):
        engine.method("rk4-matrix").check(Physics(road="sine"), weighted=True)
