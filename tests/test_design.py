"""Point sets (evaluate), designs (sample), Sobol' sensitivity, optimisation over
load cases, and grids as xarray Datasets.  Every number is checked against something computed
another way: ``grid``/``frequency`` output, scipy.stats.qmc directly, exact ANOVA indices of a
dense grid, a scipy.optimize multi-start on the closed forms, a dense grid's Pareto front."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

import qcar_fast
from qcar_fast import analysis, cases, design, frequency, optimize, points, sweep
from qcar_fast.cli import app
from qcar_fast.engine import Physics, SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import ParameterError

runner = CliRunner()
_MISSING = [m for m in ("SALib", "pymoo", "xarray") if importlib.util.find_spec(m) is None]
requires_design = pytest.mark.skipif(bool(_MISSING), reason=f"pip install 'qcar-fast[design]' (missing {_MISSING})")
BOX = (design.Range("k1", 10000.0, 40000.0), design.Range("b1", 500.0, 4000.0))  # the design box
CLASS_C = 256e-6  # [m^3] ISO 8608 class C, Gd(n0)


def _assert_same(table, reference, rows: np.ndarray) -> None:
    """Every column of ``table`` equals ``reference``'s at ``rows``, bit for bit (NaN = NaN)."""
    for name in table.column_names:
        got, want = table.column(name).to_numpy(), reference.column(name).to_numpy()[rows]
        assert got.dtype == want.dtype, name
        assert np.array_equal(got, want, equal_nan=got.dtype != bool), name


# --- 1. evaluate == grid, bit for bit ------------------------------------------------------------


@pytest.mark.parametrize(
    ("texts", "physics", "solver"),
    [
        ({"k1": "16000:24000:5", "b1": "1000:1800:4", "mu": "35:45:3"}, Physics(), (5.0, "basic")),
        (
            {"k1": "16000:24000:4", "b1": "1000:1800:3", "speed": "5:15:3", "bump_height": "-0.05"},
            Physics(road="bump", tire="contact"),
            (1.0, "basic"),
        ),
        (
            {"k1": "16000:24000:3", "b1": "1000:1800:3", "rebound_ratio": "1,2.5", "speed": "20"},
            Physics(road="iso8608", road_seed=3),
            (2.0, "iso2631"),
        ),
    ],
    ids=["step", "bump-contact", "iso-asym"],
)
def test_evaluate_equals_grid_on_shuffled_subsets(texts, physics, solver) -> None:
    from qcar_fast import metrics as metrics_mod

    solver = SolverConfig(t_end=solver[0], metrics=metrics_mod.select(solver[1]))
    spec = GridSpec.from_strings(texts, 3, physics)
    reference = sweep.grid_table(spec, solver)
    rng = np.random.default_rng(18)
    names = spec.names
    for size in (1, 7, spec.size):
        rows = rng.permutation(spec.size)[:size]
        pts = {n: reference.column(n).to_numpy()[rows] for n in names}
        got = qcar_fast.evaluate(pts, road=physics.road, tire=physics.tire, solver=solver, road_seed=physics.road_seed)
        assert got.num_rows == size
        _assert_same(got, reference, rows)


def test_evaluate_frequency_equals_frequency_grid_and_takes_dataframes() -> None:
    import pandas as pd

    spec = GridSpec.from_strings(
        {"k1": "1e4:4e4:6:log", "b1": "500:4000:5", "mu": "35:45:3", "gd0": repr(CLASS_C), "speed": "10:30:3"},
        3,
        Physics(road="iso8608"),
    )
    reference = frequency.frequency_table(spec)
    rows = np.random.default_rng(1).permutation(spec.size)[:61]
    df = pd.DataFrame({n: reference.column(n).to_numpy()[rows] for n in ("k1", "b1", "mu", "speed")})
    got = qcar_fast.evaluate_frequency(df, road_class="C")
    _assert_same(got, reference, rows)
    units = {f.name: f.metadata[b"unit"].decode() for f in got.schema}
    assert units["body_acc_wk_rms"] == "m/s^2" and units["k1"] == "N/m"


