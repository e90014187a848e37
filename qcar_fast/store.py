"""Parquet files of qcar-fast: the schema (units in field metadata), a streaming writer that
never leaves a half-written file where a good one is expected, and a checked reader.

This is the only module that writes or reads result files; it computes nothing.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from qcar_fast import escape, untrusted
from qcar_fast.metrics import BASIC, METRICS, Metric
from qcar_fast.model import PARAMETERS, ParameterError

METADATA_KEY = b"qcar_fast"  # file-level key holding the run description as JSON
FORMAT_VERSION = 1  # bump when columns or their meaning change
# Bytes a grid row takes in the file, for the disk check: 8 per float metric (random floats do not
# compress), 1 per parameter column (dictionary indices of a few levels, run-length encoded: measured
# well under 1) and 1 for the lifts_off flag (``bytes_per_row``).  10^6 paper rows measured 65 MB
# against 100 MB estimated.
DISK_RESERVE = 16 << 20  # [bytes] left free on the disk beyond the estimate (footer, metadata, others)
FIGURE_SUFFIXES = (".png", ".svg", ".pdf")  # figure formats, chosen by extension
TEMP_TAG = ".partial-"  # temporary names: .<name>.partial-<pid>-<token><suffix>, beside the target
# The manifest that makes a folder a qcar-fast dataset (dataset.py).  Its leading underscore
# makes pyarrow, pandas and polars skip it when they read the folder as a Parquet dataset
# (pd.read_parquet("big/")).
MANIFEST_NAME = "_qcar-fast-dataset.json"
PART_NAME = "part-{:06d}.parquet"  # partition file names of a dataset, by partition index
DATASET_FORMAT = 1  # bump when the manifest's layout changes


def _field(name: str, unit: str, description: str) -> pa.Field:
    kind = pa.bool_() if name == "lifts_off" else pa.float64()
    return pa.field(
        name,
        kind,
        nullable=False,
        metadata={"unit": unit, "description": description},
    )


def bytes_per_row(
    axes: Sequence[str], metrics: Sequence[str] = BASIC, definitions: Mapping[str, Metric] = METRICS
) -> int:
    """Estimated file bytes per row of a grid with these axis and metric columns (an upper
    bound): 8 per float metric, 1 per flag and 1 per axis column.  ``definitions`` holds the
    metrics (``metrics.METRICS`` for grid files; a frequency file's own, ``metrics.FREQUENCY_METRICS``)."""
    floats = sum(1 for m in metrics if not definitions[m].flag)
    return 8 * floats + (len(metrics) - floats) + len(axes)


def table(columns: Mapping[str, Any], table_schema: pa.Schema) -> pa.Table:
    """A table of ``table_schema`` from numpy columns (float64, or bool for ``lifts_off``),
    wrapping their memory without a copy.  Built from Arrow buffers because ``pa.array`` on
    numpy input imports pandas (measured: 0.3-0.5 s of every ``grid`` run's start-up)."""
    import numpy as np

    arrays = []
    for field in table_schema:
        values = np.asarray(columns[field.name])
        n = len(values)
        if field.type == pa.bool_():
            data = pa.py_buffer(np.packbits(values.astype(bool), bitorder="little"))
        else:
            data = pa.py_buffer(np.ascontiguousarray(values, dtype=np.float64))
        arrays.append(pa.Array.from_buffers(field.type, n, [None, data]))
    return pa.Table.from_arrays(arrays, schema=table_schema)


def column_units(
    axes: Sequence[str], metrics: Sequence[str] | None = None, definitions: Mapping[str, Metric] = METRICS
) -> dict[str, dict[str, str]]:
    """Unit and description of every column of a grid with these axes (and metrics, all of
    ``definitions`` by default), for the file-level JSON."""
    out = {n: {"unit": PARAMETERS[n].unit, "description": PARAMETERS[n].description} for n in axes}
    out |= {n: {"unit": definitions[n].unit, "description": definitions[n].description} for n in metrics or definitions}
    return out


def schema(
    axes: Sequence[str],
    run: Mapping[str, Any] | None = None,
    metrics: Sequence[str] | None = None,
    definitions: Mapping[str, Metric] = METRICS,
) -> pa.Schema:
    """Schema of a grid file: parameter columns (``axes``, in grid order), then metric columns.

    Parameters
    ----------
    axes : sequence of str
        The grid's axis names (``model.PARAMETERS`` keys).
    run : mapping, optional
        Run description stored as JSON under the file metadata key ``qcar_fast``.
    metrics : sequence of str, optional
        The metric columns (default: ``metrics.BASIC``).
    definitions : mapping, optional
        Where the metrics are defined (``metrics.METRICS``; a frequency file's own set).
    """
    fields = [_field(n, PARAMETERS[n].unit, PARAMETERS[n].description) for n in axes]
    fields += [_field(n, definitions[n].unit, definitions[n].description) for n in (metrics or BASIC)]
    meta = None if run is None else {METADATA_KEY: json.dumps(dict(run), sort_keys=True)}
    return pa.schema(fields, metadata=meta)


def check_writable(path: Path, force: bool) -> None:
    """Refuse to overwrite ``path`` without ``force``, or to write into a missing folder.
    Every command that writes a file asks this first."""
    if path.is_dir():
        raise ParameterError(f"-o {path}: is a folder; give a file name (e.g. {path / 'out'}{path.suffix})")
    if path.is_symlink() and not path.exists():
        raise ParameterError(f"-o {path}: is a symbolic link to a missing file; give another name or remove the link")
    if path.exists() and not path.is_file():
        raise ParameterError(f"-o {path}: is not a regular file (a FIFO, device or socket); give another name")
    if path.exists() and not force:
        raise ParameterError(f"{path} exists; pass --force to overwrite it or --out to choose another")
    if not path.parent.is_dir():
        raise ParameterError(f"folder {path.parent} does not exist")


def check_suffix(path: Path, allowed: Sequence[str], what: str) -> None:
    """Refuse a file name whose extension does not match the format written to it."""
    if path.suffix.lower() not in allowed:
        words = allowed[0] if len(allowed) == 1 else ", ".join(allowed[:-1]) + " or " + allowed[-1]
        raise ParameterError(f"{path}: {what} are written as {words}; give a name ending so")


def check_marked_folder(out: Path, force: bool, marker: str, command: str) -> None:
    """Refuse an output folder that ``command`` (paper, report) may not create or replace.

    ``out`` is resolved by the caller (so ``x/..`` is the folder it names).  The current folder
    and its parents are never replaced; anything that is not a folder is refused; an existing
    folder only with ``force`` and only if it holds ``marker``, i.e. is an earlier output of
    ``command``."""
    cwd = Path.cwd().resolve()
    if out == cwd or cwd.is_relative_to(out):
        raise ParameterError(f"-o {out}: the current folder or one of its parents; give a new folder's name")
    if not out.parent.is_dir():
        raise ParameterError(f"folder {out.parent} does not exist")
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise ParameterError(f"-o {out} exists and is not a folder; give a new folder's name")
    if out.exists():
        if not force:
            raise ParameterError(f"{out} exists; pass --force to replace it or -o to choose another")
        if not (out / marker).is_file():
            raise ParameterError(
                f"{out} was not written by qcar-fast {command} (no {marker} in it); it is left as it is: "
                "choose another -o, or remove it yourself"
            )


def publish_marked_folder(out: Path, force: bool, marker: str, command: str, write: Callable[[Path], Any]) -> Any:
    """Build a folder for ``out`` and swap it in whole: ``write(tmp)`` fills a temporary folder
    unique to this run beside ``out`` (returning the names it wrote), ``marker`` is added, and the
    folder takes ``out``'s place.  With ``force`` an earlier output there (checked again to hold
    ``marker``) is moved aside, then deleted; without it the name is claimed exclusively, so a
    folder that appeared meanwhile (another run) is left as it is and this run's discarded.
    Nothing is left behind on any exception.  Check first with ``check_marked_folder``."""
    aside = out.with_name(out.name + ".old")
    remove_stale_temps(out)
    remove_stale_temps(aside)
    tmp = temp_path(out)
    tmp.mkdir()
    try:
        names = write(tmp)
        from qcar_fast._version import __version__

        (tmp / marker).write_text(json.dumps({"written_by": f"qcar-fast {command}", "version": __version__}) + "\n")
        if out.exists() and force:
            old = temp_path(aside)
            os.rename(out, old)
            if not (old / marker).is_file():  # replaced by something else since the check: put it back
                os.rename(old, out)
                raise ParameterError(f"{out} changed while this run was writing; it is left as it is")
            os.rename(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
            return names
        try:
            os.mkdir(out)  # claim the name exclusively; the rename then replaces this empty folder
        except FileExistsError:
            raise ParameterError(
                f"{out} appeared while this run was writing it (another run?); it was left as it is and "
                "this run's output discarded"
            ) from None
        os.rename(tmp, out)
        return names
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def csv_header(name: str, unit: str | None) -> str:
    """A CSV column name with its unit, ``body_acc_rms [m/s^2]``, as every CSV qcar-fast writes
    has them; dimensionless columns (unit ``1``) and columns without one stay bare."""
    return name if unit in (None, "", "1") else f"{name} [{unit}]"


DIMENSIONLESS_LABEL = "-"  # how human-readable tables show a dimensionless unit ("1"): [-]


def unit_label(unit: str) -> str:
    """A unit as human-readable tables print it between brackets (query's table, describe, the
    reports, figure axes): ``-`` for a dimensionless or unit-less column, else the unit.  CSV
    headers leave such columns bare instead (``csv_header``)."""
    return DIMENSIONLESS_LABEL if unit in ("", "1") else unit


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # somebody else's process: alive
        return True
    return True


def _temp_pattern(path: Path) -> re.Pattern[str]:
    """Names of temporary files (or folders) of any run writing ``path``; group 1 is the PID."""
    return re.compile(re.escape(f".{path.name}{TEMP_TAG}") + r"(\d+)(?:-[0-9a-f]+)?" + re.escape(path.suffix) + "$")


# The files qcar-fast writes (-o of every command), and the exact temporary name ``temp_path``
# gives one of them: ``.<name><TEMP_TAG><pid>-<8 hex digits><suffix>``, the name ending in the
# suffix.  Only names of this form are removed beside another target's output (``remove_stale_temps``).
OUTPUT_SUFFIXES = (".parquet", ".csv", ".json", ".png", ".svg", ".pdf", ".html", ".md")
_ANY_TEMP = re.compile(r"^\.(.+)" + re.escape(TEMP_TAG) + r"(\d+)-[0-9a-f]{8}(\.[a-z]+)$")


def _stale_temp_of_any_output(name: str) -> int | None:
    """The PID in ``name`` if it is exactly a temporary file name ``temp_path`` gives an output
    of qcar-fast (of any target), else None."""
    match = _ANY_TEMP.match(name)
    if match is None or match.group(3) not in OUTPUT_SUFFIXES or not match.group(1).endswith(match.group(3)):
        return None
    return int(match.group(2))


_PART_PATTERN = re.compile(r"part-\d{6}\.parquet")  # PART_NAME's names: part-000012.parquet


def dataset_temp_pid(name: str) -> int | None:
    """The writer's PID if ``name`` is exactly the temporary name this module gives a dataset's
    partition or manifest while it is written (``.<target>.partial-<pid>-<token><suffix>``,
    ``temp_path``), else None: a user's ``.notes.txt.partial-1-ab.txt`` is not one.  The one rule
    for local folders (``dataset``) and folders at a URL (``remote``)."""
    match = re.match(r"^\.(.+?)" + re.escape(TEMP_TAG), name)
    if match is None:
        return None
    target = match.group(1)
    if not (_PART_PATTERN.fullmatch(target) or target == MANIFEST_NAME):
        return None
    full = _temp_pattern(Path(target)).fullmatch(name)
    return None if full is None else int(full.group(1))


def foreign_names(names: Iterable[str]) -> list[str]:
    """Of a folder's entry ``names``, those a new dataset may not be written beside: everything
    but temporary files of its own kind (``dataset_temp_pid``).  A dotfile is foreign too."""
    return [n for n in names if dataset_temp_pid(n) is None]


def remove_stale_temps(path: Path) -> list[Path]:
    """Delete the temporary files and folders that runs writing ``path`` left behind when they
    were killed (SIGKILL, power loss): those whose PID, in the name, is no longer running; and
    beside it, the temporary files of dead runs that wrote any other qcar-fast output in the same
    folder (``_stale_temp_of_any_output``: the exact form only, never a user's
    ``.notes.txt.partial-1-ab.txt``).  Returns what was removed."""
    pattern = _temp_pattern(path)
    removed = []
    try:
        entries = list(path.parent.iterdir())
    except OSError:
        return removed
    for entry in entries:
        match = pattern.match(entry.name)
        pid = int(match.group(1)) if match is not None else _stale_temp_of_any_output(entry.name)
        if match is None and (pid is None or entry.is_dir()):  # another target's: files of the exact form only
            continue
        if pid is None or pid == os.getpid() or pid_alive(pid):
            continue
        try:
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
        except OSError:
            continue
        removed.append(entry)
    return removed


def temp_path(path: Path) -> Path:
    """A temporary name beside ``path``, unique to this run (PID and a random token)."""
    return path.with_name(f".{path.name}{TEMP_TAG}{os.getpid()}-{secrets.token_hex(4)}{path.suffix}")


def publish(tmp: Path, path: Path, force: bool) -> None:
    """Move the finished file ``tmp`` onto ``path`` in one step.

    With ``force`` an existing ``path`` is replaced (``os.replace``).  Without it publishing is an
    exclusive create: a hard link that fails if ``path`` appeared meanwhile (another run to the
    same name), so a result is never silently lost; on filesystems without hard links an
    exclusive ``O_CREAT | O_EXCL`` claim of the name comes first.  On a clash ``tmp`` is deleted
    and ParameterError names ``path``.
    """
    if force:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise ParameterError(
            f"{path} appeared while this run was writing it (another run?); it was left as it is and "
            "this run's result discarded; pass --force to replace it"
        ) from None
    except OSError:  # no hard links here (some network or FAT filesystems): claim the name first
        try:
            os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
        except FileExistsError:
            raise ParameterError(
                f"{path} appeared while this run was writing it (another run?); it was left as it is and "
                "this run's result discarded; pass --force to replace it"
            ) from None
        os.replace(tmp, path)
        return
    os.unlink(tmp)


@contextmanager
def atomic_path(path: Path, force: bool = False) -> Iterator[Path]:
    """A temporary name in ``path``'s folder (same extension) to write to, published onto
    ``path`` (``publish``) when the block ends without an exception, deleted otherwise
    (KeyboardInterrupt, SIGTERM and SIGHUP included: the CLI turns those into exceptions).

    Temporary files of killed earlier runs to the same ``path`` are removed first.  The
    temporary file is created here, exclusively, so an unwritable folder is refused with the
    system's reason before any work is done.
    """
    path = Path(path)
    remove_stale_temps(path)
    tmp = temp_path(path)
    try:
        os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
    except OSError as err:
        raise ParameterError(f"cannot write in {path.parent}: {err.strerror or err}") from None
    try:
        yield tmp
        publish(tmp, path, force)
    finally:
        tmp.unlink(missing_ok=True)


def check_output(path: Path, force: bool, n_rows: int, row_bytes: int) -> None:
    """``check_writable``, and refuse a folder as ``path``, a folder that cannot hold files
    (``/proc``-like), or a grid the disk cannot hold (``row_bytes`` per row, ``bytes_per_row``)."""
    if path.is_dir():
        raise ParameterError(f"{path} is a folder; --out needs a file name")
    check_writable(path, force)
    check_suffix(path, (".parquet",), "grids")
    folder = path.parent
    try:
        stat = os.statvfs(folder)
    except OSError as err:
        raise ParameterError(f"cannot write in {folder}: {err.strerror or err}") from None
    if stat.f_blocks == 0:
        raise ParameterError(f"{folder} is on a virtual filesystem (like /proc) that cannot hold files")
    if not os.access(folder, os.W_OK):
        raise ParameterError(f"cannot write in {folder}: permission denied")
    need = n_rows * row_bytes
    free = stat.f_bavail * stat.f_frsize
    if need + DISK_RESERVE > free:
        raise ParameterError(
            f"{n_rows:,} rows need about {need / 1e6:,.1f} MB but {folder} has {free / 1e6:,.1f} MB "
            "free; sweep fewer points or write elsewhere"
        )


@contextmanager
def parquet_writer(
    path: Path, table_schema: pa.Schema, compression: str = "snappy", force: bool = False
) -> Iterator[Callable[[pa.Table], None]]:
    """Stream tables to ``path`` as row groups, through ``atomic_path``: yields ``append(table)``,
    which writes one row group.

    The file is closed (its footer written) inside ``atomic_path``'s block, so it is renamed onto
    ``path`` only after a complete close; any exception, KeyboardInterrupt included, deletes the
    temporary file and leaves ``path`` untouched.
    """
    with atomic_path(path, force) as tmp:
        # Dictionary-encode the parameter columns (few distinct values) only: trying it on the
        # metric columns cost 0.35 s per 10^6 rows and made the file 20 % larger (measured).
        params = [name for name in table_schema.names if name in PARAMETERS]
        writer = pq.ParquetWriter(tmp, table_schema, compression=compression, use_dictionary=params)
        try:
            yield lambda table: writer.write_table(table, row_group_size=max(table.num_rows, 1))
        except BaseException:
            writer.close()
            raise
        writer.close()


def stream_tables(
    path: Path,
    table_schema: pa.Schema,
    tables: Iterable[pa.Table],
    compression: str = "snappy",
    force: bool = False,
    progress: Callable[[int], None] | None = None,
) -> None:
    """Write ``tables`` to ``path`` as row groups through ``parquet_writer``, each encoded in a
    background thread while the next is computed (the kernels release the GIL); at most one
    waits.  ``progress`` is called with the rows written so far after each table."""
    from concurrent.futures import Future, ThreadPoolExecutor

    with parquet_writer(path, table_schema, compression, force) as append, ThreadPoolExecutor(1) as pool:
        done = 0
        pending: Future[None] | None = None
        for table in tables:
            if pending is not None:
                pending.result()  # at most one chunk waits to be written
            pending = pool.submit(append, table)
            done += table.num_rows
            if progress is not None:
                progress(done)
        if pending is not None:
            pending.result()


def read_run(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The run description of a qcar-fast file, validated against ``untrusted.RUN`` and its
    axes checked; a one-line error naming the path for anything else: a folder, a file that is
    not Parquet, a Parquet file of another program, metadata that is not a run description (not
    JSON, not an object, a key of the wrong type, no usable ``axes``), a column that is not a
    number or not named as qcar-fast names columns, or a footer whose row count disagrees with
    its row groups.  (Whether the rows are the grid the axes describe is ``analysis.grid_layout``'s
    check: a file of some of a grid's rows is still a file ``query`` reads.)"""
    path = Path(path)
    if path.is_dir():  # a dataset folder: its manifest's run description, once every partition is done
        dataset_parts(path)
        run = read_manifest(path)["run"]
        _check_axes(path, run)
        return run
    with _parquet_file(path) as f:
        meta = f.schema_arrow.metadata or {}
        _footer_rows(path, f)
        _check_columns_kinds(path, f.schema_arrow)
    return _run_of(path, meta)


def _run_of(path: Path, meta: Mapping[bytes, bytes]) -> dict[str, Any]:
    """The validated run description of a file's metadata ``meta``."""
    if METADATA_KEY not in meta:
        raise ParameterError(f"{path}: not a qcar-fast file (no '{METADATA_KEY.decode()}' metadata)")
    key = METADATA_KEY.decode()
    raw = meta[METADATA_KEY]
    where = f"{path}: damaged qcar-fast file: its '{key}' metadata"
    if len(raw) > untrusted.MAX_METADATA_BYTES:
        raise ParameterError(f"{where} is {len(raw):,} bytes, more than a qcar-fast file writes")
    try:
        run = untrusted.load_json(raw, where)
    except ParameterError as err:
        raise ParameterError(str(err).replace(f"{where}: not JSON", f"{where} is not JSON")) from None
    if not isinstance(run, dict):
        raise ParameterError(f"{where} is not a JSON object")
    untrusted.validate(run, untrusted.RUN, where)
    _check_axes(path, run)
    return run


COLUMN_TYPES = (pa.float64(), pa.bool_(), pa.int64())  # the only column types qcar-fast writes


def _check_columns_kinds(path: Path, schema: pa.Schema) -> None:
    """Every column named as qcar-fast names them (an ASCII identifier: safe in any sink) and of
    a type qcar-fast writes (no text cells to escape, no nested values)."""
    for f in schema:
        if not untrusted.column_name(f.name):
            raise ParameterError(
                f"{path}: not a qcar-fast file: a column is named {escape.one_line(repr(f.name))[:80]}"
            )
        if f.type not in COLUMN_TYPES:
            raise ParameterError(f"{path}: not a qcar-fast file: column {f.name} is {f.type}, not a number")


def _footer_rows(path: Path, f: pq.ParquetFile) -> int:
    """The footer's row count, checked against the sum of its row groups' counts."""
    meta = f.metadata
    groups = sum(meta.row_group(i).num_rows for i in range(meta.num_row_groups))
    if groups != meta.num_rows or meta.num_rows < 0:
        raise ParameterError(
            f"{path}: damaged file: its footer says {meta.num_rows:,} rows but its row groups hold {groups:,}"
        )
    return int(meta.num_rows)


def read_table(path: str | os.PathLike[str], columns: Sequence[str] | None = None) -> pa.Table:
    """Read a qcar-fast file, only the ``columns`` asked for (all by default), whole: for
    bounded memory use ``read_column`` or ``iter_batches``."""
    path = Path(path)
    if path.is_dir():
        return pa.concat_tables(read_table(part, columns) for part in dataset_parts(path))
    read_run(path)
    _check_columns(path, columns)
    with _parquet_file(path) as f:
        try:
            return f.read(columns=None if columns is None else list(columns))
        except (pa.ArrowException, OSError) as err:
            raise _damaged(path, err) from None


def read_schema(path: str | os.PathLike[str]) -> pa.Schema:
    """Column names and types of a qcar-fast file (its footer only)."""
    path = Path(path)
    if path.is_dir():
        return read_schema(dataset_parts(path)[0])
    read_run(path)
    with _parquet_file(path) as f:
        return f.schema_arrow


def count_rows(path: str | os.PathLike[str]) -> int:
    """Number of rows of a Parquet file (or of all partitions of a dataset), from the footers."""
    if Path(path).is_dir():
        return sum(count_rows(part) for part in dataset_parts(Path(path)))
    with _parquet_file(Path(path)) as f:
        return int(f.metadata.num_rows)


def iter_batches(
    path: str | os.PathLike[str], columns: Sequence[str], batch_rows: int = 1 << 16
) -> Iterator[pa.RecordBatch]:
    """The ``columns`` of a qcar-fast file in batches of at most ``batch_rows`` rows, read one
    row group at a time (memory bounded by the batch, whatever the file's size).  A dataset
    folder gives its partitions' batches one file after another, in grid order."""
    path = Path(path)
    if path.is_dir():
        for part in dataset_parts(path):
            yield from iter_batches(part, columns, batch_rows)
        return
    _check_columns(path, columns)
    with _parquet_file(path) as f:
        try:
            yield from f.iter_batches(batch_size=batch_rows, columns=list(columns), use_threads=True)
        except (pa.ArrowException, OSError) as err:
            raise _damaged(path, err) from None


def read_column(path: str | os.PathLike[str], name: str) -> Any:
    """One column of a qcar-fast file as a numpy array (float64, or bool for ``lifts_off``),
    filled batch by batch: the peak is the array itself plus one batch."""
    import numpy as np

    path = Path(path)
    _check_columns(path, [name])
    n_rows = count_rows(path)
    kind = read_schema(path).field(name).type
    untrusted.check_memory(n_rows * (1 if kind == pa.bool_() else 8), f"column {name} ({n_rows:,} rows)", path)
    out = np.empty(n_rows, dtype=bool if kind == pa.bool_() else np.float64)
    start = 0
    for batch in iter_batches(path, [name]):
        stop = start + batch.num_rows
        if stop > n_rows:
            break
        out[start:stop] = batch.column(0).to_numpy(zero_copy_only=False)
        start = stop
    if start != n_rows:
        raise ParameterError(f"{path}: damaged file: its footer says {n_rows} rows, column {name} has {start}")
    return out


@contextmanager
def _parquet_file(path: Path) -> Iterator[pq.ParquetFile]:
    """``path`` opened as exactly that local file (a name with '*' or '?' is that name, never a
    glob or a URI), its footer read, pre-buffering off so that reading streams row groups."""
    if path.is_dir():
        raise ParameterError(f"{path}: is a folder, not a qcar-fast file")
    if not path.exists():
        if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]+:/", os.fspath(path)):  # s3://b/x, as a Path: s3:/b/x
            raise ParameterError(
                f"{path}: no such file; the reading commands take local paths, not URLs: read a remote "
                "dataset where it is mounted, or copy it first (e.g. aws s3 sync)"
            )
        raise ParameterError(f"{path}: no such file")
    if not path.is_file():
        raise ParameterError(f"{path}: not a regular file")
    try:
        source = pa.OSFile(os.fspath(path))
    except OSError as err:
        raise ParameterError(f"{path}: cannot be opened ({err.strerror or _first_line(err)})") from None
    try:
        try:
            f = pq.ParquetFile(source, pre_buffer=False)
        except (pa.ArrowException, OSError) as err:
            raise ParameterError(f"{path}: not a Parquet file ({_first_line(err)})") from None
        yield f
    finally:
        source.close()


def _first_line(err: BaseException) -> str:
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    return lines[0] if lines else type(err).__name__


def _damaged(path: Path, err: BaseException) -> ParameterError:
    return ParameterError(f"{path}: damaged file, reading it failed ({_first_line(err)})")


def _check_columns(path: Path, columns: Sequence[str] | None) -> None:
    if columns is None:
        return
    if path.is_dir():
        path = dataset_parts(path)[0]
    with _parquet_file(path) as f:
        known = f.schema_arrow.names
    unknown = [c for c in columns if c not in known]
    if unknown:
        raise ParameterError(f"unknown column {unknown[0]!r}; columns are: {', '.join(known)}")


def read_manifest(path: Path) -> dict[str, Any]:
    """The manifest of the dataset folder ``path`` (``dataset.py`` writes it), validated
    (``parse_manifest``); a one-line error for a folder that is not a qcar-fast dataset."""
    file = manifest_path(path)
    if not file.exists() and not file.is_symlink():
        raise ParameterError(f"{path}: is a folder, not a qcar-fast file or dataset (it has no {MANIFEST_NAME})")
    data = untrusted.read_bytes(file, "dataset manifest", untrusted.MAX_MANIFEST_BYTES)
    return parse_manifest(data, path)


def manifest_path(folder: Path) -> Path:
    """The manifest of the dataset folder ``folder`` (which may not exist yet)."""
    return folder / MANIFEST_NAME


def parse_manifest(text: str | bytes, where: object) -> dict[str, Any]:
    """A manifest's JSON text, validated against ``untrusted.MANIFEST`` and its plan checked for
    consistency (``where`` names the dataset in errors): the partition count is what the rows
    and partition size make, every done partition is one of them with its rows, and the rows are
    the grid the run's axes describe.  Nothing is sized from a count that fails these."""
    what = f"{where}: damaged qcar-fast dataset: {MANIFEST_NAME}"
    try:
        manifest = untrusted.load_json(text, what)
    except ParameterError as err:
        raise ParameterError(str(err).replace(f"{what}: not JSON", f"{what} is not JSON")) from None
    if not isinstance(manifest, dict) or manifest.get("format") != DATASET_FORMAT:
        raise ParameterError(f"{what} is not a dataset manifest")
    untrusted.validate(manifest, untrusted.MANIFEST, what)
    plan, done, run = manifest["plan"], manifest["done"], manifest["run"]
    rows, size, partitions = plan["rows"], plan["partition_rows"], plan["partitions"]
    if partitions != -(-rows // size):
        raise ParameterError(
            f"{what}: plan.partitions = {partitions:,} is not what {rows:,} rows in partitions of {size:,} make"
        )
    _check_axes(Path(str(where)), run)
    levels = 1
    for name in axis_order(run):
        levels *= len(run["axes"][name])
    if levels != rows:
        raise ParameterError(f"{what}: plan.rows = {rows:,} but the run's axes make a grid of {levels:,}")
    for index, entry in done.items():
        i = int(index)
        if i >= partitions:
            raise ParameterError(f"{what}: done names partition {i}, but the plan has {partitions:,}")
        if entry["rows"] != min(size, rows - i * size):
            raise ParameterError(f"{what}: done.{i}.rows = {entry['rows']:,} is not partition {i}'s row count")
    return manifest


def dataset_parts(path: Path) -> list[Path]:
    """The partition files of the complete dataset folder ``path``, in grid order, each checked
    before any row is read: a regular file, its footer's rows those of the plan, its schema
    (column names, order, types, units) and run description the first partition's and the
    manifest's.  An incomplete dataset is refused, saying how to finish it."""
    manifest = read_manifest(path)
    plan = manifest["plan"]
    n, size, rows = plan["partitions"], plan["partition_rows"], plan["rows"]
    done = len(manifest["done"])  # validated: only partition numbers below n
    if done < n:
        raise ParameterError(
            f"{path}: incomplete dataset, {done} of {n} partitions done; "
            "finish it by running its grid command again with --resume"
        )
    parts = [path / PART_NAME.format(i) for i in range(n)]
    first: pa.Schema | None = None
    for i, part in enumerate(parts):
        if not untrusted.is_regular(part, follow=False):
            what = "missing" if not os.path.lexists(part) else "not a regular file (a link, a FIFO, a folder)"
            raise ParameterError(f"{path}: damaged qcar-fast dataset: partition {part.name} is {what}")
        with _parquet_file(part) as f:
            schema, footer = f.schema_arrow, _footer_rows(part, f)
        if footer != min(size, rows - i * size):
            raise ParameterError(
                f"{path}: damaged qcar-fast dataset: partition {part.name} has {footer:,} rows, its plan "
                f"{min(size, rows - i * size):,}"
            )
        if first is None:
            _check_partition_schema(path, part, schema, manifest["run"])
            first = schema
        elif not schema.equals(first, check_metadata=True):
            raise ParameterError(
                f"{path}: damaged qcar-fast dataset: partition {part.name} has other columns, types, units or "
                f"metadata than {parts[0].name}; {_schema_difference(first, schema)}"
            )
    return parts


def _check_partition_schema(path: Path, part: Path, schema: pa.Schema, run: Mapping[str, Any]) -> None:
    """The first partition: the manifest's run description, its axis columns first in grid order
    (float64), every other column float64 or the bool flag, the units of the run's columns."""
    where = f"{path}: damaged qcar-fast dataset: partition {part.name}"
    stored = (schema.metadata or {}).get(METADATA_KEY)
    if stored is None or untrusted.load_json(stored, where) != run:
        raise ParameterError(f"{where} holds another run description than the manifest")
    order = list(axis_order(run))
    if sorted(schema.names[: len(order)]) != sorted(order):
        raise ParameterError(f"{where}: its first columns are not the axes {', '.join(order)}")
    units = run.get("columns", {})
    for f in schema:
        if f.type not in (pa.float64(), pa.bool_()) or (f.name in order and f.type != pa.float64()):
            raise ParameterError(f"{where}: column {f.name} is {f.type}, not float64")
        unit = (f.metadata or {}).get(b"unit", b"").decode("utf-8", "replace")
        if f.name in units and units[f.name].get("unit", unit) != unit:
            raise ParameterError(f"{where}: column {f.name}'s unit {unit!r} is not the manifest's")


def _schema_difference(a: pa.Schema, b: pa.Schema) -> str:
    """The first difference of two schemas, in words."""
    if a.names != b.names:
        return f"its columns are {', '.join(b.names[:8])}{' ...' if len(b.names) > 8 else ''}"
    for fa, fb in zip(a, b, strict=True):
        if fa.type != fb.type:
            return f"column {fb.name} is {fb.type}, not {fa.type}"
        if fa.metadata != fb.metadata:
            return f"column {fb.name}'s unit or description differs"
    return "its run description differs"


def axis_order(run: Mapping[str, Any]) -> tuple[str, ...]:
    """The axis columns of a grid file, in grid order (the last varies fastest); ``read_run``
    has checked that the run names them."""
    return tuple(run["axis_order"])


def _check_axes(path: Path, run: Mapping[str, Any]) -> None:
    """The run description's axes: each axis of its order a known parameter with a non-empty
    list of finite numbers."""
    where = f"{path}: damaged qcar-fast file: its metadata"
    axes = run.get("axes")
    if not isinstance(axes, dict):
        raise ParameterError(f"{where} has no 'axes' object")
    order = run.get("axis_order")
    if order is None:
        raise ParameterError(f"{where} has no 'axis_order' list")
    if not isinstance(order, list) or not all(isinstance(n, str) and n in PARAMETERS for n in order):
        raise ParameterError(f"{where} has an 'axis_order' that is not a list of parameter names")
    for name in order:
        values = axes.get(name)
        if not isinstance(values, list) or not values:
            raise ParameterError(f"{where} has no list of values for axis {name!r}")
        for v in values:
            number = isinstance(v, (int, float)) and not isinstance(v, bool)
            if not number or not -_FLOAT_MAX <= v <= _FLOAT_MAX:  # refuses NaN and infinities too
                raise ParameterError(f"{where} has a value of axis {name!r} that is not a finite number")


_FLOAT_MAX = 1.7976931348623157e308  # the largest finite float64
