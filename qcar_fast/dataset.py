"""Partitioned datasets: a grid written as a folder of Parquet files, one per partition of a
fixed plan, with a manifest saying which partitions are done, so that a sweep can be resumed
after any interruption and its partitions computed by other processes (a Dask cluster).

A partition is a contiguous block of grid rows, ``[i * partition_rows, (i + 1) * partition_rows)``
cut to the grid's size, written as ``store.PART_NAME`` (``part-000012.parquet``) through
``store.parquet_writer`` (temporary name, exclusive publish), one row group per chunk.  Its
bytes depend only on the run description, the plan and the engine, never on which process
computed it or how often: a retried or resumed partition is the same file.  The manifest
(``store.MANIFEST_NAME``) is replaced atomically after each published partition, never before,
so it never names a partition that is not there.

This module plans, writes and verifies datasets; reading them is ``store``'s (``dataset_parts``),
computing rows is ``engine``'s (through ``sweep.chunk_table``), and the Dask backend lives in
``dask_backend.py``.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from qcar_fast import remote, resources, store, sweep, untrusted
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import ParameterError

PARTITION_ROWS = 1 << 20  # grid rows per partition file by default (16 chunks of sweep.CHUNK_ROWS)


@dataclass(frozen=True)
class Plan:
    """How a grid of ``rows`` rows is cut: partitions of ``partition_rows`` rows (the last one
    shorter), each written as row groups of ``chunk_rows`` rows with ``compression``."""

    rows: int
    partition_rows: int = PARTITION_ROWS
    chunk_rows: int = sweep.CHUNK_ROWS
    compression: str = "snappy"

    def __post_init__(self) -> None:
        if self.chunk_rows < 1 or self.partition_rows < self.chunk_rows or self.partition_rows % self.chunk_rows:
            raise ParameterError(
                f"partition_rows = {self.partition_rows}: must be a positive multiple of chunk_rows = {self.chunk_rows}"
            )

    @property
    def partitions(self) -> int:
        return -(-self.rows // self.partition_rows)

    def bounds(self, index: int) -> tuple[int, int]:
        """[start, stop) grid rows of partition ``index``."""
        start = index * self.partition_rows
        return start, min(start + self.partition_rows, self.rows)

    def chunks(self, index: int) -> list[tuple[int, int]]:
        """[start, stop) grid rows of each chunk (row group) of partition ``index``."""
        start, stop = self.bounds(index)
        return [(a, min(a + self.chunk_rows, stop)) for a in range(start, stop, self.chunk_rows)]

    def describe(self) -> dict[str, Any]:
        return {
            "rows": self.rows,
            "partition_rows": self.partition_rows,
            "chunk_rows": self.chunk_rows,
            "compression": self.compression,
            "partitions": self.partitions,
            "file_names": store.PART_NAME.replace("{:06d}", "{index:06d}"),
        }


@dataclass(frozen=True)
class Job:
    """Everything a process needs to compute partitions of one dataset (picklable)."""

    spec: GridSpec
    solver: SolverConfig
    folder: Path | remote.Folder  # a local (or shared) folder, or one at an fsspec URL
    plan: Plan
    run: dict[str, Any]  # the run description every partition's metadata holds

    def schema(self) -> pa.Schema:
        return store.schema(self.spec.columns_order, self.run, self.solver.metrics)

    def part_path(self, index: int) -> Path:
        """The local path of partition ``index`` (local folders only; see ``part_name``)."""
        assert isinstance(self.folder, Path)
        return self.folder / store.PART_NAME.format(index)

    @staticmethod
    def part_name(index: int) -> str:
        return store.PART_NAME.format(index)


@dataclass(frozen=True)
class PartResult:
    """A published partition: its index, rows, lift-off count and file size [bytes]; ``found``
    when the file was there already (published by an earlier attempt) and was kept."""

    index: int
    rows: int
    lifts_off: int
    file_bytes: int
    found: bool = False


@dataclass
class DatasetSummary(sweep.GridSummary):
    """``GridSummary`` of a dataset: ``path`` is the folder, ``file_bytes`` all partitions."""

    partitions: int = 0
    computed: int = 0  # partitions computed by this run (the others were there before, verified)
    backend: str = "local"
    computed_rows: int | None = None  # rows of those partitions (None: all of them)

    @property
    def rows_per_s(self) -> float:
        """Rows computed by this run per second (a resumed run's verified rows not counted)."""
        rows = self.rows if self.computed_rows is None else self.computed_rows
        return rows / self.wall_s if self.wall_s > 0 else float("inf")


class PartitionRunner(Protocol):
    """Computes partitions of a dataset and publishes each file; yields them as they finish
    (any order).  ``name`` says where, for the summary ("local", "dask tcp://...")."""

    name: str

    def run(self, job: Job, indices: list[int], progress: Callable[[int], None] | None) -> Iterator[PartResult]: ...


def is_dataset_target(out: str | os.PathLike[str]) -> bool:
    """Whether ``--out`` names a dataset: a trailing slash, an existing folder, or a URL
    (``s3://bucket/sweep/``: a remote output is always a dataset)."""
    text = os.fspath(out)
    return remote.is_url(text) or text.endswith(("/", os.sep)) or Path(text).is_dir()


def _folder(out: str | os.PathLike[str] | remote.Folder) -> Path | remote.Folder:
    if isinstance(out, remote.Folder):
        return out
    return remote.Folder(out) if remote.is_url(out) else Path(out)


def verify_part(path: Path, rows: int, run_json: bytes) -> PartResult | None:
    """The partition file at ``path`` if it is complete and ours: footer readable, ``rows``
    rows, this run's description in its metadata; None otherwise.  Anything but a regular file
    there (a FIFO would block the open) is refused with one line: it is not this tool's to replace."""
    if not untrusted.is_regular(path, follow=False):
        raise ParameterError(f"{path}: is not a regular file; a dataset's partition must be one (remove it)")
    try:
        return _verified(pq.ParquetFile(path), rows, run_json, lambda: path.stat().st_size)
    except (OSError, pa.ArrowException, KeyError):
        return None


def _verified(f: pq.ParquetFile, rows: int, run_json: bytes, size: Callable[[], int]) -> PartResult | None:
    if f.metadata.num_rows != rows or (f.schema_arrow.metadata or {}).get(store.METADATA_KEY) != run_json:
        return None
    lifts = sum(int(pc.sum(b.column(0)).as_py() or 0) for b in f.iter_batches(columns=["lifts_off"]))
    return PartResult(-1, rows, lifts, size())


def verify_job_part(job: Job, index: int, run_json: bytes) -> PartResult | None:
    """``verify_part`` for partition ``index`` of ``job``'s folder, local or remote; None when
    it is missing, incomplete or not this run's."""
    start, stop = job.plan.bounds(index)
    if isinstance(job.folder, Path):
        path = job.part_path(index)
        return verify_part(path, stop - start, run_json) if os.path.lexists(path) else None
    name = job.part_name(index)
    try:
        if not job.folder.exists(name):
            return None
        with job.folder.open(name) as handle:
            size = job.folder.size(name)
            return _verified(pq.ParquetFile(handle), stop - start, run_json, lambda: size)
    except (OSError, pa.ArrowException, KeyError):
        return None


def compute_partition(job: Job, index: int, progress: Callable[[int], None] | None = None) -> PartResult:
    """Compute partition ``index`` and publish its file; idempotent: a file already there that
    ``verify_part`` accepts is kept (the same bytes), one that it refuses is replaced.

    The next chunk is computed while a background thread encodes the last (the kernel releases
    the GIL); ``progress`` is called with the rows of each chunk finished.
    """
    start, stop = job.plan.bounds(index)
    schema = job.schema()
    run_json = schema.metadata[store.METADATA_KEY]
    found = verify_job_part(job, index, run_json)
    if found is not None:
        if progress is not None:
            progress(stop - start)
        return PartResult(index, found.rows, found.lifts_off, found.file_bytes, found=True)
    lifts = 0
    pending: Future[None] | None = None
    tables = (sweep.chunk_table(job.spec, job.solver, a, b, schema) for a, b in job.plan.chunks(index))
    if isinstance(job.folder, Path):
        path = job.part_path(index)
        writer = store.parquet_writer(path, schema, job.plan.compression, path.exists())
    else:
        writer = job.folder.parquet_writer(job.part_name(index), schema, job.plan.compression)
    try:
        with writer as append:
            with ThreadPoolExecutor(1) as pool:
                for table in tables:
                    lifts += int(pc.sum(table["lifts_off"]).as_py() or 0)
                    if pending is not None:
                        pending.result()  # at most one chunk waits to be written
                    pending = pool.submit(append, table)
                    if progress is not None:
                        progress(table.num_rows)
                if pending is not None:
                    pending.result()
    except ParameterError:  # another attempt of this task published meanwhile: keep its file if good
        found = verify_job_part(job, index, run_json)
        if found is None:
            raise
    size = (
        job.part_path(index).stat().st_size if isinstance(job.folder, Path) else job.folder.size(job.part_name(index))
    )
    return PartResult(index, stop - start, lifts, size)


class LocalPartitions:
    """Partitions one after another in this process; each kernel call uses numba's threads."""

    name = "local"

    def run(self, job: Job, indices: list[int], progress: Callable[[int], None] | None) -> Iterator[PartResult]:
        for index in indices:
            yield compute_partition(job, index, progress)


def first_difference(have: Any, want: Any, where: str = "") -> str | None:
    """The first key path (``solver.dt_s``) at which two JSON values differ, with both values;
    None when equal."""
    if isinstance(have, Mapping) and isinstance(want, Mapping):
        for key in sorted(set(have) | set(want)):
            if key not in have or key not in want:
                side = "this command" if key not in have else "the dataset"
                return f"{where}{key} is missing from {side}"
            found = first_difference(have[key], want[key], f"{where}{key}.")
            if found is not None:
                return found
        return None
    if have != want:
        return f"{where.rstrip('.') or 'value'} is {_short(have)} in the dataset, {_short(want)} in this command"
    return None


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _write_manifest(folder: Path | remote.Folder, manifest: dict[str, Any]) -> None:
    if isinstance(folder, remote.Folder):
        folder.write_manifest(manifest)
        return
    with store.atomic_path(store.manifest_path(folder), force=True) as tmp:
        tmp.write_text(json.dumps(manifest, sort_keys=True, indent=1) + "\n", encoding="utf-8")


def _remove_stale_temps(folder: Path) -> None:
    """Temporary files of killed runs in ``folder``: exactly the names ``store.dataset_temp_pid``
    recognises (a partition's or the manifest's), whose writer is no longer running; nothing else
    (the same rule as ``remote.Folder.remove_temps``)."""
    for entry in folder.iterdir():
        pid = store.dataset_temp_pid(entry.name)
        if pid is None or pid == os.getpid() or store.pid_alive(pid) or entry.is_dir():
            continue
        entry.unlink(missing_ok=True)


def _continued(folder: object, manifest: dict[str, Any], run: dict[str, Any], plan: Plan, resume: bool) -> None:
    """Refuse to continue ``manifest`` without ``resume``, or when it is not this command's grid."""
    done = len(manifest["done"])
    if not resume:
        raise ParameterError(
            f"{folder} is a qcar-fast dataset already ({done} of {manifest['plan']['partitions']} partitions "
            "done); pass --resume to continue it, or choose another folder"
        )
    mine, theirs = _comparable(run), _comparable(manifest["run"])
    diff = first_difference(theirs, mine, "") or first_difference(manifest["plan"], plan.describe(), "plan.")
    if diff is not None:
        raise ParameterError(f"{folder}: --resume refused, the dataset is not this command's grid: {diff}")


def _open_remote(folder: remote.Folder, run: dict[str, Any], plan: Plan, resume: bool) -> dict[str, Any]:
    """``_open`` for a folder at a URL; any failure of the store (no such bucket, no
    credentials, no permission, a bad path) is one line naming the URL."""
    try:
        return _open_remote_checked(folder, run, plan, resume)
    except ParameterError:
        raise
    except Exception as err:  # noqa: BLE001 - fsspec backends raise their own kinds (botocore, gcsfs, ...)
        text = str(err).splitlines()[0] if str(err) else ""
        raise ParameterError(
            f"--out {folder}: cannot use it as a dataset folder: {type(err).__name__}: {text}"
        ) from None


def _open_remote_checked(folder: remote.Folder, run: dict[str, Any], plan: Plan, resume: bool) -> dict[str, Any]:
    manifest = folder.read_manifest()
    if manifest is not None:
        _continued(folder, manifest, run, plan, resume)
        folder.remove_temps()
        return manifest
    if store.foreign_names(folder.names()):
        raise ParameterError(
            f"{folder} exists and is not a qcar-fast dataset (no {store.MANIFEST_NAME}); give a new or empty folder"
        )
    folder.remove_temps()
    folder.make()
    manifest = {"format": store.DATASET_FORMAT, "run": run, "plan": plan.describe(), "done": {}}
    folder.write_manifest(manifest)
    return manifest


def _absent(folder: Path | remote.Folder) -> str | None:
    """What ``_open`` will create in ``folder``: "folder" (it does not exist), "manifest" (an
    empty folder), or None (a dataset is there already: nothing new)."""
    if isinstance(folder, remote.Folder):
        try:
            names = folder.names()
        except Exception:  # noqa: BLE001 - _open reports what is wrong with the URL
            return None
        return None if store.MANIFEST_NAME in names else "manifest"
    if not folder.exists():
        return "folder"
    return None if store.manifest_path(folder).exists() else "manifest"


def _discard(folder: Path | remote.Folder, created: str) -> None:
    """Undo ``_open``'s creation of a dataset no partition was written to."""
    if isinstance(folder, remote.Folder):
        folder.fs.rm(folder.path(store.MANIFEST_NAME))
        return
    store.manifest_path(folder).unlink(missing_ok=True)
    if created == "folder":
        try:
            folder.rmdir()  # only if empty: never anything the user put there meanwhile
        except OSError:
            pass


def _open(folder: Path | remote.Folder, run: dict[str, Any], plan: Plan, resume: bool) -> dict[str, Any]:
    """The manifest to continue: a new one in a new or empty folder, the folder's own with
    ``resume`` (its description and plan checked against this command's); anything else is
    refused with one line, and nothing in the folder is touched."""
    if isinstance(folder, remote.Folder):
        return _open_remote(folder, run, plan, resume)
    if folder.exists() and not folder.is_dir():
        raise ParameterError(f"{folder} is a file; a dataset (--out ending in /) needs a folder")
    if folder.is_dir() and store.manifest_path(folder).exists():
        manifest = store.read_manifest(folder)
        _continued(folder, manifest, run, plan, resume)
        _remove_stale_temps(folder)
        return manifest
    if folder.is_dir():
        store.remove_stale_temps(folder / store.MANIFEST_NAME)  # a run killed while writing its first manifest
        if store.foreign_names(e.name for e in folder.iterdir()):
            raise ParameterError(
                f"{folder} exists and is not a qcar-fast dataset (no {store.MANIFEST_NAME}); give a new or empty folder"
            )
    elif not folder.parent.is_dir():
        raise ParameterError(f"folder {folder.parent} does not exist")
    else:
        try:
            folder.mkdir()
        except OSError as err:
            raise ParameterError(f"cannot create {folder}: {err.strerror or err}") from None
    manifest = {"format": store.DATASET_FORMAT, "run": run, "plan": plan.describe(), "done": {}}
    _write_manifest(folder, manifest)
    return manifest


STUDY_PROVENANCE = ("config", "config_file", "from_file")  # where a study's settings came from, not what they are


def _comparable(run: Mapping[str, Any]) -> dict[str, Any]:
    """A run description without what may differ between the runs of one dataset: the
    command line and where its study's settings came from."""
    out = {k: v for k, v in run.items() if k != "command"}
    if isinstance(out.get("study"), Mapping):
        out["study"] = {k: v for k, v in out["study"].items() if k not in STUDY_PROVENANCE}
    return out


def resume_hint(folder: Path | remote.Folder) -> str:
    """What is left of an unfinished dataset and how to finish it: its published partitions and
    --resume, except in memory (``memory://``), where nothing outlives the process."""
    if isinstance(folder, remote.Folder) and folder.in_memory:
        return f"{folder} was in this process's memory: nothing of it is kept (run the command again)"
    return "the partitions done so far are kept, finish with --resume"


def _check_disk(folder: Path, rows: int, row_bytes: int) -> None:
    try:
        stat = os.statvfs(folder)
    except OSError as err:
        raise ParameterError(f"cannot write in {folder}: {err.strerror or err}") from None
    need, free = rows * row_bytes, stat.f_bavail * stat.f_frsize
    if stat.f_blocks == 0 or not os.access(folder, os.W_OK):
        raise ParameterError(f"cannot write in {folder}: not a writable folder on a real filesystem")
    if need + store.DISK_RESERVE > free:
        raise ParameterError(
            f"{rows:,} rows still to write need about {need / 1e6:,.1f} MB but {folder} has {free / 1e6:,.1f} MB "
            "free; sweep fewer points or write elsewhere"
        )


def write_dataset(
    spec: GridSpec,
    folder: str | os.PathLike[str] | remote.Folder,
    solver: SolverConfig | None = None,
    *,
    resume: bool = False,
    threads: int | None = None,
    chunk_rows: int = sweep.CHUNK_ROWS,
    partition_rows: int = PARTITION_ROWS,
    compression: str = "snappy",
    command: str | None = None,
    progress: sweep.ProgressFn | None = None,
    runner: PartitionRunner | None = None,
    study: Mapping[str, Any] | None = None,
    starting: sweep.ProgressFn | None = None,
) -> DatasetSummary:
    """Sweep ``spec`` into the dataset folder ``folder``: the partitions not yet done, each
    published as soon as it is complete, the manifest updated after each.

    Parameters
    ----------
    folder : path or URL
        A local folder (shared by the workers for Dask), or an fsspec URL (``s3://bucket/sweep/``,
        needs fsspec and the protocol's package, e.g. s3fs; see ``remote.py``).
    resume : bool
        Continue the dataset already in ``folder`` (refused, naming the first difference, if its
        run description or plan is not this call's); a new or empty folder starts afresh.
        Partitions the manifest lists are verified (``verify_part``) and recomputed if damaged;
        the files keep the first run's description (its ``command`` too), so the result is
        byte for byte that of an uninterrupted run.
    partition_rows : int
        Grid rows per partition file, a multiple of ``chunk_rows``.
    progress : callable, optional
        Called with the number of rows finished (done before included).
    runner : PartitionRunner, optional
        Who computes the partitions (default ``LocalPartitions``, this process;
        ``dask_backend.DaskPartitions`` for a Dask cluster).
    study : mapping, optional
        The study to store in the run description (``sweep.run_description``); a ``resume``
        compares its settings, not where they came from (config text, file names).
    starting : callable, optional
        Called with the number of rows still to compute once every check has passed, before
        any work (``sweep.write_grid``'s).
    """
    solver = solver or SolverConfig()
    folder = _folder(folder)
    sweep.check(spec, solver, chunk_rows)
    plan = Plan(spec.size, partition_rows, chunk_rows, compression)
    runner = runner or LocalPartitions()
    created = _absent(folder)  # made by this call: removed again if the runner fails before any partition
    manifest = _open(folder, sweep.run_description(spec, solver, command, study), plan, resume)
    job = Job(spec, solver, folder, plan, manifest["run"])
    results = _verified_parts(job, manifest)
    todo = [i for i in range(plan.partitions) if i not in results]
    rows_todo = sum(plan.bounds(i)[1] - plan.bounds(i)[0] for i in todo)
    try:
        _check_room(folder, rows_todo, store.bytes_per_row(spec.names, solver.metrics))
    except ParameterError:  # refused before any work: the same command can be rerun as it is
        if created is not None and not manifest["done"]:
            _discard(folder, created)
        raise
    wall_s, compile_s, threads = _compute_parts(
        job, runner, todo, results, manifest, created, threads, rows_todo, progress, starting
    )
    return DatasetSummary(
        path=folder,
        rows=spec.size,
        n_steps=solver.n_steps,
        wall_s=wall_s,
        compile_s=compile_s,
        lifts_off=sum(r.lifts_off for r in results.values()),
        file_bytes=sum(r.file_bytes for r in results.values()),
        threads=getattr(runner, "threads", threads),
        method=solver.method,
        tire=spec.physics.tire,
        partitions=plan.partitions,
        computed=sum(not results[i].found for i in todo),
        backend=runner.name,
        computed_rows=sum(results[i].rows for i in todo if not results[i].found),
    )


def _verified_parts(job: Job, manifest: dict[str, Any]) -> dict[int, PartResult]:
    """The partitions the manifest lists as done whose files verify (``verify_job_part``); the
    others are struck from ``manifest["done"]``, to be computed again."""
    run_json = job.schema().metadata[store.METADATA_KEY]
    results: dict[int, PartResult] = {}
    for key, entry in list(manifest["done"].items()):  # verify what the manifest says is done
        index = int(key)
        found = verify_job_part(job, index, run_json)
        if found is None or not isinstance(entry, dict) or entry.get("rows") != found.rows:
            del manifest["done"][key]
        else:
            results[index] = PartResult(index, found.rows, found.lifts_off, found.file_bytes)
    return results


def _check_room(folder: Path | remote.Folder, rows_todo: int, row_bytes: int) -> None:
    """Refuse rows still to write that the folder's disk (or, in memory, this process) cannot hold."""
    local = folder if isinstance(folder, Path) else folder.local_path()
    if local is not None:  # an object store has no free-space figure to check
        _check_disk(local, rows_todo, row_bytes)
    elif isinstance(folder, remote.Folder) and folder.in_memory:  # held by this process: bounded by its memory
        resources.check_memory(
            rows_todo * row_bytes,
            f"--out {folder}: {rows_todo:,} rows held in this process's memory",
            "sweep fewer points or write to a folder (--out DIR/)",
        )


def _compute_parts(
    job: Job,
    runner: PartitionRunner,
    todo: list[int],
    results: dict[int, PartResult],
    manifest: dict[str, Any],
    created: str | None,
    threads: int | None,
    rows_todo: int,
    progress: sweep.ProgressFn | None,
    starting: sweep.ProgressFn | None,
) -> tuple[float, float, int]:
    """Compute the partitions ``todo`` with ``runner``, each added to ``results`` and to the
    manifest (written again) as it is published.

    Returns
    -------
    wall_s, compile_s : float
        Time [s] taken, and of it compiling.
    threads : int
        numba threads used (restored afterwards).
    """
    import numba

    folder = job.folder
    threads_before = numba.get_num_threads()
    threads = sweep.set_threads(threads)
    done_rows = sum(r.rows for r in results.values())
    t0 = time.perf_counter()
    try:
        if starting is not None and rows_todo:
            starting(rows_todo)
        compile_s = sweep.warm_up(job.spec, job.solver) if isinstance(runner, LocalPartitions) and todo else 0.0
        compile_s = getattr(runner, "compile_s", compile_s)

        def advance(rows: int) -> None:
            nonlocal done_rows
            done_rows += rows
            if progress is not None:
                progress(done_rows)

        for result in runner.run(job, todo, advance):
            results[result.index] = result
            manifest["done"][str(result.index)] = {"rows": result.rows, "lifts_off": result.lifts_off}
            _write_manifest(folder, manifest)
        compile_s = getattr(runner, "compile_s", compile_s)
    except ParameterError:  # the runner refused (no scheduler answered, no workers): nothing computed
        if created is not None and not manifest["done"]:
            _discard(folder, created)
        raise
    except OSError as err:  # disk full, folder removed, ...: name the folder; published partitions stay
        raise sweep.OutputError(f"writing {folder} failed: {err.strerror or err}; " + resume_hint(folder)) from None
    finally:
        numba.set_num_threads(threads_before)
    return time.perf_counter() - t0, compile_s, threads
