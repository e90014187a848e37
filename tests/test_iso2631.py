"""ISO 2631-1 Wk weighting and the metrics of a weighted signal, against the standard's table,
an independent state-space evaluation and closed forms of sines."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import scipy.signal

from qcar_fast import iso2631

DT = 1e-3  # [s] the engine's default step


def test_wk_against_the_standards_table():
    # ISO 2631-1:1997 Table 3 (all 37 bands 0.1..400 Hz), within 1 %
    got = iso2631.wk_magnitude(iso2631.WK_TABLE_FREQS)
    assert np.max(np.abs(got / iso2631.WK_TABLE - 1.0)) < 0.01
    # the brief's spot values
    for f, want in ((0.5, 0.418), (1.0, 0.482), (4.0, 0.967), (8.0, 1.036), (20.0, 0.636)):
        assert iso2631.wk_magnitude(f) == pytest.approx(want, rel=0.01)


def test_wk_formula_against_scipy_polynomials():
    # the same Annex A formula built independently from scipy's Butterworth designs and polynomial products
    w = {k: 2 * math.pi * v for k, v in dict(f1=0.4, f2=100.0, f3=12.5, f4=12.5, f5=2.37, f6=3.35).items()}
    bh, ah = scipy.signal.butter(2, w["f1"], "high", analog=True)
    bl, al = scipy.signal.butter(2, w["f2"], "low", analog=True)
    bt, at = [1 / w["f3"], 1.0], [1 / w["f4"] ** 2, 1 / (0.63 * w["f4"]), 1.0]
    bs = np.array([1 / w["f5"] ** 2, 1 / (0.91 * w["f5"]), 1.0]) * (w["f5"] / w["f6"]) ** 2
    as_ = [1 / w["f6"] ** 2, 1 / (0.91 * w["f6"]), 1.0]
    num = np.polymul(np.polymul(bh, bl), np.polymul(bt, bs))
    den = np.polymul(np.polymul(ah, al), np.polymul(at, as_))
    f = np.geomspace(0.05, 500, 300)
    _, h = scipy.signal.freqs(num, den, worN=2 * math.pi * f)
    np.testing.assert_allclose(iso2631.wk_response(f), h, rtol=1e-10)


def test_state_space_realises_wk():
    a, b, c, d = iso2631.wk_state_space()
    assert a.shape == (8, 8) and d == 0.0
    assert np.all(np.linalg.eigvals(a).real < 0)
    f = np.geomspace(0.05, 500, 60)
    h = [c @ np.linalg.solve(2j * math.pi * fi * np.eye(8) - a, b) + d for fi in f]
    np.testing.assert_allclose(h, iso2631.wk_response(f), rtol=1e-11)


def test_poles_and_residues_expand_wk():
    poles, residues = iso2631.wk_poles()
    s = np.array([0.3j, 2.0 + 40j, -1.0 + 7j, 600j])
    expansion = np.sum(residues / (s[:, None] - poles), axis=1)
    np.testing.assert_allclose(expansion, iso2631.wk_laplace(s), rtol=1e-10)


def _analogue_sections() -> list[tuple[list[float], list[float]]]:
    """Annex A's four sections as (numerator, denominator) polynomials in s, from the formulas."""
    w1, w2, w3, w4, w5, w6 = (2 * math.pi * f for f in (0.4, 100.0, 12.5, 12.5, 2.37, 3.35))
    q1 = q2 = 1 / math.sqrt(2)
    return [
        ([1.0, 0.0, 0.0], [1.0, w1 / q1, w1**2]),  # high-pass
        ([w2**2], [1.0, w2 / q2, w2**2]),  # low-pass
        ([1 / w3, 1.0], [1 / w4**2, 1 / (0.63 * w4), 1.0]),  # a-v transition
        (
            [(w5 / w6) ** 2 / w5**2, (w5 / w6) ** 2 / (0.91 * w5), (w5 / w6) ** 2],
            [1 / w6**2, 1 / (0.91 * w6), 1.0],
        ),  # step
    ]


def _error(dt: float, f_lo: float, f_hi: float, foh: bool = False) -> float:
    """max | |Wk_d(f)|/|Wk(f)| - 1 | over [f_lo, f_hi] Hz: scipy's sosfreqz of wk_sos(dt) (or the
    first-order-hold discretisation of each section, scipy's cont2discrete) against the analogue
    sections evaluated here."""
    f = np.geomspace(f_lo, f_hi, 4001)
    s = 2j * math.pi * f
    analogue = np.prod([np.polyval(n, s) / np.polyval(d, s) for n, d in _analogue_sections()], axis=0)
    if not foh:
        _, h = scipy.signal.sosfreqz(iso2631.wk_sos(dt), worN=f, fs=1.0 / dt)
    else:
        h = np.ones_like(s)
        for n, d in _analogue_sections():
            bd, ad, _ = scipy.signal.cont2discrete((np.pad(n, (3 - len(n), 0)), d), dt, method="foh")
            h = h * scipy.signal.freqz(np.ravel(bd), ad, worN=f, fs=1.0 / dt)[1]
    return float(np.max(np.abs(np.abs(h) / np.abs(analogue) - 1.0)))


