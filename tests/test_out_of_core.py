"""Out-of-core analysis: the streamed ANOVA sums against the whole-array algorithm
(kept as the oracle: ``analysis.variance_indices`` and friends on ``load_grid``'s arrays) and
against an independent pandas groupby ANOVA; batch, partition and pass independence; the
memory bound; ``load_slice``, ``load_effects`` and the ``report`` command."""

from __future__ import annotations

import json
import math
import tracemalloc
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qcar_fast import analysis, report, store
from qcar_fast.analysis import anova
from qcar_fast.cli import app
from qcar_fast.model import ParameterError

runner = CliRunner()

AXES = {  # grid order; ms and k2 held, four swept with different level counts
    "ms": [255.0],
    "mu": [35.0, 37.5, 40.0, 42.5, 45.0, 47.5],
    "k1": [16000.0, 17000.0, 18500.0, 20000.0, 21000.0, 23000.0, 24000.0],
    "k2": [170000.0],
    "b1": [1000.0, 1200.0, 1400.0, 1600.0, 1800.0],
    "step_height": [0.02, 0.04, 0.06, 0.08, 0.09, 0.1, 0.11, 0.12],
}
SWEPT = [p for p, v in AXES.items() if len(v) > 1]
SHAPE = tuple(len(AXES[p]) for p in SWEPT)
SUMMED = ["body_acc_rms", "tire_defl_rms", "tire_load_ratio_peak", "settling_time", "stop_contact_time"]


def synthetic_metrics(shape: tuple[int, ...], seed: int = 0) -> dict[str, np.ndarray]:
    """Metric columns (C order over ``shape``) with main effects, interactions, noise, a large
    offset against a small spread (cancellation), one axis of tiny influence, NaNs and a constant."""
    rng = np.random.default_rng(seed)
    grids = np.meshgrid(*(np.linspace(0.0, 1.0, n) for n in shape), indexing="ij")
    a, b, c, d = grids
    noise = rng.normal(size=shape)
    acc = 1000.0 + 3.0 * a + 2.0 * b**2 + 1.5 * c * d + 1e-3 * noise + 1e-4 * np.sin(7 * d)
    defl = 0.03 * np.exp(a - b) + 0.01 * c * a + 1e-2 * noise
    ratio = 0.5 + b * c + 0.7 * d**2 + 1e-4 * a  # mu: a tiny total index (about 1e-8)
    settling = 1.0 + a + b
    settling[rng.random(shape) < 0.05] = np.nan
    return {
        "body_acc_rms": acc.ravel(),
        "tire_defl_rms": defl.ravel(),
        "tire_load_ratio_peak": ratio.ravel(),
        "settling_time": settling.ravel(),
        "stop_contact_time": np.zeros(math.prod(shape)),
    }


def synthetic_table(axes: dict[str, list[float]], metrics: dict[str, np.ndarray]) -> pa.Table:
    order = list(axes)
    swept = [p for p in order if len(axes[p]) > 1]
    shape = tuple(len(axes[p]) for p in swept)
    run = {"axes": axes, "axis_order": order, "version": "test", "command": "synthetic"}
    schema = store.schema(order, run, [*metrics, "lifts_off"])
    grids = np.meshgrid(*(np.asarray(axes[p]) for p in swept), indexing="ij")
    n = math.prod(shape)
    columns = {p: np.full(n, axes[p][0]) for p in order}
    columns |= {p: g.ravel() for p, g in zip(swept, grids, strict=True)}
    columns |= metrics
    columns["lifts_off"] = metrics["tire_load_ratio_peak"] > 1.0
    return pa.table({f.name: pa.array(columns[f.name], type=f.type) for f in schema}, schema=schema)


def write_file(path: Path, table: pa.Table, row_group: int = 777) -> Path:
    pq.write_table(table, path, row_group_size=row_group)
    return path


def write_dataset(folder: Path, table: pa.Table, partition_rows: int) -> Path:
    """A dataset folder as dataset.py lays it out: partitions of ``partition_rows`` rows (the
    last one shorter), row groups of 500 rows that do not line up with them."""
    folder.mkdir()
    cuts = [*range(0, table.num_rows, partition_rows), table.num_rows]
    for i, (a, b) in enumerate(zip(cuts[:-1], cuts[1:], strict=True)):
        pq.write_table(table.slice(a, b - a), folder / store.PART_NAME.format(i), row_group_size=500)
    run = json.loads(table.schema.metadata[store.METADATA_KEY])
    manifest = {
        "format": store.DATASET_FORMAT,
        "run": run,
        "plan": {"rows": table.num_rows, "partition_rows": partition_rows, "partitions": len(cuts) - 1},
        "done": {str(i): {"rows": b - a} for i, (a, b) in enumerate(zip(cuts[:-1], cuts[1:], strict=True))},
    }
    (folder / store.MANIFEST_NAME).write_text(json.dumps(manifest))
    return folder


