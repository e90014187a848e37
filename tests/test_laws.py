"""qcar_fast.laws: the force laws and equations of motion, against model.py and hand values."""

from __future__ import annotations

import numpy as np
import pytest
from force_laws import ForceLaws

from conftest import RANDOM_SETS
from qcar_fast import laws
from qcar_fast.model import G, ParameterError, state_matrix


def random_states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    return tuple(rng.normal(0.0, scale, n) for scale in (0.05, 0.5, 0.02, 1.0))


@pytest.mark.parametrize("row", RANDOM_SETS[:6], ids=lambda r: f"ms{r[0]:.0f}")
def test_defaults_are_model_equations(row: np.ndarray) -> None:
    # linear tire, r = 1, no stop: (E1)-(E2) are model.py's equations, y' = A y in deviation
    # coordinates y = x - h after a step (w = h, w' = 0)
    ms, mu, k1, k2, b1, b2, h = row
    y1, v1, y2, v2 = random_states(np.random.default_rng(1), 50)
    fs = laws.static_tire_load(ms, mu)
    gap, k_stop = ForceLaws().stop_terms()
    a1, a2 = laws.accelerations(y1 + h, v1, y2 + h, v2, h, 0.0, ms, mu, k1, k2, b1, b2, 1.0, gap, k_stop, fs, False)
    expected = state_matrix(ms, mu, k1, k2, b1, b2) @ np.vstack([y1, v1, y2, v2])
    np.testing.assert_allclose(a1, expected[1], rtol=1e-11, atol=1e-11 * np.abs(expected[1]).max())
    np.testing.assert_allclose(a2, expected[3], rtol=1e-11, atol=1e-11 * np.abs(expected[3]).max())


def test_static_load() -> None:
    assert laws.static_tire_load(255.0, 40.0) == pytest.approx(295.0 * 9.80665, rel=1e-15)
    assert G == 9.80665


def test_tire_laws() -> None:
    fs, k2, b2 = 2900.0, 170000.0, 300.0
    x2 = np.array([0.0, 0.01, 0.03, -0.01])
    v2 = np.array([0.0, 0.5, -1.0, 0.0])
    w = np.array([0.0, 0.0, 0.005, 0.0])
    w_dot = np.array([0.0, 0.0, 0.2, 0.1])
    linear = fs + k2 * (w - x2) + b2 * (w_dot - v2)  # (L2), by hand
    np.testing.assert_allclose(laws.tire_force(x2, v2, w, w_dot, k2, b2, fs, False), linear, rtol=1e-15)
    contact = laws.tire_force(x2, v2, w, w_dot, k2, b2, fs, True)
    np.testing.assert_allclose(contact, np.maximum(linear, 0.0), rtol=1e-15)
    for flag, total in ((False, linear), (True, contact)):  # F - Fs, without cancellation
        np.testing.assert_allclose(laws.tire_force_dynamic(x2, v2, w, w_dot, k2, b2, fs, flag), total - fs, rtol=1e-12)
    assert (linear < 0).any() and (contact >= 0).all()  # the case list reaches lift-off
    # scalar and array forms agree
    for i in range(x2.size):
        assert laws.tire_force(float(x2[i]), float(v2[i]), float(w[i]), float(w_dot[i]), k2, b2, fs, True) == (
            pytest.approx(float(contact[i]), abs=1e-12)
        )


def test_damper_is_asymmetric() -> None:
    b1, r = 1500.0, 3.0
    assert laws.damper_force(-0.2, b1, r) == pytest.approx(-300.0)  # compression: b1*s'
    assert laws.damper_force(0.2, b1, r) == pytest.approx(900.0)  # rebound: r*b1*s'
    assert laws.damper_force(0.0, b1, r) == 0.0
    s_dot = np.linspace(-1, 1, 11)
    np.testing.assert_allclose(laws.damper_force(s_dot, b1, 1.0), b1 * s_dot)
    np.testing.assert_allclose(laws.damper_force(s_dot, b1, r), np.where(s_dot > 0, r * b1, b1) * s_dot)


