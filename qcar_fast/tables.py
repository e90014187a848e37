"""Tables as text and as files: the CSV, JSON and aligned-table text of rows, and ``write_table``,
which writes a table to .parquet, .csv, .json or .ndjson/.jsonl chosen by the file's suffix.

One writer for every table qcar-fast writes or prints (query's rows, sensitivity's tables, a
figure's --data, simulate's histories, a sample's design, the paper's metrics): CSV headers
carry units (``body_acc_rms [m/s^2]``, dimensionless columns bare), floats are written in
their shortest exact form, NaN and nulls as empty cells, booleans as true/false, and text cells
go through ``escape.csv_cell`` (a cell a spreadsheet would run as a formula gets a leading ').
Rows are turned into text a batch at a time, so memory does not grow with their number.  Not
for reading tables (``store``) nor for what is in them (``analysis``).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from qcar_fast import escape, store
from qcar_fast.formats import Format  # re-exported: tables.Format is the text formats' enum
from qcar_fast.metrics import FREQUENCY_METRICS, METRICS
from qcar_fast.model import PARAMETERS

TEXT_ROWS = 4096  # rows turned into CSV or JSON text at a time (bounds the text held in memory)


# A file's suffix -> the text format written there (.parquet is binary: ``write_table``).
SUFFIX_FORMATS = {".csv": Format.csv, ".json": Format.json, ".ndjson": Format.ndjson, ".jsonl": Format.ndjson}
TABLE_SUFFIXES = (".parquet", *SUFFIX_FORMATS)  # every suffix write_table knows


def suffix_format(path: Path) -> Format | None:
    """The text format ``path``'s suffix names; None for .parquet (or a suffix of no format)."""
    return SUFFIX_FORMATS.get(Path(path).suffix.lower())


def format_cell(value: object) -> str:
    """A value as the aligned table shows it: true/false, NaN, six significant digits."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "NaN" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def csv_text(text: str) -> str:
    """One text cell of CSV: formula-escaped (``escape.csv_cell``), quoted where CSV needs it."""
    text = escape.csv_cell(text)
    return '"' + text.replace('"', '""') + '"' if any(c in text for c in ',"\r\n') else text


def csv_column(column: pa.Array) -> list[str]:
    """A column's CSV cells: floats as Python writes them (shortest exact form), NaN and nulls
    empty, booleans true/false, text quoted where CSV needs it and prefixed with ' where a
    spreadsheet would run it as a formula (``escape.csv_cell``)."""
    values = column.to_pylist()
    if pa.types.is_floating(column.type):
        return ["" if v is None or v != v else repr(v) for v in values]
    if pa.types.is_boolean(column.type):
        return ["" if v is None else "true" if v else "false" for v in values]
    return ["" if v is None else csv_text(str(v)) for v in values]


def json_column(column: pa.Array) -> list[str]:
    """A column's JSON values: NaN, infinities and nulls as null, booleans true/false."""
    values = column.to_pylist()
    if pa.types.is_floating(column.type):
        return ["null" if v is None or not math.isfinite(v) else repr(v) for v in values]
    return [json.dumps(v) for v in values]


def _pieces(batches: Iterable[pa.RecordBatch]) -> Iterator[pa.RecordBatch]:
    """The batches cut to at most ``TEXT_ROWS`` rows each, empty ones dropped."""
    for batch in batches:
        for start in range(0, batch.num_rows, TEXT_ROWS):
            yield batch.slice(start, TEXT_ROWS)


def known_unit(name: str) -> str | None:
    """The unit qcar-fast's registries give a column (parameters, metrics), None for another."""
    spec = PARAMETERS.get(name) or METRICS.get(name) or FREQUENCY_METRICS.get(name)
    return None if spec is None else spec.unit


def schema_units(schema: pa.Schema) -> dict[str, str]:
    """Column name -> unit, from the fields' metadata (a qcar-fast file's, or a table's)."""
    return {f.name: (f.metadata or {}).get(b"unit", b"").decode("utf-8", "replace") for f in schema}


def file_units(file: Path) -> dict[str, str]:
    """Column name -> unit, from the field metadata of a qcar-fast file (grid, frequency or
    simulate's histories)."""
    return schema_units(store.read_schema(file))


def column_units(names: Sequence[str], known: Mapping[str, str] | None) -> list[str | None]:
    """Each column's unit: from ``known`` (a file's own metadata), else qcar-fast's registries of
    parameters and metrics, else None (a column of a derived table, e.g. sensitivity's)."""
    return [(known or {}).get(name) or known_unit(name) for name in names]


Write = Callable[[str], object]  # where text goes: a file's or stdout's write


def emit(
    batches: Iterable[pa.RecordBatch],
    names: Sequence[str],
    fmt: Format,
    table_rows: int | None = None,
    units: Mapping[str, str] | None = None,
    plain_header: bool = False,
    write: Write | None = None,
) -> int:
    """Write rows as text batch by batch as they come, so memory does not grow with their number:
    CSV (units in the header, true/false, NaN as empty), JSON (one list of records written
    incrementally; NaN and infinities as null), ndjson, or an aligned table with units in the
    header, of the first ``table_rows`` rows (all if None), followed by how many more there are.
    ``units`` (column -> unit, e.g. ``file_units``) overrides the units qcar-fast knows; ``write``
    receives the text (default: stdout).  Returns the number of rows."""
    write = write or sys.stdout.write
    if fmt is Format.json:
        return emit_json(batches, names, write)
    if fmt is Format.ndjson:
        return emit_ndjson(batches, names, write)
    if fmt is Format.csv:
        return emit_csv(batches, names, write, units, plain_header)
    return emit_table(batches, names, write, table_rows, units)