@pytest.fixture(scope="module")
def table() -> pa.Table:
    return synthetic_table(AXES, synthetic_metrics(SHAPE))


@pytest.fixture(scope="module")
def grid(tmp_path_factory: pytest.TempPathFactory, table: pa.Table) -> Path:
    return write_file(tmp_path_factory.mktemp("ooc") / "g.parquet", table)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory, table: pa.Table) -> Path:
    return write_dataset(tmp_path_factory.mktemp("ooc") / "ds", table, 777)


def oracle(path: Path, metrics: list[str], dtype: type = np.float64) -> dict[tuple[str, str], tuple[float, ...]]:
    """The whole-array algorithm (before the streamed sums): each metric as a grid-shaped array, in
    float64 as it ran, or in extended precision (np.longdouble) as a reference for both."""
    grid = analysis.load_grid(path, metrics)
    levels = [grid.levels[p] for p in grid.swept]
    out = {}
    for m in metrics:
        y = np.asarray(grid.metrics[m]).astype(dtype)
        finite = bool(np.isfinite(y).all())
        first, total = analysis.variance_indices(y) if finite else (np.full(y.ndim, np.nan),) * 2
        effects = analysis.main_effects(y)
        elastic = analysis.centre_elasticities(y, levels) if finite else np.full(y.ndim, np.nan)
        for i, p in enumerate(grid.swept):
            out[m, p] = tuple(float(v) for v in (first[i], total[i], effects[i][0], effects[i][-1], elastic[i]))
    return out


def rows_of(table: pa.Table) -> dict[tuple[str, str], tuple[float, ...]]:
    keys = ("first_order", "total", "main_effect_low", "main_effect_high", "elasticity")
    return {(r["metric"], r["parameter"]): tuple(r[k] for k in keys) for r in table.to_pylist()}


@pytest.mark.parametrize("source", ["grid", "folder"])
def test_streamed_sensitivity_equals_the_whole_array_algorithm(source: str, request: pytest.FixtureRequest) -> None:
    path = request.getfixturevalue(source)
    want = oracle(path, SUMMED)
    exact = oracle(path, SUMMED, np.longdouble)
    got = rows_of(analysis.sensitivity(path, SUMMED))
    assert got.keys() == want.keys()
    for key, row in got.items():
        # the float64 whole-array algorithm is itself off by up to ~1e-12 here (a mean of 1000 +
        # a spread of 1); the streamed sums, shifted by the first value, are closer to the exact.
        # An index is a ratio to Var(y): float64 rounds it to about 1e-15 absolute (the 9e-9 index
        # of mu in tire_load_ratio_peak carries 2e-12 of relative error in either algorithm).
        np.testing.assert_allclose(row, want[key], rtol=2e-12, atol=1e-15, equal_nan=True, err_msg=str(key))
        np.testing.assert_allclose(row, exact[key], rtol=1e-13, atol=1e-15, equal_nan=True, err_msg=str(key))
    assert all(math.isnan(got["settling_time", p][0]) for p in SWEPT)  # NaN somewhere: no indices
    assert all(got["stop_contact_time", p][:2] == (0.0, 0.0) for p in SWEPT)  # a constant: nothing varies
    assert 0 < got["tire_load_ratio_peak", "mu"][1] < 1e-7  # a tiny total index, still to 1e-13 relative


def test_streamed_indices_match_a_pandas_groupby_anova(grid: Path) -> None:
    df = pd.read_parquet(grid)
    got = rows_of(analysis.sensitivity(grid, ["body_acc_rms", "tire_defl_rms"]))
    for m in ("body_acc_rms", "tire_defl_rms"):
        var = df[m].var(ddof=0)
        for p in SWEPT:
            rest = [q for q in SWEPT if q != p]
            first = df.groupby(p)[m].transform("mean").var(ddof=0) / var
            # E[Var(y | x_~p)] directly: the mean of the within-cell population variances
            total = df.groupby(rest)[m].var(ddof=0).mean() / var
            means = df.groupby(p)[m].mean()
            assert got[m, p][0] == pytest.approx(first, rel=1e-9)
            assert got[m, p][1] == pytest.approx(total, rel=1e-9)
            assert got[m, p][2:4] == pytest.approx((means.iloc[0], means.iloc[-1]), rel=1e-12)


