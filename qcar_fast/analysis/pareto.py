"""The comfort vs road-holding conflict: Pareto fronts, carpets of two parameters, point density.

A front is read whole (``conflict_points``) for files that fit, or streamed batch by batch
(``stream_front``: only the running front kept, and the points' counts in fixed bins,
``DensityBins``); a carpet reads only its slice (``slice_points``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow as pa

from qcar_fast import store
from qcar_fast.analysis.layout import (
    SENSITIVITY_METRICS,
    STREAM_BATCH_ROWS,
    _one_line,
    middle_level,
    nearest_levels,
    swept_levels,
    unit,
)
from qcar_fast.metrics import ISO2631
from qcar_fast.model import ROAD_AXES, ParameterError

PARETO_X = "body_acc_rms"  # comfort axis of the conflict diagram (the paper's Figure 1)


def pareto_mask(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """True where (x, y) is not dominated when both are minimised.

    A point dominates another if it is no worse in both and better in one; equal points do not
    dominate each other; a point with NaN in x or y is never on the front and dominates
    nothing.  O(n log n) and vectorised: sort by x, then y; within each run of equal x only the
    smallest y can be on the front, and it is if it beats every point with smaller x (the
    running minimum of the runs before).
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    mask = np.zeros(len(x), dtype=bool)
    valid = np.flatnonzero(~(np.isnan(x) | np.isnan(y)))
    if len(valid) == 0:
        return mask
    order = valid[np.lexsort((y[valid], x[valid]))]
    xs, ys = x[order], y[order]
    new_x = np.concatenate([[True], xs[1:] != xs[:-1]])  # first point of each run of equal x
    run = np.cumsum(new_x) - 1  # run index of every sorted point
    run_min = ys[new_x]  # smallest y of each run (sorted by y within a run)
    before = np.concatenate([[math.inf], np.minimum.accumulate(run_min)[:-1]])  # min y over smaller x
    mask[order] = (run_min < before)[run] & (ys == run_min[run])
    return mask


def pareto_front(path: str | Path, x: str = PARETO_X, y: str = "tire_defl_rms") -> pa.Table:
    """The comfort vs road-holding trade-off of a grid file or dataset: its non-dominated rows
    (every axis column, x, y, ``lifts_off``), sorted by x (ties in file order).  Two streamed
    passes: the front's row numbers (``stream_front``, no density), then those rows; memory the
    front and one batch, no column held whole."""
    path = Path(path)
    found = stream_front(path, x, y, density=False).rows
    columns = [*store.axis_order(store.read_run(path)), x, y, "lifts_off"]
    parts = []
    start = 0
    for batch in store.iter_batches(path, columns):
        keep = np.isin(np.arange(start, start + batch.num_rows), found)
        if keep.any():
            parts.append(batch.filter(pa.array(keep)))
        start += batch.num_rows
    front = pa.Table.from_batches(parts) if parts else store.read_table(path, columns).slice(0, 0)
    return front.sort_by(x)


@dataclass(frozen=True)
class ConflictPoints:
    """The rows of a comfort vs road-holding diagram: two metrics, the swept parameters and the
    Pareto front, one entry per row of the file (file order)."""

    x_name: str  # comfort metric column (minimised)
    y_name: str  # road-holding metric column (minimised)
    x: np.ndarray  # shape (n,), the x column [its unit]
    y: np.ndarray  # shape (n,), the y column [its unit]
    params: dict[str, np.ndarray]  # swept parameter name -> column of shape (n,) [its unit]
    levels: dict[str, np.ndarray]  # swept parameter name -> its grid levels (the file's axes)
    front: np.ndarray  # shape (n,), bool: not dominated (``pareto_mask(x, y)``)
    lifts_off: np.ndarray | None  # shape (n,), bool; None where the file has no such column (frequency files)


