"""Figures from tables: sensitivity surfaces, main-effect curves, the comfort/road-holding
conflict diagram and time histories.

Plots only: every function takes numbers already computed (``analysis``, ``simulate``) and
returns a matplotlib Figure, drawn with the Agg backend; nothing here integrates.  Axes carry
units; colour maps are perceptually uniform and monotonic in lightness (viridis, cividis) so
they survive greyscale printing.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.cm import ScalarMappable  # noqa: E402
from matplotlib.colors import ListedColormap, Normalize  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter  # noqa: E402

from qcar_fast import store  # noqa: E402
from qcar_fast.analysis import (  # noqa: E402
    OPERATING,
    DensityBins,
    GridArrays,
    log_spaced,
    main_effects,
    middle_level,
    unit,
)
from qcar_fast.metrics import FREQUENCY_METRICS, METRICS  # noqa: E402
from qcar_fast.model import PARAMETERS, ParameterError  # noqa: E402
from qcar_fast.road import iso8608_class  # noqa: E402

SURFACE_CMAP = "viridis"  # perceptually uniform, monotonic lightness
FIG_DPI = 150  # PNG resolution
SCATTER_MAX_POINTS = 20_000  # above this the conflict diagram shows point density, not markers
AIRBORNE_LABEL = "tire force F <= 0: off the ground (glued tire: would be)"
LINESTYLES = ("-", "--", ":", "-.")  # so overlaid curves differ without colour too

# Axis words of every parameter and metric column, from their registries (``label``).
PRETTY = {
    name: spec.label
    for registry in (PARAMETERS, FREQUENCY_METRICS, METRICS)
    for name, spec in registry.items()
    if spec.label
}


def label(column: str) -> str:
    """Axis label with unit, e.g. 'suspension stiffness k1 [N/m]'; '[-]' for a dimensionless column
    (``store.unit_label``)."""
    return f"{PRETTY.get(column, column)} [{store.unit_label(unit(column))}]"


def number(value: float, digits: int = 6) -> str:
    """A number as engineers write it: never in exponent notation.

    Whole numbers print whole (16000, 170000); others with ``digits`` significant digits, trailing
    zeros dropped (40.0505, 0.1, 0.000015): the digits of ``:g`` without its ``e+04``.
    """
    value = float(value)
    if not np.isfinite(value):
        return "n/a"
    if value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return np.format_float_positional(value, precision=digits, unique=False, fractional=False, trim="-")


def _unit_suffix(column: str) -> str:
    """' kg' after a value of ``column``; nothing after a dimensionless one."""
    return f" {unit(column)}" if unit(column) != "1" else ""


def fixed_text(fixed: Mapping[str, float], digits: int = 6) -> str:
    """'mu = 40 kg, k2 = 170000 N/m, rebound_ratio = 1': names, values (``number`` with
    ``digits`` significant digits) and units, no unit after a dimensionless value."""
    return ", ".join(f"{k} = {number(v, digits)}" + (f" {unit(k)}" if unit(k) != "1" else "") for k, v in fixed.items())


HELD_DIGITS = 4  # significant digits of a held level in a title (39.95 kg, not 39.9495 kg)


def conditions_text(fixed: Mapping[str, float]) -> str:
    """What a figure's reader needs of the fixed parameters: the operating conditions (the road,
    'ISO 8608 class C road, speed = 20 m/s', 'step_height = 0.1 m') and the vehicle and law
    parameters that differ from the paper's (``model.PARAMETERS`` defaults: ms = 255 kg, k2 =
    170000 N/m, b2 = 0, symmetric damper, no bump stop are not listed)."""
    parts = []
    for p, v in fixed.items():
        if p == "gd0" and iso8608_class(v):
            parts.insert(0, f"ISO 8608 class {iso8608_class(v)} road")
        elif p in OPERATING:
            parts.append(fixed_text({p: v}, HELD_DIGITS))
    design = [p for p, v in fixed.items() if p not in OPERATING and PARAMETERS[p].default != (float(v),)]
    return ", ".join(parts + [fixed_text({p: fixed[p]}, HELD_DIGITS) for p in design])


def held_text(held: Mapping[str, float], levels: Mapping[str, np.ndarray] | None = None) -> str:
    """The held levels as every figure's title says them: 'mu = 39.95 kg (lower middle of 100
    levels)', four significant digits, the words when a value is the default level
    (``analysis.middle_level``) of its ``levels``."""
    levels = levels or {}
    return ", ".join(_held_words(p, v, levels.get(p)) for p, v in held.items())


def save(fig: Figure, path: str | Path, force: bool = False) -> Path:
    """Write ``fig`` (PNG by default; SVG or PDF by extension) and close it; an existing file
    is replaced only with ``force``."""
    path = Path(path)
    store.check_suffix(path, store.FIGURE_SUFFIXES, "figures")
    store.check_writable(path, force)
    try:
        with store.atomic_path(path, force) as tmp:
            fig.savefig(tmp, dpi=FIG_DPI, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path


LIFT_METRIC = "tire_load_ratio_peak"  # the lift-off boundary is its level 1 (dynamic unloading = static load)
LIFT_COLOUR = "tab:red"  # lift-off, and only lift-off, is drawn in red
SUBTITLE_WIDTH = 100  # characters per line of a surface's subtitle before it wraps


def _wrap(text: str, width: int) -> str:
    """``textwrap.fill`` that breaks lines only after the commas of 'name = value unit, ...'."""
    groups = [g.replace(" ", "\u00a0") for g in text.split(", ")]
    return textwrap.fill(", ".join(groups), width).replace("\u00a0", " ")


def centre_levels(levels: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Per parameter, its middle grid level (``analysis.middle_level``): of n sorted levels the
    ((n - 1) // 2)-th, i.e. the centre for odd n and the lower of the two middle levels for even n
    (100 levels over 35..45 kg: 39.9495 kg; there is no level at 40).  Always a real level."""
    return {p: middle_level(v) for p, v in levels.items()}


def _held_words(p: str, value: float, levels: np.ndarray | None, requested: float | None = None) -> str:
    """'mu = 40 kg (middle of 3 levels)' when ``value`` is the middle level of ``levels``; 'mu =
    39.74 kg (nearest level to 40 kg)' when it was snapped from ``requested``."""
    text = fixed_text({p: value}, HELD_DIGITS)
    if requested is not None and requested != value:
        text += f" (nearest level to {number(requested, HELD_DIGITS)}{_unit_suffix(p)})"
    elif levels is not None and len(levels) > 1 and value == centre_levels({p: levels})[p]:
        n = len(levels)
        text += f" (middle of {n} levels)" if n % 2 else f" (lower middle of {n} levels)"
    return text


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


