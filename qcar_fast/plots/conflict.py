"""The comfort/road-holding conflict diagram: points or their density, the Pareto front, the
carpet of constant-parameter lines and their labels (``pareto``, ``carpet``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from qcar_fast.analysis import DensityBins, unit
from qcar_fast.plots.common import held_text, label

SCATTER_MAX_POINTS = 20_000  # above this the conflict diagram shows point density, not markers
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
    x, y, front, fronts, lifts_off, labels, missing = _finite_only(x, y, front, fronts, lifts_off, labels, density)
    fig = plt.figure(figsize=(7.2, 5.8), layout="constrained")
    ax = fig.add_subplot()
    handles, lift_note, n = _draw_combinations(fig, ax, x, y, lifts_off, density, tire)
    front_lines = _draw_fronts(ax, x, y, front, fronts)
    held, carpet_labels, middle_labels = "", [], []
    if carpet is not None:
        more, carpet_labels, middle_labels, held = _draw_carpet_of(ax, carpet, held_levels)
        handles += more
    point_texts = labels is not None and n <= LABEL_MAX_POINTS
    if point_texts and labels_key:
        held = "; ".join(t for t in (held, f"points: {labels_key}") if t)
    _axis_labels(ax, x_name, y_name)
    lines = [f"Comfort vs road holding: {title_note}" if title_note else "Comfort vs road holding", conditions]
    ax.set_title("\n".join(t for t in (*lines, lift_note, held, missing) if t), fontsize=9)
    fig.legend(handles=[*handles, *front_lines], fontsize=7, loc="outside lower center", ncols=2, frameon=False)
    # labels last: their overlaps are judged in the final layout (title and legend take room)
    _hide_overlaps(ax, carpet_labels, middle_labels)
    if point_texts:
        _label_points(ax, x, y, labels)
    return fig


def _finite_only(
    x: np.ndarray,
    y: np.ndarray,
    front: np.ndarray,
    fronts: list[tuple[str, np.ndarray]],
    lifts_off: np.ndarray | None,
    labels: Sequence[str] | None,
    density: DensityBins | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[str, np.ndarray]], Any, Any, str]:
    """The combinations whose x and y are both finite (NaN, settling never reached, has no place
    on the axes), each argument cut to them, and the title's words on how many were left out
    (counted by ``density`` when the points were binned batch by batch)."""
    finite = np.isfinite(x) & np.isfinite(y)
    dropped = int((~finite).sum()) if density is None else density.seen - density.rows
    missing = f"{dropped:,} combinations without a finite value left out" if dropped else ""
    if not finite.all():
        x, y, front = x[finite], y[finite], front[finite]
        fronts = [(name, mask[finite]) for name, mask in fronts]
        lifts_off = None if lifts_off is None else np.asarray(lifts_off)[finite]
        labels = None if labels is None else [t for t, ok in zip(labels, finite, strict=True) if ok]
    return x, y, front, fronts, lifts_off, labels, missing


def _draw_combinations(
    fig: Figure,
    ax: plt.Axes,
    x: np.ndarray,
    y: np.ndarray,
    lifts_off: np.ndarray | None,
    density: DensityBins | None,
    tire: str,
) -> tuple[list, str, int]:
    """Every combination: as points (lift-off as red crosses), or as their density, binned batch
    by batch (``density``) or here above ``SCATTER_MAX_POINTS`` points.  Returns the legend
    handles, the title's lift-off line and the number of combinations."""
    lifts = np.zeros(len(x), dtype=bool) if lifts_off is None else np.asarray(lifts_off, dtype=bool)
    if density is None and len(x) > SCATTER_MAX_POINTS:  # a million markers take seconds and hide each other
        density = DensityBins.of(x, y, None if lifts_off is None else lifts, HEXBIN_GRIDSIZE)
    n = len(x) if density is None else density.rows
    colour_lift, lift_note = _lift_off_title(lifts_off, density, n, tire)
    if density is not None:
        return _draw_density(fig, ax, density, colour_lift, tire), lift_note, n
    return _draw_points(ax, x, y, lifts, colour_lift, tire), lift_note, n


def _draw_fronts(
    ax: plt.Axes, x: np.ndarray, y: np.ndarray, front: np.ndarray, fronts: list[tuple[str, np.ndarray]]
) -> list:
    """The Pareto front, or one per operating level (``fronts``: each its marker and colour);
    returns their legend handles."""
    if fronts:
        return [_draw_front(ax, x, y, mask, name, k) for k, (name, mask) in enumerate(fronts)]
    return [_draw_front(ax, x, y, front)]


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
