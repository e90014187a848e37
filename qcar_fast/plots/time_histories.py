"""Time histories of a few runs, overlaid: the paper's Figures 6-11 (``histories``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from qcar_fast.model import PARAMETERS
from qcar_fast.plots.common import LIFT_COLOUR, LINESTYLES, _wrap, label, number

AIRBORNE_LABEL = "tire force F <= 0: off the ground (glued tire: would be)"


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
