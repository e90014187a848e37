"""Grids: axis parsing, ordering, chunk/thread invariance, and the paper's 27 reference cases."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qcar_fast import engine, sweep
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import Axis, GridSpec
from qcar_fast.metrics import BASIC as METRIC_NAMES  # the metrics every run writes
from qcar_fast.model import ParameterError
from qcar_fast.sweep import grid_table

DATA = Path(__file__).resolve().parent.parent / "data"
SHORT = SolverConfig(dt=1e-3, t_end=0.3)  # enough dynamics for invariance checks, quick


@pytest.mark.parametrize(
    ("text", "n", "values"),
    [
        ("255", 3, [255.0]),
        ("16000:24000", 3, [16000.0, 20000.0, 24000.0]),
        ("1000:1800:5", 3, [1000.0, 1200.0, 1400.0, 1600.0, 1800.0]),
        ("35,40,45", 7, [35.0, 40.0, 45.0]),
        (" 2.5e2 ", 3, [250.0]),
        ("0.05:0.15", 3, [0.05, 0.1, 0.15]),
    ],
)
def test_axis_parse(text: str, n: int, values: list[float]) -> None:
    assert list(Axis.parse("ms", text, n).values) == pytest.approx(values, rel=1e-15)


@pytest.mark.parametrize(
    ("name", "text", "n", "words"),
    [
        ("k1", "abc", 3, "cannot read 'abc'"),
        ("k1", "1:2:3:4", 3, "cannot read"),
        ("k1", "1:2:2.5", 3, "cannot read"),
        ("k1", "1:2:inf", 3, "cannot read"),
        ("k1", "", 3, "cannot read"),
        ("k1", "16000:24000", 1, "at least 2 points"),
        ("k1", "5:5", 3, "equal ends"),
        ("k1", "1,1", 3, "repeated values"),
        ("mu", "-35:45", 3, "must be > 0"),
        ("b2", "-1", 3, "damping must be >= 0"),
        ("ms", "nan", 3, "not a finite number"),
    ],
)
def test_axis_parse_refuses(name: str, text: str, n: int, words: str) -> None:
    with pytest.raises(ParameterError, match=words):
        Axis.parse(name, text, n)


def test_paper_grid_is_the_papers_27_cases() -> None:
    spec = GridSpec.paper(3)
    assert spec.size == 27
    assert spec.swept == ("mu", "k1", "b1")
    assert spec.axis("k1").values == (16000.0, 20000.0, 24000.0)
    assert spec.axis("b1").values == (1000.0, 1400.0, 1800.0)
    assert spec.axis("mu").values == (35.0, 40.0, 45.0)
    assert GridSpec.paper(100).size == 10**6


def test_columns_follow_itertools_product_order() -> None:
    spec = GridSpec.from_strings({"mu": "35,40", "k1": "1e4:2e4:3", "b1": "1000", "b2": "0,10"}, 3)
    want = list(itertools.product(*(a.values for a in spec.axes)))
    cols = spec.columns(0, spec.size)
    got = list(zip(*(cols[n] for n in spec.names), strict=True))
    assert got == want
    part = spec.columns(3, 7)
    assert list(zip(*(part[n] for n in spec.names), strict=True)) == want[3:7]


def test_absurd_grid_refused_before_any_work() -> None:
    with pytest.raises(ParameterError, match="more than the"):
        GridSpec.from_strings({"ms": "1:2:1000", "mu": "1:2:1000", "k1": "1:2:1000", "k2": "1:2:100"}, 3)


def test_validate_names_the_worst_corner() -> None:
    spec = GridSpec.paper(3)
    with pytest.raises(ParameterError, match=r"mu=35 kg, k1=24000 N/m"):
        sweep.check(spec, SolverConfig(dt=0.05))


SMALL = GridSpec.from_strings({"mu": "35:45:3", "k1": "16000:24000:3", "b1": "1000:1800:3", "b2": "0,300"}, 3)


def table_values(table: pa.Table) -> dict[str, np.ndarray]:
    return {name: table[name].to_numpy() for name in table.column_names}


@settings(max_examples=15, deadline=None)
@given(chunk=st.integers(min_value=1, max_value=60))
def test_results_do_not_depend_on_chunk_size(chunk: int) -> None:
    ref = table_values(grid_table(SMALL, SHORT, chunk_rows=64))
    got = table_values(grid_table(SMALL, SHORT, chunk_rows=chunk))
    for name, col in ref.items():
        np.testing.assert_array_equal(got[name], col, err_msg=name)


@settings(max_examples=10, deadline=None)
@given(order=st.permutations(list(range(6))))
def test_results_do_not_depend_on_chunk_order(order: list[int]) -> None:
    ref = engine.compute_metrics(SMALL.columns(0, SMALL.size), SHORT)
    bounds = np.linspace(0, SMALL.size, 7).astype(int)
    parts = {}
    for k in order:
        parts[k] = engine.compute_metrics(SMALL.columns(bounds[k], bounds[k + 1]), SHORT)
    for name in METRIC_NAMES:
        joined = np.concatenate([parts[k][name] for k in range(6)])
        np.testing.assert_array_equal(joined, ref[name], err_msg=name)


def test_results_do_not_depend_on_thread_count() -> None:
    spec = GridSpec.from_strings({"mu": "35:45:8", "k1": "16000:24000:8", "b1": "1000:1800:8"}, 3)
    try:
        sweep.set_threads(1)
        one = table_values(grid_table(spec, SHORT))
        sweep.set_threads(2)
        two = table_values(grid_table(spec, SHORT))
    finally:
        sweep.set_threads(None)
    for name in one:
        np.testing.assert_array_equal(one[name], two[name], err_msg=name)


def test_set_threads_refuses_impossible_counts() -> None:
    with pytest.raises(ParameterError, match="threads = 0"):
        sweep.set_threads(0)
    with pytest.raises(ParameterError, match="threads = 4096"):
        sweep.set_threads(4096)


def test_engine_reproduces_the_stored_paper_grid() -> None:
    # data/paper_grid.parquet was written by the command stored in its own metadata
    stored = pq.read_table(DATA / "paper_grid.parquet")
    run = sweep.store.read_run(DATA / "paper_grid.parquet")
    assert run["command"] == "qcar-fast grid --n 3 --out data/paper_grid.parquet --force"
    # it predates the road and force-law axes and the airborne metrics (its metadata has since
    # gained the axis_order list every reader needs; its columns are as written): every column it
    # has is reproduced bit for bit by today's default (step road, linear laws)
    fresh = grid_table(GridSpec.paper(3))
    assert set(stored.column_names) < set(fresh.column_names)
    for name in stored.column_names:
        assert stored[name].to_pylist() == fresh[name].to_pylist(), name
    assert fresh["rebound_ratio"].to_pylist() == [1.0] * 27 and fresh["stop_k"].to_pylist() == [0.0] * 27


def test_paper_grid_lifts_the_wheel_off() -> None:
    # the seed's 0.1 m step: the linear model predicts lift-off for every one of the 27 cases
    table = grid_table(GridSpec.paper(3))
    assert all(table["lifts_off"].to_pylist())
    assert min(table["tire_load_ratio_peak"].to_pylist()) > 1.4


def test_grid_table_refuses_huge_in_memory_grids() -> None:
    with pytest.raises(ParameterError, match="use write_grid"):
        grid_table(GridSpec.paper(300))


def test_write_grid_restores_the_thread_count(tmp_path: Path) -> None:
    import numba

    before = numba.get_num_threads()
    sweep.write_grid(SMALL, tmp_path / "t.parquet", SHORT, threads=1)
    assert numba.get_num_threads() == before


def test_log_spaced_ranges() -> None:
    axis = Axis.parse("k1", "1e4:1e6:5:log", 3)
    assert axis.values[0] == 1e4 and axis.values[-1] == 1e6
    np.testing.assert_allclose(np.diff(np.log10(axis.values)), 0.5, rtol=1e-12)
    assert Axis.parse("k1", "1e4:1e6:log", 3).values == pytest.approx((1e4, 1e5, 1e6), rel=1e-12)
    with pytest.raises(ParameterError, match="a log range needs finite ends > 0"):
        Axis.parse("b1", "0:1000:3:log", 3)
    with pytest.raises(ParameterError, match="cannot read"):
        Axis.parse("k1", "1e4:1e6:5:lin", 3)
