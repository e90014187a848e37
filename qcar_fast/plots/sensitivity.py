"""Sensitivity figures: a metric's surface over two swept parameters and the main-effect curves."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from qcar_fast.analysis import GridArrays, log_spaced, main_effects, middle_level
from qcar_fast.model import ParameterError
from qcar_fast.plots.common import (
    HELD_DIGITS,
    LIFT_COLOUR,
    LIFT_METRIC,
    LINESTYLES,
    PRETTY,
    SUBTITLE_WIDTH,
    _held_words,
    _unit_suffix,
    _wrap,
    centre_levels,
    conditions_text,
    label,
    number,
)

SURFACE_CMAP = "viridis"  # perceptually uniform, monotonic lightness


def _slice(grid: GridArrays, column: str, x: str, y: str, at: Mapping[str, float]) -> np.ndarray:
    """``column`` over the levels of x (columns) and y (rows), the other swept parameters at ``at``."""
    index: list[int | slice] = []
    for p in grid.swept:
        if p in (x, y):
            index.append(slice(None))
        else:
            hits = np.flatnonzero(grid.levels[p] == at[p])
            if not hits.size:
                raise ParameterError(f"{p} = {at[p]:g} is not a level of this grid (levels: {grid.levels[p]})")
            index.append(int(hits[0]))
    values = np.asarray(grid.metrics[column][tuple(index)], dtype=np.float64)
    values = values.T if grid.swept.index(x) < grid.swept.index(y) else values  # rows follow y
    return values[np.argsort(grid.levels[y], kind="stable")][:, np.argsort(grid.levels[x], kind="stable")]


SURFACE_FINE = 240  # fine cells across each axis of a surface's colour map (at least; a whole number per step)
CONTOUR_LABEL_SIZE = 7  # [points] contour labels
CONTOUR_LABEL_MIN_LENGTH = 0.12  # [axes fraction] a shorter piece of contour is not labelled (no room)


def _contour_labels(ax: plt.Axes, lines: object) -> list:
    """One label per piece of contour line, placed at its point farthest inside the frame
    (in axes fractions, so log axes too) and away from the labels placed before it; a label whose
    box would still cross the frame or another label is removed.  Returns the labels kept."""
    to_axes = ax.transData + ax.transAxes.inverted()
    chosen: list[np.ndarray] = []
    positions = []
    segments = [seg for path in lines.get_paths() for seg in path.to_polygons(closed_only=False) if len(seg) > 1]
    for data in segments:  # each piece of each level: a level may cross the slice more than once
        frac = to_axes.transform(data)
        if np.sum(np.hypot(*np.diff(frac, axis=0).T)) < CONTOUR_LABEL_MIN_LENGTH:
            continue
        inside = np.min(np.column_stack([frac, 1 - frac]), axis=1)  # distance to the nearest edge of the frame
        apart = np.min([np.hypot(*(frac - c).T) for c in chosen], axis=0) if chosen else np.ones(len(frac))
        k = int(np.argmax(np.minimum(inside, 0.5 * apart)))
        chosen.append(frac[k])
        positions.append(tuple(data[k]))
    if not positions:
        return []
    texts = ax.clabel(lines, fontsize=CONTOUR_LABEL_SIZE, fmt=lambda v: number(v, 3), manual=positions, inline=True)
    ax.figure.canvas.draw()
    renderer = ax.figure.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    kept = []
    for t in list(texts):
        box = t.get_window_extent(renderer).padded(2.0)  # [px] clear of the frame, not touching it
        inside = frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
        if inside and not any(box.overlaps(k.get_window_extent(renderer)) for k in kept):
            kept.append(t)
        else:
            t.remove()
    return kept


def subcells(n: int) -> int:
    """Fine cells per step between two of an axis's ``n`` levels in a surface's colour map."""
    return max(1, -(-SURFACE_FINE // max(n - 1, 1)))


def _fine_axis(v: np.ndarray, log: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A fine axis over sorted levels ``v``: ``subcells`` cells per step, centred on every level
    too (so the map holds the file's value there), the outer edges exactly at the first and last
    level; (centres, edges, levels) in the interpolation coordinate (log for a log axis)."""
    u = np.log(v) if log else np.asarray(v, dtype=np.float64)
    k = subcells(len(v))
    centres = np.concatenate([np.linspace(a, b, k + 1)[:-1] for a, b in zip(u[:-1], u[1:], strict=True)] + [u[-1:]])
    edges = np.concatenate([u[:1], 0.5 * (centres[1:] + centres[:-1]), u[-1:]])
    return centres, edges, u