@pytest.mark.slow
def test_results_do_not_depend_on_batches_partitions_or_passes(
    grid: Path, folder: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    base = analysis.sensitivity(grid, SUMMED)
    same = analysis.sensitivity(folder, SUMMED)  # the same blocks: the same bits
    pd.testing.assert_frame_equal(same.to_pandas(), base.to_pandas(), check_exact=True)
    monkeypatch.setattr(anova, "ACCUMULATOR_BYTES", 1)  # one metric per pass
    assert len(analysis.pass_groups(SHAPE, SUMMED, True)) == len(SUMMED)
    passes = analysis.sensitivity(grid, SUMMED)
    pd.testing.assert_frame_equal(passes.to_pandas(), base.to_pandas(), check_exact=True)
    for rows in (1, 37, 1000):  # other blocks: equal to rounding
        sums = analysis.stream_sums(grid, SUMMED, batch_rows=rows)
        got = rows_of(analysis.sensitivity_table(sums))
        for key, row in rows_of(base).items():
            np.testing.assert_allclose(got[key], row, rtol=1e-12, atol=1e-15, equal_nan=True)


def test_main_effect_curves_and_load_effects_equal_the_means(grid: Path) -> None:
    df = pd.read_parquet(grid)
    curves = analysis.main_effect_curves(grid, ["tire_defl_rms"]).to_pandas()
    effects = analysis.load_effects(grid, ["tire_defl_rms"])
    assert effects.swept == tuple(SWEPT)
    for i, p in enumerate(SWEPT):
        want = df.groupby(p)["tire_defl_rms"].mean()
        mine = curves[curves.parameter == p]
        np.testing.assert_array_equal(mine.level.to_numpy(), want.index.to_numpy())
        np.testing.assert_allclose(mine["mean"].to_numpy(), want.to_numpy(), rtol=1e-12)
        np.testing.assert_allclose(analysis.main_effects(effects.metrics["tire_defl_rms"])[i], want, rtol=1e-12)


@pytest.mark.slow
def test_long_runs_of_equal_values_sum_without_drift(tmp_path: Path) -> None:
    """A level of 70,000 rows, all 0.1 but the first (the shift): np.bincount's plain running
    sum drifts by one rounding a row (7e-12 relative here); runs of analysis.LEVEL_RUN rows summed
    pairwise and compensated across blocks stay near 1e-13."""
    from fractions import Fraction

    n = 70_000
    axes = {"mu": [35.0, 45.0], "k1": list(np.linspace(16000.0, 24000.0, n))}
    y = np.full(2 * n, 0.1)
    y[0] = 0.7
    y[n:] = 0.3
    path = write_file(tmp_path / "flat.parquet", synthetic_table(axes, {"tire_load_ratio_peak": y}), row_group=1 << 16)
    curve = analysis.stream_sums(path, ["tire_load_ratio_peak"]).metrics["tire_load_ratio_peak"].main_effects()
    exact = (Fraction(0.7) + (n - 1) * Fraction(0.1)) / n
    assert abs(Fraction(float(curve.curves[0][0])) - exact) / exact < 5e-13
    assert abs(Fraction(float(curve.curves[0][1])) - Fraction(0.3)) / Fraction(0.3) < 5e-13


def test_a_file_not_in_grid_order_is_refused(tmp_path: Path, table: pa.Table) -> None:
    order = np.arange(table.num_rows)
    order[[500, 501]] = order[[501, 500]]
    bad = write_file(tmp_path / "bad.parquet", table.take(order))
    with pytest.raises(ParameterError, match="column step_height is not in full-factorial grid order"):
        analysis.sensitivity(bad)


def test_memory_is_the_sums_not_a_column(tmp_path: Path) -> None:
    """numpy's peak (tracemalloc) while a 400 000-row grid is streamed: the per-cell sums (16 bytes a
    cell and axis: 0.9 MB for two metrics) and a block, below a single metric column (3.2 MB)."""
    axes = {"mu": list(np.linspace(35, 45, 20)), "k1": list(np.linspace(16e3, 24e3, 50)), "b1": list(range(400))}
    shape = (20, 50, 400)
    n = math.prod(shape)
    rng = np.random.default_rng(1)
    metrics = {"body_acc_rms": rng.random(n), "tire_load_ratio_peak": rng.random(n)}
    path = write_file(tmp_path / "big.parquet", synthetic_table(axes, metrics), row_group=1 << 14)
    cells = sum(n // k for k in shape)
    tracemalloc.start()
    try:
        analysis.stream_sums(path, list(metrics), batch_rows=1 << 12)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 8 * n  # less than one column
    assert peak < 16 * cells * len(metrics) + 100 * (1 << 12) * 8  # the stated bound: sums + a block's arrays


def test_load_slice_reads_the_slice_of_a_file_or_dataset(grid: Path, folder: Path) -> None:
    whole = analysis.load_grid(grid, ["body_acc_rms", "tire_load_ratio_peak"])
    at = {"mu": 40.0, "step_height": 0.09}
    index = (2, slice(None), slice(None), 4)
    for path in (grid, folder):
        part = analysis.load_slice(path, "b1", "k1", ["body_acc_rms"], at)  # x after y in grid order
        assert part.swept == tuple(SWEPT) and set(part.metrics) == {"body_acc_rms", "tire_load_ratio_peak"}
        for m in part.metrics:
            np.testing.assert_array_equal(part.metrics[m][index], np.asarray(whole.metrics[m])[index])
        with pytest.raises(ParameterError, match="one slice"):
            part.metrics["body_acc_rms"][(0, slice(None), slice(None), 4)]
    with pytest.raises(ParameterError, match="not a level"):
        analysis.load_slice(grid, "k1", "b1", ["body_acc_rms"], {"mu": 41.0})
    with pytest.raises(ParameterError, match="'k2' was not swept"):
        analysis.load_slice(grid, "k2", "b1", ["body_acc_rms"], {})


@pytest.mark.slow
def test_plot_commands_on_a_dataset(folder: Path, tmp_path: Path) -> None:
    for kind, extra in (("surface", []), ("effects", ["--metrics", "body_acc_rms,tire_defl_rms"])):
        fig = tmp_path / f"{kind}.png"
        result = runner.invoke(app, ["plot", kind, str(folder), "--out", str(fig), *extra])
        assert result.exit_code == 0, result.output
        assert fig.stat().st_size > 1000


@pytest.mark.slow
def test_report_of_a_file(grid: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["report", str(grid)])
    assert result.exit_code == 0, result.output
    out = tmp_path / "report_g"
    text = (out / report.REPORT_NAME).read_text()
    df = pd.read_parquet(grid)
    for section in ("## What was swept", "## Lift-off", "## Best combinations", "## Sensitivity", "## Surface"):
        assert section in text
    assert f"**{len(df):,} combinations**" in text
    assert "| `k1` | N/m | 7 | 16000 | 24000 |" in text
    lifts = int(df.lifts_off.sum())
    assert 0 < lifts < len(df) and f"{lifts:,} of {len(df):,} combinations" in text
    best = df.loc[df.body_acc_rms.idxmin()]
    assert f"| `body_acc_rms` | m/s^2 | {report._num(best.body_acc_rms)} | mu = {report._num(best.mu)} kg" in text
    ground = df[~df.lifts_off].tire_load_ratio_peak.min()
    assert f"| {report._num(ground)} |" in text
    for name in (report.EFFECTS_NAME, report.SURFACE_NAME):
        assert f"]({name})" in text and (out / name).stat().st_size > 1000
    rows = json.loads((out / report.SENSITIVITY_NAME).read_text())
    pd.testing.assert_frame_equal(pd.DataFrame(rows), analysis.sensitivity(grid).to_pandas(), check_exact=True)

    again = runner.invoke(app, ["report", str(grid)])
    assert again.exit_code == 2 and "exists; pass --force" in again.output
    assert runner.invoke(app, ["report", str(grid), "-f"]).exit_code == 0
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "keep.txt").write_text("x")
    refused = runner.invoke(app, ["report", str(grid), "-o", str(mine), "--force"])
    assert refused.exit_code == 2 and "not written by qcar-fast report" in refused.output
    assert (mine / "keep.txt").read_text() == "x"
    assert not list(tmp_path.glob(".*partial*"))  # no temporary folder left


@pytest.mark.slow
def test_report_of_a_dataset_equals_that_of_its_file(grid: Path, folder: Path, tmp_path: Path) -> None:
    a = report.make_report(grid, tmp_path / "a")
    b = report.make_report(folder, tmp_path / "b")
    text_a = (a / report.REPORT_NAME).read_text().split("## What was swept")[1]
    text_b = (b / report.REPORT_NAME).read_text().split("## What was swept")[1]
    assert text_a == text_b