LABEL_MAX_POINTS = 30  # at most this many points: each is labelled with its parameter values
HEXBIN_GRIDSIZE = 47  # hexagons across the x range of the density view (prime: no beat with a grid's n)
DENSITY_CMAP = "Greys"  # density of combinations, light to dark; colour is kept for lines and lift-off
CARPET_MAX_LINES = 9  # lines drawn per family at most; a larger grid shows every k-th level, both ends kept
CARPET_COLOURS = ("tab:blue", "tab:orange")  # lines of constant a, of constant b
CARPET_STYLES = ("-", "--")  # and their line styles, so the families differ in greyscale too
LIFT_OFF_COLOUR = "tab:red"  # used for lift-off only, and only where some but not all combinations lift off
FRONT_COLOUR = "black"
LABEL_BOX = {"boxstyle": "round,pad=0.1", "facecolor": "white", "edgecolor": "none", "alpha": 0.75}  # behind labels


def _thin(n: int, most: int) -> np.ndarray:
    """Indices of at most ``most`` of ``n`` levels, evenly spaced, first and last included."""
    if n <= most:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, most)).astype(int))


LIFT_OFF_WORDS = {  # tire law -> (a lift-off marker's legend text, the reason said when every combination lifts off)
    "linear": ("linear model predicts lift-off", "glued linear tire: its force would turn negative; lifts_off"),
    "contact": ("wheel leaves the ground", "contact tire: the wheel is off the ground for a while; lifts_off"),
}


def _lift_words(tire: str) -> tuple[str, str]:
    return LIFT_OFF_WORDS.get(tire, LIFT_OFF_WORDS["linear"])


def _lift_off_note(lifts_off: np.ndarray | None, tire: str = "linear") -> tuple[bool, str]:
    """Whether lift-off is worth a colour (some but not all combinations), and the sentence for
    the title when it is not (all, or none, lift off), in the words of the file's tire law."""
    if lifts_off is None or len(lifts_off) == 0:
        return False, ""
    return _lift_off_counts(len(lifts_off), int(np.count_nonzero(lifts_off)), tire)


def _lift_off_counts(n: int, n_lift: int, tire: str = "linear") -> tuple[bool, str]:
    """``_lift_off_note`` from the counts: n combinations, n_lift of which lift off."""
    if n == 0:
        return False, ""
    if n_lift == n:
        return False, f"every one of the {n_lift:,} combinations lifts the wheel off ({_lift_words(tire)[1]})"
    if n_lift == 0:
        return False, "no combination lifts the wheel off"
    return True, ""


def point_labels(params: Mapping[str, np.ndarray], rows: np.ndarray | None = None) -> tuple[list[str], str]:
    """Short labels of points, their parameter values joined by '/' (``16000/1000/35``), and
    the key that says what they are (``k1 / b1 / mu [N/m / N*s/m / kg]``)."""
    names = list(params)
    take = slice(None) if rows is None else rows
    columns = [np.asarray(params[p])[take] for p in names]
    texts = ["/".join(f"{v:g}" for v in values) for values in zip(*columns, strict=True)]
    key = " / ".join(names) + " [" + " / ".join(unit(p) for p in names) + "]"
    return texts, key


def _label_points(ax: plt.Axes, x: np.ndarray, y: np.ndarray, texts: Sequence[str], fontsize: float = 6.0) -> None:
    """Annotate each point with its text, choosing for each (left to right) the first of six
    offsets whose box overlaps neither a label already placed nor a point."""
    ax.autoscale_view()
    ax.figure.canvas.draw()  # limits and transforms as they will be drawn
    to_px = ax.transData.transform
    points = to_px(np.column_stack([x, y]))
    scale = ax.figure.dpi / 72.0  # pixels per point
    renderer = ax.figure.canvas.get_renderer()
    placed = [tuple(t.get_window_extent(renderer).extents) for t in ax.texts if t.get_visible()]  # carpet labels
    offsets = (
        (4, 2, "left", "bottom"),
        (4, -2, "left", "top"),
        (-4, 2, "right", "bottom"),
        (-4, -2, "right", "top"),
        (0, 5, "center", "bottom"),
        (0, -5, "center", "top"),
    )
    for k in np.argsort(x, kind="stable"):
        px, py = points[k]
        w, h = 0.6 * fontsize * len(texts[k]) * scale, 1.2 * fontsize * scale
        choice = offsets[0]
        for dx, dy, ha, va in offsets:
            x0 = px + dx * scale - {"right": w, "center": w / 2}.get(ha, 0.0)
            y0 = py + dy * scale - (h if va == "top" else 0.0)
            box = (x0, y0, x0 + w, y0 + h)
            hits_label = any(box[0] < b[2] and b[0] < box[2] and box[1] < b[3] and b[1] < box[3] for b in placed)
            others = np.delete(points, k, axis=0)
            inside_x = (others[:, 0] > box[0]) & (others[:, 0] < box[2])
            hits_point = bool(np.any(inside_x & (others[:, 1] > box[1]) & (others[:, 1] < box[3])))
            if not (hits_label or hits_point):
                choice = (dx, dy, ha, va)
                break
        dx, dy, ha, va = choice
        x0 = px + dx * scale - {"right": w, "center": w / 2}.get(ha, 0.0)
        y0 = py + dy * scale - (h if va == "top" else 0.0)
        placed.append((x0, y0, x0 + w, y0 + h))
        ax.annotate(texts[k], (x[k], y[k]), xytext=(dx, dy), textcoords="offset points", ha=ha, va=va,
                    fontsize=fontsize, color="0.25", gid="point-label")  # fmt: skip


def _level_text(levels: np.ndarray, i: int) -> str:
    """Level i of a grid axis as a carpet label: rounded to a tenth of the spacing between
    levels, as an engineer reads a carpet (16000, 17030, not 17025.6; the exact values are in
    --data), never in exponent notation."""
    value = float(levels[i])
    steps = np.diff(np.sort(levels))
    step = float(steps[steps > 0].min()) if np.any(steps > 0) else abs(value) or 1.0
    digits = -int(np.floor(np.log10(step / 10.0)))  # decimals kept (negative: tens, hundreds dropped)
    text = f"{round(value, digits):.{max(0, digits)}f}"
    return text.rstrip("0").rstrip(".") if "." in text else text


