"""The frequency-domain sweep against independent computations: numpy eigenvalues, scipy's
Lyapunov solver, quadrature of |H|^2*S over frequency, a brute-force peak search, and the
time-domain engine on an ISO 8608 road."""

from __future__ import annotations

import math

import numpy as np
import pyarrow.parquet as pq
import pytest
import scipy.integrate
import scipy.linalg
import scipy.optimize
import scipy.stats

from qcar_fast import analysis, frequency, iso2631, metrics, store
from qcar_fast.engine import Physics, SolverConfig, compute_metrics
from qcar_fast.grid import GridSpec
from qcar_fast.model import VEHICLE_AXES, G, ParameterError, state_matrix
from qcar_fast.road import ISO_N_MAX, iso8608_gd0

RNG = np.random.default_rng(9)
N_RANDOM = 10
RANDOM = {
    "ms": RNG.uniform(200.0, 600.0, N_RANDOM),
    "mu": RNG.uniform(25.0, 60.0, N_RANDOM),
    "k1": RNG.uniform(10000.0, 40000.0, N_RANDOM),
    "k2": RNG.uniform(120000.0, 300000.0, N_RANDOM),
    "b1": RNG.uniform(500.0, 4000.0, N_RANDOM),
    "b2": np.where(np.arange(N_RANDOM) % 2 == 0, 0.0, RNG.uniform(50.0, 800.0, N_RANDOM)),
    "gd0": RNG.choice([16e-6, 64e-6, 256e-6, 1024e-6], N_RANDOM),
    "speed": RNG.uniform(5.0, 40.0, N_RANDOM),
}
B_ROAD = lambda p: np.array([-1.0, 0.0, -1.0, p["b2"] / p["mu"]])  # noqa: E731 (input vector for u = w')


def _one(i: int) -> dict[str, float]:
    return {k: float(v[i]) for k, v in RANDOM.items()}


@pytest.fixture(scope="module")
def computed() -> dict[str, np.ndarray]:
    return frequency.columns(RANDOM, random_road=True)


def _h(p: dict[str, float], c: np.ndarray, d: float, f: float) -> complex:
    """Output c.y + d*u per road velocity u at f [Hz], from the state matrix (not the kernel's polynomials)."""
    a = state_matrix(*(p[n] for n in VEHICLE_AXES))
    return complex(c @ np.linalg.solve(2j * math.pi * f * np.eye(4) - a, B_ROAD(p)) + d)


def _quad(fun, f_hi: float, breaks: list[float]) -> float:
    """integral_0^f_hi of fun(f) df, split at the resonances, tight tolerances."""
    edges = [0.0, *sorted(b for b in breaks if 0 < b < f_hi), f_hi]
    total = 0.0
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        if math.isinf(hi):
            val, _ = scipy.integrate.quad(fun, lo, np.inf, epsabs=0.0, epsrel=1e-11, limit=500)
        else:
            val, _ = scipy.integrate.quad(fun, lo, hi, epsabs=0.0, epsrel=1e-11, limit=500)
        total += val
    return total


def test_modes_against_numpy_eigvals(computed):
    for i in range(N_RANDOM):
        p = _one(i)
        ev = np.linalg.eigvals(state_matrix(*(p[n] for n in VEHICLE_AXES)))
        ev = ev[ev.imag >= 0]  # one of each conjugate pair (all modes underdamped here)
        ev = ev[np.argsort(np.abs(ev))]
        assert computed["body_freq"][i] == pytest.approx(abs(ev[0]) / (2 * math.pi), rel=1e-10)
        assert computed["wheel_freq"][i] == pytest.approx(abs(ev[1]) / (2 * math.pi), rel=1e-10)
        assert computed["body_damping_ratio"][i] == pytest.approx(-ev[0].real / abs(ev[0]), rel=1e-9)
        assert computed["wheel_damping_ratio"][i] == pytest.approx(-ev[1].real / abs(ev[1]), rel=1e-9)


def test_overdamped_modes_pair_the_real_poles():
    p = {"ms": np.array([255.0]), "mu": np.array([40.0]), "k1": np.array([20000.0]), "k2": np.array([170000.0])}
    p |= {"b1": np.array([30000.0]), "b2": np.array([0.0])}  # a body mode far past critical damping
    got = frequency.columns(p, random_road=False)
    ev = np.linalg.eigvals(state_matrix(255.0, 40.0, 20000.0, 170000.0, 30000.0, 0.0))
    real = np.sort(ev[np.abs(ev.imag) < 1e-9].real)
    cplx = ev[ev.imag > 1e-9]
    assert len(real) == 2 and len(cplx) == 1
    omega = math.sqrt(real[0] * real[1])
    modes = sorted([(omega, -(real[0] + real[1]) / (2 * omega)), (abs(cplx[0]), -cplx[0].real / abs(cplx[0]))])
    assert got["body_freq"][0] == pytest.approx(modes[0][0] / (2 * math.pi), rel=1e-9)
    assert got["body_damping_ratio"][0] == pytest.approx(modes[0][1], rel=1e-9)
    assert got["wheel_freq"][0] == pytest.approx(modes[1][0] / (2 * math.pi), rel=1e-9)
    assert got["wheel_damping_ratio"][0] == pytest.approx(modes[1][1], rel=1e-9)


