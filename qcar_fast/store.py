"""Parquet files of qcar-fast: the schema (units in field metadata), a streaming writer that
never leaves a half-written file where a good one is expected, and a checked reader.

This is the only module that writes or reads result files; it computes nothing.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from qcar_fast.model import METRICS, PARAMETERS, ParameterError

METADATA_KEY = b"qcar_fast"  # file-level key holding the run description as JSON
FORMAT_VERSION = 1  # bump when columns or their meaning change
BYTES_PER_ROW = 8 * (len(PARAMETERS) + len(METRICS) - 1) + 1  # uncompressed, for disk checks
DISK_MARGIN = 0.9  # use at most this fraction of the free disk


def _field(name: str, unit: str, description: str) -> pa.Field:
    kind = pa.bool_() if name == "lifts_off" else pa.float64()
    return pa.field(
        name,
        kind,
        nullable=False,
        metadata={"unit": unit, "description": description},
    )


def schema(run: Mapping[str, Any] | None = None) -> pa.Schema:
    """Schema of a grid file: parameter columns, then metric columns.

    Parameters
    ----------
    run : mapping, optional
        Run description stored as JSON under the file metadata key ``qcar_fast``.
    """
    fields = [_field(n, u, d) for n, (u, d) in PARAMETERS.items()]
    fields += [_field(n, u, d) for n, (u, d) in METRICS.items()]
    meta = None if run is None else {METADATA_KEY: json.dumps(dict(run), sort_keys=True)}
    return pa.schema(fields, metadata=meta)


def check_writable(path: Path, force: bool) -> None:
    """Refuse to overwrite ``path`` without ``force``, or to write into a missing folder.
    Every command that writes a file asks this first."""
    if path.exists() and not force:
        raise ParameterError(f"{path} exists; pass --force to overwrite it or --out to choose another")
    if not path.parent.is_dir():
        raise ParameterError(f"folder {path.parent} does not exist")


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary name in ``path``'s folder (same extension) to write to; renamed onto ``path``
    when the block ends without an exception, deleted otherwise."""
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def check_output(path: Path, force: bool, n_rows: int) -> None:
    """``check_writable``, and refuse a folder as ``path`` or a grid the disk cannot hold
    (estimated from the uncompressed row size)."""
    if path.is_dir():
        raise ParameterError(f"{path} is a folder; --out needs a file name")
    check_writable(path, force)
    folder = path.parent
    need = n_rows * BYTES_PER_ROW
    free = shutil.disk_usage(folder).free
    if need > DISK_MARGIN * free:
        raise ParameterError(
            f"{n_rows:,} rows need about {need / 1e9:.3g} GB but {folder} has {free / 1e9:.3g} GB "
            "free; sweep fewer points"
        )


@contextmanager
def parquet_writer(
    path: Path, table_schema: pa.Schema, compression: str = "snappy"
) -> Iterator[Callable[[pa.Table], None]]:
    """Stream tables to ``path`` as row groups, through ``atomic_path``: yields ``append(table)``,
    which writes one row group.

    The file is closed (its footer written) inside ``atomic_path``'s block, so it is renamed onto
    ``path`` only after a complete close; any exception, KeyboardInterrupt included, deletes the
    temporary file and leaves ``path`` untouched.
    """
    with atomic_path(path) as tmp:
        # Dictionary-encode the parameter columns (few distinct values) only: trying it on the
        # metric columns cost 0.35 s per 10^6 rows and made the file 20 % larger (measured).
        writer = pq.ParquetWriter(tmp, table_schema, compression=compression, use_dictionary=list(PARAMETERS))
        try:
            yield lambda table: writer.write_table(table, row_group_size=max(table.num_rows, 1))
        except BaseException:
            writer.close()
            raise
        writer.close()


def read_run(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The run description of a qcar-fast file; a one-line error for anything else."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"{path}: no such file")
    try:
        meta = pq.read_schema(path).metadata or {}
    except (pa.ArrowInvalid, OSError) as err:
        raise ParameterError(f"{path}: not a Parquet file ({err})") from None
    if METADATA_KEY not in meta:
        raise ParameterError(f"{path}: not a qcar-fast file (no '{METADATA_KEY.decode()}' metadata)")
    return json.loads(meta[METADATA_KEY])


def read_table(path: str | os.PathLike[str], columns: Sequence[str] | None = None) -> pa.Table:
    """Read a qcar-fast file, only the ``columns`` asked for (all by default)."""
    read_run(path)
    if columns is not None:
        known = pq.read_schema(path).names
        unknown = [c for c in columns if c not in known]
        if unknown:
            raise ParameterError(f"unknown column {unknown[0]!r}; columns are: {', '.join(known)}")
    return pq.read_table(path, columns=None if columns is None else list(columns))