def test_missing_axes_take_the_paper_middle_and_bad_values_are_refused() -> None:
    got = qcar_fast.evaluate({"k1": [20000.0]})
    assert got.column("b1")[0].as_py() == 1400.0 and got.column("mu")[0].as_py() == 40.0
    with pytest.raises(ParameterError, match="speed is not an axis of the step road"):
        qcar_fast.evaluate({"speed": [10.0]})
    with pytest.raises(ParameterError, match="k1"):
        qcar_fast.evaluate({"k1": [-1.0]})
    with pytest.raises(ParameterError, match="linear tire"):
        points.evaluate_setting(points.make_setting("frequency", "iso8608", tire="contact"), {"k1": [2e4]})


@pytest.mark.slow
def test_cli_evaluate_writes_the_grid_values_and_refuses_bad_points(tmp_path: Path) -> None:
    g = tmp_path / "g.parquet"
    assert runner.invoke(app, ["grid", "-n", "3", "-q", "-o", str(g)]).exit_code == 0
    reference = pq.read_table(g)
    rows = np.array([26, 0, 13, 5])
    pts = tmp_path / "p.csv"
    lines = ["k1 [N/m],b1,mu"] + [
        ",".join(repr(reference[c][int(i)].as_py()) for c in ("k1", "b1", "mu")) for i in rows
    ]
    pts.write_text("\n".join(lines) + "\n")
    out = tmp_path / "e.parquet"
    result = runner.invoke(app, ["evaluate", str(pts), "-q", "-o", str(out)])
    assert result.exit_code == 0, result.output
    _assert_same(pq.read_table(out, columns=reference.column_names), reference, rows)
    run = json.loads(pq.read_schema(out).metadata[b"qcar_fast"])
    assert run["kind"] == "points" and run["rows"] == 4
    assert runner.invoke(app, ["evaluate", str(pts), "-q", "-o", str(out)]).exit_code == 2  # exists, no -f
    # the axes of a points file are each variable's [min, max] over the points, not two levels
    k1 = reference["k1"].to_numpy()[rows]
    text = runner.invoke(app, ["describe", str(out)]).stdout
    assert f"varied k1 [N/m]: {k1.min():g} .. {k1.max():g} over the 4 points" in text and "swept" not in text
    axes = json.loads(runner.invoke(app, ["describe", str(out), "--format", "json"]).stdout)["axes"]
    assert axes["k1"]["levels"] is None and axes["k1"]["range"] == [k1.min(), k1.max()]
    for args in (
        ["plot", "surface", str(out), "--x", "k1", "--y", "b1", "-o", str(tmp_path / "fig.png")],
        ["sensitivity", str(out)],
        ["report", str(out), "-o", str(tmp_path / "r")],
    ):
        refused = runner.invoke(app, args)
        assert refused.exit_code == 2 and "points (evaluate), not a full-factorial grid" in refused.output, args
    bad = {
        "dir": (tmp_path, "is a folder, not a file"),
        "latin1.csv": ("k1\n2\xe9\n".encode("latin-1"), "not UTF-8"),
        "unknown.csv": (b"k1,foo\n2e4,1\n", "column 'foo' is not a parameter"),
        "nan.csv": (b"k1\nnan\n", "column 'k1'"),
        "text.csv": (b"k1\nabc\n", "not numbers"),
        "unit.csv": (b"k1 [kN/m]\n20\n", "in N/m, not kN/m"),
        "speed.csv": (b"speed\n10\n", "speed"),
    }
    for name, (content, words) in bad.items():
        path = content if isinstance(content, Path) else tmp_path / name
        if not isinstance(content, Path):
            path.write_bytes(content)
        result = runner.invoke(app, ["evaluate", str(path), "-q", "-o", str(tmp_path / "x.parquet")])
        assert result.exit_code == 2, (name, result.output)
        assert words in result.output and len(result.output.strip().splitlines()) == 1, (name, result.output)
        assert "Traceback" not in result.output