def test_bump_stop_pushes_apart() -> None:
    gap, k_stop = 0.03, 2e5
    s = np.array([0.0, -0.02, -0.03, -0.05, 0.05])
    np.testing.assert_allclose(laws.stop_force(s, gap, k_stop), [0.0, 0.0, 0.0, k_stop * 0.02, 0.0])
    assert laws.stop_force(-0.5, 0.0, 0.0) == 0.0  # no stop
    # engaged, everything else at rest: the body is pushed up, the wheel down
    fs = laws.static_tire_load(255.0, 40.0)
    a1, a2 = laws.accelerations(
        0.0, 0.0, 0.05, 0.0, 0.05, 0.0, 255.0, 40.0, 0.0, 1.7e5, 0.0, 0.0, 1.0, gap, k_stop, fs, 0
    )
    assert a1 == pytest.approx(k_stop * 0.02 / 255.0) and a2 == pytest.approx(-k_stop * 0.02 / 40.0)


def test_translation_invariance() -> None:
    # only differences enter: deviation coordinates (x - h, w - h) give the same accelerations
    rng = np.random.default_rng(4)
    x1, v1, x2, v2 = random_states(rng, 30)
    par = (255.0, 40.0, 2e4, 1.7e5, 1400.0, 100.0, 2.5, 0.01, 1e5, laws.static_tire_load(255.0, 40.0))
    for contact in (False, True):
        a = laws.accelerations(x1, v1, x2, v2, 0.1, 0.3, *par, contact)
        b = laws.accelerations(x1 - 0.1, v1, x2 - 0.1, v2, 0.0, 0.3, *par, contact)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)


def test_dtype_is_kept() -> None:
    # no float literal in the arithmetic: float32 lanes stay float32
    f32 = np.float32
    args = [np.full(4, v, dtype=f32) for v in (0.01, 0.1, 0.02, -0.3, 0.0, 0.0)]
    par = [np.full(4, v, dtype=f32) for v in (255.0, 40.0, 2e4, 1.7e5, 1400.0, 100.0, 2.5, 0.01, 1e5, 2900.0)]
    a1, a2 = laws.accelerations(*args, *par, True)
    assert a1.dtype == f32 and a2.dtype == f32
    a1_64, a2_64 = laws.accelerations(*[a.astype(np.float64) for a in args + par], True)
    np.testing.assert_allclose(a1, a1_64, rtol=1e-5)
    np.testing.assert_allclose(a2, a2_64, rtol=1e-5)


def test_jits_with_numba() -> None:
    # the kernels will jit these functions: they must compile and give the same numbers
    from numba import njit

    jitted = laws.compile_with(njit(inline="always", fastmath={"nnan", "ninf", "nsz", "contract"})).accelerations
    rng = np.random.default_rng(3)
    for _ in range(20):
        x1, v1, x2, v2, w, w_dot = rng.normal(0.0, 0.05, 6)
        par = (255.0, 40.0, 2e4, 1.7e5, 1400.0, 100.0, 2.5, 0.01, 1e5, laws.static_tire_load(255.0, 40.0))
        for contact in (False, True):
            got = jitted(x1, v1, x2, v2, w, w_dot, *par, contact)
            want = laws.accelerations(x1, v1, x2, v2, w, w_dot, *par, contact)
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


def test_step_initial_state() -> None:
    assert laws.step_initial_state(40.0, 600.0, 0.1) == (0.0, 0.0, 0.0, pytest.approx(1.5))


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"tire": "glued"}, "tire law 'glued' is unknown"),
        ({"rebound_ratio": 0.0}, "rebound_ratio = 0.0"),
        ({"rebound_ratio": float("nan")}, "rebound_ratio = nan"),
        ({"stop_k": 1e5}, "without a stop_gap"),
        ({"stop_gap": -0.01, "stop_k": 1e5}, "stop_gap = -0.01"),
        ({"stop_gap": 0.01}, "stop_k = 0.0"),
    ],
)
def test_force_laws_validation(kwargs: dict, words: str) -> None:
    with pytest.raises(ParameterError) as info:
        ForceLaws(**kwargs)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_force_laws_flags() -> None:
    assert ForceLaws().is_linear and ForceLaws().stop_terms() == (0.0, 0.0)
    law = ForceLaws(tire="contact", rebound_ratio=2.0, stop_gap=0.02, stop_k=1e5)
    assert law.contact and law.has_stop and not law.is_linear and law.stop_terms() == (0.02, 1e5)
    assert law.describe() == {"tire": "contact", "rebound_ratio": 2.0, "stop_gap": 0.02, "stop_k": 1e5}