@dataclass(frozen=True)
class Carpet:
    """Lines of constant a and of constant b through the (x, y) points of a two-parameter slice
    of a grid, the other swept parameters held at one level each (the paper's Figure 1)."""

    a: str  # parameter of the first family of lines (constant a), e.g. "k1"
    b: str  # parameter of the second family (constant b), e.g. "b1"
    a_levels: np.ndarray  # shape (n_a,), increasing [unit of a]
    b_levels: np.ndarray  # shape (n_b,), increasing [unit of b]
    x: np.ndarray  # shape (n_a, n_b): x at (a_levels[i], b_levels[j]); NaN where the file has no row
    y: np.ndarray  # shape (n_a, n_b), likewise
    rows: np.ndarray  # shape (n_a, n_b), int: the row of each point in ``ConflictPoints``; -1 where none
    held: dict[str, float]  # the other swept parameters and the level each is held at


def conflict_points(path: str | Path, x: str, y: str) -> ConflictPoints:
    """Read the two metrics, the swept parameter columns and ``lifts_off`` (if the file has it)
    of a grid or frequency file, and mark the Pareto front of (x, y), both minimised.

    Only these columns are read (8 bytes a row each).  Rows are taken as they are: the file's
    axes give the levels, but the rows are not checked against them.
    """
    path = Path(path)
    levels, has_lifts = _conflict_columns(path, x, y)
    xs, ys = store.read_column(path, x), store.read_column(path, y)
    return ConflictPoints(
        x_name=x,
        y_name=y,
        x=xs,
        y=ys,
        params={n: store.read_column(path, n) for n in levels},
        levels=levels,
        front=pareto_mask(xs, ys),
        lifts_off=store.read_column(path, "lifts_off") if has_lifts else None,
    )


OPERATING = frozenset(p for axes in ROAD_AXES.values() for p in axes)  # road and speed: conditions, not design
MAX_OPERATING_FRONTS = 6  # plot pareto draws one front per operating level up to this many levels


def operating_swept(names: Iterable[str]) -> list[str]:
    """The swept parameters among ``names`` that are operating conditions (the road's axes,
    ``model.ROAD_AXES``: step or bump height, speed, sine frequency, road roughness), not design
    parameters: a Pareto front is a choice over design parameters at one operating level."""
    return [p for p in names if p in OPERATING]


def at_operating_level(points: ConflictPoints, at: Mapping[str, float]) -> ConflictPoints:
    """The rows of ``points`` at the operating levels in ``at`` (snapped to the nearest level,
    ``nearest_levels``), their Pareto front recomputed; ``at``'s other entries are ignored."""
    chosen = nearest_levels(points.levels, {p: v for p, v in at.items() if p in OPERATING})
    if not chosen:
        return points
    keep = np.logical_and.reduce([points.params[p] == v for p, v in chosen.items()])
    x, y = points.x[keep], points.y[keep]
    return replace(
        points,
        x=x,
        y=y,
        params={p: v[keep] for p, v in points.params.items()},
        front=pareto_mask(x, y),
        lifts_off=None if points.lifts_off is None else points.lifts_off[keep],
    )


def operating_fronts(points: ConflictPoints) -> list[tuple[dict[str, float], np.ndarray]]:
    """One Pareto front per combination of the operating levels the rows hold (a front across
    operating conditions only picks the mildest excitation): per combination its levels and the
    mask over all rows, true where a row is on its own level's front.  Empty when no operating
    condition varies among the rows.  Refuses more than ``MAX_OPERATING_FRONTS`` combinations."""
    ops = [p for p in operating_swept(points.params) if len(np.unique(points.params[p])) > 1]
    if not ops:
        return []
    keys = np.column_stack([points.params[p] for p in ops])
    combos, inverse = np.unique(keys, axis=0, return_inverse=True)
    if len(combos) > MAX_OPERATING_FRONTS:
        raise ParameterError(
            f"{', '.join(ops)} swept: operating conditions, and a Pareto front is over design parameters at one "
            f"operating level; {len(combos)} levels are more than the {MAX_OPERATING_FRONTS} fronts one figure "
            f"shows: pick one with --at, e.g. --at {ops[0]}={np.unique(points.params[ops[0]])[0]:g}"
        )
    out = []
    for k, combo in enumerate(combos):
        rows = np.flatnonzero(inverse.ravel() == k)
        mask = np.zeros(len(points.x), dtype=bool)
        mask[rows] = pareto_mask(points.x[rows], points.y[rows])
        out.append(({p: float(v) for p, v in zip(ops, combo, strict=True)}, mask))
    return out


