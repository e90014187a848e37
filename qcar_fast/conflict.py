"""The conflict diagrams of a file, comfort against road holding: ``pareto_figure`` (every
combination, the Pareto front, a carpet of two parameters) and ``carpet_figure`` (the carpet of
one slice, its front), each with the table of its plotted points (``--data``).

What is shown is decided here, not in the command line: a file of at most
``plots.SCATTER_MAX_POINTS`` rows is read whole and every point drawn (labelled up to
``plots.LABEL_MAX_POINTS``), one front per operating level when operating conditions are
swept; a larger one is streamed (``analysis.stream_front``: the front and the density bins),
its carpet's slice read alone.  The data come from ``analysis``; ``plots`` draws.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from qcar_fast import analysis, plots, store
from qcar_fast.model import ParameterError


@dataclass
class ConflictFigure:
    """A drawn conflict diagram and what a caller reports of it."""

    fig: object  # the matplotlib Figure
    table: pa.Table | None  # the plotted points (``data`` asked for), else None
    on_front: int  # points on the front (fronts)
    among: int  # of this many points
    per_level: tuple[str, ...]  # the operating parameters with one front per level (none: one front)
    held: dict[str, float] | None  # the carpet's held levels (None: no carpet drawn)


def context(file: Path) -> tuple[str, str]:
    """The file's tire law (the words of lift-off) and the title line of its operating conditions
    and of what differs from the paper (``plots.conditions_text``), from its metadata."""
    laws = store.read_run(file).get("laws", {})
    tire = laws.get("tire", "linear") if isinstance(laws, dict) else "linear"
    return tire, plots.conditions_text(analysis.grid_layout(file).fixed)


def pareto_figure(
    file: Path, x: str, y: str, a: str, b: str, at: Mapping[str, float], lines: bool = False, data: bool = False
) -> ConflictFigure:
    """Comfort ``x`` against road holding ``y`` for every combination of ``file``, the Pareto
    front highlighted, and the carpet of lines of constant ``a`` and ``b`` when both are swept
    (or ``lines``, or ``at`` names a design parameter): in memory up to
    ``plots.SCATTER_MAX_POINTS`` rows, streamed above.  ``at``: levels of the carpet's other
    parameters and of the operating conditions; ``data``: also the table of the points."""
    n = store.count_rows(file)
    design = [p for p in at if p not in analysis.OPERATING]  # --at for the carpet, not an operating level
    want_carpet = lines or bool(design)
    if n <= plots.SCATTER_MAX_POINTS:  # every point is drawn: read whole (20000 rows at most)
        return _pareto_whole(file, n, x, y, a, b, at, want_carpet, data)
    return _pareto_streamed(file, n, x, y, a, b, at, want_carpet, data)


def _pareto_whole(
    file: Path, n: int, x: str, y: str, a: str, b: str, at: Mapping[str, float], want_carpet: bool, data: bool
) -> ConflictFigure:
    points = analysis.at_operating_level(analysis.conflict_points(file, x, y), at)
    title = f"{file.name}, {n:,} combinations"
    if len(points.x) < n:
        title = f"{file.name}, {len(points.x):,} of {n:,} combinations"
    found = analysis.operating_fronts(points)  # one front per operating level, if more than one
    fronts = None
    if found:
        points = dataclasses.replace(points, front=np.logical_or.reduce([mask for _, mask in found]))
        fronts = [("at " + plots.fixed_text(levels, plots.HELD_DIGITS), mask) for levels, mask in found]
    carpet = None
    if want_carpet or (a in points.levels and b in points.levels):
        carpet = analysis.carpet_slice(points, a, b, at)
    labels, key = None, ""
    if n <= plots.LABEL_MAX_POINTS:  # the carpet's parameters first: k1/b1/mu
        first = [p for p in (a, b) if p in points.params]
        order = {p: points.params[p] for p in [*first, *(q for q in points.params if q not in first)]}
        labels, key = plots.point_labels(order)
    tire, conditions = context(file)
    fig = plots.pareto(points.x, points.y, points.front, points.lifts_off, x, y, title,
                       carpet=carpet, labels=labels, labels_key=key, held_levels=points.levels,
                       fronts=fronts, tire=tire, conditions=conditions)  # fmt: skip
    per_level = analysis.operating_swept(analysis.swept_levels(file)) if fronts else ()
    return ConflictFigure(
        fig, analysis.conflict_table(points) if data else None, int(points.front.sum()), len(points.x),
        tuple(per_level), None if carpet is None else dict(carpet.held),
    )  # fmt: skip


def _pareto_streamed(
    file: Path, n: int, x: str, y: str, a: str, b: str, at: Mapping[str, float], want_carpet: bool, data: bool
) -> ConflictFigure:
    """The front, the bins of the density view, and the carpet's slice read alone."""
    levels = analysis.swept_levels(file)
    operating = analysis.operating_swept(levels)
    loose = [p for p in operating if p not in at]
    if loose:  # a streamed front across operating levels would mean nothing; one front per level is too many
        raise ParameterError(
            f"{', '.join(loose)} swept: operating conditions, and a Pareto front is over design parameters "
            f"at one operating level; above {plots.SCATTER_MAX_POINTS:,} rows give each a level with --at, "
            f"e.g. --at {loose[0]}={levels[loose[0]][0]:g}"
        )
    level = analysis.nearest_levels(levels, {p: at[p] for p in operating})
    part = carpet = None
    if want_carpet or (a in levels and b in levels):  # before the pass: refusals first
        part, held = analysis.slice_points(file, x, y, a, b, at)
        carpet = analysis.carpet_slice(part, a, b, held)
    found = analysis.stream_front(file, x, y, gridsize=plots.HEXBIN_GRIDSIZE, at=level)
    front = found.points
    title = (
        f"{file.name}, {found.density.seen:,} of {n:,} combinations" if level else f"{file.name}, {n:,} combinations"
    )
    tire, conditions = context(file)
    fig = plots.pareto(front.x, front.y, front.front, front.lifts_off, x, y, title, carpet=carpet,
                       density=found.density, held_levels=levels, tire=tire, conditions=conditions)  # fmt: skip
    table = None
    if data:
        table = analysis.conflict_table(front) if part is None else analysis.front_and_slice_table(front, part)
    held = None if carpet is None else dict(carpet.held)
    return ConflictFigure(fig, table, len(front.x), found.density.seen, (), held)