def _end_label(ax: plt.Axes, xs: np.ndarray, ys: np.ndarray, text: str, colour: str, gid: str) -> object | None:
    """Label a line at its first finite point, pushed outwards along the line's direction there."""
    ok = np.flatnonzero(np.isfinite(xs) & np.isfinite(ys))
    if len(ok) == 0:
        return None
    x0, y0 = xs[ok[0]], ys[ok[0]]
    dx = dy = 0.0
    if len(ok) > 1:  # direction from the second point to the first, in axes fractions
        (x_lo, x_hi), (y_lo, y_hi) = ax.get_xlim(), ax.get_ylim()
        dx = (x0 - xs[ok[1]]) / ((x_hi - x_lo) or 1.0)
        dy = (y0 - ys[ok[1]]) / ((y_hi - y_lo) or 1.0)
    norm = float(np.hypot(dx, dy)) or 1.0
    dx, dy = 5.0 * dx / norm, 5.0 * dy / norm
    return ax.annotate(text, (x0, y0), xytext=(dx, dy), textcoords="offset points", fontsize=7, color=colour,
                       ha="right" if dx < -1 else ("left" if dx > 1 else "center"),
                       va="top" if dy < -1 else ("bottom" if dy > 1 else "center"), gid=gid, zorder=6,
                       bbox=LABEL_BOX)  # fmt: skip


LABEL_NUDGE = 6.0  # [points] offset of a label moved off its line's end (above, below, beside the point)


LINE_SAMPLE_PX = 2.0  # [px] spacing of the points at which a label's box is tested against the lines


