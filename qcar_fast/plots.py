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
from qcar_fast.analysis import GridArrays, main_effects, unit  # noqa: E402
from qcar_fast.model import PARAMETERS, ParameterError  # noqa: E402

SURFACE_CMAP = "viridis"  # perceptually uniform, monotonic lightness
FIG_DPI = 150  # PNG resolution
SCATTER_MAX_POINTS = 20_000  # above this the conflict diagram shows point density, not markers
DENSITY_BINS = 300  # bins per axis of that density image
AIRBORNE_LABEL = "tire force F <= 0: off the ground (glued tire: would be)"
LINESTYLES = ("-", "--", ":", "-.")  # so overlaid curves differ without colour too

PRETTY = {
    "ms": "sprung mass ms",
    "mu": "unsprung mass mu",
    "k1": "suspension stiffness k1",
    "k2": "tire stiffness k2",
    "b1": "suspension damping b1",
    "b2": "tire damping b2",
    "step_height": "step height h",
    "body_acc_peak": "peak body acceleration",
    "body_acc_rms": "RMS body acceleration",
    "susp_travel_peak": "peak suspension travel",
    "tire_defl_peak": "peak tire deflection",
    "tire_defl_rms": "RMS tire deflection",
    "tire_rebound_peak": "peak tire rebound deflection",
    "tire_load_ratio_peak": "peak dynamic tire load / static load",
    "body_overshoot": "body overshoot",
    "settling_time": "settling time (2 %)",
}


def label(column: str) -> str:
    """Axis label with unit, e.g. 'suspension stiffness k1 [N/m]'; '[-]' for a dimensionless column."""
    u = unit(column)
    return f"{PRETTY.get(column, column)} [{u}]" if u != "1" else f"{PRETTY.get(column, column)} [-]"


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


