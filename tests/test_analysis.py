"""Queries against pandas, sensitivity indices against independent computations and closed
forms, the Pareto front against brute force."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qcar_fast import analysis, store
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import ParameterError
from qcar_fast.sweep import write_grid

SHORT = SolverConfig(dt=1e-3, t_end=0.5)


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("g") / "g.parquet"
    spec = GridSpec.from_strings(
        {"mu": "35:45:4", "k1": "16000:24000:5", "b1": "1000:1800:3", "step_height": "0.02,0.1"}, 3
    )
    write_grid(spec, path, SHORT)
    return path


def test_query_matches_pandas(grid_file: Path) -> None:
    df = pd.read_parquet(grid_file)
    got = analysis.query(
        grid_file,
        where="k1 > 18000 and lifts_off == false",
        sort="body_acc_rms",
        limit=7,
        columns=["k1", "b1", "mu", "body_acc_rms"],
    ).to_pandas()
    want = df[(df.k1 > 18000) & (~df.lifts_off)].sort_values("body_acc_rms").head(7)
    want = want[["k1", "b1", "mu", "body_acc_rms"]].reset_index(drop=True)
    pd.testing.assert_frame_equal(got, want)


def test_query_best_with_constraint(grid_file: Path) -> None:
    df = pd.read_parquet(grid_file)
    got = analysis.query(grid_file, where="tire_load_ratio_peak < 0.9", best="body_acc_rms").to_pylist()
    ok = df[df.tire_load_ratio_peak < 0.9]
    assert len(got) == 1
    assert got[0]["body_acc_rms"] == ok.body_acc_rms.min()
    top = analysis.query(grid_file, best="tire_rebound_peak", maximize=True, limit=3).to_pandas()
    np.testing.assert_array_equal(top.tire_rebound_peak, df.tire_rebound_peak.nlargest(3).to_numpy())


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"where": "nope > 1"}, 'column "nope" not found'),
        ({"where": "k1 >> > 1"}, r"cannot read it \(syntax error"),
        ({"columns": ["k1", "zz"]}, "unknown column 'zz'"),
        ({"sort": "zz"}, "unknown column 'zz'"),
        ({"best": "k1", "sort": "k1"}, "not both"),
    ],
)
def test_query_errors_are_one_line(grid_file: Path, kwargs: dict, words: str) -> None:
    with pytest.raises(ParameterError, match=words) as info:
        analysis.query(grid_file, **kwargs)
    assert "\n" not in str(info.value)


def anova_by_groupby(df: pd.DataFrame, y: str, params: list[str]) -> tuple[dict, dict]:
    """Independent: first-order indices from pandas group means, total indices through the
    identity S_Ti = 1 - Var(E[y | x_~i]) / Var(y)."""
    var = df[y].var(ddof=0)
    first = {p: df.groupby(p)[y].transform("mean").var(ddof=0) / var for p in params}
    total = {}
    for p in params:
        rest = [q for q in params if q != p]
        total[p] = 1.0 - df.groupby(rest)[y].transform("mean").var(ddof=0) / var
    return first, total


def test_sensitivity_matches_groupby_anova(grid_file: Path) -> None:
    df = pd.read_parquet(grid_file)
    table = analysis.sensitivity(grid_file, ["body_acc_rms", "tire_load_ratio_peak"]).to_pylist()
    swept = ["mu", "k1", "b1", "step_height"]
    for metric in ("body_acc_rms", "tire_load_ratio_peak"):
        first, total = anova_by_groupby(df, metric, swept)
        for rec in (r for r in table if r["metric"] == metric):
            assert rec["first_order"] == pytest.approx(first[rec["parameter"]], abs=1e-12)
            assert rec["total"] == pytest.approx(total[rec["parameter"]], abs=1e-12)


def test_additive_function_indices_in_closed_form() -> None:
    # y = f1(x1) + f2(x2) + f3(x3): S_i = Var(f_i) / sum Var(f_j), S_i = S_Ti, sum S_i = 1
    f = [np.array([0.0, 1.0, 5.0]), np.array([2.0, -1.0]), np.array([0.0, 0.5, 1.0, 3.0])]
    y = f[0][:, None, None] + f[1][None, :, None] + f[2][None, None, :]
    first, total = analysis.variance_indices(y)
    v = np.array([fi.var() for fi in f])
    np.testing.assert_allclose(first, v / v.sum(), rtol=1e-12)
    np.testing.assert_allclose(total, first, rtol=1e-12)
    assert first.sum() == pytest.approx(1.0, abs=1e-12)


def test_pure_interaction_has_no_first_order_effect() -> None:
    x = np.array([-1.0, 1.0])
    first, total = analysis.variance_indices(x[:, None] * x[None, :])
    np.testing.assert_allclose(first, [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(total, [1.0, 1.0], rtol=1e-12)


def test_elasticities_of_a_power_law_are_its_exponents() -> None:
    a = np.array([1.0, 2.0, 4.0, 8.0])
    b = np.array([10.0, 20.0, 30.0])
    y = 3.0 * a[:, None] ** 1.5 * b[None, :] ** -0.7
    np.testing.assert_allclose(analysis.centre_elasticities(y, [a, b]), [1.5, -0.7], rtol=1e-12)


def test_main_effect_ranges_in_sensitivity(grid_file: Path) -> None:
    df = pd.read_parquet(grid_file)
    rec = [r for r in analysis.sensitivity(grid_file, ["body_acc_peak"]).to_pylist() if r["parameter"] == "b1"][0]
    means = df.groupby("b1")["body_acc_peak"].mean()
    assert rec["main_effect_low"] == pytest.approx(means.iloc[0], rel=1e-12)
    assert rec["main_effect_high"] == pytest.approx(means.iloc[-1], rel=1e-12)


def test_main_effect_curves_match_groupby(grid_file: Path) -> None:
    df = pd.read_parquet(grid_file)
    curves = analysis.main_effect_curves(grid_file, ["tire_rebound_peak"]).to_pandas()
    for p in ("mu", "k1", "b1", "step_height"):
        mine = curves[curves.parameter == p].set_index("level")["mean"]
        want = df.groupby(p)["tire_rebound_peak"].mean()
        np.testing.assert_allclose(mine.to_numpy(), want.to_numpy(), rtol=1e-12)
        np.testing.assert_array_equal(mine.index.to_numpy(), want.index.to_numpy())


def test_sensitivity_refuses_unknown_metric(grid_file: Path) -> None:
    with pytest.raises(ParameterError, match="'k1' is not a metric"):
        analysis.sensitivity(grid_file, ["k1"])


def brute_pareto(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    n = len(x)
    keep = np.ones(n, dtype=bool)
    for i, j in itertools.product(range(n), range(n)):
        if x[j] <= x[i] and y[j] <= y[i] and (x[j] < x[i] or y[j] < y[i]):
            keep[i] = False
    return keep


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 6), st.integers(0, 6)), min_size=1, max_size=40))
def test_pareto_mask_matches_brute_force(points: list[tuple[int, int]]) -> None:
    # small integers on purpose: many ties and duplicates
    x = np.array([p[0] for p in points], dtype=float)
    y = np.array([p[1] for p in points], dtype=float)
    np.testing.assert_array_equal(analysis.pareto_mask(x, y), brute_pareto(x, y))


def test_pareto_front_of_a_file(grid_file: Path) -> None:
    df = pd.read_parquet(grid_file)
    front = analysis.pareto_front(grid_file).to_pandas()
    want = brute_pareto(df.body_acc_rms.to_numpy(), df.tire_defl_rms.to_numpy())
    assert len(front) == want.sum()
    assert front.body_acc_rms.is_monotonic_increasing


def test_load_grid_refuses_a_file_that_is_not_its_grid(tmp_path: Path, grid_file: Path) -> None:
    import pyarrow.parquet as pq

    table = pq.read_table(grid_file)
    shuffled = table.take(np.random.default_rng(0).permutation(table.num_rows))
    bad = tmp_path / "shuffled.parquet"
    pq.write_table(shuffled, bad)
    with pytest.raises(ParameterError, match="not in full-factorial grid order"):
        analysis.load_grid(bad)


def test_nearest_levels(grid_file: Path) -> None:
    grid = analysis.load_grid(grid_file, ["body_acc_rms"])
    assert analysis.nearest_levels(grid.levels, {"mu": 41.0}) == {"mu": grid.levels["mu"][2]}  # 41.67
    with pytest.raises(ParameterError, match="'ms' was not swept"):
        analysis.nearest_levels(grid.levels, {"ms": 250.0})


def old_sensitivity(path: Path, metrics: list[str]) -> dict[tuple[str, str], tuple[float, ...]]:
    """The algorithm before memory was bounded: the whole table in memory, every metric reshaped
    at once, the grid order checked against full-size meshgrids."""
    import json

    import pyarrow.parquet as pq

    table = pq.read_table(path)
    run = json.loads(table.schema.metadata[b"qcar_fast"])
    axes = run["axes"]
    swept = [p for p in run["axis_order"] if len(axes[p]) > 1]
    shape = tuple(len(axes[p]) for p in swept)
    for name, want in zip(swept, np.meshgrid(*(np.asarray(axes[p]) for p in swept), indexing="ij"), strict=True):
        assert np.array_equal(table[name].to_numpy(), want.ravel())
    ys = {m: table[m].to_numpy().reshape(shape) for m in metrics}
    levels = [np.asarray(axes[p]) for p in swept]
    out = {}
    for m, y in ys.items():
        first, total = analysis.variance_indices(y)
        effects = analysis.main_effects(y)
        elastic = analysis.centre_elasticities(y, levels)
        for i, p in enumerate(swept):
            out[m, p] = (first[i], total[i], effects[i][0], effects[i][-1], elastic[i])
    return out


def test_sensitivity_equals_the_whole_table_algorithm_exactly(grid_file: Path) -> None:
    metrics = ["body_acc_rms", "tire_load_ratio_peak", "susp_travel_peak"]
    want = old_sensitivity(grid_file, metrics)
    got = analysis.sensitivity(grid_file, metrics).to_pylist()
    assert len(got) == len(want)
    for r in got:
        row = (r["first_order"], r["total"], r["main_effect_low"], r["main_effect_high"], r["elasticity"])
        # streamed sums (analysis.stream_sums) against the whole array: equal to rounding
        np.testing.assert_allclose(row, [float(v) for v in want[r["metric"], r["parameter"]]], rtol=1e-12, atol=1e-15)


def test_sensitivity_never_holds_a_metric_column(grid_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(path, name):
        raise AssertionError(f"column {name} read whole")

    monkeypatch.setattr(store, "read_column", refuse)
    monkeypatch.setattr(store, "read_table", refuse)
    analysis.sensitivity(grid_file)  # streamed batch by batch (tests/test_out_of_core.py checks the sums)
    analysis.main_effect_curves(grid_file)


def test_grid_order_check_catches_two_swapped_rows(tmp_path: Path, grid_file: Path) -> None:
    import pyarrow.parquet as pq

    table = pq.read_table(grid_file)
    order = np.arange(table.num_rows)
    order[[70, 71]] = order[[71, 70]]  # neighbours along b1, the fastest swept axis: only b1 changes
    bad = tmp_path / "swapped.parquet"
    pq.write_table(table.take(order), bad)
    with pytest.raises(ParameterError, match="column b1 is not in full-factorial grid order"):
        analysis.load_grid(bad)


@pytest.mark.parametrize(
    ("value", "words"),
    [
        (float("nan"), "not a finite number"),
        (float("inf"), "not a finite number"),
        (1e300, "outside the swept range of mu, 35 to 45 kg"),
        (34.999, "outside the swept range of mu, 35 to 45 kg"),
    ],
)
def test_nearest_levels_refuses_non_finite_and_out_of_range(grid_file: Path, value: float, words: str) -> None:
    grid = analysis.load_grid(grid_file, ["body_acc_rms"])
    with pytest.raises(ParameterError, match=words):
        analysis.nearest_levels(grid.levels, {"mu": value})
    assert analysis.nearest_levels(grid.levels, {"mu": 45.0}) == {"mu": 45.0}