def test_paper_grid_modes():
    spec = GridSpec.paper(3)
    got = frequency.columns(spec.columns(0, spec.size), random_road=False)
    body, wheel = got["body_freq"], got["wheel_freq"]
    assert 1.215 <= body.min() < 1.225 and 1.48 < body.max() <= 1.49  # the issue: 1.22-1.49 Hz
    assert 9.9 <= wheel.min() < 9.95 and 11.75 < wheel.max() <= 11.8  # the issue: 9.9-11.8 Hz


def test_lyapunov_against_scipy_and_the_augmented_system(computed):
    aw, bw, cw, _ = iso2631.wk_state_space()
    for i in range(N_RANDOM):
        p = _one(i)
        a = state_matrix(*(p[n] for n in VEHICLE_AXES))
        q = frequency.road_intensity(p["gd0"], p["speed"])
        big = np.zeros((12, 12))
        big[:4, :4] = a
        big[4:, 4:] = aw
        big[4:, :4] = np.outer(bw, a[1])
        b = np.concatenate([B_ROAD(p), np.zeros(8)])
        cov = scipy.linalg.solve_continuous_lyapunov(big, -q * np.outer(b, b))
        assert computed["body_acc_rms"][i] == pytest.approx(math.sqrt(a[1] @ cov[:4, :4] @ a[1]), rel=1e-9)
        travel = cov[0, 0] - 2 * cov[0, 2] + cov[2, 2]
        assert computed["susp_travel_rms"][i] == pytest.approx(math.sqrt(travel), rel=1e-9)
        assert computed["body_acc_wk_rms"][i] == pytest.approx(math.sqrt(cw @ cov[4:, 4:] @ cw), rel=1e-9)


@pytest.mark.parametrize("i", [0, 1, 2, 3, 5])  # odd i: b2 > 0
def test_rms_against_quadrature_of_the_spectrum(computed, i):
    p = _one(i)
    cols = frequency.columns({k: np.array([v]) for k, v in p.items()}, random_road=True)
    a = state_matrix(*(p[n] for n in VEHICLE_AXES))
    q = frequency.road_intensity(p["gd0"], p["speed"])
    one_sided = 2.0 * q  # one-sided PSD of the road velocity in f [m^2/s^2/Hz]
    breaks = [cols["body_freq"][0], cols["wheel_freq"][0], 0.4, 2.37, 3.35, 12.5, 100.0]
    fs = (p["ms"] + p["mu"]) * G
    cases = {
        "body_acc_rms": (a[1], 0.0, math.inf, False),
        "body_acc_wk_rms": (a[1], 0.0, math.inf, True),
        "susp_travel_rms": (np.array([1.0, 0, -1, 0]), 0.0, math.inf, False),
        "tire_defl_rms": (np.array([0.0, 0, 1, 0]), 0.0, ISO_N_MAX * p["speed"], False),
        # (Fs - F)/Fs = (k2*y2 + b2*(v2 - u))/Fs
        "tire_load_ratio_rms": (np.array([0, 0, p["k2"], p["b2"]]) / fs, -p["b2"] / fs, ISO_N_MAX * p["speed"], False),
    }
    for name, (c, d, f_hi, weighted) in cases.items():

        def power(f, c=c, d=d, weighted=weighted):
            h = _h(p, c, d, f) * (iso2631.wk_response(f) if weighted else 1.0)
            return abs(h) ** 2 * one_sided

        want = math.sqrt(_quad(power, f_hi, breaks))
        assert cols[name][0] == pytest.approx(want, rel=1e-6), name
    sigma = cols["tire_load_ratio_rms"][0]
    assert cols["lift_off_fraction"][0] == pytest.approx(scipy.stats.norm.sf(1.0, scale=sigma), rel=1e-9)