def _fine_values(xs: np.ndarray, ys: np.ndarray, values: np.ndarray, logs: tuple[bool, bool]) -> tuple:
    """The slice's values interpolated linearly (in log coordinates on a log axis) onto fine
    cells that cover exactly the swept range: (x edges, y edges, values) for ``pcolormesh``.  A
    value at a level is the file's own; between levels it is drawn from its neighbours only."""
    cx, ex, ux = _fine_axis(xs, logs[0])
    cy, ey, uy = _fine_axis(ys, logs[1])
    rows = np.array([np.interp(cx, ux, row) for row in values])  # along x, per level of y
    fine = np.array([np.interp(cy, uy, col) for col in rows.T]).T  # then along y
    back = (np.exp if logs[0] else np.asarray), (np.exp if logs[1] else np.asarray)
    return back[0](ex), back[1](ey), fine


def surface(
    grid: GridArrays,
    x: str,
    y: str,
    z: str,
    at: Mapping[str, float] | None = None,
    note: str = "",
    requested: Mapping[str, float] | None = None,
) -> Figure:
    """Heat map with contour lines of metric z over parameters x and y, the other swept
    parameters held at grid levels.

    Parameters
    ----------
    grid : GridArrays
        The file's grid (``analysis.load_grid``); if it holds ``tire_load_ratio_peak`` the
        lift-off boundary (that ratio = 1) is drawn in red wherever the slice crosses it, and the
        subtitle says so when every or no combination shown lifts off.
    x, y : str
        Swept parameters on the horizontal and vertical axis; the axes span exactly their
        swept range (log-scaled for a log-spaced axis).
    z : str
        Metric shown in colour.
    at : mapping, optional
        Level of each other swept parameter (already a grid level, e.g. ``analysis.nearest_levels``);
        a parameter not given is held at its middle level (``centre_levels``).
    note : str
        A line added to the subtitle.
    requested : mapping, optional
        The values asked for before they were snapped to the levels in ``at``: the subtitle says
        'mu = 39.74 kg (nearest level to 40 kg)', once.

    The colour is the metric at the grid's points, interpolated linearly between them onto fine
    cells (``_fine_values``: colours of the colour bar, unlike Gouraud shading's blend of
    RGB), so that the map covers exactly the swept range with no half cells at its edges; every
    contour level carries one label inside the frame (``_contour_labels``).  The subtitle names
    the held levels, the operating conditions and what differs from the paper (``conditions_text``).
    """
    for name in (x, y):
        if name not in grid.swept:
            raise ParameterError(f"{name!r} was not swept in this file; swept: {', '.join(grid.swept)}")
    if x == y:
        raise ParameterError("--x and --y must be different parameters")
    held_levels = {p: grid.levels[p] for p in grid.swept if p not in (x, y)}
    at = {**centre_levels(held_levels), **(at or {})}
    values = _slice(grid, z, x, y, at)
    fig, ax = plt.subplots(figsize=(6.8, 5.6), layout="constrained")
    xs, ys = (np.sort(np.asarray(grid.levels[p], dtype=np.float64)) for p in (x, y))
    logs = log_spaced(xs), log_spaced(ys)
    if min(len(xs), len(ys)) >= 2 and np.isfinite(values).all():
        mesh = ax.pcolormesh(*_fine_values(xs, ys, values, logs), shading="flat", cmap=SURFACE_CMAP)
    else:  # a single level or a hole: one flat cell per point, clipped to the swept range
        mesh = ax.pcolormesh(xs, ys, values, shading="nearest", cmap=SURFACE_CMAP)
    lines = None
    if min(len(xs), len(ys)) >= 3 and np.isfinite(values).all() and np.ptp(values) > 0:
        lines = ax.contour(xs, ys, values, levels=8, colors="white", linewidths=0.7)
    notes = [note] if note else []
    handles = _lift_off_boundary(ax, grid, x, y, at, notes) if LIFT_METRIC in grid.metrics else []
    cbar = fig.colorbar(mesh, ax=ax)
    cbar.set_label(label(z))
    ax.set_xlabel(label(x))
    ax.set_ylabel(label(y))
    _swept_range_axes(ax, xs, ys, logs)
    requested = requested or {}
    held = [_held_words(p, at[p], held_levels[p], requested.get(p)) for p in held_levels]
    conditions = conditions_text(grid.fixed)
    said = [*held, conditions] if conditions else held
    subtitle = _wrap(", ".join(said), SUBTITLE_WIDTH) if said else ""
    lines_ = [subtitle, *(_wrap(n, SUBTITLE_WIDTH) for n in notes)]
    fig.suptitle(f"{PRETTY.get(z, z)} over {x} and {y}", fontsize=10)
    ax.set_title("\n".join(t for t in lines_ if t), fontsize=7.5)
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=7.5, frameon=False)
    if lines is not None:  # labels last: in the final layout
        _contour_labels(ax, lines)
    return fig