# --- 2. designs -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["sobol", "halton", "lhs"])
def test_qmc_designs_are_scipys_own_scrambled_seeded_points(name: str) -> None:
    from scipy.stats import qmc

    engine = {"sobol": qmc.Sobol, "halton": qmc.Halton, "lhs": qmc.LatinHypercube}[name]
    ranges = [design.Range("k1", 16000.0, 24000.0), design.Range("k2", 1e5, 1e6, log=True)]
    s = design.sample(name, 64, ranges, {"mu": 40.0}, seed=7)
    u = engine(2, scramble=True, rng=7).random(64)
    np.testing.assert_array_equal(s.columns["k1"], 16000.0 + u[:, 0] * 8000.0)
    np.testing.assert_allclose(np.log(s.columns["k2"]), np.log(1e5) + u[:, 1] * np.log(10.0), rtol=1e-14)
    assert np.all(s.columns["mu"] == 40.0) and s.record["seed"] == 7
    again = design.sample(name, 64, ranges, {"mu": 40.0}, seed=7)
    np.testing.assert_array_equal(again.columns["k2"], s.columns["k2"])


def test_log_range_is_log_uniform() -> None:
    s = design.sample("random", 20000, [design.Range.parse("k1", "1e3:1e6:log")], seed=1)
    decades = np.histogram(np.log10(s.columns["k1"]), bins=[3, 4, 5, 6])[0]
    assert np.all(np.abs(decades / 20000 - 1 / 3) < 0.02)  # a third in each decade


@requires_design
def test_cli_sample_saltelli_stores_salib_problem(tmp_path: Path) -> None:
    out = tmp_path / "s.parquet"
    args = ["sample", "--design", "saltelli", "-n", "64", "--k1", "16000:24000", "--b1", "1000:1800", "--ms", "300"]
    result = runner.invoke(app, [*args, "-o", str(out)])
    assert result.exit_code == 0, result.output
    run = json.loads(pq.read_schema(out).metadata[b"qcar_fast"])
    problem = run["design"]["salib_problem"]
    assert problem["names"] == ["k1", "b1"] and problem["bounds"] == [[16000.0, 24000.0], [1000.0, 1800.0]]
    assert pq.read_metadata(out).num_rows == 64 * 4 == run["design"]["rows_expected"]
    assert runner.invoke(app, ["sample", "--k1", "1,2,3", "-o", str(tmp_path / "l.parquet")]).exit_code == 2
    odd = runner.invoke(app, ["sample", "-n", "100", "--k1", "16000:24000", "-o", str(tmp_path / "o.csv")])
    assert odd.exit_code == 0 and "not a power of 2" in odd.output


# --- 3. Sobol' indices against the exact ANOVA of a dense grid ------------------------------------