def carpet_front(points: analysis.ConflictPoints, carpet: object) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The carpet's points that the slice holds: their rows in ``points``, the Pareto mask over
    the carpet's grid of points (false where the slice has no row), and its lift-off mask."""
    present = carpet.rows >= 0  # type: ignore[attr-defined]
    rows = carpet.rows[present]  # type: ignore[attr-defined]
    front = np.zeros(present.shape, dtype=bool)
    front[present] = analysis.pareto_mask(points.x[rows], points.y[rows])
    lifts = None
    if points.lifts_off is not None:
        lifts = np.zeros(present.shape, dtype=bool)
        lifts[present] = points.lifts_off[rows]
    return rows, front, lifts


def carpet_figure(
    file: Path, x: str, y: str, a: str, b: str, at: Mapping[str, float], data: bool = False
) -> ConflictFigure:
    """The conflict diagram of one slice: lines of constant ``a`` and of constant ``b`` through
    the points (the other swept parameters at their levels in ``at``, else their middle ones),
    the slice's Pareto front highlighted; only the slice's rows are read."""
    points, held = analysis.slice_points(file, x, y, a, b, at)
    carpet = analysis.carpet_slice(points, a, b, held)
    rows, front, lifts = carpet_front(points, carpet)
    note = ("other swept parameters held at " + plots.held_text(carpet.held, points.levels)) if carpet.held else ""
    tire, conditions = context(file)
    title = f"Comfort vs road holding: {file.name}, {len(rows):,} of {store.count_rows(file):,} combinations"
    fig = plots.carpet(carpet.x, carpet.y, carpet.a_levels, carpet.b_levels, (x, y, a, b), title,
                       front=front, lifts_off=lifts, note=note, tire=tire, conditions=conditions)  # fmt: skip
    table = analysis.conflict_table(points, rows, front[carpet.rows >= 0]) if data else None
    return ConflictFigure(fig, table, int(front.sum()), len(rows), (), dict(carpet.held))
