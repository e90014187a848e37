"""Sweeps: a grid cut into chunks, each chunk's metrics computed in this process (the kernels use
every core), the rows streamed to Parquet, and the run description stored with them.

Memory stays bounded however large the grid is: a chunk is computed, handed to the writer and
dropped.  Beyond one process a grid is a dataset (``dataset.py``), whose partitions a
``dataset.PartitionRunner`` computes: this process, or a Dask cluster (``dask_backend.py``).
This module computes no metric itself (``engine.py``) and formats nothing for people.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from qcar_fast import engine, store
from qcar_fast._version import __version__
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import SETTLING_BAND, G, ParameterError

CHUNK_ROWS = 1 << 16  # combinations per chunk and Parquet row group (a multiple of BLOCK)
GRID_TABLE_MAX_ROWS = 20_000_000  # grid_table holds everything in memory; write_grid streams
# combination-steps per kernel call and thread: about 0.2-0.7 s at this project's 6e7-2e8 a thread (fewer calls:
# no cost measurable), the most an interrupted worker runs on; the main thread answers a signal at once
SUB_CHUNK_STEPS = 40_000_000
SIGNAL_POLL_S = 0.05  # [s] how often the main thread wakes while a kernel call runs in its worker
CANCEL_WAIT_S = 0.25  # [s] how long an interrupted sweep waits for its worker's call to end
CALIBRATION_STEPS = 4_000_000  # combination-steps a thread runs to measure this machine's rate (~50 ms)
LONG_RUN_S = 60.0  # [s] runs estimated to take longer are announced before they start
# [combination-steps/s a thread] faster than any machine measured (6e7-2e8): below LONG_RUN_S at
# this rate a run is not timed at all, so ordinary runs pay nothing for the estimate
FASTEST_RATE = 5e8

ProgressFn = Callable[[int], None]  # called with the number of rows finished


class OutputError(OSError):
    """Writing a result failed for a reason outside the input (disk full, folder gone); the
    message names the file.  Nothing was published."""


def check(spec: GridSpec, solver: SolverConfig, chunk_rows: int = CHUNK_ROWS) -> int:
    """Check the solver and physics against the whole grid before any work; return N steps."""
    if chunk_rows < 1:
        raise ParameterError(f"chunk_rows = {chunk_rows}: must be >= 1")
    lo, hi = spec.bounds()
    return engine.check(solver, spec.physics, lo, hi, spec.roads)


def chunk_table(spec: GridSpec, solver: SolverConfig, start: int, stop: int, schema: pa.Schema) -> pa.Table:
    """Rows ``start <= i < stop`` of the grid: parameters and metrics, as a table of ``schema``.

    In the main thread the kernel runs in a worker thread, in calls of about ``SUB_CHUNK_STEPS``
    combination-steps a thread, while the main thread waits interruptibly: a signal is answered
    within ``SIGNAL_POLL_S`` however long the chunk, and the worker stops at its next call (the
    results do not depend on how rows are cut into calls)."""
    params = spec.columns(start, stop)
    if threading.current_thread() is threading.main_thread():
        metrics = _interruptible_metrics(params, solver, spec.physics)
    else:  # a Dask task or a caller's thread: no signal arrives here
        metrics = engine.compute_metrics(params, solver, spec.physics)
    return store.table({**params, **metrics}, schema)


def sub_chunk_rows(n_steps: int, threads: int) -> int:
    """Rows per kernel call: about ``SUB_CHUNK_STEPS`` combination-steps a thread, whole blocks,
    at least one block a thread."""
    from qcar_fast.kernels.cpu import BLOCK

    rows = SUB_CHUNK_STEPS * threads // max(n_steps, 1)
    return max(BLOCK * threads, rows // BLOCK * BLOCK)


def _interruptible_metrics(
    params: Mapping[str, np.ndarray], solver: SolverConfig, physics: engine.Physics
) -> dict[str, np.ndarray]:
    """``engine.compute_metrics`` of ``params`` in sub-chunks run by a worker thread; a
    KeyboardInterrupt (Ctrl-C, or ``_entry``'s SIGTERM/SIGHUP) reaches the waiting main thread
    at once, tells the worker to stop after its current call and waits ``CANCEL_WAIT_S`` for it."""
    import numba

    n = len(params["ms"])
    threads = numba.get_num_threads()  # numba's thread count is per calling thread: hand it on
    step = sub_chunk_rows(solver.n_steps, threads)
    parts: list[dict[str, np.ndarray]] = []
    failed: list[BaseException] = []
    cancel = threading.Event()
    done = threading.Event()

    def work() -> None:
        try:
            numba.set_num_threads(threads)
            for a in range(0, n, step):
                if cancel.is_set():
                    return
                sub = {name: col[a : a + step] for name, col in params.items()}
                parts.append(engine.compute_metrics(sub, solver, physics))
        except BaseException as err:  # handed to the main thread
            failed.append(err)
        finally:
            done.set()

    worker = threading.Thread(target=work, name=KERNEL_THREAD, daemon=True)
    worker.start()
    try:
        while not done.wait(SIGNAL_POLL_S):
            pass
    except BaseException:
        cancel.set()
        done.wait(CANCEL_WAIT_S)
        raise
    if failed:
        raise failed[0]
    if len(parts) == 1:
        return parts[0]
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}


KERNEL_THREAD = "qcar-fast-kernel"  # the name of ``_interruptible_metrics``'s worker threads


def kernel_busy() -> bool:
    """Some interrupted sweep's worker is still inside a kernel call (it ends at the call's end;
    the console script then exits without waiting for it, its temporary files already removed)."""
    return any(t.name == KERNEL_THREAD and t.is_alive() for t in threading.enumerate())


def may_take_longer(rows: int, solver: SolverConfig, seconds: float, threads: int | None = None) -> bool:
    """Whether ``rows`` could take longer than ``seconds`` even at ``FASTEST_RATE``: only then is
    the run worth timing (``estimate_seconds``)."""
    import numba

    threads = min(max(threads or numba.config.NUMBA_NUM_THREADS, 1), numba.config.NUMBA_NUM_THREADS)
    return rows * solver.n_steps > seconds * FASTEST_RATE * threads


def estimate_seconds(
    spec: GridSpec, solver: SolverConfig, threads: int | None = None, rows: int | None = None
) -> float:
    """Seconds ``rows`` (default: the whole grid) of ``spec`` are expected to take on this
    machine with ``threads`` numba threads (default: all): the kernel is compiled or loaded,
    then timed on the grid's first rows (``CALIBRATION_STEPS`` combination-steps a thread)."""
    import numba

    from qcar_fast.kernels.cpu import BLOCK

    check(spec, solver)
    threads = min(max(threads or numba.config.NUMBA_NUM_THREADS, 1), numba.config.NUMBA_NUM_THREADS)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(threads)
        warm_up(spec, solver)
        budget = CALIBRATION_STEPS * threads
        steps = max(1, min(solver.n_steps, budget // (BLOCK * threads)))
        n = min(spec.size, max(BLOCK * threads, budget // steps // BLOCK * BLOCK))
        short = SolverConfig(dt=solver.dt, t_end=steps * solver.dt, method=solver.method, metrics=solver.metrics)
        first = spec.columns(0, n)
        t0 = time.perf_counter()
        engine.compute_metrics(first, short, spec.physics)
        elapsed = max(time.perf_counter() - t0, 1e-6)
    finally:
        numba.set_num_threads(before)
    rate = -(-n // BLOCK) * BLOCK * steps / elapsed  # combination-steps/s, padded blocks included
    return (spec.size if rows is None else rows) * solver.n_steps / rate


def duration_words(seconds: float) -> str:
    """``seconds`` as a person reads a duration: 45 s, 3.5 minutes, 2.1 hours, 4 days, 3.2 years."""
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("hours", 3600), ("minutes", 60)):
        if seconds >= 2 * size or (unit == "minutes" and seconds >= size):
            return f"{seconds / size:.2g} {unit}" if seconds / size < 100 else f"{seconds / size:,.0f} {unit}"
    return f"{seconds:.0f} s"


def chunk_bounds(size: int, chunk_rows: int = CHUNK_ROWS) -> list[tuple[int, int]]:
    """[start, stop) of every chunk of a grid of ``size`` rows, in order."""
    return [(start, min(start + chunk_rows, size)) for start in range(0, size, chunk_rows)]


def iter_tables(
    spec: GridSpec,
    solver: SolverConfig,
    schema: pa.Schema,
    chunk_rows: int = CHUNK_ROWS,
) -> Iterator[pa.Table]:
    """Tables of at most ``chunk_rows`` combinations each, in grid order, computed one after
    another in this process."""
    check(spec, solver, chunk_rows)
    for start, stop in chunk_bounds(spec.size, chunk_rows):
        yield chunk_table(spec, solver, start, stop, schema)


def run_description(
    spec: GridSpec, solver: SolverConfig, command: str | None, study: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """What a file's metadata records about the run that made it (no timestamps, so the same
    command gives the same file); ``study`` (``study.Study.record``: the settings as TOML, for
    ``grid --from-file``) under the key ``study`` when given."""
    physics = spec.physics
    m = engine.method(solver.method).resolve(physics, solver.weighted)  # the method that runs (auto chooses)
    run = {
        "format_version": store.FORMAT_VERSION,
        "package": "qcar-fast",
        "version": __version__,
        "solver": {
            "method": m.name,
            **({"method_requested": solver.method} if solver.method != m.name else {}),
            "dt_s": solver.dt,
            "t_end_s": solver.t_end,
            "n_steps": solver.n_steps,
            "precision": np.dtype(m.dtype).name,
            "method_description": m.description,
            "samples": "t_k = k*dt, k = 1..n_steps",
        },
        "road": {"kind": physics.road, **{k: v for k, v in physics.describe().items() if k.startswith("road_")}},
        "laws": physics.law_words(),
        "model": "2-DOF quarter car, laws.py: "
        + ("tire leaves the ground (contact)" if physics.tire == "contact" else "tire always in contact (linear)"),
        "gravity_m_s2": G,
        "settling_band": SETTLING_BAND,
        "axes": spec.describe(),
        "axis_order": list(spec.names),  # the JSON is stored with sorted keys: the grid's order is this
        # every column's unit and description, also here where DuckDB and polars can read them
        # (pandas and polars drop Arrow field metadata; DuckDB cannot see it)
        "columns": store.column_units(spec.columns_order, solver.metrics),
        "metrics": list(solver.metrics),
        "grid_order": "row-major over " + ", ".join(spec.names) + " (last fastest)",
        "command": command,
    }
    if study is not None:
        run["study"] = dict(study)
    return run


def grid_table(
    spec: GridSpec,
    solver: SolverConfig | None = None,
    chunk_rows: int = CHUNK_ROWS,
    command: str | None = None,
) -> pa.Table:
    """The whole grid as one in-memory pyarrow Table (use ``write_grid`` for large grids)."""
    solver = solver or SolverConfig()
    if spec.size > GRID_TABLE_MAX_ROWS:
        raise ParameterError(f"{spec.size:,} rows is too many to hold in memory; use write_grid to stream them")
    schema = store.schema(spec.columns_order, run_description(spec, solver, command), solver.metrics)
    return pa.concat_tables(iter_tables(spec, solver, schema, chunk_rows))


@dataclass
class GridSummary:
    """What a finished ``write_grid`` reports."""

    path: Path
    rows: int
    n_steps: int
    wall_s: float
    compile_s: float
    lifts_off: int
    file_bytes: int
    threads: int
    method: str = "rk4"
    tire: str = "linear"

    @property
    def rows_per_s(self) -> float:
        return self.rows / self.wall_s if self.wall_s > 0 else math.inf

    @property
    def steps_per_s(self) -> float:
        return self.rows_per_s * self.n_steps


def warm_up(spec: GridSpec, solver: SolverConfig) -> float:
    """Compile (or load from cache) the kernel the sweep uses, on one step of its first row;
    return seconds taken."""
    t0 = time.perf_counter()
    first = spec.columns(0, 1)
    warm = SolverConfig(dt=solver.dt, t_end=solver.dt, method=solver.method, metrics=solver.metrics)  # the same kernel
    engine.compute_metrics(first, warm, spec.physics)
    return time.perf_counter() - t0


def set_threads(threads: int | None) -> int:
    """Use ``threads`` numba threads (all available when None); return the number in use."""
    import numba

    available = numba.config.NUMBA_NUM_THREADS
    if threads is None:
        threads = available
    if not 1 <= threads <= available:
        raise ParameterError(f"threads = {threads}: must be between 1 and {available} on this machine")
    numba.set_num_threads(threads)
    return threads


def write_grid(
    spec: GridSpec,
    path: str | Path,
    solver: SolverConfig | None = None,
    *,
    force: bool = False,
    threads: int | None = None,
    chunk_rows: int = CHUNK_ROWS,
    command: str | None = None,
    progress: ProgressFn | None = None,
    compression: str = "snappy",
    study: Mapping[str, Any] | None = None,
    starting: ProgressFn | None = None,
) -> GridSummary:
    """Sweep ``spec`` and stream the rows to the Parquet file ``path``.

    Each chunk becomes a row group as soon as it is computed; the next chunk is computed while
    a background thread encodes the last (the kernel releases the GIL).  The file appears at
    ``path`` only once complete.

    Parameters
    ----------
    progress : callable, optional
        Called with the number of rows finished after each chunk.
    study : mapping, optional
        The study to store in the metadata (``run_description``).
    starting : callable, optional
        Called with the number of rows to compute once every check has passed, before any work
        (the CLI's estimate of a long run).
    """
    solver = solver or SolverConfig()
    path = Path(path)
    check(spec, solver, chunk_rows)
    store.check_output(path, force, spec.size, store.bytes_per_row(spec.names, solver.metrics))
    import numba

    threads_before = numba.get_num_threads()
    threads = set_threads(threads)
    try:
        if starting is not None:
            starting(spec.size)
        return _write_grid(spec, path, solver, threads, chunk_rows, command, progress, compression, force, study)
    except OSError as err:  # disk full, folder removed, ...: name the file; nothing was published
        raise OutputError(f"writing {path} failed: {err.strerror or err}; no file was written") from None
    finally:
        numba.set_num_threads(threads_before)


def _write_grid(
    spec: GridSpec,
    path: Path,
    solver: SolverConfig,
    threads: int,
    chunk_rows: int,
    command: str | None,
    progress: ProgressFn | None,
    compression: str,
    force: bool,
    study: Mapping[str, Any] | None = None,
) -> GridSummary:
    schema = store.schema(spec.columns_order, run_description(spec, solver, command, study), solver.metrics)
    t0 = time.perf_counter()
    compile_s = warm_up(spec, solver)
    lifts_off = 0

    def counted(tables: Iterable[pa.Table]) -> Iterator[pa.Table]:
        nonlocal lifts_off
        for table in tables:
            lifts_off += int(pc.sum(table["lifts_off"]).as_py() or 0)
            yield table

    tables = iter_tables(spec, solver, schema, chunk_rows)
    store.stream_tables(path, schema, counted(tables), compression, force, progress)
    wall = time.perf_counter() - t0
    return GridSummary(
        path=path,
        rows=spec.size,
        n_steps=solver.n_steps,
        wall_s=wall,
        compile_s=compile_s,
        lifts_off=lifts_off,
        file_bytes=path.stat().st_size,
        threads=threads,
        method=engine.method(solver.method).resolve(spec.physics, solver.weighted).name,
        tire=spec.physics.tire,
    )