def fixed_text(fixed: Mapping[str, float]) -> str:
    """'mu = 40 kg, k2 = 170000 N/m, rebound_ratio = 1': names, values (``number``) and units,
    no unit after a dimensionless value."""
    return ", ".join(f"{k} = {number(v)}" + (f" {unit(k)}" if unit(k) != "1" else "") for k, v in fixed.items())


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
    """Per parameter, its middle grid level: of n sorted levels the ((n - 1) // 2)-th, i.e. the
    centre for odd n and the lower of the two middle levels for even n (100 levels over 35..45 kg:
    39.9495 kg; there is no level at 40).  Always a real level, never an interpolated value."""
    return {p: float(np.sort(np.asarray(v, dtype=np.float64))[(len(v) - 1) // 2]) for p, v in levels.items()}


def _held_words(p: str, value: float, levels: np.ndarray | None) -> str:
    """'mu = 40 kg (middle of 3 levels)' when ``value`` is the middle level of ``levels``."""
    text = fixed_text({p: value})
    if levels is not None and len(levels) > 1 and value == centre_levels({p: levels})[p]:
        n = len(levels)
        text += f" (middle of {n} levels)" if n % 2 else f" (lower middle of {n} levels)"
    return text


def _log_spaced(v: np.ndarray) -> bool:
    """True for an axis of >= 3 positive levels spaced evenly in log, not in linear scale."""
    v = np.sort(v)
    if len(v) < 3 or v[0] <= 0:
        return False
    return bool(np.allclose(np.diff(np.log(v)), np.log(v[1] / v[0])) and not np.allclose(np.diff(v), v[1] - v[0]))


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


def _edges(v: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around sorted levels ``v``: midway between neighbours (geometrically on a log
    axis), the outer edges at the first and last level, so the cells cover exactly the swept range."""
    mids = np.sqrt(v[1:] * v[:-1]) if log else 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0]], mids, [v[-1]]])


def surface(grid: GridArrays, x: str, y: str, z: str, at: Mapping[str, float] | None = None, note: str = "") -> Figure:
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
        A line added to the subtitle (e.g. which requested values were snapped to grid levels).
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
    logs = _log_spaced(xs), _log_spaced(ys)
    mesh = ax.pcolormesh(_edges(xs, logs[0]), _edges(ys, logs[1]), values, shading="flat", cmap=SURFACE_CMAP)
    if min(len(xs), len(ys)) >= 3 and np.isfinite(values).all() and np.ptp(values) > 0:
        lines = ax.contour(xs, ys, values, levels=8, colors="white", linewidths=0.7)
        ax.clabel(lines, fontsize=7, fmt=lambda v: number(v, 3))
    notes = [note] if note else []
    handles = []
    if LIFT_METRIC in grid.metrics:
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
    cbar = fig.colorbar(mesh, ax=ax)
    cbar.set_label(label(z))
    ax.set_xlabel(label(x))
    ax.set_ylabel(label(y))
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
    held = [_held_words(p, at[p], held_levels[p]) for p in held_levels]
    held += [fixed_text({p: v}) for p, v in grid.fixed.items()]
    subtitle = _wrap(", ".join(held), SUBTITLE_WIDTH) if held else ""
    lines_ = [subtitle, *(_wrap(n, SUBTITLE_WIDTH) for n in notes)]
    fig.suptitle(f"{PRETTY.get(z, z)} over {x} and {y}", fontsize=10)
    ax.set_title("\n".join(t for t in lines_ if t), fontsize=7.5)
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=7.5, frameon=False)
    return fig


def effects(grid: GridArrays, metrics: Sequence[str]) -> Figure:
    """Main-effect curves: one panel per metric, one curve per swept parameter, against the
    parameter relative to its grid centre (dimensionless, so the curves share an axis)."""
    n = len(metrics)
    cols = 2 if n == 4 else min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.3 * rows), squeeze=False)
    for ax, m in zip(axes.flat, metrics, strict=False):
        curves = main_effects(grid.metrics[m])
        for i, (p, curve) in enumerate(zip(grid.swept, curves, strict=True)):
            levels = grid.levels[p]
            centre = levels[len(levels) // 2]
            ax.plot(
                levels / centre,
                curve,
                LINESTYLES[i % len(LINESTYLES)],
                marker="o",
                markersize=3,
                label=f"{p} (centre {centre:g} {unit(p)})",
            )
        ax.set_xlabel("parameter / its grid centre [-]")
        ax.set_ylabel(label(m))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle(
        "Main effects: mean of each metric at each level of one parameter"
        + (f"\n(fixed: {fixed_text(grid.fixed)})" if grid.fixed else ""),
        fontsize=10,
    )
    fig.tight_layout()
    return fig


def pareto(
    x: np.ndarray,
    y: np.ndarray,
    front: np.ndarray,
    lifts_off: np.ndarray,
    x_name: str,
    y_name: str,
    title_note: str = "",
) -> Figure:
    """The conflict diagram (the paper's Figure 1, from data): every combination, the Pareto
    front highlighted, combinations that lift the wheel off drawn as crosses."""
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    on = ~lifts_off
    groups = [
        (on, "0.3", "o", f"wheel stays on the ground ({on.sum():,})", "Greys"),
        (lifts_off, "tab:red", "x", f"linear model predicts lift-off ({lifts_off.sum():,})", "Reds"),
    ]
    handles = []
    if len(x) <= SCATTER_MAX_POINTS:
        for mask, colour, marker, text, _ in groups:
            if mask.any():
                handles.append(ax.scatter(x[mask], y[mask], s=10, c=colour, marker=marker, linewidths=0.6, label=text))
    else:  # a million markers take seconds and hide each other: draw point density instead
        from matplotlib.colors import LogNorm
        from matplotlib.patches import Patch

        edges = (np.linspace(x.min(), x.max(), DENSITY_BINS + 1), np.linspace(y.min(), y.max(), DENSITY_BINS + 1))
        for mask, colour, _, text, cmap in groups:
            if mask.any():
                counts, _, _ = np.histogram2d(x[mask], y[mask], bins=edges)
                image = np.ma.masked_equal(counts.T, 0)
                ax.pcolormesh(edges[0], edges[1], image, cmap=cmap, norm=LogNorm(vmin=1), alpha=0.8, rasterized=True)
                handles.append(Patch(color=colour, label=text + ", density"))
    order = np.argsort(x[front])
    (line,) = ax.plot(
        x[front][order],
        y[front][order],
        "-",
        color="black",
        linewidth=1.6,
        marker="o",
        markersize=3,
        label=f"Pareto front ({front.sum():,})",
    )
    ax.set_xlabel(label(x_name) + "   (better comfort <-)")
    ax.set_ylabel(label(y_name) + "   (better road holding <-)")
    ax.set_title("Comfort vs road holding" + (f"\n{title_note}" if title_note else ""), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(handles=[*handles, line], fontsize=7, loc="upper right")
    return fig


HISTORY_PANELS = (
    ("body_acc", "body acceleration x1''", "m/s^2"),
    ("tire_defl", "tire deflection x2 - w (< 0: compressed)", "m"),
    ("susp_travel", "suspension travel x1 - x2", "m"),
    ("x1", "body displacement x1", "m"),
)
HISTORY_ZOOM = 0.5  # [s] of the zoomed row after the road's last change (a step: the first 0.5 s)
HISTORY_ZOOM_MAX = 0.6  # zoom only if the zoomed window is at most this fraction of the run
HISTORY_CMAP = "viridis"  # runs of one parameter swept in order: dark (lowest) to light (highest)
HISTORY_CMAP_TOP = 0.85  # top of the map used, so the highest value is not pale yellow on white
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
    lo = max(float(t[0]), float(t[first]) - 0.1 * HISTORY_ZOOM)
    hi = float(t[last]) + HISTORY_ZOOM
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
        For a road that changes once (a step, a bump) two rows: the window where the runs differ
        (``_zoom_window``) on top, the whole run below; otherwise one row of four panels' 2x2.
        Intervals where a wheel is off the ground (F <= 0; with the linear tire, where the
        model says it would be) are shaded in every panel with one legend entry; the body panel
        shows the road w; one legend for the figure.  Runs of one parameter swept in order are
        drawn in value order on a sequential colour map (a colour bar from
        ``HISTORY_COLOURBAR_RUNS`` runs on), others in the default colour cycle.
    """
    param = _swept_in_order(runs) if len(runs) > 1 else None
    order = sorted(range(len(runs)), key=lambda i: float(runs[i][param])) if param else list(range(len(runs)))
    if param:  # colour follows the value (as on the colour bar), on the map's part below HISTORY_CMAP_TOP
        cmap = ListedColormap(plt.get_cmap(HISTORY_CMAP)(np.linspace(0.0, HISTORY_CMAP_TOP, 256)))
        norm = Normalize(min(float(r[param]) for r in runs), max(float(r[param]) for r in runs))
        colours = [cmap(norm(float(runs[i][param]))) for i in order]
    else:
        colours = [HISTORY_CYCLE[i % len(HISTORY_CYCLE)] for i in range(len(runs))]
    with_bar = param is not None and len(runs) >= HISTORY_COLOURBAR_RUNS
    zoom = _zoom_window(t, runs)
    if zoom:
        fig, grid_axes = plt.subplots(
            2, 4, figsize=(15, 7.2), height_ratios=(2.2, 1.0), sharex="row", layout="constrained"
        )
        rows = [grid_axes[0], grid_axes[1]]
    else:
        fig, grid_axes = plt.subplots(2, 2, figsize=(10, 7.0), sharex=True, layout="constrained")
        rows = [list(grid_axes.flat)]
    for r, row in enumerate(rows):
        for ax, (key, name, u) in zip(row, HISTORY_PANELS, strict=True):
            for j, i in enumerate(order):
                ax.plot(t, runs[i][key], "-" if with_bar else LINESTYLES[j % len(LINESTYLES)], color=colours[j], lw=1.0,
                        label=None if with_bar else labels[i])  # fmt: skip
            ax.set_ylabel(f"{name} [{u}]" if r == 0 else f"[{u}]", fontsize=8 if r == 0 else 7)
            ax.grid(alpha=0.3)
            if r == 1:
                ax.set_title(f"{name.split(' (')[0]}: whole run", fontsize=7.5)
            if key == "x1":
                ws = [np.asarray(runs[i]["w"]) for i in order if "w" in runs[i]]
                distinct = [w for k, w in enumerate(ws) if not any(np.array_equal(w, v) for v in ws[:k])]
                for k, w in enumerate(distinct):  # the road under the body, once per distinct road
                    ax.plot(t, w, color="0.5", linewidth=0.8, linestyle="--", label="road w" if k == 0 else None)
        if zoom and r == 0:
            row[0].set_xlim(*zoom)
            for ax in row:
                _fit_y(ax, t, zoom)
        else:
            row[0].set_xlim(float(t[0]), float(t[-1]))  # the whole run, no margin beyond it
        for ax in row[-2:] if not zoom else row:
            ax.set_xlabel(f"time t [s], zoom: {zoom[0]:.3g} to {zoom[1]:.3g} s" if zoom and not r else "time t [s]")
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
        bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=fig.axes, shrink=0.6, pad=0.01)
        bar.set_label(label(param), fontsize=8)
    fig.legend(handles, names, loc="outside lower center", ncol=min(len(names), 4), fontsize=7.5, frameon=False)
    fig.suptitle(_wrap(title, int(fig.get_figwidth() * 12)), fontsize=10)
    return fig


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
    one panel per quantity, log frequency; the ISO 2631-1 Wk weighting |Wk(f)| on a second
    axis of the body-acceleration panel.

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
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 8.4), sharex=True)
    for ax, (key, name, u) in zip(axes, TRANSMISSIBILITY_PANELS, strict=True):
        for i, (curve, lab) in enumerate(zip(curves, labels, strict=True)):
            ax.loglog(f, np.abs(curve[key]), LINESTYLES[i % len(LINESTYLES)], linewidth=1.2, label=lab)
        ax.set_ylabel(f"{name} [{u}]", fontsize=8)
        ax.grid(alpha=0.3, which="both")
    weight_ax = axes[0].twinx()
    weight_ax.semilogx(f, wk, color="0.45", linewidth=1.0, linestyle=(0, (1, 1)), label="ISO 2631-1 Wk (right axis)")
    weight_ax.set_ylabel("weighting |Wk(f)| [-]", fontsize=8)
    weight_ax.set_ylim(0.0, 1.2)
    axes[-1].set_xlabel("frequency f [Hz]")
    handles, names = axes[0].get_legend_handles_labels()
    h2, n2 = weight_ax.get_legend_handles_labels()
    fig.legend(handles + h2, names + n2, loc="lower center", ncol=2, fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return fig


def carpet(
    x: np.ndarray, y: np.ndarray, a: np.ndarray, b: np.ndarray, names: tuple[str, str, str, str], title: str
) -> Figure:
    """Conflict diagram as engineers draw it (the paper's Figure 1): the points of a grid over two
    parameters a and b, joined by lines of constant a and lines of constant b (a carpet), each
    line labelled with its level.

    Parameters
    ----------
    x, y : ndarray, shape (n_a, n_b)
        Comfort and road-holding metric at every (a, b) level pair.
    a, b : ndarray, shape (n_a,), (n_b,)
        The levels.
    names : tuple of str
        Column names of x, y, a and b (for labels and units).
    """
    fig, ax = plt.subplots(figsize=(7.2, 5.4))
    for i, level in enumerate(a):
        ax.plot(x[i, :], y[i, :], "-", color="tab:blue", linewidth=1.0)
        ax.annotate(f"{names[2]} = {level:g}", (x[i, 0], y[i, 0]), fontsize=7, color="tab:blue",
                    xytext=(2, 5), textcoords="offset points", rotation=20)  # fmt: skip
    for j, level in enumerate(b):
        ax.plot(x[:, j], y[:, j], "--", color="tab:orange", linewidth=1.0)
        ax.annotate(f"{names[3]} = {level:g}", (x[-1, j], y[-1, j]), fontsize=7, color="tab:orange",
                    xytext=(0, -10), textcoords="offset points")  # fmt: skip
    ax.plot(x.ravel(), y.ravel(), "o", color="0.2", markersize=3)
    ax.set_xlabel(label(names[0]))
    ax.set_ylabel(label(names[1]))
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.plot([], [], "-", color="tab:blue", label=f"constant {names[2]} [{unit(names[2])}]")
    ax.plot([], [], "--", color="tab:orange", label=f"constant {names[3]} [{unit(names[3])}]")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return fig
