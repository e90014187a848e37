"""qcar_fast.road: every road against its closed form, ISO 8608 against Gd(n), validation messages."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from qcar_fast.model import ParameterError
from qcar_fast.road import (
    ISO8608_CLASSES,
    ROADS,
    BumpRoad,
    Iso8608Road,
    ProfileRoad,
    Road,
    SineRoad,
    StepRoad,
    iso8608_band_power,
    iso8608_gd0,
    iso8608_psd,
    road_from_description,
)

DT = 1e-3
T_SAMPLES = np.arange(2001) * DT  # sample times t_k = k*dt over 2 s


def one_line_error(fn, *args, **kwargs) -> str:
    with pytest.raises(ParameterError) as info:
        fn(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message and message
    return message


def example_roads(tmp_path: Path) -> list[Road]:
    x = np.linspace(0.0, 40.0, 81)
    csv = tmp_path / "profile.csv"
    csv.write_text(
        "x,z\n" + "\n".join(f"{a!r},{b!r}" for a, b in zip(x.tolist(), (0.01 * np.sin(x)).tolist(), strict=True)) + "\n"
    )
    return [
        StepRoad(0.08),
        BumpRoad(bump_height=0.05, bump_length=0.6, speed=12.0, road_delay=0.3),
        BumpRoad(bump_height=-0.04, bump_length=0.4, speed=3.0, road_delay=0.0),
        SineRoad(sine_amplitude=0.02, sine_freq=3.0),
        Iso8608Road.from_class("C", speed=15.0, seed=7),
        ProfileRoad.from_csv(csv, speed=10.0),
    ]


# --- closed forms at the sample times --------------------------------------------------------


def test_step_closed_form() -> None:
    road = StepRoad(0.1)
    t = np.array([-1.0, -1e-12, 0.0, 1e-9, 1.0])
    np.testing.assert_array_equal(road.height(t), [0, 0, 0.1, 0.1, 0.1])  # t = 0 is 0+
    np.testing.assert_array_equal(road.rate(t), 0.0)
    assert road.jump == 0.1 and road.breakpoints(5.0).size == 0
    assert road.initial_state(40.0, 600.0) == (0.0, 0.0, 0.0, pytest.approx(600.0 * 0.1 / 40.0))


def test_bump_closed_form_and_pothole() -> None:
    for height in (0.05, -0.05):  # negative: a pothole
        road = BumpRoad(bump_height=height, bump_length=0.6, speed=12.0, road_delay=0.3)
        t_off = 0.3 + 0.6 / 12.0
        expected_w, expected_r = [], []
        for t in T_SAMPLES:
            on = 0.0 <= 12.0 * (t - 0.3) <= 0.6
            phase = 2.0 * math.pi * 12.0 * (t - 0.3) / 0.6
            expected_w.append(height / 2.0 * (1.0 - math.cos(phase)) if on else 0.0)
            expected_r.append(height / 2.0 * 2.0 * math.pi * 12.0 / 0.6 * math.sin(phase) if on else 0.0)
        np.testing.assert_allclose(road.height(T_SAMPLES), expected_w, rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(road.rate(T_SAMPLES), expected_r, rtol=1e-13, atol=1e-13)
        assert np.sign(road.height(0.325)) == np.sign(height)
        assert road.height(0.3 + 0.025) == pytest.approx(height)  # the crest (trough) at mid-length
        np.testing.assert_allclose(road.breakpoints(2.0), [0.3, t_off])
        assert road.jump == 0.0 and road.initial_state(40.0, 600.0) == (0.0, 0.0, 0.0, 0.0)


def test_sine_closed_form() -> None:
    road = SineRoad(sine_amplitude=0.02, sine_freq=3.0)
    expected = [0.02 * math.sin(2 * math.pi * 3.0 * t) for t in T_SAMPLES]
    np.testing.assert_allclose(road.height(T_SAMPLES), expected, rtol=1e-12, atol=1e-17)
    expected_rate = [0.02 * 2 * math.pi * 3.0 * math.cos(2 * math.pi * 3.0 * t) for t in T_SAMPLES]
    np.testing.assert_allclose(road.rate(T_SAMPLES), expected_rate, rtol=1e-12, atol=1e-15)
    assert road.height(-0.1) == 0.0 and road.rate(-0.1) == 0.0 and road.breakpoints(2.0).size == 0


def test_profile_linear_interpolation(tmp_path: Path) -> None:
    x = np.array([2.0, 3.0, 5.0, 6.0, 20.0])
    z = np.array([0.01, 0.03, -0.01, 0.0, 0.02])
    road = ProfileRoad(x=x, z=z, speed=4.0)
    for t in T_SAMPLES[::37]:
        pos = 2.0 + 4.0 * t  # the wheel starts at x[0]
        i = max(j for j in range(len(x) - 1) if x[j] <= pos)
        slope = (z[i + 1] - z[i]) / (x[i + 1] - x[i])
        assert road.height(t) == pytest.approx(z[i] + slope * (pos - x[i]) - z[0], abs=1e-15)
        assert road.rate(t) == pytest.approx(4.0 * slope, rel=1e-14)
    np.testing.assert_allclose(road.breakpoints(2.0), [0.25, 0.75, 1.0])
    # the piece's own rate at its ends (a solver's last stage), not the next segment's
    assert road.rate_on(0.75, 0.25, 0.75) == pytest.approx(4.0 * (-0.04 / 2.0))
    assert road.rate(0.75) == pytest.approx(4.0 * 0.01)
    road.check_horizon(4.5)  # 18 m of 18 m


@pytest.mark.parametrize("index", range(6))
def test_rate_is_the_derivative_of_height(tmp_path: Path, index: int) -> None:
    road = example_roads(tmp_path)[index]
    t = np.random.default_rng(index).uniform(0.01, 1.9, 200)
    breaks = road.breakpoints(2.0)
    eps = 1e-6
    if breaks.size:  # keep away from the kinks
        t = t[np.min(np.abs(t[:, None] - breaks[None, :]), axis=1) > 10 * eps]
    numeric = (road.height(t + eps) - road.height(t - eps)) / (2 * eps)
    scale = np.abs(road.rate(t)).max() + 1e-12
    np.testing.assert_allclose(road.rate(t), numeric, rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize("index", range(6))
def test_stage_table_and_description(tmp_path: Path, index: int) -> None:
    road = example_roads(tmp_path)[index]
    w, w_dot = road.stage_table(DT, 1000)
    t = np.arange(2001) * DT / 2
    assert w.shape == (2001,) and w.dtype == np.float64
    np.testing.assert_array_equal(w, road.height(t))
    np.testing.assert_array_equal(w_dot, road.rate(t))
    w32, _ = road.stage_table(DT, 1000, np.float32)
    assert w32.dtype == np.float32
    description = json.loads(json.dumps(road.describe()))  # JSON-ready
    assert description["kind"] == road.kind and ROADS[road.kind] is type(road)
    again = road_from_description(description)
    np.testing.assert_array_equal(again.height(t), road.height(t))  # regenerated exactly
    np.testing.assert_array_equal(again.rate(t), road.rate(t))
    if road.jump == 0.0:
        assert road.height(0.0) == pytest.approx(0.0, abs=1e-15)  # starts at w = 0


# --- ISO 8608 -----------------------------------------------------------------------------------


def test_iso8608_classes() -> None:
    # ISO 8608:2016 Table 1, geometric means of Gd(n0) [1e-6 m^3]
    table = {"A": 16, "B": 64, "C": 256, "D": 1024, "E": 4096, "F": 16384, "G": 65536, "H": 262144}
    assert list(ISO8608_CLASSES) == list(table)
    for key, value in table.items():
        assert iso8608_gd0(key) == pytest.approx(value * 1e-6, rel=1e-15)
        assert iso8608_gd0(key.lower()) == iso8608_gd0(key)
    assert iso8608_psd(0.1, 256e-6) == pytest.approx(256e-6)
    assert iso8608_psd(0.2, 256e-6) == pytest.approx(64e-6)  # (n/n0)^-2
    assert "not an ISO 8608 class" in one_line_error(iso8608_gd0, "J")
    road = Iso8608Road.from_class("d", speed=20.0)
    assert road.road_class == "D" and road.gd0 == 1024e-6
    assert "does not match road class" in one_line_error(Iso8608Road, gd0=1e-4, road_class="A")


PERIOD_DX = 0.16  # [m]: 62500 samples per 10 km period, Nyquist 3.1 cycles/m above the band's 2.83


@pytest.fixture(scope="module")
def iso_period() -> tuple[Iso8608Road, np.ndarray]:
    """A class C road sampled over exactly one period (10 km)."""
    road = Iso8608Road.from_class("C", speed=20.0, seed=11)
    return road, road.elevation(np.arange(62_500) * PERIOD_DX)


def test_iso8608_variance_equals_integral_of_psd(iso_period: tuple[Iso8608Road, np.ndarray]) -> None:
    road, z = iso_period
    band = iso8608_band_power(0.011, 2.83, road.gd0)  # closed form of the integral
    # the integral by quadrature too, so the closed form is not taken on trust
    n = np.geomspace(0.011, 2.83, 200001)
    assert band == pytest.approx(np.trapezoid(iso8608_psd(n, road.gd0), n), rel=1e-8)
    assert road.variance == pytest.approx(band, rel=1e-12)
    # the sampled road over one period
    assert np.mean(z) == pytest.approx(0.0, abs=1e-9)
    assert np.var(z) == pytest.approx(band, rel=1e-6)
    # and over a stretch that is not a period (3 km): within a few %
    assert np.var(z[: int(3000 / PERIOD_DX)]) == pytest.approx(band, rel=0.08)


def test_iso8608_spectrum_in_bands(iso_period: tuple[Iso8608Road, np.ndarray]) -> None:
    road, z = iso_period
    m = z.size
    spectrum = np.fft.rfft(z) / m
    n = np.fft.rfftfreq(m, PERIOD_DX)
    power = 2.0 * np.abs(spectrum) ** 2  # one-sided variance per frequency bin [m^2]
    edges = np.geomspace(0.011, 2.83, 9)  # 8 bands of 32 components each
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        inside = (n >= lo) & (n < hi)
        measured = power[inside].sum()
        assert measured == pytest.approx(iso8608_band_power(lo, hi, road.gd0), rel=0.02)
        # as a PSD: mean of Gd over the band vs Gd at the band's geometric centre, (n/n0)^-2
        centre = math.sqrt(lo * hi)
        assert measured / (hi - lo) == pytest.approx(iso8608_psd(centre, road.gd0), rel=0.03)
    assert power[n > 2.84].sum() < 1e-12 * power.sum()  # nothing outside the band
    assert power[(n > 0) & (n < 0.0109)].sum() < 1e-12 * power.sum()


def test_iso8608_seed_and_speed() -> None:
    t = np.linspace(0.0, 3.0, 3001)
    a = Iso8608Road.from_class("C", speed=20.0, seed=1)
    np.testing.assert_array_equal(a.height(t), Iso8608Road.from_class("C", speed=20.0, seed=1).height(t))
    other = Iso8608Road.from_class("C", speed=20.0, seed=2).height(t)
    assert np.abs(other - a.height(t)).max() > 0.1 * np.std(a.height(t))
    # the same road at every speed: w_V(t) = z(V*t) - z(0)
    slow = Iso8608Road.from_class("C", speed=5.0, seed=1)
    np.testing.assert_allclose(slow.height(t * 4.0), a.height(t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(slow.rate(t * 4.0) * 4.0, a.rate(t), rtol=0, atol=1e-9)
    # amplitude doubles with 4x Gd(n0) (class C -> D), same phases
    d = Iso8608Road.from_class("D", speed=20.0, seed=1)
    np.testing.assert_allclose(d.height(t), 2.0 * a.height(t), rtol=1e-12, atol=1e-15)


# --- validation -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("cls", "kwargs", "words"),
    [
        (StepRoad, {"step_height": 0.0}, "step_height = 0 m: must be > 0"),
        (StepRoad, {"step_height": float("nan")}, "step_height = nan m: must be a finite number"),
        (BumpRoad, {"bump_height": 0.0}, "bump_height = 0 m: must be non-zero"),
        (BumpRoad, {"bump_length": -1.0}, "bump_length = -1 m: must be > 0"),
        (BumpRoad, {"speed": 0.0}, "speed = 0 m/s: must be > 0"),
        (BumpRoad, {"road_delay": -0.1}, "road_delay = -0.1 s: must be >= 0"),
        (SineRoad, {"sine_freq": float("inf")}, "sine_freq = inf Hz"),
        (SineRoad, {"sine_amplitude": -0.01}, "sine_amplitude = -0.01 m: must be > 0"),
        (Iso8608Road, {"gd0": 0.0}, "gd0 = 0 m^3: must be > 0"),
        (Iso8608Road, {"seed": -3}, "road_seed = -3"),
        (Iso8608Road, {"seed": 1.5}, "road_seed = 1.5"),
        (Iso8608Road, {"n_min": 3.0}, "n_max = 2.83 cycles/m must exceed n_min = 3 cycles/m"),
        (Iso8608Road, {"n_components": 100_000}, "bands narrower"),
    ],
)
def test_road_validation(cls: type, kwargs: dict, words: str) -> None:
    assert words in one_line_error(cls, **kwargs)


def test_profile_validation(tmp_path: Path) -> None:
    ok = {"x": [0.0, 1.0, 2.0], "z": [0.0, 0.01, 0.0], "speed": 1.0}
    assert "x must increase strictly, but x[2] = 1 m follows x[1] = 1 m" in one_line_error(
        ProfileRoad, **{**ok, "x": [0.0, 1.0, 1.0]}
    )
    assert "x[1] = 0.5 m follows x[0] = 1 m" in one_line_error(ProfileRoad, **{**ok, "x": [1.0, 0.5, 2.0]})
    assert "z[1] = nan is not a finite number" in one_line_error(ProfileRoad, **{**ok, "z": [0.0, np.nan, 0.0]})
    assert "x[0] = inf is not a finite number" in one_line_error(ProfileRoad, **{**ok, "x": [np.inf, 1.0, 2.0]})
    assert "3 positions but 2 elevations" in one_line_error(ProfileRoad, **{**ok, "z": [0.0, 1.0]})
    assert "at least 2 points" in one_line_error(ProfileRoad, x=[0.0], z=[0.0], speed=1.0)
    assert "speed = -1 m/s" in one_line_error(ProfileRoad, **{**ok, "speed": -1.0})
    road = ProfileRoad(**ok)
    road.check_horizon(2.0)
    message = one_line_error(road.check_horizon, 2.5)
    assert "covers 2 m of road, but speed*t_end = 1 m/s * 2.5 s = 2.5 m" in message
    # from a file: the path is named; bad rows and missing files are one line too
    bad = tmp_path / "bad.csv"
    bad.write_text("x,z\n0,0\n1,oops\n")
    assert f"profile {bad}: data row 2 is not two numbers" in one_line_error(ProfileRoad.from_csv, bad, 1.0)
    assert "missing.csv: no such file" in one_line_error(ProfileRoad.from_csv, tmp_path / "missing.csv", 1.0)
    short = tmp_path / "short.csv"
    short.write_text("0,0\n1,0.01\n")  # no header
    assert f"profile {short}: covers 1 m" in one_line_error(ProfileRoad.from_csv(short, 2.0).check_horizon, 1.0)
    nan_file = tmp_path / "nan.csv"
    nan_file.write_text("x,z\n0,0\n1,nan\n")
    assert f"profile {nan_file}: z[1] = nan" in one_line_error(ProfileRoad.from_csv, nan_file, 1.0)


def test_profile_description_detects_a_changed_file(tmp_path: Path) -> None:
    path = tmp_path / "road.csv"
    path.write_text("x,z\n0,0\n1,0.01\n2,0\n")
    description = ProfileRoad.from_csv(path, 1.0).describe()
    assert description["n_points"] == 3 and description["source"] == str(path)
    path.write_text("x,z\n0,0\n1,0.02\n2,0\n")
    assert "has changed since the run" in one_line_error(road_from_description, description)
    assert "road kind 'ramp' is unknown" in one_line_error(road_from_description, {"kind": "ramp"})
