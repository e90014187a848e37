"""tables.write_table and the emitters, describe and the carpet's Pareto mask as library calls
(no CliRunner): each format read back by an independent reader (csv, json, pyarrow)."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from qcar_fast import describe, store, tables
from qcar_fast.model import ParameterError

PAPER_GRID = Path(__file__).parents[1] / "data" / "paper_grid.parquet"


def _table() -> pa.Table:
    unit = {b"unit": b"N/m"}
    fields = [
        pa.field("k1", pa.float64(), metadata=unit),
        pa.field("lifts_off", pa.bool_()),
        pa.field("note", pa.string()),
    ]
    data = {"k1": [20000.0, 0.1, math.nan], "lifts_off": [True, False, True], "note": ["=1+1", 'a,"b"', None]}
    return pa.Table.from_pydict(data, schema=pa.schema(fields))


def test_write_table_picks_the_format_by_suffix(tmp_path: Path) -> None:
    table = _table()
    assert tables.write_table(table, tmp_path / "t.parquet") == 3
    back = pq.read_table(tmp_path / "t.parquet")
    assert back.schema.equals(table.schema, check_metadata=True) and back.slice(0, 2).equals(table.slice(0, 2))
    assert math.isnan(back.column("k1")[2].as_py())

    tables.write_table(table, tmp_path / "t.csv")
    with open(tmp_path / "t.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["k1 [N/m]", "lifts_off", "note"]  # the unit from the field's metadata
    assert rows[1] == ["20000.0", "true", "'=1+1"]  # a formula start escaped with '
    assert rows[2] == ["0.1", "false", 'a,"b"']  # quoted by CSV, read back whole
    assert rows[3] == ["", "true", ""]  # NaN and null: empty cells

    tables.write_table(table, tmp_path / "t.json")
    records = json.loads((tmp_path / "t.json").read_text())
    assert records[0] == {"k1": 20000.0, "lifts_off": True, "note": "=1+1"} and records[2]["k1"] is None
    assert (tmp_path / "t.json").read_text() == json.dumps(records, indent=1) + "\n"

    tables.write_table(table, tmp_path / "t.ndjson")
    lines = (tmp_path / "t.ndjson").read_text().splitlines()
    assert [json.loads(line) for line in lines] == records


def test_write_table_refuses_an_unknown_suffix_and_an_existing_file(tmp_path: Path) -> None:
    with pytest.raises(ParameterError):
        tables.write_table(_table(), tmp_path / "t.xlsx")
    tables.write_table(_table(), tmp_path / "t.csv")
    with pytest.raises(ParameterError):
        tables.write_table(_table(), tmp_path / "t.csv")
    tables.write_table(_table().slice(0, 1), tmp_path / "t.csv", force=True)
    assert len((tmp_path / "t.csv").read_text().splitlines()) == 2


def test_a_batch_reader_is_written_a_batch_at_a_time(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tables, "TEXT_ROWS", 2)
    table = pa.table({"k1": np.arange(7, dtype=float)})
    reader = pa.RecordBatchReader.from_batches(table.schema, table.to_batches(max_chunksize=3))
    assert tables.write_table(reader, tmp_path / "t.json") == 7
    assert [r["k1"] for r in json.loads((tmp_path / "t.json").read_text())] == list(range(7))


def test_the_aligned_table_shows_the_first_rows_and_counts_the_rest() -> None:
    out: list[str] = []
    total = tables.emit(_table().to_batches(), ["k1", "lifts_off", "note"], tables.Format.table, 2, write=out.append)
    text = "".join(out).splitlines()
    assert total == 3 and text[0].split() == ["k1", "[N/m]", "lifts_off", "[-]", "note"]
    assert text[1].split() == ["20000", "true", "=1+1"] and text[-1].startswith("... and 1 more rows")


def test_describe_is_a_dict_of_the_file() -> None:
    doc = describe.describe(PAPER_GRID)
    run = store.read_run(PAPER_GRID)
    assert doc["rows"] == store.count_rows(PAPER_GRID) == 27
    assert [c["name"] for c in doc["columns"]] == store.read_schema(PAPER_GRID).names
    assert {n for n, a in doc["axes"].items() if a["swept"]} == {"k1", "b1", "mu"}
    assert doc["axes"]["k1"] == {"unit": "N/m", "swept": True, "levels": list(run["axes"]["k1"])}
    lifted = int(np.count_nonzero(pq.read_table(PAPER_GRID, columns=["lifts_off"]).column(0).to_numpy()))
    assert doc["lift_off"] == {"column": "lifts_off", "rows": lifted}
    lines = describe.read_description(PAPER_GRID).lines()
    assert lines[0].startswith(f"{PAPER_GRID}: 27 rows") and "columns:" in lines


def test_describe_does_not_load_the_compiler() -> None:
    call = f"describe.describe({str(PAPER_GRID)!r})"
    code = f"import sys; from qcar_fast import describe; {call}; print('numba' in sys.modules)"
    assert (
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
        == "False"
    )


def test_the_carpet_front_is_the_pareto_set_of_the_points_the_slice_holds() -> None:
    from qcar_fast import analysis, conflict

    points, held = analysis.slice_points(PAPER_GRID, "body_acc_rms", "tire_defl_rms", "k1", "b1", {"mu": 40.0})
    carpet = analysis.carpet_slice(points, "k1", "b1", held)
    rows, front, _ = conflict.carpet_front(points, carpet)
    x, y = points.x[rows], points.y[rows]
    # independently: a point is on the front when no other point is as good in both and better in one
    dominated = [
        any(x[j] <= x[i] and y[j] <= y[i] and (x[j] < x[i] or y[j] < y[i]) for j in range(len(x)))
        for i in range(len(x))
    ]
    assert front[carpet.rows >= 0].tolist() == [not d for d in dominated]
    assert len(rows) == 9 and held == {"mu": 40.0}
