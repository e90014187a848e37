"""``qcar-fast report``: a Markdown report of any grid file or dataset, out of core.

What was swept (with units), how many rows, whether and where the wheel lifts off, the best
combination for the main metrics, the exact sensitivity table, a main-effects figure and a
surface figure, written into one folder.  Every number comes from one streamed pass over the
file (``analysis.stream_sums``: the sums of the exact ANOVA, the optima and the lift-off count per
level) and one slice read (``analysis.load_slice``), so a 10^8-row dataset is reported in the
memory its sums take, never a whole column.

This module writes the report of an existing grid; it computes no rows (``sweep``, ``dataset``)
and draws through ``plots`` only.  ``paper.py`` is the seed paper's study, a different thing.
The folder is built under a temporary name and swapped in whole (as ``paper.make_paper``
does); ``--force`` replaces only a folder this module wrote (it holds ``MARKER``).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa

from qcar_fast import analysis, escape, store
from qcar_fast._version import __version__
from qcar_fast.model import ParameterError

MARKER = ".qcar-fast-report"  # file in every report folder: `report --force` replaces only those
REPORT_NAME = "report.md"  # the Markdown file of the folder
EFFECTS_NAME = "effects.png"  # main-effect curves, one panel per main metric
SURFACE_NAME = "surface.png"  # the comfort metric over the two most influential parameters
SENSITIVITY_NAME = "sensitivity.json"  # the sensitivity table as JSON rows
SURFACE_METRIC = "body_acc_rms"  # drawn on the surface when the file has it (the paper's comfort metric)
# an -o ending so names a file: report writes a folder (REPORT_NAME inside it) and refuses these
FILE_SUFFIXES = (".md", ".markdown", ".html", ".htm", ".pdf", ".txt", ".png", ".svg", ".json", ".csv", ".parquet")


def default_folder(path: str | os.PathLike[str]) -> Path:
    """``report_<name>`` in the current folder, for a file or dataset named ``<name>``."""
    name = Path(path).name.removesuffix(".parquet") or "grid"
    return Path(f"report_{name}")


def solver_words(run: dict, precision: bool = False) -> str | None:
    """How a grid file's rows were integrated ("rk4, dt = 0.001 s, t_end = 5 s"), from its
    metadata ``run`` (``store.read_run``); None for a frequency file, whose rows are closed forms."""
    if run.get("kind") == "frequency":
        return None
    solver = run.get("solver", {})
    words = f"{solver.get('method', '?')}, dt = {solver.get('dt_s', '?')} s, t_end = {solver.get('t_end_s', '?')} s"
    return words + (f", {solver.get('precision', '?')}" if precision else "")


def road_words(run: dict) -> str:
    """The road of a file as "kind = iso8608, road_class = C, ...": an ISO 8608 road's class from
    its gd0 levels (``road.iso8608_class``; omitted when a level is no class's), and no seed for a
    frequency file (its stationary RMS values need no realisation of the road)."""
    from qcar_fast.road import iso8608_class

    road = dict(run.get("road", {}))
    if run.get("kind") == "frequency":
        road.pop("road_seed", None)
    gd0 = run.get("axes", {}).get("gd0")
    if road.get("kind") == "iso8608" and gd0:
        classes = [iso8608_class(g) for g in gd0]
        road.pop("road_class", None)
        if all(classes):
            road["road_class"] = ", ".join(str(c) for c in classes)
    return ", ".join(f"{k} = {v}" for k, v in road.items())


def gaussian_lift_off(path: str | os.PathLike[str]) -> str | None:
    """What a frequency file's ``lift_off_fraction`` says (one streamed pass over that column):
    the worst combination's share of time and how many combinations predict any lift-off;
    None if the file has no such column (no ISO 8608 road)."""
    if "lift_off_fraction" not in store.read_schema(path).names:
        return None
    worst, above, rows = 0.0, 0, 0
    for batch in store.iter_batches(path, ["lift_off_fraction"]):
        v = batch.column(0).to_numpy(zero_copy_only=False)
        rows += len(v)
        if len(v):
            worst = max(worst, float(np.nanmax(v)))
        above += int(np.count_nonzero(v > 0.0))
    if above == 0:
        return f"the Gaussian model predicts no lift-off in any of the {rows:,} combinations (`lift_off_fraction` 0)"
    return (
        f"the Gaussian model predicts lift-off for {_num(100.0 * worst, 3)} % of the time in the worst combination; "
        f"{above:,} of {rows:,} combinations above 0 (`lift_off_fraction`, the share of time the linear model's "
        "Gaussian dynamic tire load exceeds the static load)"
    )


def make_report(path: str | os.PathLike[str], out: str | os.PathLike[str] | None = None, force: bool = False) -> Path:
    """Write the report of the grid file or dataset ``path`` into folder ``out``; return it.

    Parameters
    ----------
    path : str or Path
        A grid file (``grid -o g.parquet``) or a complete dataset folder (``grid -o DIR/``).
    out : str or Path, optional
        The report folder [default: ``default_folder(path)``]; ``force`` replaces only an
        earlier report (``store.check_marked_folder``).

    Notes
    -----
    Memory: that of ``analysis.stream_sums`` with totals and optima over the file's continuous
    metrics (16 * sum_i N / n_i bytes per metric, in passes of at most
    ``analysis.ACCUMULATOR_BYTES``) plus one x-y slice for the surface.
    """
    path = Path(path)
    if out is not None and Path(out).suffix.lower() in FILE_SUFFIXES:
        raise ParameterError(
            f"-o {out}: report writes a folder: give a name without an extension, e.g. -o {Path(out).stem or 'rep'}"
        )
    given = Path(out) if out is not None else default_folder(path)
    target = given.resolve()
    store.check_marked_folder(target, force, MARKER, "report")
    metrics = analysis.file_metrics(path)
    if not metrics:
        raise ParameterError(f"{path}: no continuous metric columns to report on")
    sums = analysis.stream_sums(path, metrics, totals=True, optimum=True)
    store.publish_marked_folder(target, force, MARKER, "report", lambda tmp: _write_all(tmp, path, sums))
    return given


def _num(value: float, digits: int = 4) -> str:
    from qcar_fast import plots

    return plots.number(value, digits)


def _index(value: float) -> str:
    """A variance index (0 to 1) to 4 decimals: 0.0000 means below 0.00005."""
    return f"{value:.4f}" if math.isfinite(value) else "n/a"


def _unit(name: str) -> str:
    """The unit as the tables print it: '-' for a dimensionless column (``store.unit_label``)."""
    return store.unit_label(analysis.unit(name))


def _value(name: str, value: float) -> str:
    """``name = value unit`` as engineers write it; a dimensionless value has no unit after it."""
    unit = analysis.unit(name)
    return f"{name} = {_num(value, 6)}" + ("" if unit in ("", "1") else f" {unit}")


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def _combination(layout: analysis.GridLayout, row: int) -> str:
    return ", ".join(_value(p, v) for p, v in layout.combination(row).items())


def surface_axes(sums: analysis.GridSums, metric: str) -> tuple[str, str]:
    """The two swept parameters with the largest total index of ``metric`` (grid order on ties
    or NaN), in grid order."""
    layout = sums.layout
    _, total = sums.metrics[metric].indices()
    score = np.where(np.isfinite(total), total, -1.0)
    top = sorted(np.argsort(-score, kind="stable")[:2])
    return layout.swept[top[0]], layout.swept[top[1]]


def _lift_section(sums: analysis.GridSums, tire: str, gaussian: str | None = None) -> list[str]:
    """Whether and where the wheel lifts off: the count, and per swept parameter the levels at
    which it does and its share at the first and last level; a frequency file's ``gaussian``
    words (``gaussian_lift_off``) instead where it has no ``lifts_off``."""
    layout = sums.layout
    n = layout.rows
    lines = ["## Lift-off", ""]
    if sums.lift_levels is None:
        if gaussian:
            return lines + [gaussian[0].upper() + gaussian[1:] + ".", ""]
        return lines + ["This file has no `lifts_off` column.", ""]
    share = 100.0 * sums.lifts_off / max(n, 1)
    if sums.lifts_off == 0:
        return lines + [f"No combination lifts the wheel off (column `lifts_off` false in all {n:,} rows).", ""]
    lines.append(
        f"{sums.lifts_off:,} of {n:,} combinations ({_num(share, 3)} %) lift the wheel off for a while "
        + (
            "(column `lifts_off`: the tire force reached zero)."
            if tire == "contact"
            else "(column `lifts_off`: the linear, glued tire's force went below zero, where a real tire would "
            "have left the ground; sweep with --tire contact to model it)."
        )
    )
    lines += ["", "Where, per swept parameter (share of the combinations at that level that lift off):", ""]
    rows = []
    for i, p in enumerate(layout.swept):
        counts = sums.lift_levels[i]
        per_level = n // layout.shape[i]
        levels = layout.levels[p]
        hit = np.flatnonzero(counts > 0)
        lo_share, hi_share = 100.0 * counts[0] / per_level, 100.0 * counts[-1] / per_level
        span = f"{_num(levels[hit].min(), 6)} .. {_num(levels[hit].max(), 6)}" if hit.size else "none"
        rows.append(
            [
                f"`{p}` [{_unit(p)}]",
                span,
                f"{_num(lo_share, 3)} % at {_num(levels[0], 6)}",
                f"{_num(hi_share, 3)} % at {_num(levels[-1], 6)}",
            ]
        )
    lines.append(_table(["parameter", "levels with lift-off", "at the first level", "at the last level"], rows))
    return [*lines, ""]


def _write_all(d: Path, path: Path, sums: analysis.GridSums) -> None:
    """Write the report's files into ``d``: the sensitivity table, the figures, then report.md."""
    from qcar_fast import plots

    layout = sums.layout
    run = store.read_run(path)
    metrics = list(sums.metrics)
    main = [m for m in analysis.EFFECT_METRICS if m in sums.metrics] or metrics[:6]
    sens = analysis.sensitivity_table(sums)
    (d / SENSITIVITY_NAME).write_text(json.dumps(sens.to_pylist(), indent=1) + "\n")

    effects = layout.grid_arrays({m: sums.metrics[m].main_effects() for m in main})
    plots.save(plots.effects(effects, main), d / EFFECTS_NAME)
    z = SURFACE_METRIC if SURFACE_METRIC in sums.metrics else main[0]
    surface = _draw_surface(d, path, sums, z) if len(layout.swept) >= 2 else ""

    laws = run.get("laws", {})
    text = [
        *_introduction(path, run, layout),
        *_lift_section(sums, escape.markdown(laws.get("tire", "linear")), gaussian_lift_off(path)),
        *_best_section(sums, main),
        *_sensitivity_section(sens),
        "## Main effects",
        "",
        f"![main effects]({EFFECTS_NAME})",
        "",
        "The mean of each main metric at each level of one parameter, over all the others.",
        "",
    ]
    if surface:
        text += ["## Surface", "", surface, ""]
    empty = [m for m in metrics if not math.isfinite(sums.metrics[m].best)]
    if empty:
        text += [f"No finite value at all: {', '.join(empty)}.", ""]
    (d / REPORT_NAME).write_text("\n".join(text), encoding="utf-8")


def _draw_surface(d: Path, path: Path, sums: analysis.GridSums, z: str) -> str:
    """Draw ``z`` over the two parameters it depends on most (``surface_axes``), the others at their
    middle level, into ``d``; the report's words under the figure."""
    from qcar_fast import plots

    layout = sums.layout
    x, y = surface_axes(sums, z)
    held = {p: v for p, v in layout.levels.items() if p not in (x, y)}
    at = plots.centre_levels(held)
    extra = [analysis.SLICE_EXTRA] if analysis.SLICE_EXTRA in sums.metrics and z != analysis.SLICE_EXTRA else []
    grid = analysis.load_slice(path, x, y, [z, *extra], at)
    plots.save(plots.surface(grid, x, y, z, at), d / SURFACE_NAME)
    where = ", ".join(_value(p, v) for p, v in at.items()) or "no other swept parameter"
    return (
        f"![{z} over {x} and {y}]({SURFACE_NAME})\n\n`{z}` over `{x}` and `{y}` (the two parameters with the "
        f"largest total index of `{z}`), the others at their middle level: {where}."
    )


def _introduction(path: Path, run: dict, layout: analysis.GridLayout) -> list[str]:
    """The title, where the file came from (command, solver, road, laws), and what it swept and held."""
    solver = solver_words(run)
    laws = run.get("laws", {})
    kind = "dataset" if path.is_dir() else "file"
    md, code = escape.markdown, escape.markdown_code  # every string from the file goes through one of them
    return [
        f"# qcar-fast report: {md(path.name)}",
        "",
        f"{kind.capitalize()} {code(path)}: **{layout.rows:,} combinations** (rows), written by qcar-fast "
        f"{md(run.get('version', '?'))}; this report by qcar-fast {__version__}.",
        "",
        f"- command: {code(run.get('command') or '(library call)')}",
        *([f"- solver: {md(solver)}"] if solver else []),
        "- road: " + md(road_words(run) or "?"),
        "- laws: " + (md(", ".join(f"{k} = {v}" for k, v in laws.items())) or "linear tire, symmetric damper, no stop"),
        "",
        "## What was swept",
        "",
        _table(
            ["parameter", "unit", "levels", "from", "to"],
            [[f"`{p}`", _unit(p), str(len(v)), _num(v.min(), 6), _num(v.max(), 6)] for p, v in layout.levels.items()],
        ),
        "",
        "Held fixed: " + (", ".join(_value(p, v) for p, v in layout.fixed.items()) or "nothing"),
        "",
    ]


def _best_section(sums: analysis.GridSums, main: Sequence[str]) -> list[str]:
    """The smallest value of each main metric and where it is, and (if some rows lift off) the
    smallest among the rows that keep the ground."""
    layout = sums.layout
    lines = [
        "## Best combinations",
        "",
        "The smallest value of each main metric over the grid"
        + (", and the smallest among the combinations that keep the wheel on the ground:" if sums.lifts_off else ":"),
        "",
    ]
    header = ["metric", "unit", "best", "at"] + (["best on the ground", "at"] if sums.lifts_off else [])
    rows = []
    for m in main:
        s = sums.metrics[m]
        row = [f"`{m}`", _unit(m), _num(s.best), _combination(layout, s.best_row) if s.best_row >= 0 else "n/a"]
        if sums.lifts_off:
            ok = s.best_ground_row >= 0
            row += [_num(s.best_ground), _combination(layout, s.best_ground_row) if ok else "every row lifts off"]
        rows.append(row)
    return [*lines, _table(header, rows), ""]


def _sensitivity_section(sens: pa.Table) -> list[str]:
    """The sensitivity table: variance indices, main effects at the ends, elasticities."""
    return [
        "## Sensitivity",
        "",
        "Exact variance decomposition of the full-factorial grid (no sampling noise): first-order "
        "index S_i = Var(E[y | x_i]) / Var(y), total index S_Ti = E[Var(y | x_~i)] / Var(y); the main "
        "effect (mean over all other parameters) at the first and last level; the elasticity "
        "d ln y / d ln p at the grid centre. NaN: the metric is NaN somewhere (e.g. settling never reached).",
        "",
        _table(
            ["metric", "parameter", "S_i", "S_Ti", "main effect, first level", "last level", "elasticity"],
            [
                [
                    f"`{r['metric']}` [{_unit(r['metric'])}]",
                    f"`{r['parameter']}`",
                    _index(r["first_order"]),
                    _index(r["total"]),
                    _num(r["main_effect_low"]),
                    _num(r["main_effect_high"]),
                    _num(r["elasticity"], 3),
                ]
                for r in sens.to_pylist()
            ],
        ),
        "",
    ]
