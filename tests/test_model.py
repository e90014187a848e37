"""Validation and the eigenvalue enclosure behind the dt checks."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import RANDOM_SETS
from qcar_fast.kernels import block
from qcar_fast.kernels import cpu as kernels
from qcar_fast.model import (
    RK4,
    ButcherTableau,
    ParameterError,
    SpectrumBound,
    check_solver,
    state_matrix,
    validate_values,
)


@pytest.mark.parametrize(
    ("name", "values", "words"),
    [
        ("ms", [255.0, 0.0], "must be > 0"),
        ("k2", [-1.0], "must be > 0"),
        ("b1", [-5.0], "damping must be >= 0"),
        ("mu", [np.nan], "not a finite number"),
        ("k1", [np.inf], "not a finite number"),
        ("step_height", [0.0], "step height must be > 0"),
        ("zz", [1.0], "unknown parameter"),
    ],
)
def test_validate_values_refuses(name: str, values: list[float], words: str) -> None:
    with pytest.raises(ParameterError, match=words):
        validate_values(name, np.array(values))


def test_zero_damping_is_allowed() -> None:
    validate_values("b1", np.array([0.0]))


@pytest.mark.parametrize("i", range(len(RANDOM_SETS)))
def test_enclosure_contains_every_eigenvalue(i: int) -> None:
    ms, mu, k1, k2, b1, b2, _ = RANDOM_SETS[i]
    lam = np.linalg.eigvals(state_matrix(ms, mu, k1, k2, b1, b2))
    bound = SpectrumBound.for_box(ms, mu, k1, k2, b1, b2)
    assert np.all(np.abs(lam) <= bound.radius * (1 + 1e-12))
    assert np.all(lam.real <= 1e-9)
    assert np.all(lam.real >= -bound.c_max * (1 + 1e-12))
    complex_ = lam[np.abs(lam.imag) > 1e-9]
    assert np.all(np.abs(complex_) <= np.sqrt(bound.k_max) * (1 + 1e-12))
    assert np.all(complex_.real >= -bound.c_max / 2 * (1 + 1e-12))


def test_box_bound_covers_interior_points() -> None:
    rng = np.random.default_rng(1)
    bound = SpectrumBound.for_box(200.0, 25.0, 40000.0, 300000.0, 4000.0, 800.0)
    for _ in range(200):
        ms, mu, k1, k2, b1, b2 = rng.uniform([200, 25, 1e4, 1.2e5, 0, 0], [600, 60, 4e4, 3e5, 4e3, 800])
        lam = np.linalg.eigvals(state_matrix(ms, mu, k1, k2, b1, b2))
        assert np.abs(lam).max() <= bound.radius * (1 + 1e-12)


def test_rk4_tableau_gives_the_taylor_polynomial() -> None:
    # RK4's stability polynomial is exp's Taylor polynomial of degree 4; Heun's (2 stages) of degree 2
    assert RK4.stability_coefficients == (1.0, 1.0, 0.5, 1.0 / 6.0, 1.0 / 24.0)
    heun = ButcherTableau("Heun", a=((), ("1",)), b=("1/2", "1/2"))
    assert heun.stability_coefficients == (1.0, 1.0, 0.5)
    z = np.array([-2.0, -1.0 + 1.0j, 0.3j])
    np.testing.assert_allclose(RK4.amplification(z), np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24), rtol=1e-15)
    assert 2.78 < SpectrumBound(c_max=0.0, k_max=1.0).dt_stability(RK4) < 2.83  # RK4 reaches 2*sqrt(2) on the axis


def test_stability_limit_is_safe_and_not_far_off() -> None:
    # at the bound's dt, RK4 is stable for the real eigenvalues; the true limit is not much larger
    ms, mu, k1, k2, b1, b2 = 255.0, 35.0, 24000.0, 170000.0, 1800.0, 0.0
    lam = np.linalg.eigvals(state_matrix(ms, mu, k1, k2, b1, b2))
    bound = SpectrumBound.for_box(ms, mu, k1, k2, b1, b2)
    dt = bound.dt_stability(RK4)
    assert RK4.amplification(dt * lam).max() <= 1.0
    true_limit = next(d for d in np.linspace(dt, 3 * dt, 2001) if RK4.amplification(d * lam).max() > 1)
    assert true_limit < 1.3 * dt


def test_refused_dt_really_diverges() -> None:
    # the check is not just paperwork: RK4 well past the limit blows up
    row = [255.0, 35.0, 24000.0, 170000.0, 1800.0, 0.0, 0.1]
    bound = SpectrumBound.for_box(*row[:6])
    dt = 1.3 * bound.dt_stability(RK4)
    with pytest.raises(ParameterError, match="unstable"):
        check_solver(dt, 5.0, bound, "here")
    out = np.empty((2001, len(kernels.TRAJECTORY_COLUMNS)))
    lane = np.array([*row, *block.law_array(1)[:, 0]])  # linear laws: rebound ratio 1, no stop
    kernels.trajectory_kernel()(lane, np.zeros(1), np.zeros(1), np.zeros(2), dt, 2000, 9.80665, out)
    assert not np.all(np.abs(out[-1, :4]) < 1.0)


@pytest.mark.parametrize(
    ("dt", "t_end", "words"),
    [
        (0.0, 5.0, "dt = 0.0 s: must be"),
        (-1e-3, 5.0, "must be a finite number > 0"),
        (1e-3, np.nan, "t_end = nan"),
        (1e-3, 1e-4, "shorter than one step"),
        (0.01, 5.0, "20 steps per period"),
        (1e-9, 1.0, "more than 1e8 steps"),
    ],
)
def test_check_solver_refuses(dt: float, t_end: float, words: str) -> None:
    bound = SpectrumBound.for_box(255.0, 35.0, 24000.0, 170000.0, 1800.0, 0.0)
    with pytest.raises(ParameterError, match=words):
        check_solver(dt, t_end, bound, "the paper's stiffest corner")


def test_paper_grid_limits() -> None:
    bound = SpectrumBound.for_box(255.0, 35.0, 24000.0, 170000.0, 1800.0, 0.0)
    assert check_solver(1e-3, 5.0, bound, "") == 5000
    # wheel hop ~ sqrt((k1 + k2)/mu) = 74 rad/s: stability near 2.6/74 s, resolution 0.31/74 s
    assert 0.030 < bound.dt_stability(RK4) < 0.040
    assert 0.0035 < bound.dt_resolution() < 0.0045
