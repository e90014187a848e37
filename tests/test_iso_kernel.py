"""The ISO 2631-1 metrics computed inside the sweep kernels against the same definitions applied
offline (qcar_fast.iso2631, scipy.signal.sosfilt) to the engine's own time histories."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from qcar_fast import iso2631, metrics
from qcar_fast.engine import Physics, SolverConfig, compute_metrics
from qcar_fast.grid import GridSpec
from qcar_fast.model import G, ParameterError
from qcar_fast.simulate import simulate
from qcar_fast.sweep import check

WEIGHTED = metrics.select("iso2631")


@pytest.mark.slow
@pytest.mark.parametrize(
    ("physics", "texts"),
    [
        (Physics(), {"k1": "16000,24000", "b1": "1000,1800", "mu": "40"}),
        (Physics(road="iso8608", road_class="C"), {"speed": "10,25", "b2": "0,300", "mu": "40"}),
        (Physics(road="bump", tire="contact"), {"bump_height": "-0.06", "speed": "6,12", "rebound_ratio": "1,3"}),
    ],
    ids=["step", "iso8608", "pothole-contact"],
)
def test_weighted_metrics_equal_the_offline_definitions(physics: Physics, texts: dict[str, str]) -> None:
    spec = GridSpec.from_strings(texts, 2, physics)
    # simulate's histories are switch-located RK4 where the laws switch: the same method here
    method = "rk4" if spec.physics.linear else "rk4-located"
    solver = SolverConfig(dt=1e-3, t_end=3.0, metrics=WEIGHTED, method=method)
    check(spec, solver)
    got = compute_metrics(spec.columns(0, spec.size), solver, spec.physics)
    t, runs = simulate(spec, SolverConfig(dt=solver.dt, t_end=solver.t_end))
    for i, run in enumerate(runs):
        acc = run["body_acc"][1:]  # samples t_k, k = 1..N (t = 0+ is not one)
        aw = iso2631.weight(acc, solver.dt)
        fs = (run["ms"] + run["mu"]) * G
        ratio = (fs - run["tire_force"][1:]) / fs
        want = {
            "body_acc_wk_rms": iso2631.aw_rms(aw),
            "body_vdv": iso2631.vdv(aw, solver.dt),
            "body_acc_wk_peak": float(np.max(np.abs(aw))),
            "crest_factor": iso2631.crest_factor(aw),
            "mtvv": iso2631.mtvv(aw, solver.dt),
            "tire_load_ratio_rms": float(np.sqrt(np.mean(ratio**2))),
            "susp_travel_rms": float(np.sqrt(np.mean(run["susp_travel"][1:] ** 2))),
        }
        for name, value in want.items():
            assert got[name][i] == pytest.approx(value, rel=1e-9), (name, i)
        assert got["body_vdv"][i] > got["body_acc_wk_rms"][i] * solver.t_end**0.25 * 0.5  # VDV grows with T^(1/4)


def test_default_run_writes_only_the_basic_metrics_and_matches_with_the_filter_on() -> None:
    spec = GridSpec.paper(2)
    basic = compute_metrics(spec.columns(0, spec.size), SolverConfig(t_end=1.0))
    both = compute_metrics(spec.columns(0, spec.size), SolverConfig(t_end=1.0, metrics=WEIGHTED))
    assert tuple(basic) == metrics.BASIC and set(both) == set(WEIGHTED)
    for name in metrics.BASIC:  # the filter only adds: the basic metrics are the same numbers
        np.testing.assert_allclose(both[name], basic[name], rtol=1e-12, equal_nan=True)


def test_metric_selection() -> None:
    assert metrics.select(None) == metrics.BASIC
    assert metrics.select("iso2631") == (*metrics.BASIC, *metrics.ISO2631)
    assert metrics.select("mtvv,body_vdv") == (*metrics.BASIC, "body_vdv", "mtvv")
    with pytest.raises(ParameterError, match="unknown metric 'nope'"):
        metrics.select("nope")
    with pytest.raises(ParameterError, match="basic metrics only"):
        check(GridSpec.paper(2), SolverConfig(method="exact", metrics=WEIGHTED))
    # the sets inside a comma list: their union, in METRICS order; the empty text refused
    assert metrics.select("basic,mtvv") == (*metrics.BASIC, "mtvv")
    assert metrics.select("mtvv, iso2631") == metrics.select("iso2631")
    assert metrics.select("susp_travel_rms,basic,body_vdv") == (*metrics.BASIC, "body_vdv", "susp_travel_rms")
    for empty in ("", " , "):
        with pytest.raises(ParameterError, match="empty"):
            metrics.select(empty)


def _independent_wk_error(dt: float, f: np.ndarray) -> np.ndarray:
    """| |Wk_d|/|Wk| - 1 | at f [Hz]: scipy's sosfreqz of the kernel's biquads against Annex A's
    four analogue sections, multiplied out here (not iso2631's own response functions)."""
    _, h = scipy.signal.sosfreqz(iso2631.wk_sos(dt), worN=f, fs=1.0 / dt)
    s = 2j * np.pi * f
    w1, w2, w3, w4, w5, w6 = (2 * np.pi * x for x in (0.4, 100.0, 12.5, 12.5, 2.37, 3.35))
    q = 1 / np.sqrt(2)
    wk = (s**2 / (s**2 + w1 / q * s + w1**2)) * (w2**2 / (s**2 + w2 / q * s + w2**2))
    wk *= (1 + s / w3) / (1 + s / (0.63 * w4) + (s / w4) ** 2)
    wk *= (1 + s / (0.91 * w5) + (s / w5) ** 2) / (1 + s / (0.91 * w6) + (s / w6) ** 2) * (w5 / w6) ** 2
    return np.abs(np.abs(h) / np.abs(wk) - 1.0)


def test_coarse_dt_is_refused_with_the_weighted_metrics() -> None:
    f = np.geomspace(0.5, 80.0, 4001)
    limit = iso2631.max_dt()
    # the limit is where the Wk error over 0.5-80 Hz crosses the tolerance (independent error, finer grid)
    assert _independent_wk_error(limit, f).max() <= iso2631.MAX_ERROR * (1 + 1e-6)
    assert _independent_wk_error(limit * 1.01, f).max() > iso2631.MAX_ERROR
    assert 1e-3 < limit < 1.25e-3  # the default dt passes (1.4 % at 80 Hz), 1.2 ms does not
    spec = GridSpec.paper(2)
    check(spec, SolverConfig(metrics=WEIGHTED))  # the default dt = 1 ms
    check(spec, SolverConfig(dt=4e-3, t_end=1.0))  # the basic metrics do not care
    err = _independent_wk_error(4e-3, f)
    want = f"{err.max():.1%} off at {f[np.argmax(err)]:.3g} Hz"
    assert want == "26.4% off at 80 Hz"
    with pytest.raises(ParameterError, match=rf"^dt = 4 ms: the discretised Wk is {want}; .* need dt <= 1\.19 ms"):
        check(spec, SolverConfig(dt=4e-3, t_end=1.0, metrics=metrics.select("mtvv")))
    with pytest.raises(ValueError, match=r"^dt = 5 ms is too coarse for the Wk weighting"):  # beyond wk_sos
        iso2631.check_dt(5e-3)
