"""Point sets: the engine's second input.  Any list of parameter combinations (a design, an
optimiser's population, a shuffled subset of a grid) in, one row of metrics per point out, in
the same order, computed by the same kernels as ``grid`` and ``frequency``.

A point set is a table of parameter columns (any of the road's axes, ``model.axis_names``);
a missing axis takes the value ``Setting.fixed`` gives it, else its default (the middle of the
paper's range: ``model.PAPER_MIDDLE``).  ``DOMAINS`` maps a domain name to the object that owns
its axes, checks and metric columns: ``time`` (``engine.compute_metrics``, the RK4 sweep) and
``frequency`` (``frequency.columns``, the closed forms of the linear model).  The same
parameters give bit for bit the same metrics as a grid: the kernels' lanes are independent.

Points files are untrusted input: ``read_points_file`` is the one place they are read.  This
module writes Parquet through ``store``; it parses no CLI text (``cli_design``) and knows no
sampler or optimiser (``design``, ``optimize``).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from qcar_fast import engine, store, untrusted
from qcar_fast._version import __version__
from qcar_fast.engine import Physics, SolverConfig
from qcar_fast.metrics import FREQUENCY_METRICS, METRICS, MODE_METRICS, Metric
from qcar_fast.model import (
    LAW_AXES,
    PARAMETERS,
    ROAD_AXES,
    UNFITTED_B1_DAMPER,
    VEHICLE_AXES,
    ParameterError,
    axis_names,
    default_values,
    law_refusal,
    validate_values,
)

SMALL_FREQUENCY_CALL = 256  # rows up to which the frequency kernel runs on one thread (its SWEEP_BLOCK: one task)
SMALL_TIME_CALL = 32  # rows up to which the RK4 kernel runs on one thread (one kernel BLOCK)
CHUNK_ROWS = 1 << 16  # points per engine call and Parquet row group (as sweep.CHUNK_ROWS)
MAX_POINTS = 20_000_000  # rows a points file may have (all are held in memory: 8 bytes per value)
MAX_FILE_BYTES = 1 << 30  # [bytes] largest points file read
POINT_SUFFIXES = (".parquet", ".csv")  # formats of a points file, by extension


def point_default(road: str, name: str) -> float:
    """The value an axis missing from a point set takes: its default, or the middle of its
    default range (k1 = 20000 N/m, b1 = 1400 N*s/m, mu = 40 kg: the paper's middle case)."""
    values = default_values(road, name)
    return float(sum(values) / len(values))


# --- domains: time (RK4 sweep) and frequency (closed forms) ------------------------------------


@dataclass(frozen=True)
class Setting:
    """Everything an evaluation needs besides the points' own columns.

    Parameters
    ----------
    domain : str
        A key of ``DOMAINS``.
    physics : engine.Physics
        Road kind, tire law and road extras (its ``asym``/``stop`` flags are set from the values).
    solver : engine.SolverConfig
        Time domain: step, horizon, method and metric columns (ignored in the frequency domain).
    fixed : mapping of str to float
        Values [SI] of axes the points do not have (else ``point_default``).
    """

    domain: str = "time"
    physics: Physics = field(default_factory=Physics)
    solver: SolverConfig = field(default_factory=SolverConfig)
    fixed: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.domain not in DOMAINS:
            raise ParameterError(f"unknown domain {self.domain!r}; domains: {', '.join(DOMAINS)}")
        names = self.axes
        for name, value in self.fixed.items():
            if name not in names:
                raise ParameterError(
                    f"{name} is not an axis of the {self.physics.road} road; its axes: {', '.join(names)}"
                )
            validate_values(name, np.array([value], dtype=np.float64))

    @property
    def axes(self) -> tuple[str, ...]:
        """The axes of the road and of the laws (``Physics.law_axes``: the damper's, the cubic
        stop's and the top-out's when the physics has them)."""
        return axis_names(self.physics.road, self.physics.law_axes)

    @property
    def file_order(self) -> tuple[str, ...]:
        """The parameter columns as a file shows them: vehicle, force laws, road."""
        return (*VEHICLE_AXES, *LAW_AXES, *self.physics.law_axes, *ROAD_AXES[self.physics.road])

    @property
    def definitions(self) -> dict[str, Metric]:
        return DOMAINS[self.domain].definitions(self)

    @property
    def metrics(self) -> tuple[str, ...]:
        return tuple(self.definitions)

    def columns(self, points: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Every axis column for ``points`` (float64, shape (n,)): given, fixed or default."""
        names = self.axes
        unknown = [name for name in points if name not in names]
        if unknown:
            where = f"the {self.physics.road} road" if unknown[0] in PARAMETERS else "qcar-fast"
            raise ParameterError(f"{unknown[0]} is not an axis of {where}; its axes: {', '.join(names)}")
        refused = [name for name in points if law_refusal(name, self.physics.damper_kind)]
        if refused:
            raise ParameterError(str(law_refusal(refused[0], self.physics.damper_kind)))
        n = _length(points)
        gap = "stop_gap" in points or "stop_gap" in self.fixed
        if gap and "stop_k" not in points and "stop_k" not in self.fixed:  # (a stop_k of 0 on some row: no stop there)
            raise ParameterError("stop_gap is given but stop_k is not: give the bump stop's stiffness [N/m] too")
        out = {}
        for name in names:
            if name in points:
                col = np.ascontiguousarray(points[name], dtype=np.float64)
                if n:
                    validate_values(name, col)
            elif name in UNFITTED_B1_DAMPER and self.physics.damper_kind != "passive":
                col = np.full(n, UNFITTED_B1_DAMPER[name])  # the b1-and-r damper is not fitted
            else:
                value = self.fixed.get(name, point_default(self.physics.road, name))
                col = np.full(n, float(value))
            out[name] = col
        if self.physics.damper_kind in ("skyhook", "groundhook") and n:
            bad = np.flatnonzero(out["c_min"] > out["c_max"])
            if bad.size:
                i = int(bad[0])
                raise ParameterError(
                    f"point {i}: c_min = {out['c_min'][i]:g} N*s/m exceeds c_max = {out['c_max'][i]:g} N*s/m "
                    "(a semi-active damper gives c_min <= c <= c_max)"
                )
        return out

    def compute(self, cols: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Metric columns for the full axis columns ``cols`` (``columns``), checked first."""
        return DOMAINS[self.domain].compute(self, cols)

    def describe(self) -> dict[str, Any]:
        """What a file's metadata records about this setting."""
        out: dict[str, Any] = {"domain": self.domain, **self.physics.describe(), "fixed": dict(self.fixed)}
        if self.domain == "time":
            s = self.solver
            out["solver"] = {"method": s.method, "dt_s": s.dt, "t_end_s": s.t_end, "n_steps": s.n_steps}
        return out


def _length(points: Mapping[str, np.ndarray]) -> int:
    lengths = {len(np.asarray(v)) for v in points.values()}
    if len(lengths) > 1:
        raise ParameterError(f"point columns of different lengths: {sorted(lengths)}")
    return lengths.pop() if lengths else 0


def _with_flags(physics: Physics, cols: Mapping[str, np.ndarray]) -> Physics:
    """The physics with the kernel flags the values need (as ``grid.GridSpec`` sets them), or
    that it has already: the asymmetric damper's or the stop's kernel variant gives the same
    metric to rounding, not bit for bit, at rebound_ratio 1 or stop_k 0, so a grid that swept
    them ran every row in those variants (``Physics(asym=True, stop=True)`` to match it)."""
    from dataclasses import replace

    asym = physics.asym or bool(np.any(cols["rebound_ratio"] != 1.0))
    stop = physics.stop or bool(np.max(cols["stop_k"], initial=0.0) > 0)
    return replace(physics, asym=asym, stop=stop)


@contextmanager
def _threads_for(n: int, small: int) -> Iterator[None]:
    """One numba thread for a call of at most ``small`` rows (an optimiser's population): waking
    the pool costs more than the work there, on a busy machine most of all; all threads otherwise."""
    if n > small:
        yield
        return
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _road_groups(cols: Mapping[str, np.ndarray], road_axes: tuple[str, ...]) -> np.ndarray:
    """A stable order of the rows that puts equal roads next to each other (the engine groups
    consecutive rows sharing one road into one kernel call)."""
    if not road_axes:
        return np.arange(_length(cols))
    return np.lexsort([cols[name] for name in reversed(road_axes)])


class TimeDomain:
    """The RK4 engine (``engine.compute_metrics``): every road and force law."""

    name = "time"

    @staticmethod
    def definitions(setting: Setting) -> dict[str, Metric]:
        return {name: METRICS[name] for name in setting.solver.metrics}

    @staticmethod
    def compute(setting: Setting, cols: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        n = _length(cols)
        if n == 0:
            return {name: np.empty(0, dtype=bool if name == "lifts_off" else np.float64) for name in setting.metrics}
        physics = _with_flags(setting.physics, cols)
        lo = {name: float(np.min(c)) for name, c in cols.items()}
        hi = {name: float(np.max(c)) for name, c in cols.items()}
        road_axes = ROAD_AXES[physics.road]
        order = _road_groups(cols, road_axes)
        params = {name: c[order] for name, c in cols.items()}

        def roads() -> list:
            keys = np.unique(np.stack([params[a] for a in road_axes], axis=1), axis=0)
            return [physics.make_road(dict(zip(road_axes, row, strict=True))) for row in keys]

        engine.check(setting.solver, physics, lo, hi, roads)
        with _threads_for(n, SMALL_TIME_CALL):
            out = engine.compute_metrics(params, setting.solver, physics)
        inverse = np.empty_like(order)
        inverse[order] = np.arange(n)
        return {name: col[inverse] for name, col in out.items()}


class FrequencyDomain:
    """The closed forms of the linear model (``frequency.columns``): modes and peaks, and on
    an ISO 8608 road the stationary RMS responses."""

    name = "frequency"

    @staticmethod
    def definitions(setting: Setting) -> dict[str, Metric]:
        return dict(FREQUENCY_METRICS if setting.physics.road == "iso8608" else MODE_METRICS)

    @staticmethod
    def compute(setting: Setting, cols: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        from qcar_fast import frequency

        physics = setting.physics
        if physics.tire != "linear":
            raise ParameterError(
                f"tire {physics.tire}: the frequency domain needs the linear tire (a tire that leaves the ground is "
                "not a linear system); use the time domain"
            )
        nonlinear = physics.nonlinear_law_words()
        if nonlinear is not None:
            raise ParameterError(f"{nonlinear} is not linear; use the time domain")
        if np.any(cols["rebound_ratio"] != 1.0):
            raise ParameterError("rebound_ratio != 1: an asymmetric damper is not linear; use the time domain")
        if np.any(cols["stop_k"] > 0):
            raise ParameterError("a bump stop (stop_k > 0) is not linear; use the time domain")
        if np.any((cols["b1"] == 0.0) & (cols["b2"] == 0.0)):
            raise ParameterError(
                "b1 = 0 and b2 = 0 N*s/m at some point: an undamped quarter car has no stationary response"
            )
        with _threads_for(_length(cols), SMALL_FREQUENCY_CALL):
            return frequency.columns(cols, physics.road == "iso8608")


# Evaluation domains: name -> the object owning their metrics and checks.
DOMAINS: dict[str, Any] = {d.name: d for d in (TimeDomain, FrequencyDomain)}


# --- the Python API ------------------------------------------------------------------------------


def as_columns(points: Any) -> dict[str, np.ndarray]:
    """Parameter columns of a pandas DataFrame, pyarrow Table or mapping of arrays, float64."""
    if isinstance(points, pa.Table):
        return {name: points.column(name).to_numpy().astype(np.float64) for name in points.column_names}
    if hasattr(points, "columns") and hasattr(points, "to_numpy"):  # pandas
        return {str(name): np.asarray(points[name].to_numpy(), dtype=np.float64) for name in points.columns}
    if isinstance(points, Mapping):
        return {str(k): np.atleast_1d(np.asarray(v, dtype=np.float64)) for k, v in points.items()}
    raise ParameterError(f"points: give a DataFrame, a pyarrow Table or a dict of arrays, not {type(points).__name__}")


def make_setting(
    domain: str,
    road: str | Physics,
    tire: str = "linear",
    metrics: str | tuple[str, ...] | None = "basic",
    solver: SolverConfig | None = None,
    fixed: Mapping[str, float] | None = None,
    road_class: str | None = None,
    road_seed: int = 0,
    road_file: str | None = None,
) -> Setting:
    """A ``Setting`` from the keyword arguments of ``evaluate`` (``road_class`` fixes gd0)."""
    from qcar_fast import metrics as metrics_mod
    from qcar_fast import road as road_mod

    physics = road if isinstance(road, Physics) else Physics(road, tire, road_seed=road_seed, road_class=road_class,
                                                              road_file=road_file)  # fmt: skip
    fixed = dict(fixed or {})
    if road_class is not None:
        fixed.setdefault("gd0", road_mod.iso8608_gd0(road_class))
    if solver is None:
        names = metrics if isinstance(metrics, tuple) else metrics_mod.select(metrics)
        solver = SolverConfig(metrics=names)
    return Setting(domain, physics, solver, fixed)


def evaluate_setting(setting: Setting, points: Any, command: str | None = None) -> pa.Table:
    """``points`` evaluated under ``setting``, as one table (parameters then metrics, the rows
    in the points' order), with a file's metadata."""
    cols = setting.columns(as_columns(points))
    table_schema = schema(setting, cols, command)
    return pa.concat_tables(list(iter_tables(setting, cols, table_schema)), promote_options="none")


def evaluate(
    points: Any,
    *,
    road: str | Physics = "step",
    tire: str = "linear",
    metrics: str | None = "basic",
    solver: SolverConfig | None = None,
    fixed: Mapping[str, float] | None = None,
    road_class: str | None = None,
    road_seed: int = 0,
) -> pa.Table:
    """Time-domain metrics of every point, by the RK4 engine ``grid`` uses.

    Parameters
    ----------
    points : pandas.DataFrame, pyarrow.Table or dict of array_like, shape (n,) each
        Parameter columns in SI units (any axes of ``road``; missing ones take ``fixed`` or
        their default, ``point_default``).
    road : str or engine.Physics
        Road kind (``model.ROAD_AXES``), or the whole physics.
    tire : str
        ``linear`` or ``contact``.
    metrics : str
        ``basic``, ``iso2631`` or a comma list (``metrics.select``); ignored when ``solver`` is given.
    solver : engine.SolverConfig, optional
        Step, horizon and method [default: the paper's 1 ms, 5 s, rk4].
    road_class : str, optional
        ISO 8608 class A..H: the gd0 of points without a gd0 column.

    Returns
    -------
    pyarrow.Table
        n rows in the points' order: every axis, then every metric; units in field metadata.
    """
    setting = make_setting("time", road, tire, metrics, solver, fixed, road_class, road_seed)
    return evaluate_setting(setting, points)


def evaluate_frequency(
    points: Any,
    *,
    road: str = "iso8608",
    fixed: Mapping[str, float] | None = None,
    road_class: str | None = None,
) -> pa.Table:
    """Frequency-domain metrics of every point (linear model, closed forms, as ``frequency``):
    modes and transmissibility peaks, and on the ISO 8608 road (``road_class`` or a gd0 column,
    ``speed``) the stationary RMS columns.  ``points`` as in ``evaluate``."""
    setting = make_setting("frequency", road, "linear", None, None, fixed, road_class)
    return evaluate_setting(setting, points)


# --- files ---------------------------------------------------------------------------------------


def run_description(
    setting: Setting, cols: Mapping[str, np.ndarray], command: str | None, extra: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """A points file's metadata: ``kind`` points, each axis's [min, max] (``axes``, as
    ``store.read_run`` checks them), the setting, every column's unit, and ``extra``."""
    axes = {}
    for name in setting.axes:
        col = cols[name]
        lo, hi = (float(np.min(col)), float(np.max(col))) if len(col) else (math.nan, math.nan)
        axes[name] = [lo] if lo == hi else [lo, hi]
    run: dict[str, Any] = {
        "format_version": store.FORMAT_VERSION,
        "package": "qcar-fast",
        "version": __version__,
        "kind": "points",
        "rows": int(_length(cols)),
        "axes": axes,
        "axis_order": list(setting.axes),
        "road": {"kind": setting.physics.road},
        "setting": setting.describe(),
        "laws": setting.physics.law_words(),
        "columns": store.column_units(setting.file_order, list(setting.metrics), setting.definitions),
        "metrics": list(setting.metrics),
        "command": command,
    }
    if setting.domain == "time":
        s = setting.solver
        m = engine.method(s.method).resolve(setting.physics, s.weighted)  # the method that runs (auto chooses)
        run["solver"] = {"method": m.name, "dt_s": s.dt, "t_end_s": s.t_end, "n_steps": s.n_steps,
                         "precision": np.dtype(m.dtype).name, "method_description": m.description}  # fmt: skip
        if s.method != m.name:
            run["solver"]["method_requested"] = s.method
    else:
        run["method"] = "closed form, linear model (as qcar-fast frequency)"
    run |= dict(extra or {})
    return run


def schema(
    setting: Setting, cols: Mapping[str, np.ndarray], command: str | None, extra: Mapping[str, Any] | None = None
) -> pa.Schema:
    run = run_description(setting, cols, command, extra)
    return store.schema(setting.file_order, run, list(setting.metrics), setting.definitions)


def iter_tables(
    setting: Setting, cols: Mapping[str, np.ndarray], table_schema: pa.Schema, chunk_rows: int = CHUNK_ROWS
) -> Iterator[pa.Table]:
    """Tables of at most ``chunk_rows`` points each, in the points' order."""
    n = _length(cols)
    if n == 0:
        yield store.table({**cols, **setting.compute(cols)}, table_schema)
        return
    _check_all(setting, cols)
    for start in range(0, n, chunk_rows):
        part = {name: c[start : start + chunk_rows] for name, c in cols.items()}
        yield store.table({**part, **setting.compute(part)}, table_schema)


def check_box(setting: Setting, cols: Mapping[str, np.ndarray]) -> None:
    """Refuse every point within the columns' [min, max] box if some point of it cannot run:
    the time domain's solver and physics checks over the box (``engine.check``), and the
    frequency domain's on the lowest and highest corner (its refusals are per value)."""
    if setting.domain == "time":
        _check_all(setting, cols)
        return
    lo = {name: np.array([np.min(c)]) for name, c in cols.items()}
    hi = {name: np.array([np.max(c)]) for name, c in cols.items()}
    setting.compute({name: np.concatenate([lo[name], hi[name]]) for name in cols})


def _check_all(setting: Setting, cols: Mapping[str, np.ndarray]) -> None:
    """Refuse the whole point set before any work (a chunk's check sees only its rows)."""
    if setting.domain != "time":
        return
    physics = _with_flags(setting.physics, cols)
    lo = {name: float(np.min(c)) for name, c in cols.items()}
    hi = {name: float(np.max(c)) for name, c in cols.items()}
    engine.check(setting.solver, physics, lo, hi)


@dataclass
class PointsSummary:
    """What a finished ``write_points`` reports."""

    path: Path
    rows: int
    wall_s: float
    file_bytes: int


def write_points(
    setting: Setting,
    points: Mapping[str, np.ndarray],
    path: str | Path,
    *,
    force: bool = False,
    command: str | None = None,
    extra: Mapping[str, Any] | None = None,
    progress: Callable[[int], None] | None = None,
) -> PointsSummary:
    """Evaluate ``points`` and stream the rows to the Parquet file ``path`` (published only
    when complete: ``store.stream_tables``), a row group per ``CHUNK_ROWS`` points."""
    from qcar_fast.sweep import OutputError

    path = Path(path)
    cols = setting.columns(points)
    if _length(cols):
        _check_all(setting, cols)
    store.check_output(path, force, _length(cols), 8 * (len(cols) + len(setting.metrics)))
    table_schema = schema(setting, cols, command, extra)
    t0 = time.perf_counter()
    try:
        store.stream_tables(path, table_schema, iter_tables(setting, cols, table_schema), "snappy", force, progress)
    except OSError as err:
        raise OutputError(f"writing {path} failed: {err.strerror or err}; no file was written") from None
    return PointsSummary(path, _length(cols), time.perf_counter() - t0, path.stat().st_size)


def _refuse(path: Path, message: str) -> ParameterError:
    return ParameterError(f"{path}: {message}")


def check_regular(path: Path, max_bytes: int) -> int:
    """Refuse anything but a regular file of at most ``max_bytes`` (a folder, a FIFO, a device,
    a missing file), with one line naming it; return its size."""
    return untrusted.regular_file(path, "points file", max_bytes)  # the one reader's rules


def read_text(path: str | os.PathLike[str], max_bytes: int) -> str:
    """An untrusted text file (a case study's TOML): a regular file, bounded, UTF-8."""
    return untrusted.read_text(Path(path), "study", max_bytes)


def read_points_file(
    path: str | os.PathLike[str], allowed: tuple[str, ...] = tuple(PARAMETERS)
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read an untrusted points file (.parquet or .csv): the one reader of such files.

    Requires a regular file of at most ``MAX_FILE_BYTES`` and ``MAX_POINTS`` rows; CSV must be
    UTF-8 with a header of parameter names (``k1`` or ``k1 [N/m]`` with the parameter's own
    unit); every column must be a name in ``allowed`` with finite numbers inside the
    parameter's physical range.  Anything else is one ``ParameterError`` naming the file (and
    the column).

    Returns
    -------
    columns : dict of ndarray, shape (n,)
        float64, in the file's column order.
    run : dict
        The file's qcar-fast metadata (a design's ``design`` record), or {} for a plain file.
    """
    path = Path(path)
    check_regular(path, MAX_FILE_BYTES)
    suffix = path.suffix.lower()
    if suffix not in POINT_SUFFIXES:
        raise _refuse(path, f"a points file is {' or '.join(POINT_SUFFIXES)} (by extension)")
    run: dict[str, Any] = {}
    if suffix == ".csv":
        table = _read_csv(path)
    else:
        import pyarrow.parquet as pq

        try:
            with open(path, "rb") as handle:
                f = pq.ParquetFile(handle)
                if f.metadata.num_rows > MAX_POINTS:
                    raise _refuse(path, f"{f.metadata.num_rows:,} rows; at most {MAX_POINTS:,}")
                table = f.read()
        except ParameterError:
            raise
        except Exception as err:  # noqa: BLE001 - any reader failure is a damaged file
            raise _refuse(path, f"not a readable Parquet file ({_first_line(err)})") from None
        meta = (table.schema.metadata or {}).get(store.METADATA_KEY)
        if meta is not None:
            run = untrusted.load_json(meta, f"{path}: its qcar_fast metadata")
            run = run if isinstance(run, dict) else {}
    if table.num_rows > MAX_POINTS:
        raise _refuse(path, f"{table.num_rows:,} rows; at most {MAX_POINTS:,}")
    if table.num_columns == 0:
        raise _refuse(path, "no columns")
    cols: dict[str, np.ndarray] = {}
    for name, column in zip(table.column_names, table.columns, strict=True):
        key = _column_name(path, name, allowed)
        if key in cols:
            raise _refuse(path, f"column {key!r} appears twice")
        if not (pa.types.is_floating(column.type) or pa.types.is_integer(column.type)):
            raise _refuse(path, f"column {name!r} is {column.type}, not numbers")
        if column.null_count:
            raise _refuse(path, f"column {name!r} has {column.null_count} empty values")
        values = column.to_numpy().astype(np.float64)
        try:
            if len(values):
                validate_values(key, values)
        except ParameterError as err:
            raise _refuse(path, f"column {name!r}: {err}") from None
        cols[key] = values
    return cols, run


def _column_name(path: Path, name: str, allowed: tuple[str, ...]) -> str:
    """``k1`` or ``k1 [N/m]`` (the CSV header store.csv_header writes) -> ``k1``."""
    key, unit = name.strip(), None
    if key.endswith("]") and " [" in key:
        key, unit = key[:-1].split(" [", 1)
    if key not in allowed:
        known = ", ".join(allowed)
        raise _refuse(path, f"column {name!r} is not a parameter qcar-fast can take here; parameters: {known}")
    if unit is not None and unit != PARAMETERS[key].unit:
        raise _refuse(path, f"column {name!r}: {key} is in {PARAMETERS[key].unit}, not {unit}")
    return key


def _read_csv(path: Path) -> pa.Table:
    import pyarrow.csv as pcsv

    data = path.read_bytes()
    data = data.removeprefix(b"\xef\xbb\xbf")  # a byte-order mark (spreadsheets write one)
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise _refuse(path, f"not UTF-8 text (byte {err.start})") from None
    try:
        return pcsv.read_csv(pa.py_buffer(data), convert_options=pcsv.ConvertOptions(strings_can_be_null=False))
    except (pa.ArrowInvalid, pa.ArrowTypeError) as err:
        raise _refuse(path, f"not a CSV table of numbers ({_first_line(err)})") from None


def _first_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return (text[0] if text else type(err).__name__)[:200]