def _line_points(ax: plt.Axes) -> np.ndarray:
    """Points every ``LINE_SAMPLE_PX`` along every drawn line of ``ax`` (the carpet, the front),
    and its markers, in display pixels, shape (n, 2)."""
    out = [np.empty((0, 2))]
    for line in ax.lines:
        xy = np.column_stack([line.get_xdata(), line.get_ydata()]).astype(np.float64)
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        if not len(xy):
            continue
        px = ax.transData.transform(xy)
        out.append(px)
        if line.get_linestyle() in ("None", "", " ") or len(px) < 2:
            continue
        for a, b in zip(px[:-1], px[1:], strict=True):
            k = int(np.hypot(*(b - a)) // LINE_SAMPLE_PX)
            if k > 1:
                out.append(a + (b - a) * np.linspace(0.0, 1.0, k + 1)[1:-1, None])
    return np.concatenate(out)


def _hide_overlaps(ax: plt.Axes, texts: Sequence[object], optional: Sequence[object] = ()) -> None:
    """Place labels ends first (the first label of a family names its parameter): each takes the
    first of its places (at the end of its line, pushed outwards; above, below, right or left of
    its point, near and then twice as far) that lies inside the axes frame clear of the labels
    already placed and of every drawn line and point (a k1 label no longer sits on the b1 = 1000
    line); failing that, the first inside the frame clear of labels; failing that, the first
    clear of labels even across the frame; a label with no such place is hidden, so that no
    label overprints another, a line or the frame when room exists.  The ``optional`` labels
    (a family's middle levels, tried after ``texts``) are shown only where they are clear of
    everything: a crowded carpet drops some middle labels rather than print them on a line."""
    ax.figure.canvas.draw()
    renderer = ax.figure.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    lines = _line_points(ax)
    kept: list = []
    must = len(texts)
    for k, text in enumerate([*texts, *optional]):
        places = [(text.xyann, text.get_ha(), text.get_va())]  # at the line's end, pushed outwards
        for n in (LABEL_NUDGE, 2 * LABEL_NUDGE, 3 * LABEL_NUDGE):
            places += [((0.0, n), "center", "bottom"), ((0.0, -n), "center", "top"),
                       ((n, 0.0), "left", "center"), ((-n, 0.0), "right", "center"),
                       ((n, n), "left", "bottom"), ((-n, n), "right", "bottom"),
                       ((n, -n), "left", "top"), ((-n, -n), "right", "top")]  # fmt: skip
        ranked = []  # (rank, order, place, box): 0 clear of all, 1 inside the frame, 2 clear of labels only
        for order, place in enumerate(places):
            box = _place_label(text, place, renderer)
            if any(box.overlaps(other) for other in kept):
                continue
            inside = frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
            hits = bool(np.any((lines[:, 0] > box.x0) & (lines[:, 0] < box.x1)
                               & (lines[:, 1] > box.y0) & (lines[:, 1] < box.y1)))  # fmt: skip
            ranked.append((0 if inside and not hits else (1 if inside else 2), order, place, box))
            if ranked[-1][0] == 0:
                break
        if k >= must:
            ranked = [r for r in ranked if r[0] == 0]
        if not ranked:
            text.set_visible(False)
            continue
        _, _, place, box = min(ranked, key=lambda r: (r[0], r[1]))
        _place_label(text, place, renderer)
        kept.append(box)


def _place_label(text: object, place: tuple, renderer: object) -> object:
    """Move an annotation to ``place`` (offset [points], ha, va); returns its padded box [px]."""
    offset, ha, va = place
    text.xyann = offset
    text.set_ha(ha)
    text.set_va(va)
    return text.get_window_extent(renderer).padded(2.0)  # [px] a gap between labels


def _draw_carpet(
    ax: plt.Axes, x: np.ndarray, y: np.ndarray, a: np.ndarray, b: np.ndarray, names: Sequence[str]
) -> tuple[list, list, list]:
    """Lines of constant a (through x[i, :]) and of constant b (through x[:, j]), at most
    ``CARPET_MAX_LINES`` of each, each labelled with its level at one end (constant-a lines at
    their lowest b, constant-b lines at their highest a; the lowest level of each family says
    the parameter's name, ``k1 = 16000``).  Returns the two legend handles and the labels, in
    the order ``_hide_overlaps`` should try them once the figure's layout is final: the first
    and last of each family, then (optional: shown where clear of everything) the others."""
    ax.margins(0.06)
    ax.autoscale_view()
    families = (
        (names[0], a, _thin(len(a), CARPET_MAX_LINES), lambda i: (x[i, :], y[i, :])),
        (names[1], b, _thin(len(b), CARPET_MAX_LINES), lambda j: (x[::-1, j], y[::-1, j])),
    )
    handles, ends, middles = [], [], []
    for (name, levels, chosen, line), colour, style in zip(families, CARPET_COLOURS, CARPET_STYLES, strict=True):
        labels = []
        for k, i in enumerate(chosen):
            xs, ys = line(i)
            ax.plot(xs, ys, style, color=colour, linewidth=1.1, zorder=3, gid=f"carpet:{name}")
            value = _level_text(levels, i)
            labels.append(_end_label(ax, xs, ys, f"{name} = {value}" if k == 0 else value, colour,
                                     f"carpet-label:{name}"))  # fmt: skip
        labels = [t for t in labels if t is not None]
        ends += labels[:1] + labels[-1:] if len(labels) > 1 else labels
        middles += labels[1:-1]
        every = "" if len(chosen) == len(levels) else f", {len(chosen)} of {len(levels)} levels"
        (handle,) = ax.plot([], [], style, color=colour, label=f"constant {name} [{unit(name)}]{every}")
        handles.append(handle)
    return handles, ends, middles  # the first and last label of each family have precedence


FRONT_MARKERS = ("o", "s", "^", "D", "v", "P")  # one per front when there is one per operating level
FRONT_COLOURS = ("black", "tab:purple", "tab:brown", "tab:olive", "tab:cyan", "tab:pink")  # never red (lift-off)


def _draw_front(
    ax: plt.Axes, x: np.ndarray, y: np.ndarray, front: np.ndarray, name: str = "", k: int = 0
) -> plt.Line2D:
    """The front's points as markers, not joined: on a grid the non-dominated points of
    neighbouring lines alternate, and a line through them in x order is a saw-tooth the design
    space does not have.  ``name`` qualifies the legend text, ``k`` picks the marker and colour."""
    order = np.argsort(x[front], kind="stable")
    n = int(front.sum())
    (line,) = ax.plot(
        x[front][order],
        y[front][order],
        linestyle="none",
        color=FRONT_COLOURS[k % len(FRONT_COLOURS)],
        marker=FRONT_MARKERS[k % len(FRONT_MARKERS)],
        markersize=4.5 if n <= 60 else 3.0,
        markeredgecolor="white",
        markeredgewidth=0.5,
        zorder=5,
        label=f"Pareto front{' ' + name if name else ''} ({n:,})",
        gid="pareto-front",
    )
    return line


def _axis_labels(ax: plt.Axes, x_name: str, y_name: str) -> None:
    """Each axis says which way is better in words (an arrow turns with a vertical label)."""
    ax.set_xlabel(label(x_name) + "   (lower: better comfort)")
    ax.set_ylabel(label(y_name) + "   (lower: better road holding)")
    ax.grid(alpha=0.3)


def pareto(
    x: np.ndarray,
    y: np.ndarray,
    front: np.ndarray,
    lifts_off: np.ndarray | None,
    x_name: str,
    y_name: str,
    title_note: str = "",
    *,
    carpet: object | None = None,
    labels: Sequence[str] | None = None,
    labels_key: str = "",
    density: DensityBins | None = None,
    held_levels: Mapping[str, np.ndarray] | None = None,
    fronts: Sequence[tuple[str, np.ndarray]] | None = None,
    tire: str = "linear",
    conditions: str = "",
) -> Figure:
    """The conflict diagram (the paper's Figure 1) from data, as engineers draw it: every
    combination, a carpet of lines of constant a and constant b (``analysis.Carpet``, the
    other swept parameters held at one level), the Pareto front highlighted.

    Up to ``LABEL_MAX_POINTS`` points are labelled (``labels``, explained by ``labels_key``);
    above ``SCATTER_MAX_POINTS`` the points are drawn as their density (hexagonal bins, log
    scale, with a colourbar: hexagons do not line up with a regular grid's spacing, so no
    moiré).  Lift-off is drawn in red only where some but not all combinations lift off
    (crosses; in the density view a hatched region where at least half of a bin's
    combinations do); if all or none do, the title says so once.

    Parameters
    ----------
    x, y : ndarray, shape (n,)
        Comfort and road-holding metric of every combination (both minimised) [their units].
    front : ndarray of bool, shape (n,)
        The Pareto front (``analysis.pareto_mask``).
    lifts_off : ndarray of bool, shape (n,), or None
        Combinations whose wheel leaves (would leave) the ground; None if unknown.
    x_name, y_name : str
        Column names (labels and units).
    carpet : analysis.Carpet, optional
        Lines of constant a and b to draw over the points.
    density : analysis.DensityBins, optional
        Every combination's bin, counted batch by batch (``analysis.stream_front``): the density
        view is drawn from it, and x, y, front and lifts_off are then only the points to mark
        (the front's rows); without it, more than ``SCATTER_MAX_POINTS`` points are binned here.
    held_levels : mapping, optional
        The grid levels of the carpet's held parameters: the title says '(middle of N levels)'
        where one is held at its default level (``held_text``).
    fronts : sequence of (str, ndarray of bool, shape (n,)), optional
        One front per operating level (a file that sweeps the road or the speed: a front across
        operating conditions would only pick the mildest excitation), each with its name
        ('at speed = 5 m/s'); drawn instead of ``front``, each in its own marker and colour.
    tire : {"linear", "contact"}
        The file's tire law, for the words of lift-off (``LIFT_OFF_WORDS``).
    conditions : str
        The operating conditions and what differs from the paper (``conditions_text``), a title line.
    """
    x, y, front = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64), np.asarray(front, dtype=bool)
    fronts = [(name, np.asarray(mask, dtype=bool)) for name, mask in fronts or []]
    finite = np.isfinite(x) & np.isfinite(y)
    dropped = int((~finite).sum()) if density is None else density.seen - density.rows
    missing = f"{dropped:,} combinations without a finite value left out" if dropped else ""
    if not finite.all():  # NaN (settling never reached) has no place on the axes
        x, y, front = x[finite], y[finite], front[finite]
        fronts = [(name, mask[finite]) for name, mask in fronts]
        lifts_off = None if lifts_off is None else np.asarray(lifts_off)[finite]
        labels = None if labels is None else [t for t, ok in zip(labels, finite, strict=True) if ok]
    fig = plt.figure(figsize=(7.2, 5.8), layout="constrained")
    ax = fig.add_subplot()
    lifts = np.zeros(len(x), dtype=bool) if lifts_off is None else np.asarray(lifts_off, dtype=bool)
    if density is None and len(x) > SCATTER_MAX_POINTS:  # a million markers take seconds and hide each other
        density = DensityBins.of(x, y, None if lifts_off is None else lifts, HEXBIN_GRIDSIZE)
    n = len(x) if density is None else density.rows
    colour_lift, lift_note = _lift_off_title(lifts_off, density, n, tire)
    if density is not None:  # draw their density, binned batch by batch or here
        handles = _draw_density(fig, ax, density, colour_lift, tire)
    else:
        handles = _draw_points(ax, x, y, lifts, colour_lift, tire)
    if fronts:
        front_lines = [_draw_front(ax, x, y, mask, name, k) for k, (name, mask) in enumerate(fronts)]
    else:
        front_lines = [_draw_front(ax, x, y, front)]
    held, carpet_labels, middle_labels = "", [], []
    if carpet is not None:
        more, carpet_labels, middle_labels, held = _draw_carpet_of(ax, carpet, held_levels)
        handles += more
    point_texts = labels is not None and n <= LABEL_MAX_POINTS
    if point_texts and labels_key:
        held = "; ".join(t for t in (held, f"points: {labels_key}") if t)
    _axis_labels(ax, x_name, y_name)
    lines = ["Comfort vs road holding" + (f": {title_note}" if title_note else ""), conditions, lift_note, held,
             missing]  # fmt: skip
    ax.set_title("\n".join(t for t in lines if t), fontsize=9)
    fig.legend(handles=[*handles, *front_lines], fontsize=7, loc="outside lower center", ncols=2, frameon=False)
    # labels last: their overlaps are judged in the final layout (title and legend take room)
    _hide_overlaps(ax, carpet_labels, middle_labels)
    if point_texts:
        _label_points(ax, x, y, labels)
    return fig