@pytest.mark.slow
@requires_design
def test_saltelli_total_indices_match_exact_anova_of_dense_grid(tmp_path: Path) -> None:
    """The issue's check in the frequency domain (fast): the three axes, N = 4096."""
    axes = {"k1": "16000:24000", "b1": "1000:1800", "mu": "35:45"}
    grid_file = tmp_path / "dense.parquet"
    spec = GridSpec.from_strings({**axes, "gd0": repr(CLASS_C), "speed": "25"}, 40, Physics(road="iso8608"))
    frequency.write_frequency(spec, grid_file)
    exact = analysis.sensitivity(grid_file, ["body_acc_wk_rms", "tire_load_ratio_rms", "susp_travel_rms"])
    s = design.sample("saltelli", 4096, [design.Range.parse(n, t) for n, t in axes.items()], seed=0)
    evaluated = tmp_path / "e.parquet"
    setting = points.make_setting("frequency", "iso8608", road_class="C", fixed={"speed": 25.0})
    points.write_points(setting, s.columns, evaluated, extra={"design": s.record})
    sobol = design.sobol_indices(evaluated, ["body_acc_wk_rms", "tire_load_ratio_rms", "susp_travel_rms"])
    want = {
        (m, p): t
        for m, p, t in zip(*(exact.column(c).to_pylist() for c in ("metric", "parameter", "total")), strict=True)
    }
    for m, p, st, conf in zip(
        *(sobol.column(c).to_pylist() for c in ("metric", "parameter", "total", "total_conf")), strict=True
    ):
        assert abs(st - want[(m, p)]) <= 0.03, (m, p, st, want[(m, p)])
        assert abs(st - want[(m, p)]) <= max(conf, 0.005), (m, p, st, conf, want[(m, p)])
    # the CLI picks sobol by itself for this file and anova for the grid
    result = runner.invoke(app, ["sensitivity", str(evaluated), "--metrics", "body_acc_wk_rms", "--format", "json"])
    assert result.exit_code == 0 and "total_conf" in result.output
    assert (
        "total_conf" not in runner.invoke(app, ["sensitivity", str(grid_file), "--metrics", "body_acc_wk_rms"]).output
    )
    refused = runner.invoke(app, ["sensitivity", str(grid_file), "--method", "sobol"])
    assert refused.exit_code == 2 and "Saltelli" in refused.output
    unknown = runner.invoke(app, ["sensitivity", str(grid_file), "--method", "morris"])
    assert unknown.exit_code == 2 and "choose one of auto, anova, sobol" in unknown.output


# --- 4. optimisation ---------------------------------------------------------------------------------


def _comfort_setting() -> points.Setting:
    return points.make_setting("frequency", "iso8608", road_class="C", fixed={"speed": 25.0})


def _closed_form(x: np.ndarray) -> dict[str, np.ndarray]:
    """The frequency module's closed forms at (k1, b1) rows, class C, 25 m/s, the paper's car."""
    x = np.atleast_2d(x)
    n = len(x)
    params = {"ms": np.full(n, 255.0), "mu": np.full(n, 40.0), "k1": x[:, 0], "k2": np.full(n, 170000.0)}
    params |= {"b1": x[:, 1], "b2": np.zeros(n), "gd0": np.full(n, CLASS_C), "speed": np.full(n, 25.0)}
    return frequency.columns(params, random_road=True)


@pytest.mark.slow
@requires_design
def test_single_objective_optimum_matches_scipy_multistart_on_the_closed_form() -> None:
    from scipy.optimize import minimize

    problem = cases.Problem(BOX, (cases.Case(None, _comfort_setting()),), ("body_acc_wk_rms",),
                            ("susp_travel_rms <= 0.015",))  # fmt: skip
    result = optimize.run(problem, evaluations=3000, seed=1)
    row = result.table.to_pylist()[0]
    assert row["feasible"] and row["susp_travel_rms"] <= 0.015 * (1 + 1e-9)
    scale = np.array([30000.0, 3500.0])
    lo = np.array([10000.0, 500.0])
    best = math.inf
    for x0 in np.random.default_rng(0).random((20, 2)):  # an independent optimiser, many starts
        res = minimize(
            lambda u: _closed_form(lo + u * scale)["body_acc_wk_rms"][0],
            x0,
            method="SLSQP",
            bounds=[(0, 1)] * 2,
            constraints=[{"type": "ineq", "fun": lambda u: 0.015 - _closed_form(lo + u * scale)["susp_travel_rms"][0]}],
        )
        value = _closed_form(lo + res.x * scale)
        if value["susp_travel_rms"][0] <= 0.015 * (1 + 1e-6):
            best = min(best, value["body_acc_wk_rms"][0])
    assert abs(row["body_acc_wk_rms"] - best) <= 0.005 * best, (row, best)
    run = json.loads(result.table.schema.metadata[b"qcar_fast"])
    assert run["optimize"]["seed"] == 1 and run["optimize"]["evaluations_total"] == result.evaluations