def _conflict_columns(path: Path, x: str, y: str) -> tuple[dict[str, np.ndarray], bool]:
    """The swept parameters of a grid or frequency file (grid order) with their sorted levels,
    and whether it has ``lifts_off``; x and y checked to be columns of it (one-line errors)."""
    names = store.read_schema(path).names
    metrics = [m for m in SENSITIVITY_METRICS if m in names]
    for name, what in ((x, "--x"), (y, "--y")):
        if name not in names:
            hint = " (grid files have it with --metrics iso2631)" if name in ISO2631 else ""
            raise ParameterError(f"{what} {name!r} is not a column of {path}{hint}; its metrics: {', '.join(metrics)}")
    return swept_levels(path), "lifts_off" in names


def carpet_held(
    levels: Mapping[str, np.ndarray], a: str, b: str, at: Mapping[str, float] | None = None
) -> dict[str, float]:
    """The level at which a carpet of ``a`` and ``b`` holds each other swept parameter: its value
    in ``at`` snapped to the nearest level (``nearest_levels``), else its middle level
    (``middle_level``).  Refuses a or b not swept, a == b, and ``at`` naming a or b."""
    for name in (a, b):
        if name not in levels:
            raise ParameterError(f"{name!r} was not swept in this file; swept: {', '.join(levels) or 'none'}")
    if a == b:
        raise ParameterError(f"the carpet needs two different parameters, not {a} twice")
    at = dict(at or {})
    for name in at:
        if name in (a, b):
            raise ParameterError(f"--at {name}: {name} is already a family of carpet lines")
    centre = {p: middle_level(v) for p, v in levels.items() if p not in (a, b)}
    return {**centre, **nearest_levels(levels, at)}


def carpet_slice(points: ConflictPoints, a: str, b: str, at: Mapping[str, float] | None = None) -> Carpet:
    """The carpet of lines of constant ``a`` and constant ``b`` through ``points``, every other
    swept parameter held at its level in ``at`` (snapped to the nearest grid level,
    ``nearest_levels``) or, if not given, at its middle level (``middle_level``, as ``plot surface``).

    Raises ParameterError if a or b was not swept, if they are the same, if ``at`` names a or b,
    or if two rows of the slice share an (a, b) pair (the file sweeps something else as well).
    """
    held = carpet_held(points.levels, a, b, at)
    mask = np.ones(len(points.x), dtype=bool)
    for p, level in held.items():
        mask &= points.params[p] == level
    idx = np.flatnonzero(mask)
    a_levels, b_levels = points.levels[a], points.levels[b]
    ia = np.searchsorted(a_levels, points.params[a][idx]).clip(0, len(a_levels) - 1)
    ib = np.searchsorted(b_levels, points.params[b][idx]).clip(0, len(b_levels) - 1)
    on_level = (a_levels[ia] == points.params[a][idx]) & (b_levels[ib] == points.params[b][idx])
    idx, ia, ib = idx[on_level], ia[on_level], ib[on_level]
    rows = np.full((len(a_levels), len(b_levels)), -1, dtype=np.int64)
    if len(np.unique(ia * len(b_levels) + ib)) != len(idx):
        raise ParameterError(f"several rows share one ({a}, {b}) pair at {held}: the carpet needs one row per pair")
    rows[ia, ib] = idx
    present = rows >= 0
    x = np.where(present, points.x[rows.clip(0)], np.nan)
    y = np.where(present, points.y[rows.clip(0)], np.nan)
    return Carpet(a=a, b=b, a_levels=a_levels, b_levels=b_levels, x=x, y=y, rows=rows, held=held)


