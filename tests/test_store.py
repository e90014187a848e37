"""Parquet files: schema and units, pandas round trip, atomic and non-clobbering writes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from qcar_fast import engine, store, sweep
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.metrics import BASIC
from qcar_fast.model import ParameterError
from qcar_fast.sweep import grid_table, write_grid

SHORT = SolverConfig(dt=1e-3, t_end=0.2)
SPEC = GridSpec.from_strings({"mu": "35:45:4", "k1": "16000:24000:5", "b1": "1000:1800:7"}, 3)


def test_round_trip_through_pandas(tmp_path: Path) -> None:
    path = tmp_path / "g.parquet"
    summary = write_grid(SPEC, path, SHORT, chunk_rows=32, command="qcar-fast grid test")
    assert summary.rows == 140 and path.stat().st_size == summary.file_bytes
    df = pd.read_parquet(path)
    assert list(df.columns) == list(SPEC.columns_order) + list(BASIC)  # the default metric set
    assert df["lifts_off"].dtype == bool
    assert all(df[c].dtype == np.float64 for c in df.columns if c != "lifts_off")
    mem = grid_table(SPEC, SHORT).to_pandas()
    pd.testing.assert_frame_equal(df, mem)
    assert summary.lifts_off == int(df["lifts_off"].sum())


def test_units_and_run_are_in_the_metadata(tmp_path: Path) -> None:
    path = tmp_path / "g.parquet"
    write_grid(SPEC, path, SHORT, command="qcar-fast grid --n 3")
    schema = pq.read_schema(path)
    assert schema.field("k1").metadata[b"unit"] == b"N/m"
    assert schema.field("b1").metadata[b"unit"] == b"N*s/m"
    assert schema.field("body_acc_rms").metadata[b"unit"] == b"m/s^2"
    assert schema.field("settling_time").metadata[b"unit"] == b"s"
    for name in schema.names:
        assert schema.field(name).metadata[b"description"]
    run = json.loads(schema.metadata[b"qcar_fast"])
    assert run["solver"] == {
        "method": "rk4",
        "dt_s": 1e-3,
        "t_end_s": 0.2,
        "n_steps": 200,
        "precision": "float64",
        "method_description": "classical RK4, four stages per step, float64",
        "samples": "t_k = k*dt, k = 1..n_steps",
    }
    assert run["road"]["kind"] == "step"
    assert run["command"] == "qcar-fast grid --n 3"
    assert run["axes"]["k1"] == [16000.0, 18000.0, 20000.0, 22000.0, 24000.0]
    assert run["version"]
    assert store.read_run(path) == run


def test_same_command_same_bytes(tmp_path: Path) -> None:
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    write_grid(SPEC, a, SHORT, command="x")
    write_grid(SPEC, b, SHORT, command="x")
    assert a.read_bytes() == b.read_bytes()


def test_row_groups_follow_chunks(tmp_path: Path) -> None:
    path = tmp_path / "g.parquet"
    write_grid(SPEC, path, SHORT, chunk_rows=48)
    meta = pq.ParquetFile(path).metadata
    assert [meta.row_group(i).num_rows for i in range(meta.num_row_groups)] == [48, 48, 44]


def test_refuses_to_overwrite_without_force(tmp_path: Path) -> None:
    path = tmp_path / "g.parquet"
    path.write_bytes(b"precious")
    with pytest.raises(ParameterError, match="exists; pass --force"):
        write_grid(SPEC, path, SHORT)
    assert path.read_bytes() == b"precious"
    write_grid(SPEC, path, SHORT, force=True)
    assert len(pd.read_parquet(path)) == SPEC.size


def test_refuses_missing_folder_and_folder_as_file(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="does not exist"):
        write_grid(SPEC, tmp_path / "nope" / "g.parquet", SHORT)
    with pytest.raises(ParameterError, match="is a folder"):
        write_grid(SPEC, tmp_path, SHORT, force=True)


def _fake_statvfs(free_bytes: int, blocks: int = 1000):
    class Stat:
        f_bavail = free_bytes // 4096
        f_frsize = 4096
        f_blocks = blocks

    return lambda _: Stat()


def test_refuses_a_grid_the_disk_cannot_hold(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(store.os, "statvfs", _fake_statvfs(10_000))
    with pytest.raises(ParameterError, match="MB free"):
        write_grid(SPEC, tmp_path / "g.parquet", SHORT)


def test_disk_check_compares_file_size_with_free_space(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the estimate is an upper bound of the real file, and not far above it
    path = tmp_path / "g.parquet"
    spec = GridSpec.from_strings({"mu": "35:45:10", "k1": "16000:24000:10", "b1": "1000:1800:100"}, 3)
    write_grid(spec, path, SHORT)
    real = path.stat().st_size
    estimate = spec.size * store.bytes_per_row(spec.names)
    assert real < estimate < 2 * real, (real, estimate)
    # a grid whose file fits into the free space (with the reserve) is not refused
    monkeypatch.setattr(store.os, "statvfs", _fake_statvfs(estimate + store.DISK_RESERVE + 8192))
    write_grid(spec, tmp_path / "h.parquet", SHORT)


def test_refuses_a_virtual_filesystem_with_the_reason(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ParameterError, match="virtual filesystem"):
        write_grid(SPEC, Path("/proc/x.parquet"), SHORT)


@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError])
def test_interrupted_run_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exc: type) -> None:
    path = tmp_path / "g.parquet"
    old = tmp_path / "old.parquet"
    real = engine.compute_metrics
    calls = []

    def failing(params, solver, *args):
        calls.append(1)
        if len(calls) == 3:
            raise exc()
        return real(params, solver, *args)

    monkeypatch.setattr(sweep.engine, "compute_metrics", failing)
    with pytest.raises(exc):
        write_grid(SPEC, path, SHORT, chunk_rows=32)
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary file left behind either
    # and an existing good file survives an interrupted --force run untouched
    monkeypatch.setattr(sweep.engine, "compute_metrics", real)
    write_grid(SPEC, old, SHORT)
    before = old.read_bytes()
    calls.clear()
    monkeypatch.setattr(sweep.engine, "compute_metrics", failing)
    with pytest.raises(exc):
        write_grid(SPEC, old, SHORT, chunk_rows=32, force=True)
    assert old.read_bytes() == before


def test_read_run_refuses_foreign_files(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="no such file"):
        store.read_run(tmp_path / "missing.parquet")
    text = tmp_path / "t.parquet"
    text.write_text("hello")
    with pytest.raises(ParameterError, match="not a Parquet file"):
        store.read_run(text)
    other = tmp_path / "o.parquet"
    pd.DataFrame({"a": [1.0]}).to_parquet(other)
    with pytest.raises(ParameterError, match="not a qcar-fast file"):
        store.read_run(other)


def test_read_table_reads_only_known_columns(tmp_path: Path) -> None:
    path = tmp_path / "g.parquet"
    write_grid(SPEC, path, SHORT)
    assert store.read_table(path, ["k1", "body_acc_rms"]).column_names == ["k1", "body_acc_rms"]
    with pytest.raises(ParameterError, match="unknown column 'nope'"):
        store.read_table(path, ["nope"])


def test_units_are_in_the_file_level_json_that_duckdb_reads(tmp_path: Path) -> None:
    # pandas and polars drop Arrow field metadata and DuckDB cannot see it: the run description
    # (a plain key-value entry of the Parquet footer) carries every column's unit as well
    import duckdb

    path = tmp_path / "g.parquet"
    write_grid(SPEC, path, SHORT)
    con = duckdb.connect()
    rows = con.execute(
        "SELECT decode(value) FROM parquet_kv_metadata(?) WHERE decode(key) = 'qcar_fast'", [str(path)]
    ).fetchall()
    columns = json.loads(rows[0][0])["columns"]
    schema = pq.read_schema(path)
    assert sorted(columns) == sorted(schema.names)  # stored with sorted keys
    for name in schema.names:
        assert columns[name]["unit"] == schema.field(name).metadata[b"unit"].decode()
    assert columns["body_acc_rms"]["unit"] == "m/s^2" and columns["k1"]["unit"] == "N/m"


def test_polars_reads_the_units_and_the_rows(tmp_path: Path) -> None:
    # the README's polars one-liner: read_parquet_metadata gives the file-level JSON with the units
    pl = pytest.importorskip("polars")
    path = tmp_path / "g.parquet"
    write_grid(SPEC, path, SHORT)
    columns = json.loads(pl.read_parquet_metadata(str(path))["qcar_fast"])["columns"]
    assert columns["body_acc_rms"]["unit"] == "m/s^2" and columns["k1"]["unit"] == "N/m"
    frame = pl.read_parquet(path)
    assert frame.height == pq.ParquetFile(path).metadata.num_rows and frame["lifts_off"].dtype == pl.Boolean