def test_band_limit_matters_only_for_the_tire():
    # the tire deflection over all frequencies (Lyapunov) exceeds the band-limited one by the
    # road's own variance above the band; the body outputs' tails are negligible
    p = {
        k: np.array([v]) for k, v in {"ms": 255.0, "mu": 40.0, "k1": 2e4, "k2": 1.7e5, "b1": 1400.0, "b2": 0.0}.items()
    }
    p |= {"gd0": np.array([iso8608_gd0("C")]), "speed": np.array([20.0])}
    cols = frequency.columns(p, random_road=True)
    a = state_matrix(255.0, 40.0, 2e4, 1.7e5, 1400.0, 0.0)
    q = frequency.road_intensity(iso8608_gd0("C"), 20.0)
    cov = scipy.linalg.solve_continuous_lyapunov(
        a, -q * np.outer(B_ROAD({"b2": 0.0, "mu": 40.0}), B_ROAD({"b2": 0.0, "mu": 40.0}))
    )
    full = cov[2, 2]
    band = cols["tire_defl_rms"][0] ** 2
    # above 2.83 cycles/m (56.6 Hz) the wheel barely moves (|x2/w| ~ k2/(mu*omega^2) = 3 %), so the
    # deflection's tail is the road's own variance there, Gd(n0)*n0^2/n_max, to within a few per cent
    assert full - band == pytest.approx(iso8608_gd0("C") * 0.1**2 / ISO_N_MAX, rel=0.05)
    assert full - band > 0.05 * band  # and it is not negligible: why the tire outputs are band-limited


def _gain(p: dict[str, float], f: float, kind: str) -> float:
    """|x1''/w| or |(Fs - F)/(Fs*w)| at f [Hz] from the state matrix (u = s*w)."""
    a = state_matrix(*(p[n] for n in VEHICLE_AXES))
    s = 2j * math.pi * f
    y = np.linalg.solve(s * np.eye(4) - a, B_ROAD(p)) * s
    if kind == "acc":
        return abs(a[1] @ y)
    return abs((p["k2"] * y[2] + p["b2"] * (y[3] - s)) / ((p["ms"] + p["mu"]) * G))


def _brute_peak(p: dict[str, float], kind: str) -> tuple[float, float]:
    """(f, gain) of the largest gain over PEAK_BAND: every 20th of 20001 log points, then scipy's
    bounded scalar minimiser between the neighbours of the best (or that end of the band)."""
    f = np.geomspace(*frequency.PEAK_BAND, 20001)
    coarse = np.array([_gain(p, fi, kind) for fi in f[::20]])
    k = int(np.argmax(coarse)) * 20
    lo, hi = f[max(k - 40, 0)], f[min(k + 40, f.size - 1)]
    res = scipy.optimize.minimize_scalar(
        lambda x: -_gain(p, x, kind), bounds=(lo, hi), method="bounded", options={"xatol": 1e-10}
    )
    candidates = [(res.x, -res.fun), (lo, _gain(p, lo, kind)), (hi, _gain(p, hi, kind))]
    return max(candidates, key=lambda c: c[1])


@pytest.mark.slow
def test_transmissibility_peaks_against_brute_force(computed):
    for i in range(N_RANDOM):
        p = _one(i)
        for kind, col in (("acc", "body_acc_trans"), ("load", "tire_load_trans")):
            best_f, best = _brute_peak(p, kind)
            assert computed[col + "_peak"][i] == pytest.approx(best, rel=1e-9), (i, kind)
            assert computed[col + "_freq"][i] == pytest.approx(best_f, rel=1e-4), (i, kind)


def test_transfer_matches_the_state_space():
    p = _one(3)
    f = np.geomspace(0.1, 100, 37)
    h = frequency.transfer(p, f)
    a = state_matrix(*(p[n] for n in VEHICLE_AXES))
    fs = (p["ms"] + p["mu"]) * G
    for j, fj in enumerate(f):
        s = 2j * math.pi * fj
        y = np.linalg.solve(s * np.eye(4) - a, B_ROAD(p)) * s
        assert h["body_acc"][j] == pytest.approx(a[1] @ y, rel=1e-10)
        assert h["susp_travel"][j] == pytest.approx(y[0] - y[2], rel=1e-10)
        assert h["tire_load"][j] == pytest.approx((p["k2"] * y[2] + p["b2"] * (y[3] - s)) / fs, rel=1e-10)


def test_refuses_nonlinear_laws():
    for physics, texts, words in (
        (Physics(road="iso8608", tire="contact"), {}, "linear tire"),
        (Physics(road="iso8608"), {"rebound_ratio": "2"}, "asymmetric damper"),
        (Physics(road="iso8608"), {"stop_gap": "0.05", "stop_k": "1e5"}, "bump stop"),
        (Physics(road="iso8608"), {"b1": "0,1000", "b2": "0"}, "undamped"),
    ):
        spec = GridSpec.from_strings(texts, 3, physics)
        with pytest.raises(ParameterError, match=words):
            frequency.check(spec)
        with pytest.raises(ParameterError, match=words):
            frequency.frequency_table(spec)


