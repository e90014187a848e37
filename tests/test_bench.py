"""The benchmark harness: the peers compute the same metrics, records carry what they claim."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from qcar_fast import bench
from qcar_fast.cli import app
from qcar_fast.grid import SolverConfig

SHORT = SolverConfig(dt=1e-3, t_end=0.3)
PEERS = ["scipy-solve_ivp-rk45", "scipy-lsim", "numpy-rk4", "numba-naive"]


@pytest.mark.parametrize("name", PEERS)
def test_peers_compute_the_engines_metrics(name: str) -> None:
    params = bench.paper_like_params(5, seed=3)
    want = bench.METHODS["engine-exact"][0](params, SHORT)
    got = bench.METHODS[name][0](params, SHORT)
    tol = {"scipy-solve_ivp-rk45": 1e-5, "scipy-lsim": 1e-9, "numpy-rk4": 1e-5, "numba-naive": 1e-5}[name]
    for metric in bench.CONTINUOUS:
        np.testing.assert_allclose(got[metric], want[metric], rtol=tol, err_msg=f"{name} {metric}")
    np.testing.assert_array_equal(got["lifts_off"], want["lifts_off"])


def test_measure_all_records() -> None:
    records = bench.measure_all({"numpy-rk4": 64, "engine-rk4": 64}, SHORT, repeats=1)
    assert [r.method for r in records] == ["numpy-rk4", "engine-rk4"]
    for r in records:
        assert r.n == 64 and r.n_steps == 300
        assert r.combination_steps_per_s == pytest.approx(64 * 300 / r.run_s)
        assert 0 < r.max_rel_error < 1e-4
        assert r.peak_rss_mib > 10


def test_machine_limit_is_plausible() -> None:
    m = bench.machine_limit()
    assert m.cores >= 1 and m.vector_doubles in (2, 4, 8)
    assert m.measured_gflops > 0.5
    assert m.rk4_bound_measured == pytest.approx(m.measured_gflops * 1e9 / bench.FLOPS_RK4_STEP)


def test_bench_cli_writes_json(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # a miniature suite through the real command, so its output path and format are covered
    small = {name: (fn, note, 4, 4) for name, (fn, note, _, _) in bench.METHODS.items()}
    monkeypatch.setattr(bench, "METHODS", small)
    out = tmp_path / "b.json"
    result = CliRunner().invoke(app, ["bench", "--quick", "--json", str(out)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert isinstance(data, list)
    assert {r["method"] for r in data} == set(small) | {"bound-rk4-flops-nominal", "bound-rk4-flops-measured"}
    for r in data:
        assert {"method", "n", "combination_steps_per_s", "max_rel_error", "compile_s", "peak_rss_mib"} <= set(r)
    engine = next(r for r in data if r["method"] == "engine-rk4")
    assert engine["ratio_to_engine"] == 1.0 and engine["cold_compile_s"] > 0
    assert "| engine-rk4 |" in result.stdout
    again = CliRunner().invoke(app, ["bench", "--quick", "--json", str(out)])
    assert again.exit_code == 2 and "exists" in again.output