def _lift_off_title(lifts_off: np.ndarray | None, density: DensityBins | None, n: int, tire: str) -> tuple[bool, str]:
    """Whether lift-off is worth a colour, and the title's words for it: from the points'
    flags, or from the counts of ``density`` where it counted lift-off."""
    if density is None:
        return _lift_off_note(lifts_off, tire)
    # counted in the bins: lift-off known where the bins counted it
    return _lift_off_counts(n, density.lifted_rows, tire) if density.lifted is not None else (False, "")


def _draw_points(ax: plt.Axes, x: np.ndarray, y: np.ndarray, lifts: np.ndarray, colour_lift: bool, tire: str) -> list:
    """Every combination as a grey dot, those that lift off as red crosses where ``colour_lift``;
    returns the legend handles."""
    n = len(x)
    size = 18 if n <= LABEL_MAX_POINTS else (8 if n <= 2000 else 3)
    on = ~lifts if colour_lift else np.ones(n, dtype=bool)
    text = "wheel stays on the ground" if colour_lift else "combinations"
    handles = [ax.scatter(x[on], y[on], s=size, c="0.35", marker="o", linewidths=0, zorder=2,
                          label=f"{text} ({int(on.sum()):,})")]  # fmt: skip
    if colour_lift:
        handles.append(ax.scatter(x[lifts], y[lifts], s=size * 1.3, c=LIFT_OFF_COLOUR, marker="x",
                                  linewidths=0.8, zorder=2,
                                  label=f"{_lift_words(tire)[0]} ({int(lifts.sum()):,})"))  # fmt: skip
    return handles


def _draw_carpet_of(ax: plt.Axes, carpet: Any, held_levels: Mapping[str, np.ndarray] | None) -> tuple:
    """``_draw_carpet`` of an ``analysis.Carpet``: its legend handles, line labels and middle
    labels, and the title's words for the levels its other parameters are held at."""
    more, carpet_labels, middle_labels = _draw_carpet(ax, carpet.x, carpet.y, carpet.a_levels,
                                                      carpet.b_levels, (carpet.a, carpet.b))  # fmt: skip
    held = ""
    if carpet.held:
        held = f"lines of constant {carpet.a} and {carpet.b} at " + held_text(carpet.held, held_levels)
    return more, carpet_labels, middle_labels, held


def _draw_density(fig: Figure, ax: plt.Axes, density: DensityBins, colour_lift: bool, tire: str = "linear") -> list:
    """The points' density as log-scaled hexagons with a colourbar, from their counts (the
    image ``hexbin`` draws from the points: each hexagon drawn once at its centre with its
    count), and the lift-off region when it is worth a colour; returns the legend handles."""
    from matplotlib.colors import LogNorm

    cmap = matplotlib.colors.LinearSegmentedColormap.from_list(
        "density", matplotlib.colormaps[DENSITY_CMAP](np.linspace(0.25, 0.9, 256))
    )
    cx, cy, counts = density.hexagons()
    hexes = ax.hexbin(cx, cy, C=counts, reduce_C_function=np.sum, gridsize=density.gridsize, extent=density.extent,
                      mincnt=1, cmap=cmap, norm=LogNorm(), linewidths=0.2, edgecolors="face", zorder=1,
                      gid="density")  # fmt: skip
    fig.colorbar(hexes, ax=ax, label="combinations per hexagon (log scale)", shrink=0.85)
    return [_lift_off_region(ax, density, tire)] if colour_lift else []


def _lift_off_region(ax: plt.Axes, density: DensityBins, tire: str = "linear") -> object:
    """Hatch, in red, where at least half of the combinations in a bin lift off (the square
    bins of ``density``, ``HEXBIN_GRIDSIZE`` across), and outline it; returns the legend handle."""
    from matplotlib.patches import Patch

    total, lifted, xe, ye = density.total, density.lifted, density.x_edges, density.y_edges
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.ma.masked_invalid(lifted / total).T
    xc, yc = 0.5 * (xe[1:] + xe[:-1]), 0.5 * (ye[1:] + ye[:-1])
    region = ax.contourf(xc, yc, share, levels=[0.5, 1.0 + 1e-9], colors="none", hatches=["////"], zorder=2)
    region.set_edgecolor(LIFT_OFF_COLOUR)
    region.set_linewidth(0.0)
    ax.contour(xc, yc, share, levels=[0.5], colors=LIFT_OFF_COLOUR, linewidths=1.0, zorder=2)
    n_lift = density.lifted_rows
    return Patch(facecolor="none", edgecolor=LIFT_OFF_COLOUR, hatch="////",
                 label=f"{_lift_words(tire)[0]} ({n_lift:,}): at least half of a bin")  # fmt: skip