def conflict_table(points: ConflictPoints, rows: np.ndarray | None = None, front: np.ndarray | None = None) -> pa.Table:
    """The plotted points as a table: the swept parameters, x, y, ``on_front`` and ``lifts_off``
    (where the file has it), with each column's unit in its field metadata.

    ``rows`` selects (and orders) the rows written, all of them by default; ``front``, of the
    same length, replaces ``points.front`` (the front of those rows alone, for a slice).
    """
    take = slice(None) if rows is None else np.asarray(rows, dtype=np.int64)
    columns: dict[str, np.ndarray] = {p: v[take] for p, v in points.params.items()}
    columns[points.x_name] = points.x[take]
    columns[points.y_name] = points.y[take]
    columns["on_front"] = points.front[take] if front is None else np.asarray(front, dtype=bool)
    if points.lifts_off is not None:
        columns["lifts_off"] = points.lifts_off[take]
    fields = []
    for name, values in columns.items():
        unit_text = "1" if name == "on_front" else unit(name)
        kind = pa.bool_() if values.dtype == bool else pa.float64()
        fields.append(pa.field(name, kind, nullable=False, metadata={"unit": unit_text}))
    schema = pa.schema(fields, metadata={b"qcar_fast_conflict": json.dumps({"x": points.x_name, "y": points.y_name})})
    return pa.Table.from_arrays([pa.array(v) for v in columns.values()], schema=schema)


DENSITY_GRIDSIZE = 47  # hexagons across the x range of the density view (plots.HEXBIN_GRIDSIZE: prime, no beat)


