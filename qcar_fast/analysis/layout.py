"""Where a grid file's rows sit: its axes and levels, its metrics, grid-shaped arrays and slices.

A full-factorial grid file holds its rows in row-major order over the swept axes
(``GridLayout``), so its metadata and footers alone say which row holds which combination:
``grid_layout`` reads that, ``load_grid`` gives the metrics as grid-shaped arrays (one whole
column on access: for grids that fit in memory) and ``load_slice`` reads one x-y slice only.
The units, levels and metric names every other part of ``analysis`` refers to are here too.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from qcar_fast import store
from qcar_fast.metrics import FREQUENCY_METRICS, ISO2631, METRIC_NAMES, METRICS
from qcar_fast.model import PARAMETERS, ParameterError

# continuous metrics of grid files and of frequency files (the flag lifts_off is not one)
SENSITIVITY_METRICS = tuple(dict.fromkeys([*(m for m in METRIC_NAMES if m != "lifts_off"), *FREQUENCY_METRICS]))
STREAM_BATCH_ROWS = 1 << 16  # rows per batch of a streamed pass over a file (one row group of a grid file)


def unit(column: str) -> str:
    """SI unit of a column of a grid file."""
    spec = PARAMETERS.get(column) or METRICS.get(column) or FREQUENCY_METRICS.get(column)
    if spec is None:
        raise ParameterError(f"unknown column {column!r}")
    return spec.unit


def middle_level(levels: Sequence[float] | np.ndarray) -> float:
    """The one default level of a swept parameter: of its n sorted levels the ((n - 1) // 2)-th,
    the middle for odd n and the lower of the two middle ones for even n (100 levels over
    35..45 kg: 39.9495 kg).  Always a real level.  ``plot surface``, ``plot pareto``, ``plot
    carpet``, ``report`` and the explorer's sliders all start there."""
    values = np.sort(np.asarray(levels, dtype=np.float64))
    if values.size == 0:
        raise ParameterError("a parameter without levels has no middle level")
    return float(values[(values.size - 1) // 2])


def log_spaced(levels: Sequence[float] | np.ndarray) -> bool:
    """True for an axis of >= 3 positive levels spaced evenly in log, not in linear scale (a
    ``a:b:n:log`` range): figures and the explorer draw it on a log axis."""
    v = np.sort(np.asarray(levels, dtype=np.float64))
    if len(v) < 3 or v[0] <= 0:
        return False
    return bool(np.allclose(np.diff(np.log(v)), np.log(v[1] / v[0])) and not np.allclose(np.diff(v), v[1] - v[0]))


def require_metric(name: str, what: str = "metric", path: str | Path | None = None) -> None:
    """Refuse a name that is not one of the continuous metrics, or with ``path`` not one of
    that file's (``file_metrics``); the error lists the valid names (the file's own)."""
    if path is not None:
        _refuse_histories(Path(path), store.read_run(path))
        valid = file_metrics(path)
        if name not in valid:
            why = "is not a metric of this file" if name in SENSITIVITY_METRICS else "is not a metric"
            hint = " (grid files have it with --metrics iso2631)" if name in ISO2631 else ""
            raise ParameterError(f"{what} {name!r} {why}{hint}; its metrics: {', '.join(valid) or 'none'}")
    elif name not in SENSITIVITY_METRICS:
        raise ParameterError(f"{what} {name!r} is not a metric; metrics: {', '.join(SENSITIVITY_METRICS)}")


def _one_line(err: BaseException) -> str:
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    first = lines[0] if lines else type(err).__name__
    return first if len(first) <= 300 else first[:297] + "..."


def _known_columns(names: Sequence[str], columns: Sequence[str]) -> None:
    for c in columns:
        if c not in names:
            raise ParameterError(f"unknown column {c!r}; columns are: {', '.join(names)}")


class _MetricColumns(Mapping):
    """Metric name -> grid-shaped array, read from the file when asked for (not kept): holding
    a ``GridArrays`` costs nothing, and each access costs one column."""

    def __init__(self, path: Path, names: Sequence[str], shape: tuple[int, ...]) -> None:
        self._path = path
        self._names = tuple(names)
        self._shape = shape

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._names:
            raise KeyError(name)
        return store.read_column(self._path, name).reshape(self._shape)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


@dataclass(frozen=True)
class GridArrays:
    """A grid file's metrics as arrays shaped like the grid of its swept parameters."""

    swept: tuple[str, ...]  # swept parameter names, in grid order
    levels: dict[str, np.ndarray]  # values of each swept parameter
    fixed: dict[str, float]  # parameters held at one value
    metrics: Mapping[str, np.ndarray]  # each of shape tuple(len(levels[p]) for p in swept), read on access


def _check_order_batch(
    path: Path, layout: GridLayout, start: int, columns: Sequence[np.ndarray], rows: np.ndarray | None = None
) -> None:
    """Each swept column of one batch (rows ``start ...``) equals its axis at the levels the row
    index gives in row-major grid order."""
    if rows is None:
        rows = np.arange(start, start + len(columns[0]), dtype=np.int64)
    for i, name in enumerate(layout.swept):
        want = layout.levels[name][layout.level_index(rows, i)]
        if not np.array_equal(columns[i], want):
            raise ParameterError(f"{path}: column {name} is not in full-factorial grid order")


def _check_grid_order(path: Path, swept: Sequence[str], axes: Mapping[str, np.ndarray], shape: tuple[int, ...]) -> None:
    """Each swept column equals its axis repeated in row-major grid order, batch by batch (the
    full-size index grids are never built)."""
    layout = GridLayout(tuple(swept), {n: np.asarray(axes[n]) for n in swept}, {}, tuple(shape))
    start = 0
    for batch in store.iter_batches(path, list(swept)):
        columns = [batch.column(i).to_numpy(zero_copy_only=False) for i in range(len(swept))]
        _check_order_batch(path, layout, start, columns)
        start += batch.num_rows


def file_metrics(path: str | Path) -> tuple[str, ...]:
    """The continuous metrics a file holds (the basic set, and the ISO 2631-1 ones if it was
    written with them), in ``SENSITIVITY_METRICS`` order."""
    names = set(store.read_schema(path).names)
    return tuple(m for m in SENSITIVITY_METRICS if m in names)


@dataclass(frozen=True)
class GridLayout:
    """Where each row of a full-factorial grid file sits: rows are in row-major (C) order over
    the swept axes, so a row index gives its level indices by arithmetic."""

    swept: tuple[str, ...]  # swept parameter names, in grid order
    levels: dict[str, np.ndarray]  # values of each swept parameter
    fixed: dict[str, float]  # parameters held at one value
    shape: tuple[int, ...]  # levels per swept axis

    @property
    def rows(self) -> int:
        return math.prod(self.shape)

    def stride(self, i: int) -> int:
        """Rows between neighbouring levels of axis ``i``."""
        return math.prod(self.shape[i + 1 :])

    def level_index(self, rows: np.ndarray, i: int) -> np.ndarray:
        """Level index of axis ``i`` of each row."""
        return (rows // self.stride(i)) % self.shape[i]

    def cell_index(self, rows: np.ndarray, i: int) -> np.ndarray:
        """Index, in ``[0, rows / shape[i])``, of each row's levels of all the other axes (its
        cell for axis ``i``: the rows that differ from it in axis ``i`` only)."""
        s = self.stride(i)
        return (rows // (self.shape[i] * s)) * s + rows % s

    def row(self, index: Sequence[int]) -> int:
        """Row of the grid point with these level indices."""
        return sum(int(k) * self.stride(i) for i, k in enumerate(index))

    def combination(self, row: int) -> dict[str, float]:
        """The swept parameters' values at ``row``."""
        return {p: float(self.levels[p][(row // self.stride(i)) % self.shape[i]]) for i, p in enumerate(self.swept)}

    def grid_arrays(self, metrics: Mapping[str, Any]) -> GridArrays:
        return GridArrays(swept=self.swept, levels=dict(self.levels), fixed=dict(self.fixed), metrics=metrics)


def _refuse_histories(path: Path, run: Mapping[str, Any]) -> None:
    """Refuse simulate's time histories where a grid of combinations is needed (one line)."""
    if run.get("kind") == "histories":  # simulate --out: rows are time samples, not combinations
        raise ParameterError(
            f"{path}: time histories (simulate --out), one row per sample, not a grid of combinations; "
            "query and describe read it, the grid commands need a grid file or dataset"
        )


def grid_layout(path: str | Path, metrics: Sequence[str] = ()) -> GridLayout:
    """The layout of a full-factorial grid file or dataset from its metadata and footers only
    (nothing else is read): its axes, the columns ``metrics`` checked to exist, and its row
    count checked against the axes."""
    path = Path(path)
    run = store.read_run(path)
    _refuse_histories(path, run)
    if run.get("kind") == "points":  # evaluate --out: any point set, its axes hold each one's [min, max]
        raise ParameterError(
            f"{path}: points (evaluate), not a full-factorial grid: query and describe read it, "
            "sensitivity --method sobol an evaluated saltelli design; the grid commands need a grid file or dataset"
        )
    names = store.axis_order(run)
    axes = {name: np.asarray(run["axes"][name], dtype=np.float64) for name in names}
    swept = tuple(n for n in names if len(axes[n]) > 1)
    if not swept:
        raise ParameterError(f"{path}: no parameter was swept; nothing to compare")
    shape = tuple(len(axes[n]) for n in swept)
    _known_columns(store.read_schema(path).names, [*swept, *metrics])
    n_rows = math.prod(shape)
    rows = store.count_rows(path)
    if rows != n_rows:
        raise ParameterError(f"{path}: {rows} rows, but its axes describe {n_rows}")
    fixed = {n: float(axes[n][0]) for n in names if n not in swept}
    return GridLayout(swept, {n: axes[n] for n in swept}, fixed, shape)


def load_grid(path: str | Path, metrics: Sequence[str] | None = None) -> GridArrays:
    """A full-factorial grid file as grid-shaped arrays, checking that its rows are the grid its
    metadata describes; the metrics are read when asked for, one column at a time (8 bytes a
    row each: for files that fit; ``stream_sums`` and ``load_slice`` never hold a column)."""
    path = Path(path)
    metrics = file_metrics(path) if metrics is None else metrics
    layout = grid_layout(path, metrics)
    _check_grid_order(path, layout.swept, layout.levels, layout.shape)
    return layout.grid_arrays(_MetricColumns(path, metrics, layout.shape))


def swept_levels(path: str | Path) -> dict[str, np.ndarray]:
    """The swept parameters of a file or dataset (grid order) and their sorted levels, from its
    metadata alone."""
    run = store.read_run(path)
    axes = {n: np.asarray(run["axes"][n], dtype=np.float64) for n in store.axis_order(run)}
    return {n: np.unique(v) for n, v in axes.items() if len(v) > 1}


def nearest_levels(levels: Mapping[str, np.ndarray], at: Mapping[str, float]) -> dict[str, float]:
    """Snap requested parameter values to the nearest grid level; a value that is not a finite
    number, or lies outside the swept range [min, max], is refused (naming the range)."""
    out = {}
    for name, value in at.items():
        if name not in levels:
            raise ParameterError(f"{name!r} was not swept in this file; swept: {', '.join(levels)}")
        values = levels[name]
        if not math.isfinite(value):
            raise ParameterError(f"--at {name}={value}: not a finite number")
        lo, hi = float(values.min()), float(values.max())
        if not lo <= value <= hi:
            raise ParameterError(
                f"--at {name}={value:g} is outside the swept range of {name}, {lo:g} to {hi:g} {unit(name)}"
            )
        out[name] = float(values[np.abs(values - value).argmin()])
    return out


SLICE_EXTRA = "tire_load_ratio_peak"  # read beside the drawn metric when the file has it (lift-off contour)


class SlicedMetric:
    """One metric of a slice read by ``load_slice``: indexed like the whole grid-shaped array,
    but only at the slice (the held axes at their levels, x and y whole), which gives the
    (n_a, n_b) array in file order."""

    def __init__(self, values: np.ndarray, index: tuple[int | slice, ...]) -> None:
        self.values = values
        self.index = index
        self.ndim = len(index)

    def __getitem__(self, index: Any) -> np.ndarray:
        key = index if isinstance(index, tuple) else (index,)
        same = len(key) == self.ndim and all(
            (k == slice(None)) if isinstance(w, slice) else (not isinstance(k, slice) and int(k) == w)
            for k, w in zip(key, self.index, strict=False)
        )
        if not same:
            raise ParameterError("this metric was read for one slice of the grid only (analysis.load_slice)")
        return self.values


def load_slice(path: str | Path, x: str, y: str, metrics: Sequence[str], at: Mapping[str, float]) -> GridArrays:
    """The x-y slice of a grid file or dataset, the other swept axes held at the levels ``at``
    (a held axis not in ``at`` at its middle level, the ((n - 1) // 2)-th of its sorted levels):
    only those rows and only the columns x, y, ``metrics`` (and ``SLICE_EXTRA`` if present) are
    read, row groups outside the slice skipped by their statistics (pyarrow.dataset with a
    filter on the held axes).

    Returns
    -------
    grid : GridArrays
        The file's swept axes, levels and fixed values; each metric a ``SlicedMetric`` that gives
        the (n_a, n_b) slice (a, b = x, y in file order) when indexed at it, as ``plots.surface``
        does.  Memory: the slice, n_x * n_y rows of the columns read.
    """
    import pyarrow.compute as pc
    import pyarrow.dataset as ds
    import pyarrow.fs

    path = Path(path)
    layout = grid_layout(path, [*metrics])
    for name in (x, y):
        if name not in layout.swept:
            raise ParameterError(f"{name!r} was not swept in this file; swept: {', '.join(layout.swept)}")
    if x == y:
        raise ParameterError("--x and --y must be different parameters")
    held: dict[str, float] = {}
    index: list[int | slice] = []
    for p in layout.swept:
        values = layout.levels[p]
        if p in (x, y):
            index.append(slice(None))
            continue
        value = float(at[p]) if p in at else float(np.sort(values)[(len(values) - 1) // 2])
        hits = np.flatnonzero(values == value)
        if not hits.size:
            raise ParameterError(f"{p} = {value:g} is not a level of this grid; snap it with nearest_levels first")
        held[p] = value
        index.append(int(hits[0]))
    names = store.read_schema(path).names
    read = [*dict.fromkeys([*metrics, *([SLICE_EXTRA] if SLICE_EXTRA in names else [])])]
    a, b = (x, y) if layout.swept.index(x) < layout.swept.index(y) else (y, x)
    files = [str(p) for p in store.dataset_parts(path)] if path.is_dir() else [str(path)]
    source = ds.dataset(files, format="parquet", filesystem=pyarrow.fs.LocalFileSystem())
    condition = None
    for p, value in held.items():
        term = pc.field(p) == value
        condition = term if condition is None else condition & term
    try:
        table = source.to_table(columns=[a, b, *read], filter=condition)
    except (pa.ArrowException, OSError) as err:
        raise ParameterError(f"{path}: damaged file, reading it failed ({_one_line(err)})") from None
    shape = (len(layout.levels[a]), len(layout.levels[b]))
    if table.num_rows != shape[0] * shape[1]:
        raise ParameterError(f"{path}: the slice has {table.num_rows} rows, its axes describe {shape[0] * shape[1]}")
    position = []
    for p in (a, b):  # each row's level index of a and b, from its values (in whatever order they came)
        values = layout.levels[p]
        order = np.argsort(values, kind="stable")
        got = table[p].to_numpy()
        k = np.clip(np.searchsorted(values[order], got), 0, len(values) - 1)
        if not np.array_equal(values[order][k], got):
            raise ParameterError(f"{path}: column {p} holds values that are not its levels")
        position.append(order[k])
    flat = position[0] * shape[1] + position[1]
    if not np.array_equal(np.sort(flat), np.arange(len(flat))):
        raise ParameterError(f"{path}: the slice is not a full grid of {a} and {b}")
    arrays = {}
    for m in read:
        out = np.empty(len(flat))
        out[flat] = table[m].to_numpy(zero_copy_only=False)
        arrays[m] = SlicedMetric(out.reshape(shape), tuple(index))
    return layout.grid_arrays(arrays)