HISTORY_PANELS = (
    ("body_acc", "body acceleration x1''", "m/s^2"),
    ("tire_defl", "tire deflection x2 - w (< 0: compressed)", "m"),
    ("susp_travel", "suspension travel x1 - x2", "m"),
    ("x1", "body displacement x1", "m"),
    ("x2", "wheel displacement x2", "m"),
)
ROAD_PANELS = ("x1", "x2")  # the panels that show the road w under the displacement
HISTORY_ZOOM = 0.5  # [s] of the zoomed row after the road's last change (a step: the first 0.5 s)
HISTORY_ZOOM_MAX = 0.6  # zoom only if the zoomed window is at most this fraction of the run
HISTORY_ZOOM_ROUND = 0.05  # [s] the zoomed window's ends are rounded to this (0 to 0.55 s, not 0 to 0.563 s)
HISTORY_CMAP = "viridis"  # runs of one parameter swept in order: dark (lowest) to light (highest)
HISTORY_CMAP_TOP = 0.58  # top of the map used: every line at least 3:1 contrast on white (WCAG), none pale
HISTORY_LINE_WIDTH = 1.3  # [points]
HISTORY_LABEL_SIZE = 9  # [points] panel y labels
HISTORY_COLOURBAR_RUNS = 7  # from this many ordered runs a colour bar replaces their legend entries
HISTORY_CYCLE = ("C0", "C1", "C2", "C4", "C5", "C6", "C7", "C8", "C9")  # the default cycle without red (lift-off)
LIFT_LABELS = {
    "linear": "glued (linear) tire: F <= 0, where the wheel would leave the ground",
    "contact": "wheel off the ground (contact tire: F = 0)",
}
LIFT_ALPHA = 0.25  # opacity of the lift-off shading where every run is off the ground; one run's band is lighter