@pytest.mark.slow
@requires_design
def test_two_objective_front_hypervolume_matches_a_dense_grid_with_a_tenth_of_the_evaluations() -> None:
    from pymoo.indicators.hv import HV

    k1, b1 = np.meshgrid(np.linspace(10000, 40000, 300), np.linspace(500, 4000, 300), indexing="ij")
    dense = _closed_form(np.column_stack([k1.ravel(), b1.ravel()]))
    f_grid = np.column_stack([dense["body_acc_wk_rms"], dense["tire_load_ratio_rms"]])
    front = f_grid[analysis.pareto_mask(f_grid[:, 0], f_grid[:, 1])]
    ref = front.max(axis=0) + 0.1 * (front.max(axis=0) - front.min(axis=0))
    hv_grid = HV(ref_point=ref)(front)
    problem = cases.Problem(BOX, (cases.Case(None, _comfort_setting()),), ("body_acc_wk_rms", "tire_load_ratio_rms"))
    budget = 8800  # the search; with the check and the final re-evaluation <= 90000 / 10
    result = optimize.run(problem, evaluations=budget, seed=0)
    assert result.evaluations <= 9000  # the check, the search and the final re-evaluation: <= 1/10
    f_opt = np.column_stack([result.table.column(c).to_numpy() for c in ("body_acc_wk_rms", "tire_load_ratio_rms")])
    hv_opt = HV(ref_point=ref)(f_opt)
    assert abs(hv_opt - hv_grid) <= 0.01 * hv_grid, (hv_opt, hv_grid)


@requires_design
def test_constraints_use_the_where_grammar_and_its_errors(tmp_path: Path) -> None:
    base = ["optimize", "--domain", "frequency", "--road-class", "C", "--speed", "25", "--k1", "10000:40000"]
    base += ["--objective", "body_acc_wk_rms", "--evaluations", "200", "-q", "-o", str(tmp_path / "o.parquet")]
    for condition, words in [
        ("susp_travel_rms <= (SELECT 1)", "subquery is not allowed"),
        ("read_csv('x') > 0", "the function read_csv() is not allowed"),
        ("nosuch <= 1", 'column "nosuch" not found'),
        ("susp_travel_rms <= 0.015; DROP TABLE x", "statements are not allowed"),
    ]:
        result = runner.invoke(app, [*base, "--constraint", condition])
        assert result.exit_code == 2, result.output
        assert words in result.output and "--constraint" in result.output, result.output
        assert len(result.output.strip().splitlines()) == 1
    bad = runner.invoke(app, [*base[:9], "--objective", "nosuch", "-q", "-o", str(tmp_path / "o.parquet")])
    assert bad.exit_code == 2 and "no such metric" in bad.output


def test_violation_is_signed_by_the_comparison() -> None:
    with cases.Constraints(["a <= 1", "b > 2 and a < 3", "not c"], ["a", "b", "c"]) as constraints:
        g, ok = constraints.evaluate({"a": np.array([0.5, 2.0]), "b": np.array([3.0, 1.0]), "c": np.array([0.0, 1.0])})
    np.testing.assert_allclose(g[:, 0], [-0.5, 1.0])
    np.testing.assert_allclose(g[:, 1], [-1.0, 1.0])  # greatest(2 - b, a - 3)
    assert g[0, 2] <= 0 < g[1, 2] and ok.tolist() == [True, False]


# --- 5. load cases ---------------------------------------------------------------------------------

STUDY = """
[axes]
k1 = "10000:40000"
b1 = "500:4000"
[[case]]
name = "comfort"
domain = "frequency"
road_class = "C"
speed = 25
ms = 320
[[case]]
name = "pothole"
road = "bump"
bump_height = -0.05
bump_length = 0.5
speed = 15
tire = "contact"
ms = 400
t_end = 0.5
metrics = ["basic"]
[objectives]
minimize = ["comfort.body_acc_wk_rms"]
[constraints]
all = ["comfort.susp_travel_rms <= 0.015", "worst:tire_defl_rms < 1"]
[optimize]
evaluations = 400
pop_size = 20
"""