def _nonsingular(lo: float, hi: float, expander: float = 0.1, tiny: float = 1e-15) -> tuple[float, float]:
    """A range widened as matplotlib's ``transforms.nonsingular`` widens it for ``hexbin``
    (an empty or non-finite range), so that the bins here are the ones hexbin would lay."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return -expander, expander
    lo, hi = min(lo, hi), max(lo, hi)
    biggest = max(abs(lo), abs(hi))
    if biggest < (1e6 / tiny) * np.finfo(float).tiny or (hi == 0 and lo == 0):
        return -expander, expander
    if hi - lo <= biggest * tiny:
        return lo - expander * abs(lo), hi + expander * abs(hi)
    return lo, hi


class DensityBins:
    """Counts of a conflict diagram's points in fixed bins, added batch by batch.

    Two sets of bins over one range (the finite minimum and maximum of x and y, found before
    the first batch: ``finite_ranges``): the hexagons of matplotlib's ``hexbin`` with
    ``gridsize`` across and ``extent`` this range, in its order and by its arithmetic (so
    ``plots.pareto`` draws from the counts the image hexbin draws from the points), and a square
    ``gridsize`` x ``gridsize`` histogram (``np.histogram2d``'s bins) of all points and of those
    that lift off (the red region).  Points with a non-finite x or y are not counted.
    Memory: 8 * (2 * gridsize^2 / sqrt(3) + 2 * gridsize^2) bytes (about 60 kB at 47), whatever the rows.
    """

    def __init__(
        self, x_range: tuple[float, float], y_range: tuple[float, float], gridsize: int = DENSITY_GRIDSIZE,
        lifts: bool = False,
    ) -> None:  # fmt: skip
        xmin, xmax = _nonsingular(*x_range)
        ymin, ymax = _nonsingular(*y_range)
        self.gridsize = gridsize
        self.extent = (xmin, xmax, ymin, ymax)  # hexbin's extent [units of x and y]
        self.nx, self.ny = gridsize, int(gridsize / math.sqrt(3))
        padding = 1.0e-9 * (xmax - xmin)  # as hexbin pads x
        self._x0 = xmin - padding
        self._sx = ((xmax + padding) - self._x0) / self.nx
        self._sy = (ymax - ymin) / self.ny
        self._n1 = (self.nx + 1) * (self.ny + 1)  # hexagons of the first lattice
        self.hexes = np.zeros(self._n1 + self.nx * self.ny, dtype=np.int64)  # counts, hexbin's order
        self.x_edges = np.linspace(xmin, xmax, gridsize + 1)
        self.y_edges = np.linspace(ymin, ymax, gridsize + 1)
        self.total = np.zeros((gridsize, gridsize), dtype=np.int64)  # [i, j]: x bin i, y bin j
        self.lifted = np.zeros((gridsize, gridsize), dtype=np.int64) if lifts else None
        self.seen = 0  # points given to add
        self.rows = 0  # finite points counted
        self.lifted_rows = 0  # of which lift off

    def add(self, x: np.ndarray, y: np.ndarray, lifts: np.ndarray | None = None) -> None:
        """Count one batch of points (``lifts``: their lift-off flags, if counted)."""
        ok = np.isfinite(x) & np.isfinite(y)
        self.seen += len(x)
        x, y = x[ok], y[ok]
        self.rows += len(x)
        nx, ny = self.nx, self.ny
        ix = (x - self._x0) / self._sx
        iy = (y - self.extent[2]) / self._sy
        ix1, iy1 = np.round(ix).astype(np.int64), np.round(iy).astype(np.int64)
        ix2, iy2 = np.floor(ix).astype(np.int64), np.floor(iy).astype(np.int64)
        i1 = np.where((ix1 >= 0) & (ix1 < nx + 1) & (iy1 >= 0) & (iy1 < ny + 1), ix1 * (ny + 1) + iy1 + 1, 0)
        i2 = np.where((ix2 >= 0) & (ix2 < nx) & (iy2 >= 0) & (iy2 < ny), ix2 * ny + iy2 + 1, 0)
        first = (ix - ix1) ** 2 + 3.0 * (iy - iy1) ** 2 < (ix - ix2 - 0.5) ** 2 + 3.0 * (iy - iy2 - 0.5) ** 2
        self.hexes[: self._n1] += np.bincount(i1[first], minlength=1 + self._n1)[1:]
        self.hexes[self._n1 :] += np.bincount(i2[~first], minlength=1 + nx * ny)[1:]
        g = self.gridsize
        i, j = self._square(x, self.x_edges), self._square(y, self.y_edges)
        inside = (i >= 0) & (i < g) & (j >= 0) & (j < g)
        flat = i[inside] * g + j[inside]
        self.total += np.bincount(flat, minlength=g * g).reshape(g, g)
        if self.lifted is not None and lifts is not None:
            hit = np.asarray(lifts, dtype=bool)[ok]
            self.lifted_rows += int(np.count_nonzero(hit))
            self.lifted += np.bincount(flat[hit[inside]], minlength=g * g).reshape(g, g)

    @staticmethod
    def _square(v: np.ndarray, edges: np.ndarray) -> np.ndarray:
        """Bin index of each value as ``np.histogram2d`` finds it (the last edge closes the last bin)."""
        k = np.searchsorted(edges, v, side="right")
        k[v == edges[-1]] -= 1
        return k - 1

    def hexagons(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centres x, y [units of x and y] and counts of the hexagons holding a point."""
        nx, ny = self.nx, self.ny
        cx = np.concatenate([np.repeat(np.arange(nx + 1.0), ny + 1), np.repeat(np.arange(nx) + 0.5, ny)])
        cy = np.concatenate([np.tile(np.arange(ny + 1.0), nx + 1), np.tile(np.arange(ny) + 0.5, nx)])
        full = self.hexes > 0
        return cx[full] * self._sx + self._x0, cy[full] * self._sy + self.extent[2], self.hexes[full]

    @classmethod
    def of(
        cls, x: np.ndarray, y: np.ndarray, lifts: np.ndarray | None = None, gridsize: int = DENSITY_GRIDSIZE
    ) -> DensityBins:
        """The bins of points held in memory (one batch)."""
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        ok = np.isfinite(x) & np.isfinite(y)
        ranges = [(float(v[ok].min()), float(v[ok].max())) if ok.any() else (math.nan, math.nan) for v in (x, y)]
        bins = cls(ranges[0], ranges[1], gridsize, lifts is not None)
        bins.add(x, y, lifts)
        return bins


def _statistics_range(path: Path, name: str) -> tuple[float, float] | None:
    """The finite minimum and maximum of a float column from the Parquet statistics of every row
    group (NaN is left out of them); None where a row group has none, or they are not finite."""
    import pyarrow.parquet as pq

    lo, hi = math.inf, -math.inf
    try:
        for part in store.dataset_parts(path) if path.is_dir() else [path]:
            with pa.OSFile(str(part)) as source:
                meta = pq.ParquetFile(source).metadata
                j = meta.schema.to_arrow_schema().get_field_index(name)
                for g in range(meta.num_row_groups):
                    column = meta.row_group(g).column(j)
                    if meta.row_group(g).num_rows == 0:
                        continue
                    stats = column.statistics
                    if column.path_in_schema != name or stats is None or not stats.has_min_max:
                        return None
                    low, high = float(stats.min), float(stats.max)
                    if not (math.isfinite(low) and math.isfinite(high)):
                        return None
                    lo, hi = min(lo, low), max(hi, high)
    except (pa.ArrowException, OSError, ValueError, TypeError):
        return None  # the streamed pass reads it, and says what is wrong
    return (lo, hi) if lo <= hi else None


def finite_ranges(
    path: str | Path, names: Sequence[str], batch_rows: int = STREAM_BATCH_ROWS
) -> dict[str, tuple[float, float]]:
    """The smallest and largest finite value of each column: from the Parquet column statistics
    where every row group has them (the footers only), else from one streamed pass over the
    columns lacking them (one batch in memory).  (NaN, NaN) for a column with no finite value."""
    path = Path(path)
    out = {n: r for n in names if (r := _statistics_range(path, n)) is not None}
    rest = [n for n in names if n not in out]
    if rest:
        lo, hi = dict.fromkeys(rest, math.inf), dict.fromkeys(rest, -math.inf)
        for batch in store.iter_batches(path, rest, batch_rows):
            for j, n in enumerate(rest):
                v = batch.column(j).to_numpy(zero_copy_only=False)
                v = v[np.isfinite(v)]
                if len(v):
                    lo[n], hi[n] = min(lo[n], float(v.min())), max(hi[n], float(v.max()))
        out |= {n: (lo[n], hi[n]) if lo[n] <= hi[n] else (math.nan, math.nan) for n in rest}
    return {n: out[n] for n in names}


@dataclass(frozen=True)
class ConflictFront:
    """A conflict diagram of a file too large to hold: its Pareto front with the front rows'
    parameters, the density of all its points in fixed bins, and counts (``stream_front``)."""

    points: ConflictPoints  # the front's rows only, in file order (``front`` all True)
    rows: np.ndarray  # int64, shape (k,): their row numbers in the file (dataset: across its partitions)
    n_rows: int  # rows of the file
    density: DensityBins | None  # None unless asked for
    lifts_off: int | None  # rows that lift off; None where the file has no such column


def stream_front(
    path: str | Path,
    x: str,
    y: str,
    *,
    density: bool = True,
    gridsize: int = DENSITY_GRIDSIZE,
    batch_rows: int = STREAM_BATCH_ROWS,
    at: Mapping[str, float] | None = None,
) -> ConflictFront:
    """The Pareto front of (x, y), both minimised, of a grid or frequency file or a dataset,
    read batch by batch, and (``density``) the points' counts in fixed bins.

    The front of a union is the front of the union of the parts' fronts (a dominated point is
    dominated by a point of some part's front: dominance is transitive), so each batch's own
    front (``pareto_mask``) is merged into the running one and only that is kept, with each
    row's parameters, lift-off flag and row number.  Ties and NaN as ``pareto_mask`` treats
    them: equal points are all kept, a row with NaN in x or y is never on the front.  The bins'
    range comes first (``finite_ranges``: the column statistics, else one streamed pass).

    Parameters
    ----------
    path : str or Path
        A grid or frequency file or a dataset folder.
    x, y : str
        The comfort and the road-holding metric (columns of the file).
    density : bool
        Also count every point in ``DensityBins`` of ``gridsize``.
    batch_rows : int
        Rows read per batch.
    at : mapping, optional
        Swept parameters and the level (exactly a grid level) each must have: only those rows
        are binned and can be on the front (one operating level of a file that sweeps the road
        or the speed, ``operating_swept``); the bins' range stays the whole file's.

    Returns
    -------
    front : ConflictFront

    Notes
    -----
    Memory, for k rows on the front, d swept parameters and b = ``batch_rows``: 8 * (d + 4) * k
    bytes for the front, one batch of the d + 3 columns read and the temporaries of its front
    and its bins, at most ``FRONT_BYTES_PER_BATCH_ROW`` * b bytes together, and the bins
    (about 60 kB).  No column is ever held whole (8 bytes a row).
    """
    path = Path(path)
    levels, has_lifts = _conflict_columns(path, x, y)
    swept = list(levels)
    bins = None
    if density:
        ranges = finite_ranges(path, [x, y], batch_rows)
        bins = DensityBins(ranges[x], ranges[y], gridsize, has_lifts)
    columns = [x, y, *(["lifts_off"] if has_lifts else []), *swept]
    first = 3 if has_lifts else 2  # index of the first parameter column
    keep = _empty_front(len(swept))
    start = lifted = 0
    at = _checked_levels(at, swept)
    for batch in store.iter_batches(path, columns, batch_rows):
        values = [batch.column(i).to_numpy(zero_copy_only=False) for i in range(len(columns))]
        rows = np.arange(start, start + batch.num_rows, dtype=np.int64)
        start += batch.num_rows
        if at:
            values, rows = _rows_at(values, rows, at, [values[first + swept.index(p)] for p in at])
        bx, by = np.asarray(values[0], dtype=np.float64), np.asarray(values[1], dtype=np.float64)
        lifts = np.asarray(values[2], dtype=bool) if has_lifts else np.zeros(len(bx), dtype=bool)
        if has_lifts:
            lifted += int(np.count_nonzero(lifts))
        if bins is not None:
            bins.add(bx, by, lifts if has_lifts else None)
        take = np.flatnonzero(pareto_mask(bx, by))
        here = [bx[take], by[take], lifts[take], rows[take], *(np.asarray(v[take], float) for v in values[first:])]
        keep = _merged_front(keep, here)
    points = ConflictPoints(
        x_name=x, y_name=y, x=keep[0], y=keep[1], params=dict(zip(swept, keep[4:], strict=True)), levels=levels,
        front=np.ones(len(keep[0]), dtype=bool), lifts_off=keep[2] if has_lifts else None,
    )  # fmt: skip
    return ConflictFront(points, keep[3], start, bins, lifted if has_lifts else None)


def _empty_front(n_swept: int) -> list[np.ndarray]:
    """A running front with no point yet: x, y, lift-off flags, row numbers, then the swept
    parameters' values."""
    keep: list[np.ndarray] = [np.empty(0), np.empty(0), np.empty(0, dtype=bool), np.empty(0, dtype=np.int64)]
    return keep + [np.empty(0) for _ in range(n_swept)]


def _checked_levels(at: Mapping[str, float] | None, swept: Sequence[str]) -> dict[str, float]:
    """``at`` as a dict, each of its parameters one of ``swept`` (else ``ParameterError``)."""
    at = dict(at or {})
    for name in at:
        if name not in swept:
            raise ParameterError(f"{name!r} was not swept in this file; swept: {', '.join(swept)}")
    return at


def _rows_at(
    values: list[np.ndarray], rows: np.ndarray, at: Mapping[str, float], columns: Sequence[np.ndarray]
) -> tuple[list[np.ndarray], np.ndarray]:
    """A batch's columns and row numbers cut to the rows where each column of ``columns`` (the
    batch's columns of the parameters of ``at``, in its order) has its level in ``at``."""
    sel = np.logical_and.reduce([np.asarray(c) == v for c, v in zip(columns, at.values(), strict=True)])
    return [np.asarray(v)[sel] for v in values], rows[sel]


def _merged_front(keep: list[np.ndarray], here: list[np.ndarray]) -> list[np.ndarray]:
    """The front of two sets of rows, each given as columns (x, y first, then anything carried
    along): the running front ``keep`` and one batch's own front ``here``."""
    merged = [np.concatenate([k, h]) for k, h in zip(keep, here, strict=True)]
    on = pareto_mask(merged[0], merged[1])
    return [m[on] for m in merged]


FRONT_BYTES_PER_BATCH_ROW = 400  # [bytes] stream_front's bound on a batch and its temporaries, per row read


def slice_points(
    path: str | Path, x: str, y: str, a: str, b: str, at: Mapping[str, float] | None = None
) -> tuple[ConflictPoints, dict[str, float]]:
    """The rows of the carpet of ``a`` and ``b``: every other swept parameter held at its level
    (``carpet_held``: ``at`` snapped, else the centre), read alone, as ``load_slice`` reads a
    surface (pyarrow.dataset with a filter on the held levels: row groups outside skipped by
    their statistics; only the parameters, x, y and ``lifts_off`` read).

    Returns
    -------
    points : ConflictPoints
        The slice's rows in file order; ``front`` is the slice's own front.  ``carpet_slice(points,
        a, b, held)`` gives the carpet ``carpet_slice`` gives from the whole file.
    held : dict
        The level of each held parameter.  Memory: the slice's rows (n_a * n_b for a full grid).
    """
    import pyarrow.compute as pc
    import pyarrow.dataset as ds
    import pyarrow.fs

    path = Path(path)
    levels, has_lifts = _conflict_columns(path, x, y)
    held = carpet_held(levels, a, b, at)
    columns = [*levels, *dict.fromkeys([x, y]), *(["lifts_off"] if has_lifts else [])]
    files = [str(p) for p in store.dataset_parts(path)] if path.is_dir() else [str(path)]
    condition = None
    for p, value in held.items():
        term = pc.field(p) == value
        condition = term if condition is None else condition & term
    try:
        source = ds.dataset(files, format="parquet", filesystem=pyarrow.fs.LocalFileSystem())
        table = source.to_table(columns=columns, filter=condition)
    except (pa.ArrowException, OSError) as err:
        raise ParameterError(f"{path}: damaged file, reading it failed ({_one_line(err)})") from None
    if table.num_rows == 0:  # the levels come from the metadata: rows that do not hold them are not the grid it says
        levels = ", ".join(f"{p} = {v:g}" for p, v in held.items())
        raise ParameterError(
            f"{path}: no rows at the levels its metadata lists for the slice ({levels}); "
            "the file's rows and its axes disagree (a damaged file?)"
        )
    xs = table[x].to_numpy(zero_copy_only=False).astype(np.float64)
    ys = table[y].to_numpy(zero_copy_only=False).astype(np.float64)
    points = ConflictPoints(
        x_name=x,
        y_name=y,
        x=xs,
        y=ys,
        params={p: table[p].to_numpy(zero_copy_only=False).astype(np.float64) for p in levels},
        levels=levels,
        front=pareto_mask(xs, ys),
        lifts_off=table["lifts_off"].to_numpy(zero_copy_only=False).astype(bool) if has_lifts else None,
    )
    return points, held


def front_and_slice_table(front: ConflictPoints, part: ConflictPoints) -> pa.Table:
    """``--data`` of a large grid: the front's rows (``on_front`` true) and the rows of a slice
    (``slice_points``) not on it (false), each once, sorted by the swept parameters in grid order
    (the file's order for a grid file), as ``conflict_table``."""
    names = list(front.params)
    on = {tuple(v) for v in zip(*(front.params[p] for p in names), strict=True)}
    extra = np.array([tuple(v) not in on for v in zip(*(part.params[p] for p in names), strict=True)], dtype=bool)
    extra = extra.reshape(len(part.x))

    def join(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.concatenate([u, v[extra]])

    both = ConflictPoints(
        x_name=front.x_name,
        y_name=front.y_name,
        x=join(front.x, part.x),
        y=join(front.y, part.y),
        params={p: join(front.params[p], part.params[p]) for p in names},
        levels=front.levels,
        front=np.concatenate([np.ones(len(front.x), dtype=bool), np.zeros(int(extra.sum()), dtype=bool)]),
        lifts_off=None if front.lifts_off is None else join(front.lifts_off, part.lifts_off),
    )
    order = np.lexsort([both.params[p] for p in reversed(names)]) if names else np.arange(len(both.x))
    return conflict_table(both, order, both.front[order])
