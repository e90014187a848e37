"""Exact ANOVA sensitivity of a full-factorial grid, streamed: variance indices, main effects, elasticities.

On a full-factorial grid with equal weights the ANOVA (Hoeffding) decomposition is finite and
exact.  Sensitivity, main effects and the report's optima stream the rows in blocks and keep
only the sums the decomposition needs (``stream_sums``: 16 * sum_i N / n_i bytes per metric for
N rows and n_i levels of axis i); no metric column is ever held whole.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from qcar_fast import store, untrusted
from qcar_fast.analysis.layout import (
    STREAM_BATCH_ROWS,
    GridArrays,
    GridLayout,
    _check_order_batch,
    file_metrics,
    grid_layout,
    require_metric,
)
from qcar_fast.model import ParameterError

EFFECT_METRICS = (
    "body_acc_peak",
    "body_acc_rms",
    "susp_travel_peak",
    "tire_rebound_peak",
    "tire_defl_rms",
    "tire_load_ratio_peak",
)  # default panels of `plot effects`
FREQUENCY_EFFECT_METRICS = (
    "body_freq",
    "wheel_freq",
    "body_acc_wk_rms",
    "susp_travel_rms",
    "tire_load_ratio_rms",
    "lift_off_fraction",
)  # default panels of `plot effects` on a frequency file (those of them it has)


def default_effect_metrics(path: str | Path) -> list[str]:
    """The panels `plot effects` draws without --metrics: ``EFFECT_METRICS`` for a grid file,
    ``FREQUENCY_EFFECT_METRICS`` for a frequency file (one with ``body_freq``), those the file has."""
    names = set(store.read_schema(path).names)
    wanted = FREQUENCY_EFFECT_METRICS if "body_freq" in names else EFFECT_METRICS
    return [m for m in wanted if m in names] or list(EFFECT_METRICS)


@dataclass(frozen=True)
class MainEffects:
    """Main-effect curves computed already (by a streamed pass, ``stream_sums``): one array of
    means per swept axis.  ``main_effects`` returns them as they are, so a ``GridArrays`` holding
    these instead of arrays draws ``plots.effects`` without a metric column in memory."""

    curves: tuple[np.ndarray, ...]


def main_effects(y: np.ndarray | MainEffects) -> list[np.ndarray]:
    """Mean of ``y`` at each level of each axis, averaged over all the other axes (``y`` of grid
    shape, or the ``MainEffects`` of a streamed pass, returned as they are)."""
    if isinstance(y, MainEffects):
        return list(y.curves)
    return [y.mean(axis=tuple(j for j in range(y.ndim) if j != i)) for i in range(y.ndim)]


def variance_indices(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First-order and total Sobol indices of a full-factorial grid, exactly.

    On a full-factorial grid with equal weights the ANOVA (Hoeffding) decomposition is finite
    and exact, so the indices carry no sampling noise: S_i = Var(E[y | x_i]) / Var(y) and
    S_Ti = E[Var(y | x_~i)] / Var(y), with every expectation a plain mean over the grid.
    In memory (the test oracle and small grids); ``MetricSums.indices`` is the streamed twin.
    """
    var = y.var()
    if var == 0.0:
        zero = np.zeros(y.ndim)
        return zero, zero
    first = np.array([m.var() for m in main_effects(y)]) / var
    total = np.array([y.var(axis=i).mean() for i in range(y.ndim)]) / var
    return first, total