def _spans(t: np.ndarray, flag: np.ndarray) -> list[tuple[float, float]]:
    """[t_start, t_end] of every run of True samples in ``flag`` (times of its first and last sample)."""
    edges = np.diff(np.concatenate([[0], np.asarray(flag, dtype=bool).astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(float(t[a]), float(t[b])) for a, b in zip(starts, stops, strict=True)]


def _zoom_window(t: np.ndarray, runs: Sequence[Mapping[str, np.ndarray]]) -> tuple[float, float] | None:
    """The window where the runs differ most: from the road's first change to ``HISTORY_ZOOM``
    after its last (a step changes only at t = 0+: [0, 0.5 s]); None when the road keeps changing
    (sine, random road) so that the window would be most of the run."""
    changes = [np.flatnonzero(np.diff(np.asarray(r["w"])) != 0) for r in runs if "w" in r]
    changes = [c for c in changes if c.size]
    first = min(int(c[0]) for c in changes) if changes else 0
    last = max(int(c[-1]) + 1 for c in changes) if changes else 0
    step = HISTORY_ZOOM_ROUND
    lo = max(float(t[0]), np.floor((float(t[first]) - 0.1 * HISTORY_ZOOM) / step) * step)
    hi = max(np.round((float(t[last]) + HISTORY_ZOOM) / step) * step, float(t[last]) + 0.5 * HISTORY_ZOOM)
    hi = float(np.round(hi, 9))  # 0.55, not 0.5500000000000000444
    lo = float(np.round(lo, 9))
    span = float(t[-1] - t[0])
    return (lo, hi) if span > 0 and hi - lo <= HISTORY_ZOOM_MAX * span else None


def _swept_in_order(runs: Sequence[Mapping[str, object]]) -> str | None:
    """The one model or road parameter (``model.PARAMETERS``) that differs between the runs, if
    exactly one does."""
    scalars = [k for k in runs[0] if k in PARAMETERS]
    varying = [k for k in scalars if len({float(r[k]) for r in runs}) > 1]
    return varying[0] if len(varying) == 1 else None


def histories(
    t: np.ndarray,
    runs: Sequence[Mapping[str, np.ndarray]],
    labels: Sequence[str],
    title: str,
    tire: str | None = None,
) -> Figure:
    """Time histories of several runs overlaid, one panel per quantity (the paper's Figs 6-11).

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    runs : sequence of mapping
        Per run, arrays of shape (n,) under the keys of ``HISTORY_PANELS``, the road ``w`` [m],
        ``airborne`` (bool) or ``tire_force`` [N], and its parameters as floats
        (``simulate.simulate``).
    labels : sequence of str
        Legend text of each run.
    title : str
        Figure title (wrapped to the figure's width).
    tire : {"linear", "contact"}, optional
        Tire law, for the wording of the lift-off shading; inferred when not given (a negative
        tire force can only come from the glued linear tire).

    Returns
    -------
    Figure
        One panel per ``HISTORY_PANELS`` entry (body acceleration, tire deflection, suspension
        travel, body and wheel displacement with the road under them).  For a road that changes
        once (a step, a bump) two rows: the window where the runs differ (``_zoom_window``, its ends
        rounded to ``HISTORY_ZOOM_ROUND``) on top, the whole run below; otherwise the five panels in
        a 2x3 grid.
        Intervals where a wheel is off the ground (F <= 0; with the linear tire, where the
        model says it would be) are shaded in every panel with one legend entry; the body panel
        shows the road w; one legend for the figure.  Runs of one parameter swept in order are
        drawn in value order on the dark part of a sequential colour map (each line at least 3:1
        contrast on white; a colour bar from ``HISTORY_COLOURBAR_RUNS`` runs on), others in the
        default colour cycle.
    """
    param, order, colours, scale = _history_colours(runs)
    with_bar = param is not None and len(runs) >= HISTORY_COLOURBAR_RUNS
    zoom = _zoom_window(t, runs)
    fig, rows = _history_grid(zoom)
    for r, row in enumerate(rows):
        _draw_history_row(row, r, t, [runs[i] for i in order], [labels[i] for i in order], colours, with_bar, zoom)
    spans, lifting = _shade_lift_off(fig, t, runs)
    handles: list = []
    names: list[str] = []
    for h, lab in zip(*fig.axes[0].get_legend_handles_labels(), strict=True):
        handles.append(h)
        names.append(lab)
    if spans:
        if tire is None:
            glued = any(np.min(np.asarray(run["tire_force"])) < 0 for run in runs if "tire_force" in run)
            tire = "linear" if glued else "contact"
        handles.append(Patch(color=LIFT_COLOUR, alpha=LIFT_ALPHA, linewidth=0))
        names.append(LIFT_LABELS.get(tire, AIRBORNE_LABEL) + (" (darker: more runs)" if lifting > 1 else ""))
    road_ax = rows[0][3]
    for h, lab in zip(*road_ax.get_legend_handles_labels(), strict=True):
        if lab not in names:
            handles.append(h)
            names.append(lab)
    if with_bar:
        bar = fig.colorbar(ScalarMappable(norm=scale[1], cmap=scale[0]), ax=fig.axes, shrink=0.6, pad=0.01)
        bar.set_label(label(param), fontsize=8)
    fig.legend(handles, names, loc="outside lower center", ncol=min(len(names), 4), fontsize=7.5, frameon=False)
    fig.suptitle(_wrap(title, int(fig.get_figwidth() * 12)), fontsize=10)
    return fig


def _history_colours(runs: Sequence[Mapping[str, np.ndarray]]) -> tuple[str | None, list[int], list, tuple | None]:
    """The parameter the runs sweep in order (None: none), the order the runs are drawn in, their
    colours in that order, and the (colour map, norm) of the colour bar when colour follows it."""
    param = _swept_in_order(runs) if len(runs) > 1 else None
    order = sorted(range(len(runs)), key=lambda i: float(runs[i][param])) if param else list(range(len(runs)))
    if param:  # colour follows the value (as on the colour bar), on the map's part below HISTORY_CMAP_TOP
        cmap = ListedColormap(plt.get_cmap(HISTORY_CMAP)(np.linspace(0.0, HISTORY_CMAP_TOP, 256)))
        norm = Normalize(min(float(r[param]) for r in runs), max(float(r[param]) for r in runs))
        return param, order, [cmap(norm(float(runs[i][param]))) for i in order], (cmap, norm)
    return param, order, [HISTORY_CYCLE[i % len(HISTORY_CYCLE)] for i in range(len(runs))], None


def _history_grid(zoom: tuple[float, float] | None) -> tuple[Figure, list[list[plt.Axes]]]:
    """The figure and its rows of panels: the zoomed window over the whole run (two rows), or
    the panels in one 2x3 grid."""
    n_panels = len(HISTORY_PANELS)
    if zoom:
        fig, grid_axes = plt.subplots(
            2, n_panels, figsize=(3.6 * n_panels, 7.4), height_ratios=(2.2, 1.0), sharex="row", layout="constrained"
        )
        return fig, [list(grid_axes[0]), list(grid_axes[1])]
    fig, grid_axes = plt.subplots(2, 3, figsize=(13, 7.0), sharex=True, layout="constrained")
    for ax in grid_axes.flat[n_panels:]:
        fig.delaxes(ax)
    return fig, [list(grid_axes.flat)[:n_panels]]


def _draw_history_row(
    row: list[plt.Axes],
    r: int,
    t: np.ndarray,
    runs: Sequence[Mapping[str, np.ndarray]],
    labels: Sequence[str],
    colours: Sequence,
    with_bar: bool,
    zoom: tuple[float, float] | None,
) -> None:
    """Row ``r`` of the panels: every run (in drawing order, with its label and colour) in each
    panel, the road under the displacements, the time axis zoomed (top row) or whole."""
    for ax, (key, name, u) in zip(row, HISTORY_PANELS, strict=True):
        for j, run in enumerate(runs):
            ax.plot(t, run[key], "-" if with_bar else LINESTYLES[j % len(LINESTYLES)], color=colours[j],
                    lw=HISTORY_LINE_WIDTH, label=None if with_bar else labels[j])  # fmt: skip
        ax.set_ylabel(f"{name} [{u}]" if r == 0 else f"[{u}]", fontsize=HISTORY_LABEL_SIZE)
        ax.grid(alpha=0.3)
        if r == 1:
            ax.set_title(f"{name.split(' (')[0]}: whole run", fontsize=8.5)
        if key in ROAD_PANELS:
            ws = [np.asarray(run["w"]) for run in runs if "w" in run]
            distinct = [w for k, w in enumerate(ws) if not any(np.array_equal(w, v) for v in ws[:k])]
            for k, w in enumerate(distinct):  # the road under the body, once per distinct road
                ax.plot(t, w, color="0.5", linewidth=0.8, linestyle="--", label="road w" if k == 0 else None)
    if zoom and r == 0:
        row[0].set_xlim(*zoom)
        for ax in row:
            _fit_y(ax, t, zoom)
    else:
        row[0].set_xlim(float(t[0]), float(t[-1]))  # the whole run, no margin beyond it
    for ax in row:
        window = f"time t [s], zoom: {number(zoom[0], 3)} to {number(zoom[1], 3)} s" if zoom and not r else ""
        ax.set_xlabel(window or "time t [s]")


def _shade_lift_off(fig: Figure, t: np.ndarray, runs: Sequence[Mapping[str, np.ndarray]]) -> tuple[list, int]:
    """Shade, in every panel, the intervals where a run's wheel is off the ground (``airborne``,
    else a tire force <= 0), the bands of all runs stacked reaching ``LIFT_ALPHA``; returns the
    intervals and how many runs lift off."""
    flags = [
        np.asarray(run["airborne"], dtype=bool) if "airborne" in run else np.asarray(run["tire_force"]) <= 0
        for run in runs
        if "airborne" in run or "tire_force" in run
    ]
    spans = [s for flag in flags for s in _spans(t, flag)]
    lifting = sum(1 for flag in flags if flag.any())
    alpha = 1.0 - (1.0 - LIFT_ALPHA) ** (1.0 / max(lifting, 1))  # bands of all runs stacked reach LIFT_ALPHA
    for a, b in spans:
        for ax in fig.axes:
            ax.axvspan(a, b, color=LIFT_COLOUR, alpha=alpha, linewidth=0)
    return spans, lifting


def _fit_y(ax: plt.Axes, t: np.ndarray, window: tuple[float, float]) -> None:
    """Y limits of ``ax`` to its lines' data inside the time window (5 % margin)."""
    inside = (t >= window[0]) & (t <= window[1])
    ys = [np.asarray(line.get_ydata())[inside] for line in ax.lines if len(line.get_ydata()) == len(t)]
    ys = [y[np.isfinite(y)] for y in ys if y.size]
    if not ys or not any(y.size for y in ys):
        return
    lo, hi = min(float(y.min()) for y in ys if y.size), max(float(y.max()) for y in ys if y.size)
    pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.05
    ax.set_ylim(lo - pad, hi + pad)


TRANSMISSIBILITY_PANELS = (
    ("body_acc", "body acceleration |x1''/w|", "1/s^2"),
    ("susp_travel", "suspension travel |(x1 - x2)/w|", "-"),
    ("tire_load", "tire load |(Fs - F)/(Fs*w)|", "1/m"),
)


def transmissibility(
    f: np.ndarray,
    curves: Sequence[Mapping[str, np.ndarray]],
    labels: Sequence[str],
    wk: np.ndarray,
    title: str,
) -> Figure:
    """Bode magnitudes per road displacement of several combinations overlaid (linear model),
    one panel per quantity, log frequency and log magnitude; the ISO 2631-1 Wk weighting
    |Wk(f)| in its own panel below, on a linear scale (a second, linear axis in the log
    body-acceleration panel left a wide empty band), so each axis has one scale.

    Parameters
    ----------
    f : ndarray, shape (n,)
        Frequencies [Hz].
    curves : sequence of mapping
        Per combination, complex or magnitude arrays of shape (n,) under the keys of
        ``TRANSMISSIBILITY_PANELS`` (``frequency.transfer``).
    wk : ndarray, shape (n,)
        |Wk(f)| [-] (``iso2631.wk_magnitude``).
    """
    n = len(TRANSMISSIBILITY_PANELS)
    fig, axes = plt.subplots(n + 1, 1, figsize=(7.5, 9.4), sharex=True, height_ratios=(*([1.0] * n), 0.55),
                             layout="constrained")  # fmt: skip
    for ax, (key, name, u) in zip(axes, TRANSMISSIBILITY_PANELS, strict=False):
        for i, (curve, lab) in enumerate(zip(curves, labels, strict=True)):
            ax.loglog(f, np.abs(curve[key]), LINESTYLES[i % len(LINESTYLES)], linewidth=1.2, label=lab)
        ax.set_ylabel(f"{name} [{u}]", fontsize=8)
        ax.grid(alpha=0.3, which="both")
    weight_ax = axes[-1]
    weight_ax.semilogx(f, wk, color="0.3", linewidth=1.2, label="ISO 2631-1 Wk (bottom panel)")
    weight_ax.set_ylabel("weighting |Wk(f)| [-]", fontsize=8)
    weight_ax.set_ylim(0.0, 1.2)
    weight_ax.set_xlim(float(f[0]), float(f[-1]))
    weight_ax.grid(alpha=0.3, which="both")
    weight_ax.set_xlabel("frequency f [Hz]")
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncol=2, fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=10)
    return fig


def carpet(
    x: np.ndarray,
    y: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    names: tuple[str, str, str, str],
    title: str,
    *,
    front: np.ndarray | None = None,
    lifts_off: np.ndarray | None = None,
    note: str = "",
    tire: str = "linear",
    conditions: str = "",
) -> Figure:
    """Conflict diagram as engineers draw it (the paper's Figure 1): the points of a grid over two
    parameters a and b, joined by lines of constant a and lines of constant b (a carpet), each
    line labelled with its level (at most ``CARPET_MAX_LINES`` per family; a finer grid shows
    every k-th level, both ends included, and the legend says how many).

    Parameters
    ----------
    x, y : ndarray, shape (n_a, n_b)
        Comfort and road-holding metric at every (a, b) level pair [their units]; NaN where
        there is no point.
    a, b : ndarray, shape (n_a,), (n_b,)
        The levels.
    names : tuple of str
        Column names of x, y, a and b (for labels and units).
    title : str
        First line of the title.
    front : ndarray of bool, shape (n_a, n_b), optional
        Points on the Pareto front of these points, highlighted.
    lifts_off : ndarray of bool, shape (n_a, n_b), optional
        Points whose wheel leaves the ground: red crosses where some but not all do; if all
        or none do, the title says so instead.
    note : str
        A further title line (what is held fixed).
    tire : {"linear", "contact"}
        The file's tire law, for the words of lift-off (``LIFT_OFF_WORDS``).
    conditions : str
        The operating conditions (road class, speed) and what differs from the paper
        (``conditions_text``), a title line.
    """
    fig = plt.figure(figsize=(7.2, 5.8), layout="constrained")
    ax = fig.add_subplot()
    present = np.isfinite(x) & np.isfinite(y)
    colour_lift, lift_note = _lift_off_note(None if lifts_off is None else np.asarray(lifts_off)[present], tire)
    lifts = np.zeros(x.shape, dtype=bool) if lifts_off is None else np.asarray(lifts_off, dtype=bool)
    nodes = np.zeros(x.shape, dtype=bool)  # where drawn lines cross: every point unless the lines are thinned
    nodes[np.ix_(_thin(len(a), CARPET_MAX_LINES), _thin(len(b), CARPET_MAX_LINES))] = True
    plain = present & nodes & ~(lifts & colour_lift)
    ax.plot(x[plain], y[plain], "o", color="0.2", markersize=3, zorder=4, gid="carpet-points")
    handles, carpet_labels, middle_labels = _draw_carpet(ax, x, y, a, b, names[2:])
    if colour_lift:
        lifted, count = lifts & present & nodes, int((lifts & present).sum())
        handles.append(ax.scatter(x[lifted], y[lifted], s=24, c=LIFT_OFF_COLOUR, marker="x", linewidths=0.9,
                                  zorder=4, label=f"{_lift_words(tire)[0]} ({count:,})"))  # fmt: skip
    if front is not None:
        on_front = np.asarray(front, dtype=bool).ravel() & present.ravel()
        handles.append(_draw_front(ax, x.ravel(), y.ravel(), on_front))
    ax.set_xlabel(label(names[0]))
    ax.set_ylabel(label(names[1]))
    ax.grid(alpha=0.3)
    ax.set_title("\n".join(t for t in (title, conditions, lift_note, note) if t), fontsize=9)
    fig.legend(handles=handles, fontsize=7, loc="outside lower center", ncols=min(len(handles), 3), frameon=False)
    _hide_overlaps(ax, carpet_labels, middle_labels)  # in the final layout
    return fig