def _lift_off_boundary(
    ax: plt.Axes, grid: GridArrays, x: str, y: str, at: Mapping[str, float], notes: list[str]
) -> list:
    """Draw where the slice lifts the wheel off (``LIFT_METRIC`` = 1: a dashed red boundary, the
    side beyond it hatched) and return the legend's handles for it; when the whole slice is on
    one side, add a line saying so to ``notes`` instead."""
    handles: list = []
    xs, ys = (np.sort(np.asarray(grid.levels[p], dtype=np.float64)) for p in (x, y))
    ratio = np.ma.masked_invalid(_slice(grid, LIFT_METRIC, x, y, at))
    finite = ratio.compressed()
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (np.nan, np.nan)
    if lo < 1.0 <= hi:  # the boundary lies in the slice (contact tire: the ratio saturates at 1)
        level = 1.0 if hi > 1.0 else 1.0 - 1e-9
        boundary = ax.contour(xs, ys, ratio, levels=[level], colors=LIFT_COLOUR, linewidths=1.8, linestyles="--")
        boundary.set_gid("lift-off")
        with plt.rc_context({"hatch.color": LIFT_COLOUR, "hatch.linewidth": 0.6}):
            side = ax.contourf(xs, ys, ratio, levels=[level, np.inf], colors="none", hatches=["///"])
        side.set_gid("lift-off side")
        handles += [
            Line2D([], [], color=LIFT_COLOUR, linestyle="--", linewidth=1.8,
                   label="lift-off boundary: peak tire load ratio = 1"),
            Patch(facecolor="none", edgecolor=LIFT_COLOUR, hatch="///", linewidth=0,
                  label="wheel leaves the ground (ratio > 1)"),
        ]  # fmt: skip
    elif lo >= 1.0:
        notes.append(
            f"every combination shown lifts the wheel off (peak tire load ratio {number(lo, 3)} to {number(hi, 3)})"
        )
    elif hi < 1.0:
        notes.append(f"no combination shown lifts the wheel off (peak tire load ratio at most {number(hi, 3)})")
    return handles


def _swept_range_axes(ax: plt.Axes, xs: np.ndarray, ys: np.ndarray, logs: tuple[bool, bool]) -> None:
    """Axes that span exactly the swept levels ``xs`` and ``ys``, log-scaled where ``logs`` says."""
    for levels, log, axis, set_scale, set_lim in (
        (xs, logs[0], ax.xaxis, ax.set_xscale, ax.set_xlim),
        (ys, logs[1], ax.yaxis, ax.set_yscale, ax.set_ylim),
    ):
        if log:  # plain numbers at 1, 2 and 5 per decade, not 3x10^3
            set_scale("log")
            axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(FuncFormatter(lambda v, _: number(v, 3)))
            axis.set_minor_formatter(NullFormatter())
        set_lim(float(levels[0]), float(levels[-1]))  # the swept range: no padding beyond the data


EFFECT_MARKER_LEVELS = 12  # a curve of at most this many levels marks them; a finer one is a plain line


def effects(grid: GridArrays, metrics: Sequence[str]) -> Figure:
    """Main-effect curves: one panel per metric, one curve per swept parameter, against the
    parameter relative to its default level (``analysis.middle_level``, the lower middle for an
    even count, as every other figure holds it), so that the curves share a dimensionless axis.
    Levels are marked on coarse grids only; one legend for the figure, under the panels; the
    title lists the operating conditions and what differs from the paper (``conditions_text``)."""
    n = len(metrics)
    cols = 2 if n == 4 else min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.1 * rows + 0.9), squeeze=False, layout="constrained")
    for ax, m in zip(axes.flat, metrics, strict=False):
        curves = main_effects(grid.metrics[m])
        for i, (p, curve) in enumerate(zip(grid.swept, curves, strict=True)):
            levels = np.asarray(grid.levels[p], dtype=np.float64)
            centre = middle_level(levels)
            marker = "o" if len(levels) <= EFFECT_MARKER_LEVELS else None
            ax.plot(levels / centre, curve, LINESTYLES[i % len(LINESTYLES)], marker=marker, markersize=3.5,
                    color=f"C{i}", label=f"{p} / {number(centre, HELD_DIGITS)}{_unit_suffix(p)}")  # fmt: skip
        ax.set_xlabel("parameter / its default level [-]")
        ax.set_ylabel(label(m))
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    handles, names = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncols=min(len(names), 4), fontsize=8, frameon=False,
               title="each parameter divided by its default level (the middle one; the lower middle for an even count)",
               title_fontsize=7.5)  # fmt: skip
    held = conditions_text(grid.fixed)
    fig.suptitle(
        "Main effects: mean of each metric at each level of one parameter" + (f"\n({held})" if held else ""),
        fontsize=10,
    )
    return fig