def centre_elasticities(y: Any, levels: Sequence[np.ndarray]) -> np.ndarray:
    """d ln y / d ln p for each axis at the grid centre (level n//2 of every axis), by a
    central difference over its neighbouring levels (one-sided at an edge); NaN where y <= 0.
    ``y`` is indexed by level-index tuples only (an array, or the points a streamed pass kept)."""
    centre = tuple(len(v) // 2 for v in levels)
    out = np.full(len(levels), np.nan)
    for i, values in enumerate(levels):
        lo = max(centre[i] - 1, 0)
        hi = min(centre[i] + 1, len(values) - 1)
        a = list(centre)
        b = list(centre)
        a[i], b[i] = lo, hi
        ya, yb = y[tuple(a)], y[tuple(b)]
        if ya > 0 and yb > 0 and values[lo] > 0:
            out[i] = (math.log(yb) - math.log(ya)) / (math.log(values[hi]) - math.log(values[lo]))
    return out


def _elasticity_points(shape: Sequence[int]) -> list[tuple[int, ...]]:
    """The grid points ``centre_elasticities`` reads: the centre and its neighbours per axis."""
    centre = tuple(n // 2 for n in shape)
    points = {centre}
    for i, n in enumerate(shape):
        for k in (max(centre[i] - 1, 0), min(centre[i] + 1, n - 1)):
            points.add(centre[:i] + (k,) + centre[i + 1 :])
    return sorted(points)


# --- out of core: the exact ANOVA of a full-factorial grid from sums gathered batch by batch ------

# [bytes] per-cell sums (``MetricSums.within``) one pass may hold: 16 * sum_i N / n_i per metric;
# metrics beyond it are summed in further passes over the file (each reads only its own columns).
ACCUMULATOR_BYTES = 768 << 20


@dataclass
class MetricSums:
    """What a streamed pass keeps of one metric y over a full-factorial grid of N rows: enough
    for its exact ANOVA, main effects, centre elasticities and optimum.

    Every sum is of y - c with c the metric's value in row 0 (variances do not depend on the
    shift, and it keeps E[(y - c)^2] - E[y - c]^2 from cancelling).
    """

    name: str
    rows: int  # N
    shift: float  # c [unit of the metric]
    total: float  # sum of (y - c) over all rows
    square: float  # sum of (y - c)^2 over all rows
    level_sums: list[np.ndarray]  # per axis i, shape (n_i,): sum of (y - c) over the rows at each level
    within: np.ndarray | None  # per axis i: sum over rows of (y - mean of its cell)^2 (cell: GridLayout.cell_index)
    points: dict[tuple[int, ...], float]  # y at the grid points centre_elasticities reads
    finite: bool  # no NaN or infinity anywhere
    best: float = math.nan  # smallest value (NaN: none), and its row
    best_row: int = -1
    best_ground: float = math.nan  # smallest value among rows that keep the ground (lifts_off false)
    best_ground_row: int = -1

    def main_effects(self) -> MainEffects:
        return MainEffects(tuple(self.shift + s / (self.rows / len(s)) for s in self.level_sums))

    def variance(self) -> float:
        """Var(y) over the grid (population variance)."""
        mean = self.total / self.rows
        return max(self.square / self.rows - mean * mean, 0.0)

    def indices(self) -> tuple[np.ndarray, np.ndarray]:
        """First-order and total indices, as ``variance_indices`` of the whole array: S_i =
        Var(E[y | x_i]) / Var(y) from the level sums, S_Ti = E[Var(y | x_~i)] / Var(y) from the
        within-cell sums of squares; NaN where y is not finite everywhere."""
        d = len(self.level_sums)
        if not self.finite or self.within is None:
            return np.full(d, np.nan), np.full(d, np.nan)
        var = self.variance()
        if var == 0.0:
            return np.zeros(d), np.zeros(d)
        first = np.array([np.var(s / (self.rows / len(s))) for s in self.level_sums]) / var
        total = np.maximum(self.within, 0.0) / self.rows / var
        return first, total


LEVEL_RUN = 1024  # rows summed in plain order per level sum; the runs' sums are then added pairwise


class _Compensated:
    """A running sum (of floats, or of arrays elementwise) with Neumaier's compensation: its
    error stays at a few roundings whatever the number of terms, where a plain running sum
    gains one rounding per term."""

    def __init__(self, shape: int | tuple[int, ...] = ()) -> None:
        self.sum = np.zeros(shape)
        self.err = np.zeros(shape)

    def add(self, x: Any) -> None:
        t = self.sum + x
        self.err += np.where(np.abs(self.sum) >= np.abs(x), (self.sum - t) + x, (x - t) + self.sum)
        self.sum = t

    @property
    def value(self) -> np.ndarray:
        return self.sum + self.err


def _level_sums(bins: np.ndarray, runs: int, n: int, z: np.ndarray) -> np.ndarray:
    """Sum of ``z`` at each of ``n`` levels; ``bins`` is run * n + level, so each level's
    rows are summed in runs of ``LEVEL_RUN`` rows (np.bincount adds in plain order, and a plain
    sum of 65,536 equal values is off by about 65,536 roundings) and the runs pairwise."""
    part = np.bincount(bins, weights=z, minlength=runs * n).reshape(runs, n)
    return np.ascontiguousarray(part.T).sum(axis=1)


class _Sums:
    """The running sums of one metric during a pass (``MetricSums`` when finished)."""

    def __init__(self, name: str, shape: tuple[int, ...], totals: bool, points: Sequence[tuple[int, ...]]) -> None:
        self.name = name
        self.shape = shape
        self.totals = totals
        self.shift = math.nan
        self.total = _Compensated()
        self.square = _Compensated()
        self.finite = True
        self.level_sums = [_Compensated(n) for n in shape]
        rows = math.prod(shape)
        # per axis: the first value of each cell (its level-0 row, read before the others), and
        # the sums of y minus it over the cell and of its square over all rows
        self.cell_shift = [np.zeros(rows // n) for n in shape] if totals else []
        self.cell_sum = [np.zeros(rows // n) for n in shape] if totals else []
        self.cell_square = [_Compensated() for _ in shape]
        self.want = {point: None for point in points}
        self.points: dict[tuple[int, ...], float] = {}
        self.best, self.best_row, self.best_ground, self.best_ground_row = math.inf, -1, math.inf, -1

    def add(
        self,
        y: np.ndarray,
        start: int,
        levels: list[tuple[np.ndarray, int]],
        cells: list[tuple],
        optimum: bool,
        lifts: np.ndarray | None,
    ) -> None:
        if start == 0:
            self.shift = float(y[0])
        if self.finite and not np.isfinite(y).all():
            self.finite = False
            self.cell_shift, self.cell_sum = [], []  # the indices are NaN now: stop summing for them
        z = y - self.shift
        self.total.add(z.sum())
        self.square.add(np.square(z).sum())
        for i, n in enumerate(self.shape):
            self.level_sums[i].add(_level_sums(*levels[i], n, z))
        if self.totals and self.finite:
            for i, (cell, low, rel, span, first) in enumerate(cells):
                shift = self.cell_shift[i]
                shift[cell[first]] = y[first]
                d = y - shift[cell]
                self.cell_square[i].add(np.square(d).sum())
                self.cell_sum[i][low : low + span] += np.bincount(rel, weights=d, minlength=span)
        if optimum:  # the optimum, and the optimum among rows that keep the ground
            safe = np.where(np.isnan(y), np.inf, y)
            j = int(np.argmin(safe))
            if safe[j] < self.best:
                self.best, self.best_row = float(safe[j]), start + j
            ground = safe if lifts is None else np.where(lifts, np.inf, safe)
            j = int(np.argmin(ground))
            if ground[j] < self.best_ground:
                self.best_ground, self.best_ground_row = float(ground[j]), start + j

    def finish(self) -> MetricSums:
        within = None
        if self.totals and self.finite:
            within = np.array(
                [
                    float(sq.value) - float(np.square(s).sum()) / n
                    for sq, s, n in zip(self.cell_square, self.cell_sum, self.shape, strict=True)
                ]
            )
        best = (self.best, self.best_row) if math.isfinite(self.best) else (math.nan, -1)
        ground = (self.best_ground, self.best_ground_row) if math.isfinite(self.best_ground) else (math.nan, -1)
        return MetricSums(
            self.name,
            math.prod(self.shape),
            self.shift,
            float(self.total.value),
            float(self.square.value),
            [s.value for s in self.level_sums],
            within,
            self.points,
            self.finite,
            *best,
            *ground,
        )


@dataclass
class GridSums:
    """A streamed pass over a grid file or dataset: its layout, each metric's ``MetricSums``,
    and the lift-off count per level of each swept axis (when asked for)."""

    layout: GridLayout
    metrics: dict[str, MetricSums]
    lifts_off: int = 0  # rows that lift off
    lift_levels: list[np.ndarray] | None = None  # per axis i, shape (n_i,): rows lifting off at each level

    def count_lift_off(self, lifts: np.ndarray, levels: Sequence[np.ndarray]) -> None:
        """Add one block's lift-off flags (``levels``: each row's level index per axis) to the
        count and to the count at each level of each axis."""
        self.lifts_off += int(np.count_nonzero(lifts))
        for i, level in enumerate(levels):
            self.lift_levels[i] += np.bincount(level[lifts], minlength=len(self.lift_levels[i]))


def pass_groups(shape: Sequence[int], metrics: Sequence[str], totals: bool) -> list[tuple[str, ...]]:
    """Metrics summed together in each pass: as many as fit in ``ACCUMULATOR_BYTES`` (at least one)."""
    per_metric = 16 * sum(math.prod(shape) // n for n in shape) if totals else 0
    k = max(1, ACCUMULATOR_BYTES // per_metric) if per_metric else max(1, len(metrics))
    return [tuple(metrics[j : j + k]) for j in range(0, len(metrics), k)] or [()]


def stream_sums(
    path: str | Path,
    metrics: Sequence[str],
    *,
    totals: bool = True,
    optimum: bool = False,
    batch_rows: int = STREAM_BATCH_ROWS,
) -> GridSums:
    """Sums for the exact ANOVA of a full-factorial grid file or dataset, read batch by batch.

    Rows are in row-major order over the swept axes (``GridLayout``), so each row's level of axis
    i and its cell for axis i (its levels of all the other axes) follow from its index; the grid
    order is checked against the swept columns on the way (first pass).

    Parameters
    ----------
    path : str or Path
        A grid file or a dataset folder.
    metrics : sequence of str
        Metric columns to sum.
    totals : bool
        Also gather the within-cell sums of squares the total indices need.
    optimum : bool
        Also find each metric's smallest value (and among rows that keep the ground), and count
        lift-off per level of each axis (reads ``lifts_off``).
    batch_rows : int
        Rows read per batch.

    Returns
    -------
    sums : GridSums

    Notes
    -----
    Memory, for N rows and n_i levels of swept axis i: with ``totals``, 16 * sum_i N / n_i bytes
    per metric summed in one pass (a first value and a sum per cell and axis), the metrics split
    into passes so that a pass holds at most ``ACCUMULATOR_BYTES`` (one metric at least); without
    it 8 * sum_i n_i bytes per metric.  Beside that, one batch of the columns read and a few
    int64 arrays of ``batch_rows`` per axis.  No metric column is ever held whole (8 N bytes).
    """
    path = Path(path)
    layout = grid_layout(path, metrics)
    shape = layout.shape
    per_metric = 16 * sum(layout.rows // n for n in shape) if totals else 8 * sum(shape)
    untrusted.check_memory(per_metric, "the sums of one metric", path)
    names = store.read_schema(path).names
    counting = optimum and "lifts_off" in names
    result = GridSums(layout, {}, 0, [np.zeros(n, dtype=np.int64) for n in shape] if counting else None)
    for number, group in enumerate(pass_groups(shape, list(metrics), totals)):
        swept = [*layout.swept] if number == 0 else []  # the first pass also checks the grid order
        flags = ["lifts_off"] if counting else []
        if not [*swept, *flags, *group]:
            break
        sums = _sum_pass(path, result, group, swept, flags, totals=totals, optimum=optimum, batch_rows=batch_rows)
        for m in group:
            result.metrics[m] = sums[m].finish()
            del sums[m]
    return result


def _sum_pass(
    path: Path,
    result: GridSums,
    group: Sequence[str],
    swept: Sequence[str],
    flags: Sequence[str],
    *,
    totals: bool,
    optimum: bool,
    batch_rows: int,
) -> dict[str, _Sums]:
    """One read of the file, batch by batch: the running sums of the metrics of ``group``.

    With ``swept`` (the swept columns: the first pass) the grid order is checked and the lift-off
    flags (``flags``: ``["lifts_off"]`` or none) are counted into ``result``; the values at the
    grid points ``centre_elasticities`` reads are kept.  A file whose rows disagree with its
    footer's count is refused (``ParameterError``).
    """
    layout = result.layout
    points = _elasticity_points(layout.shape)
    point_rows = {layout.row(p): p for p in points}
    sums = {m: _Sums(m, layout.shape, totals, points) for m in group}
    start = 0
    for values in _row_blocks(path, [*swept, *flags, *group], batch_rows):
        stop = start + len(values[0])
        if stop > layout.rows:
            raise ParameterError(f"{path}: damaged file: more rows than its footer says")
        rows = np.arange(start, stop, dtype=np.int64)
        if swept:
            _check_order_batch(path, layout, start, values[: len(swept)], rows)
        levels, level_bins, cells = _block_bins(layout, rows, totals)
        lifts = values[len(swept)].astype(bool) if flags else None
        if lifts is not None and swept:
            result.count_lift_off(lifts, levels)
        here = [(r, p) for r, p in point_rows.items() if start <= r < stop]
        for j, m in enumerate(group):
            y = np.asarray(values[len(swept) + len(flags) + j], dtype=np.float64)
            sums[m].add(y, start, level_bins, cells, optimum, lifts)
            for r, p in here:
                sums[m].points[p] = float(y[r - start])
        start = stop
    if start != layout.rows:
        raise ParameterError(f"{path}: damaged file: its footer says {layout.rows} rows, the columns have {start}")
    return sums


def _block_bins(layout: GridLayout, rows: np.ndarray, totals: bool) -> tuple[list, list, list]:
    """Where the rows ``rows`` (one block, consecutive) sit in the grid, per axis i: their level
    index; the bins ``_level_sums`` adds them in (run of ``LEVEL_RUN`` rows * n_i + level) with
    the number of runs; and with ``totals`` their cell (``GridLayout.cell_index``) as
    (cell, lowest cell, cell - lowest, cells spanned, rows at level 0), what ``_Sums.add`` takes."""
    d = len(layout.shape)
    levels = [layout.level_index(rows, i) for i in range(d)]
    run = np.arange(len(rows), dtype=np.int64) // LEVEL_RUN
    runs = int(run[-1]) + 1
    level_bins = [(run * layout.shape[i] + levels[i], runs) for i in range(d)]
    cells = []
    if totals:
        for i in range(d):
            cell = layout.cell_index(rows, i)
            low = int(cell.min())
            cells.append((cell, low, cell - low, int(cell.max()) - low + 1, levels[i] == 0))
    return levels, level_bins, cells


def _row_blocks(path: Path, columns: Sequence[str], block_rows: int) -> Iterator[list[np.ndarray]]:
    """The ``columns`` as numpy arrays in blocks of exactly ``block_rows`` rows (the last one
    shorter), whatever the row groups and partitions: the sums of ``stream_sums`` are then the
    same to the bit for a file and a dataset of the same grid."""
    pending: list[list[np.ndarray]] = [[] for _ in columns]
    have = 0
    for batch in store.iter_batches(path, columns, block_rows):
        for j in range(len(columns)):
            pending[j].append(batch.column(j).to_numpy(zero_copy_only=False))
        have += batch.num_rows
        while have >= block_rows:
            joined = [np.concatenate(p) if len(p) > 1 else p[0] for p in pending]
            yield [c[:block_rows] for c in joined]
            pending = [[c[block_rows:]] for c in joined]
            have -= block_rows
    if have:
        yield [np.concatenate(p) if len(p) > 1 else p[0] for p in pending]


def _chosen_metrics(path: str | Path, metrics: Sequence[str] | None) -> tuple[str, ...]:
    chosen = tuple(metrics) if metrics else file_metrics(path)
    for m in chosen:
        require_metric(m, "--metrics", path)
    return chosen


def sensitivity_table(sums: GridSums) -> pa.Table:
    """The ``sensitivity`` table from the sums of a streamed pass."""
    layout = sums.layout
    levels = [layout.levels[p] for p in layout.swept]
    rows: dict[str, list] = {
        k: []
        for k in ("metric", "parameter", "first_order", "total", "main_effect_low", "main_effect_high", "elasticity")
    }
    for m, s in sums.metrics.items():
        first, total = s.indices()
        effects = s.main_effects().curves
        elastic = centre_elasticities(s.points, levels) if s.finite else np.full(len(levels), np.nan)
        for i, p in enumerate(layout.swept):
            rows["metric"].append(m)
            rows["parameter"].append(p)
            rows["first_order"].append(float(first[i]))
            rows["total"].append(float(total[i]))
            rows["main_effect_low"].append(float(effects[i][0]))
            rows["main_effect_high"].append(float(effects[i][-1]))
            rows["elasticity"].append(float(elastic[i]))
    return pa.table(rows)


def sensitivity(path: str | Path, metrics: Sequence[str] | None = None) -> pa.Table:
    """Per metric and swept parameter: first-order and total variance indices (exact on the
    grid), the main effect's range, and the elasticity at the grid centre.

    Out of core: the file or dataset is streamed in batches (``stream_sums``), never a metric
    column held.  Memory for N rows and n_i levels of swept axis i: at most
    max(``ACCUMULATOR_BYTES``, 16 * sum_i N / n_i) bytes of sums plus one batch (4 axes of 100
    levels, N = 10^8: 64 MB per metric, all eleven basic metrics in one pass).

    Returns
    -------
    table : pyarrow.Table
        One row per (metric, parameter); metrics with NaN values (settling never reached
        somewhere) get NaN indices.
    """
    chosen = _chosen_metrics(path, metrics)
    return sensitivity_table(stream_sums(path, chosen, totals=True))


def main_effect_curves(path: str | Path, metrics: Sequence[str] | None = None) -> pa.Table:
    """Main-effect curves as a long table: per metric, swept parameter and level, the mean of
    the metric over all the other swept parameters at that level.  One streamed pass of level
    sums (8 * sum_i n_i bytes per metric beside one batch; no column held)."""
    chosen = tuple(metrics) if metrics else file_metrics(path)
    for m in chosen:
        require_metric(m, "--metrics", path)
    sums = stream_sums(path, chosen, totals=False)
    layout = sums.layout
    rows: dict[str, list] = {"metric": [], "parameter": [], "level": [], "mean": []}
    for m in chosen:
        for p, curve in zip(layout.swept, sums.metrics[m].main_effects().curves, strict=True):
            for level, mean in zip(layout.levels[p], curve, strict=True):
                rows["metric"].append(m)
                rows["parameter"].append(p)
                rows["level"].append(float(level))
                rows["mean"].append(float(mean))
    return pa.table(rows)


def load_effects(path: str | Path, metrics: Sequence[str]) -> GridArrays:
    """A ``GridArrays`` whose metrics are ``MainEffects`` from one streamed pass of level sums:
    what ``plots.effects`` draws, with no metric column in memory."""
    for m in metrics:
        require_metric(m, "--metrics", path)
    sums = stream_sums(path, metrics, totals=False)
    return sums.layout.grid_arrays({m: sums.metrics[m].main_effects() for m in metrics})