def test_analogue_sections_are_wk():
    f = np.geomspace(0.1, 400.0, 200)
    s = 2j * math.pi * f
    mine = np.prod([np.polyval(n, s) / np.polyval(d, s) for n, d in _analogue_sections()], axis=0)
    np.testing.assert_allclose(mine, iso2631.wk_response(f), rtol=1e-12)


def test_discretisation_error_at_1ms():
    # the measured numbers quoted in DISCRETISATION_NOTE and the README, measured here independently of
    # iso2631.discretisation_error: 0.064 %, 1.40 %, 3.3 % (FOH sections: 0.26 %, 4.2 %, 6.5 %)
    assert 5e-4 < _error(DT, 0.5, 20.0) < 6.5e-4
    assert 0.013 < _error(DT, 0.5, 80.0) < 0.0145
    assert 0.03 < _error(DT, 0.1, 100.0) < 0.034
    # Tustin with prewarping beats the exact first-order-hold discretisation of each section
    with warnings.catch_warnings():  # scipy warns about the leading zeros of the low-pass numerator
        warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
        foh = [_error(DT, 0.5, 20.0, True), _error(DT, 0.5, 80.0, True), _error(DT, 0.1, 100.0, True)]
    assert 0.0025 < foh[0] < 0.0027 and 0.04 < foh[1] < 0.044 and 0.063 < foh[2] < 0.067
    # and the error falls as dt^2
    ratio = _error(DT, 0.5, 20.0) / _error(DT / 2, 0.5, 20.0)
    assert 3.5 < ratio < 4.5
    # the project's own measure agrees with this one
    assert iso2631.discretisation_error(DT, 0.5, 80.0) == pytest.approx(_error(DT, 0.5, 80.0), rel=1e-3)


def _steady_sine(f: float, amplitude: float, t_settle: float, t_keep: float) -> np.ndarray:
    n_settle = round(t_settle / DT)
    n_keep = round(t_keep / DT)
    t = np.arange(1, n_settle + n_keep + 1) * DT
    aw = iso2631.weight(amplitude * np.sin(2 * math.pi * f * t), DT)
    return aw[n_settle:]


@pytest.mark.parametrize("f", [0.5, 1.0, 2.0, 4.0, 8.0, 16.0])
def test_sine_gives_a_times_wk_over_root2(f):
    amplitude = 2.5  # [m/s^2]
    aw = _steady_sine(f, amplitude, t_settle=30.0, t_keep=20.0)  # 20 s: whole periods for every f here
    want = amplitude * iso2631.wk_magnitude(f) / math.sqrt(2.0)
    assert iso2631.aw_rms(aw) == pytest.approx(want, rel=1e-3)
    assert iso2631.crest_factor(aw) == pytest.approx(math.sqrt(2.0), rel=2e-3)


@pytest.mark.parametrize("f", [1.0, 5.0])
def test_vdv_of_a_sine(f):
    amplitude, t_keep = 1.7, 40.0
    aw = _steady_sine(f, amplitude, t_settle=30.0, t_keep=t_keep)
    want = (3.0 * t_keep / 8.0) ** 0.25 * amplitude * iso2631.wk_magnitude(f)
    assert iso2631.vdv(aw, DT) == pytest.approx(want, rel=1e-3)
    # the fourth power integral, not a root-mean-quad: doubling the duration multiplies it by 2^(1/4)
    assert iso2631.vdv(np.tile(aw, 2), DT) == pytest.approx(2**0.25 * iso2631.vdv(aw, DT), rel=1e-12)


def test_running_rms_and_mtvv_closed_forms():
    # a constant signal c from t = 0: running RMS^2 = c^2 (1 - exp(-t/tau)), exactly at the samples
    c = 0.8
    t = np.arange(1, 5001) * DT
    np.testing.assert_allclose(iso2631.running_rms(np.full(t.size, c), DT), c * np.sqrt(1 - np.exp(-t)), rtol=1e-12)
    # a steady sine: the running mean of sin^2 ripples, max = A^2/2 (1 + 1/sqrt(1 + (2 w tau)^2))
    f, amplitude = 0.5, 1.3
    t = np.arange(1, 60001) * DT
    sig = amplitude * np.sin(2 * math.pi * f * t)
    x = 2 * 2 * math.pi * f * iso2631.MTVV_TAU
    want = amplitude * math.sqrt(0.5 * (1 + 1 / math.sqrt(1 + x * x)))
    assert iso2631.mtvv(sig, DT) == pytest.approx(want, rel=2e-3)


def test_weight_matches_scipy_sosfilt_and_refuses_coarse_steps():
    rng = np.random.default_rng(1)
    acc = rng.normal(size=2000)
    np.testing.assert_allclose(iso2631.weight(acc, DT), scipy.signal.sosfilt(iso2631.wk_sos(DT), acc))
    with pytest.raises(ValueError, match="too coarse"):
        iso2631.wk_sos(0.01)