@pytest.mark.slow
def test_time_domain_engine_agrees_on_a_class_c_road():
    # ISO 8608 class C at 20 m/s, 200 s, dt = 1 ms, b2 = 0: the engine's RMS within 3 % of the closed form,
    # the weighted ones (a_w through the kernel's own Wk biquads, the travel) from the same run
    physics = Physics(road="iso8608", road_class="C")
    spec = GridSpec.from_strings({"k1": "16000,24000", "b1": "1000,1800", "mu": "40"}, 2, physics)
    params = spec.columns(0, spec.size)
    closed = frequency.columns(params, random_road=True)
    sim = compute_metrics(params, SolverConfig(dt=1e-3, t_end=200.0, metrics=metrics.select("iso2631")), physics)
    for name in ("body_acc_rms", "tire_defl_rms", "susp_travel_rms", "body_acc_wk_rms", "tire_load_ratio_rms"):
        # measured: within 0.55 %, 0.1 %, 1.0 %, 0.16 % and 0.1 %
        np.testing.assert_allclose(sim[name], closed[name], rtol=0.03, err_msg=name)


def test_write_and_read_back(tmp_path):
    spec = GridSpec.from_strings({"k1": "16000:24000", "b1": "1000:1800", "mu": "35,45"}, 5, Physics(road="iso8608"))
    path = tmp_path / "freq.parquet"
    summary = frequency.write_frequency(spec, path, chunk_rows=7, command="test")
    assert summary.rows == spec.size == 50 and path.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["freq.parquet"]  # no temporary debris
    table = pq.read_table(path)
    assert table.column_names == [*spec.columns_order, *frequency.FREQUENCY_METRICS]
    for name, metric in frequency.FREQUENCY_METRICS.items():
        assert table.schema.field(name).metadata[b"unit"].decode() == metric.unit
    whole = frequency.frequency_table(spec)
    for name in frequency.FREQUENCY_METRICS:  # chunking changes nothing
        np.testing.assert_array_equal(table[name].to_numpy(), whole[name].to_numpy())
    run = store.read_run(path)
    assert run["kind"] == "frequency" and run["axis_order"] == list(spec.names)
    grid = analysis.load_grid(path, ["body_acc_wk_rms", "tire_load_ratio_rms"])
    assert grid.swept == ("mu", "k1", "b1")
    direct = frequency.columns(spec.columns(0, spec.size), True)["body_acc_wk_rms"].reshape(2, 5, 5)
    np.testing.assert_array_equal(grid.metrics["body_acc_wk_rms"], direct)
    rows = pq.read_table(path).to_pandas()
    got = analysis.query(path, "k1 > 20000 and body_acc_wk_rms < 2", sort="body_acc_wk_rms", limit=3)
    want = rows[(rows.k1 > 20000) & (rows.body_acc_wk_rms < 2)].nsmallest(3, "body_acc_wk_rms")
    np.testing.assert_array_equal(got["body_acc_wk_rms"].to_numpy(), want["body_acc_wk_rms"].to_numpy())
    sens = analysis.sensitivity(path, ["body_acc_rms", "tire_defl_rms"])  # the names the time domain shares
    assert set(sens["parameter"].to_pylist()) == {"mu", "k1", "b1"}
    # exclusive publishing: an existing file is kept without force
    with pytest.raises(ParameterError, match="exists"):
        frequency.write_frequency(spec, path)
    frequency.write_frequency(spec, path, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["freq.parquet"]


def test_step_road_file_has_modes_only(tmp_path):
    spec = GridSpec.paper(3)
    path = tmp_path / "modes.parquet"
    frequency.write_frequency(spec, path)
    names = pq.read_schema(path).names
    assert "body_freq" in names and "body_acc_rms" not in names


@pytest.mark.slow
def test_gaussian_lift_off_against_the_time_domain():
    # class E at 20 m/s: the linear tire's simulated share of time with F <= 0 is the Gaussian
    # prediction (measured within 1.5 %); the contact tire, once off, stays off longer (measured +25 %)
    gd0 = repr(iso8608_gd0("E"))
    texts = {"gd0": gd0, "k1": "20000", "b1": "1000,1800", "mu": "40"}
    solver = SolverConfig(dt=1e-3, t_end=200.0)
    shares = {}
    for tire in ("linear", "contact"):
        physics = Physics(road="iso8608", road_class="E", tire=tire)
        params = GridSpec.from_strings(texts, 2, physics).columns(0, 2)
        shares[tire] = compute_metrics(params, solver, physics)["airborne_time"] / solver.t_end
    closed = frequency.columns(params, random_road=True)["lift_off_fraction"]
    np.testing.assert_allclose(shares["linear"], closed, rtol=0.05)
    assert np.all(shares["contact"] > 1.1 * closed)