def _stream(batches: Iterable[pa.RecordBatch], write: Write, text: Callable[[pa.RecordBatch, int], str]) -> int:
    """Write ``text(piece, rows before it)`` of each piece of the batches; the number of rows."""
    total = 0
    for batch in _pieces(batches):
        write(text(batch, total))
        total += batch.num_rows
    return total


def _records(batch: pa.RecordBatch, keys: Sequence[str], opening: str, sep: str, closing: str) -> list[str]:
    """The batch's rows as JSON objects: each key (quoted, with its colon) before its value."""
    rows = zip(*(json_column(c) for c in batch.columns), strict=True)
    return [opening + sep.join(k + v for k, v in zip(keys, row, strict=True)) + closing for row in rows]


def emit_json(batches: Iterable[pa.RecordBatch], names: Sequence[str], write: Write) -> int:
    """JSON: the same text as ``json.dumps(list_of_records, indent=1)``, built a batch at a time."""
    keys = ["  " + json.dumps(name) + ": " for name in names]

    def text(batch: pa.RecordBatch, before: int) -> str:
        return ("[\n" if not before else ",\n") + ",\n".join(_records(batch, keys, " {\n", ",\n", "\n }"))

    total = _stream(batches, write, text)
    write("\n]\n" if total else "[]\n")
    return total


def emit_ndjson(batches: Iterable[pa.RecordBatch], names: Sequence[str], write: Write) -> int:
    """JSON Lines: one object per row on its own line, values as ``json_column`` writes them."""
    keys = [json.dumps(name) + ": " for name in names]
    return _stream(batches, write, lambda batch, _: "".join(_records(batch, keys, "{", ", ", "}\n")))


def emit_csv(
    batches: Iterable[pa.RecordBatch],
    names: Sequence[str],
    write: Write,
    units: Mapping[str, str] | None = None,
    plain_header: bool = False,
) -> int:
    """CSV: a header of names with units (``body_acc_rms [m/s^2]``; dimensionless and unit-less
    columns bare, ``store.csv_header``), or of the bare names with ``plain_header`` (for csvcut
    -c k1 and the like; ``describe --format json`` gives the units), then the rows as
    ``csv_column`` writes them."""
    header = [store.csv_header(n, u) for n, u in zip(names, column_units(names, units), strict=True)]
    if plain_header:
        header = list(names)
    write(",".join(csv_text(h) for h in header) + "\n")

    def text(batch: pa.RecordBatch, _: int) -> str:
        columns = [csv_column(c) for c in batch.columns]
        return "".join(",".join(row) + "\n" for row in zip(*columns, strict=True))

    return _stream(batches, write, text)


def emit_table(
    batches: Iterable[pa.RecordBatch],
    names: Sequence[str],
    write: Write,
    table_rows: int | None,
    units: Mapping[str, str] | None = None,
) -> int:
    """An aligned table of the first ``table_rows`` rows (all if None), units in the header
    (``[-]`` for dimensionless), then a line saying how many more rows there are."""
    shown = [None if u is None else store.unit_label(u) for u in column_units(names, units)]
    header = [name if u is None else f"{name} [{u}]" for name, u in zip(names, shown, strict=True)]
    cells: list[list[str]] = []
    total = 0
    for batch in batches:
        room = batch.num_rows if table_rows is None else max(table_rows - len(cells), 0)
        if room:
            columns = (c.to_pylist() for c in batch.slice(0, room).columns)
            cells += [[format_cell(v) for v in row] for row in zip(*columns, strict=True)]
        total += batch.num_rows
    widths = [max([len(h)] + [len(c[i]) for c in cells]) for i, h in enumerate(header)]
    write("  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True)) + "\n")
    for c in cells:
        write("  ".join(v.rjust(w) for v, w in zip(c, widths, strict=True)) + "\n")
    if total > len(cells):
        write(
            f"... and {total - len(cells):,} more rows (the table shows the first {len(cells)}; "
            "--format csv or json prints every row, --limit fewer)\n"
        )
    return total


def write_table(
    table: pa.Table | pa.RecordBatchReader,
    path: Path,
    force: bool = False,
    *,
    units: Mapping[str, str] | None = None,
    plain_header: bool = False,
) -> int:
    """Write ``table`` to ``path`` in the format its suffix names: .parquet (the table's schema
    and metadata as they are), .csv (units in the header: ``units``, else the fields' metadata,
    else the registries), .json, .ndjson or .jsonl; atomically (``store.atomic_path``), refusing
    to replace a file without ``force``.  A ``RecordBatchReader`` is written a batch at a time.
    Returns the number of rows written."""
    path = Path(path)
    store.check_suffix(path, TABLE_SUFFIXES, "tables")
    fmt = suffix_format(path)
    with store.atomic_path(path, force) as tmp:
        batches = table if isinstance(table, pa.RecordBatchReader) else table.to_batches()
        if fmt is None:  # .parquet, a batch at a time: a reader's rows are never held whole
            rows = 0
            with pq.ParquetWriter(tmp, table.schema) as writer:
                for batch in batches:
                    writer.write_batch(batch)
                    rows += batch.num_rows
            return rows
        with open(tmp, "w", encoding="utf-8", newline="") as handle:
            known = schema_units(table.schema) if units is None else units
            return emit(batches, table.schema.names, fmt, None, known, plain_header, write=handle.write)