@requires_design
def test_cases_join_per_design_and_match_separate_evaluations(tmp_path: Path) -> None:
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    problem = cases.load(study)
    assert [c.name for c in problem.cases] == ["comfort", "pothole"]
    x = {"k1": np.array([12000.0, 30000.0]), "b1": np.array([900.0, 3000.0])}
    cols = problem.evaluate(x)
    comfort = qcar_fast.evaluate_frequency({**x, "ms": [320.0] * 2, "speed": [25.0] * 2}, road_class="C")
    np.testing.assert_array_equal(cols["comfort.body_acc_wk_rms"], comfort.column("body_acc_wk_rms").to_numpy())
    pothole = qcar_fast.evaluate(
        {**x, "ms": [400.0] * 2, "speed": [15.0] * 2, "bump_height": [-0.05] * 2, "bump_length": [0.5] * 2},
        road="bump", tire="contact", solver=SolverConfig(t_end=0.5),
    )  # fmt: skip
    np.testing.assert_array_equal(cols["pothole.airborne_time"], pothole.column("airborne_time").to_numpy())
    np.testing.assert_array_equal(
        cols["worst.tire_defl_rms"],
        np.maximum(comfort.column("tire_defl_rms").to_numpy(), pothole.column("tire_defl_rms").to_numpy()),
    )
    out = tmp_path / "d.parquet"
    result = runner.invoke(app, ["optimize", "--cases", str(study), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "generation" in result.output and "ETA" in result.output  # progress (stderr, mixed in by the runner)
    table = pq.read_table(out)
    assert {"comfort.body_acc_wk_rms", "pothole.airborne_time", "worst.body_acc_rms", "feasible"} <= set(
        table.column_names
    )
    run = json.loads(table.schema.metadata[b"qcar_fast"])
    assert run["optimize"]["pop_size"] == 20 and run["problem"]["cases"][1]["tire"] == "contact"
    query = runner.invoke(app, ["query", str(out), "--where", "feasible and comfort.susp_travel_rms <= 0.015"])
    assert query.exit_code == 0, query.output


@requires_design
@pytest.mark.parametrize(
    ("change", "words"),
    [
        (("[optimize]", "[optimise]"), "unknown key 'optimise'"),
        (('name = "pothole"', 'name = "worst"'), "name must be"),
        (("bump_height = -0.05", 'bump_height = "deep"'), "case pothole.bump_height: must be a number"),
        (("ms = 400", "gd0 = 1e-4"), "not a parameter of the bump road"),
        (('domain = "frequency"', 'domain = "laplace"'), "is not one of"),
        (("k1 = ", "kk = "), "axes.kk: not a parameter"),
    ],
)
def test_bad_case_studies_are_one_line_naming_file_and_key(tmp_path: Path, change, words: str) -> None:
    study = tmp_path / "study.toml"
    study.write_text(STUDY.replace(*change))
    result = runner.invoke(app, ["optimize", "--cases", str(study), "-q", "-o", str(tmp_path / "o.parquet")])
    assert result.exit_code == 2, result.output
    assert words in result.output and str(study) in result.output and len(result.output.strip().splitlines()) == 1


# --- 6. xarray, help, missing extras --------------------------------------------------------------


@requires_design
def test_open_grid_to_xarray(tmp_path: Path) -> None:
    out = tmp_path / "g.parquet"
    spec = GridSpec.from_strings({"k1": "16000:24000:4", "b1": "1000:1800:3", "mu": "35:45:2"}, 3)
    sweep.write_grid(spec, out, SolverConfig(t_end=0.5))
    ds = qcar_fast.open_grid(out).to_xarray()
    assert ds.body_acc_rms.dims == ("mu", "k1", "b1") and ds.body_acc_rms.attrs["units"] == "m/s^2"
    assert ds.k1.attrs["units"] == "N/m" and float(ds.ms) == 255.0
    table = pq.read_table(out)
    np.testing.assert_array_equal(ds.body_acc_rms.values.ravel(), table.column("body_acc_rms").to_numpy())
    held = ds.body_acc_rms.sel(mu=40, method="nearest")  # the one-liner, without .plot()
    assert held.dims == ("k1", "b1") and float(held.mu) == 45.0


def test_new_commands_have_help_with_examples() -> None:
    for command in ("evaluate", "sample", "optimize"):
        result = runner.invoke(app, [command, "--help"])
        assert result.exit_code == 0 and "Examples" in result.output and "-o, --out" in result.output


def test_a_missing_extra_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real = builtins.__import__

    def no_salib(name: str, *args, **kwargs):
        if name.startswith("SALib"):
            raise ImportError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_salib)
    import sys

    for key in [k for k in sys.modules if k.startswith("SALib")]:
        monkeypatch.delitem(sys.modules, key)
    with pytest.raises(ParameterError, match=r"pip install '\.\[design\]' in the qcar-fast clone"):
        design.require("SALib.sample.sobol")


@pytest.mark.slow
@requires_design
def test_plot_pareto_draws_an_optimize_front(tmp_path: Path) -> None:
    out, fig = tmp_path / "f.parquet", tmp_path / "f.png"
    args = ["optimize", "--domain", "frequency", "--road-class", "C", "--speed", "25", "--k1", "10000:40000"]
    args += ["--b1", "500:4000", "--objective", "body_acc_wk_rms", "--objective", "tire_load_ratio_rms"]
    result = runner.invoke(app, [*args, "--evaluations", "400", "--pop-size", "20", "-q", "-o", str(out)])
    assert result.exit_code == 0, result.output
    drawn = runner.invoke(app, ["plot", "pareto", str(out), "-o", str(fig)])
    assert drawn.exit_code == 0, drawn.output
    assert fig.stat().st_size > 10_000 and "Pareto front: 20 of 20 designs" in drawn.output
    evaluated = tmp_path / "e.parquet"
    again = runner.invoke(
        app,
        [
            "evaluate",
            str(out),
            "--domain",
            "frequency",
            "--road-class",
            "C",
            "--speed",
            "25",
            "-q",
            "-o",
            str(evaluated),
        ],
    )
    assert (
        again.exit_code == 2 and "column 'body_freq' is not a parameter" in again.output
    )  # a points file has parameters only


@requires_design
def test_second_order_indices_and_a_tampered_design_record(tmp_path: Path) -> None:
    axes = [design.Range("k1", 16000.0, 24000.0), design.Range("b1", 1000.0, 1800.0)]
    s = design.sample("saltelli", 256, axes, seed=0, second_order=True)
    assert len(s.columns["k1"]) == 256 * 6 == s.record["rows_expected"]
    evaluated = tmp_path / "e.parquet"
    points.write_points(_comfort_setting(), s.columns, evaluated, extra={"design": s.record})
    table = design.sobol_indices(evaluated, ["body_acc_wk_rms"], second_order=True)
    pair = table.to_pylist()[-1]
    assert pair["parameter"] == "k1,b1" and abs(pair["second_order"]) < 0.1 and math.isnan(pair["total"])
    bad = pq.read_table(evaluated)
    run = json.loads(bad.schema.metadata[b"qcar_fast"])
    run["design"]["salib_problem"]["names"] = ["k1", "__import__"]
    tampered = tmp_path / "t.parquet"
    pq.write_table(bad.replace_schema_metadata({b"qcar_fast": json.dumps(run)}), tampered)
    result = runner.invoke(app, ["sensitivity", str(tampered), "--method", "sobol"])
    assert result.exit_code == 2 and "damaged Saltelli design record" in result.output


@requires_design
def test_maximise_ga_and_the_metrics_an_objective_names(tmp_path: Path) -> None:
    body = cases.Problem((design.Range("k1", 10000.0, 40000.0),), (cases.Case(None, _comfort_setting()),),
                         ("max:body_freq",))  # fmt: skip
    result = optimize.run(body, evaluations=400, pop_size=20, algorithm="ga", seed=2)
    assert result.algorithm == "ga" and result.table.column("k1")[0].as_py() > 0.99 * 40000  # stiffest: fastest
    setting = points.make_setting("time", "step", solver=SolverConfig(t_end=0.5))
    problem = cases.Problem(BOX, (cases.Case(None, setting),), ("body_acc_wk_rms",), ("susp_travel_rms <= 0.05",))
    assert {"body_acc_wk_rms", "susp_travel_rms"} <= set(problem.cases[0].setting.metrics)  # iso2631 names, added
    with pytest.raises(ParameterError, match="frequency-domain metric"):
        cases.Problem(BOX, (cases.Case(None, setting),), ("wheel_freq",))
    with pytest.raises(ParameterError, match="is for several objectives"):
        optimize.choose("nsga2", 1)


@requires_design
def test_cli_evaluate_cases_joins_every_case(tmp_path: Path) -> None:
    study = tmp_path / "study.toml"
    study.write_text(STUDY)
    pts = tmp_path / "p.csv"
    pts.write_text("k1,b1\n12000,900\n30000,3000\n")
    out = tmp_path / "c.parquet"
    result = runner.invoke(app, ["evaluate", str(pts), "--cases", str(study), "-o", str(out)])
    assert result.exit_code == 0, result.output
    table = pq.read_table(out)
    assert table.num_rows == 2 and table.column("k1").to_pylist() == [12000.0, 30000.0]
    assert {"comfort.body_acc_wk_rms", "pothole.airborne_time", "feasible"} <= set(table.column_names)
    assert json.loads(table.schema.metadata[b"qcar_fast"])["kind"] == "cases"
    refused = runner.invoke(app, ["evaluate", str(pts), "--cases", str(study), "--ms", "300", "-o", str(out)])
    assert refused.exit_code == 2 and "drop --ms" in refused.output


@requires_design
def test_a_box_some_corner_of_which_cannot_run_is_refused_before_the_search() -> None:
    setting = points.make_setting("time", "step", solver=SolverConfig(t_end=0.5))
    stiff = (design.Range("k1", 1e4, 1e7), design.Range("b1", 500.0, 4000.0))
    problem = cases.Problem(stiff, (cases.Case(None, setting),), ("body_acc_rms",))
    with pytest.raises(ParameterError, match=r"dt = 0.001 s is too large.*k1=1e\+07"):
        optimize.run(problem, evaluations=400, pop_size=20, progress=lambda line: pytest.fail(line))
    linear = points.make_setting("frequency", "iso8608", road_class="C")
    no_damping = cases.Problem((design.Range("b1", 0.0, 100.0),), (cases.Case("c", linear),), ("c.body_acc_wk_rms",))
    with pytest.raises(ParameterError, match="case c: b1 = 0 and b2 = 0"):
        no_damping.check()


def test_evaluate_matches_a_grid_that_swept_the_laws_given_its_kernel_variant() -> None:
    """A grid with rebound_ratio != 1 or stop_k > 0 somewhere runs every row in the asymmetric /
    stop kernel; its r = 1, stop_k = 0 rows equal evaluate's bit for bit with the same variant
    (Physics(asym=True, stop=True)), and to rounding (<= 4 ulp here) with the plain one."""
    texts = {"k1": "16000:24000:3", "rebound_ratio": "1,2.5", "stop_gap": "0,0.05", "stop_k": "0,2e5"}
    spec = GridSpec.from_strings(texts, 3, Physics())
    solver = SolverConfig(t_end=0.3)
    reference = sweep.grid_table(spec, solver)
    plain_rows = (reference.column("rebound_ratio").to_numpy() == 1) & (reference.column("stop_k").to_numpy() == 0)
    rows = np.flatnonzero(plain_rows)
    pts = {n: reference.column(n).to_numpy()[rows] for n in spec.names}
    _assert_same(qcar_fast.evaluate(pts, road=Physics(asym=True, stop=True), solver=solver), reference, rows)
    plain = qcar_fast.evaluate(pts, solver=solver)
    for name in ("body_acc_rms", "susp_travel_peak", "body_overshoot"):
        np.testing.assert_allclose(plain.column(name).to_numpy(), reference.column(name).to_numpy()[rows], rtol=1e-15)
