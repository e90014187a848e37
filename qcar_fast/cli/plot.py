"""``qcar-fast plot``: the figures of a file (surface, effects, pareto, carpet) and the
transmissibility of a few vehicles.  What a figure shows is computed in the library
(``analysis``, ``conflict``) and drawn by ``plots``; these commands check the names, call and
say what was written.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from qcar_fast import engine
from qcar_fast import grid as grid_mod
from qcar_fast.cli import design
from qcar_fast.cli.common import (
    QuietOpt,
    check_figure,
    complete_metric,
    complete_metrics,
    complete_parameter,
    figures,
    finish_plot,
    note,
    parse_at,
    split_list,
    user_errors,
)
from qcar_fast.cli.options import AXES, PARETO_X, FileArg, SweepOptions, axis_options
from qcar_fast.model import PAPER_MIDDLE, PARAMETERS, VEHICLE_AXES, ParameterError

plot_app = typer.Typer(
    help="Figures from a grid file (PNG, or SVG/PDF by extension).",
    no_args_is_help=True,
    context_settings={"help_option_names": ["-h", "--help"]},
)
OutFig = Annotated[Path | None, typer.Option("-o", "--out", help="Figure file (.png, .svg or .pdf, by extension).")]
ForceOpt = Annotated[bool, typer.Option("-f", "--force", help="Overwrite the figure if it exists.")]
DATA_SUFFIXES = (".csv", ".parquet")  # formats of a figure's --data, by extension
AtOpt = Annotated[str | None, typer.Option(help="Levels of the other swept parameters, e.g. mu=40 [default: centre].")]
DataOpt = Annotated[
    Path | None, typer.Option(help="Also write the plotted points here (.csv or .parquet, by extension).")
]


@plot_app.command("surface")
def plot_surface(
    file: FileArg,
    x: Annotated[str, typer.Option(help="Parameter on the horizontal axis.", autocompletion=complete_parameter)] = "k1",
    y: Annotated[str, typer.Option(help="Parameter on the vertical axis.", autocompletion=complete_parameter)] = "b1",
    z: Annotated[str, typer.Option(help="Metric shown in colour.", autocompletion=complete_metric)] = "body_acc_rms",
    at: AtOpt = None,
    out: OutFig = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Heat map and contours of a metric over two swept parameters, the others held fixed.

    --at values must be finite and inside the swept range [min, max] of their parameter; a
    value between grid levels is snapped to the nearest level, and the command says so.

    Examples:

    
      qcar-fast plot surface g.parquet --x k1 --y b1 --z body_acc_rms --at mu=40
      qcar-fast plot surface g.parquet --z tire_load_ratio_peak --out load.svg
    """
    from qcar_fast import analysis

    with user_errors():
        analysis.require_metric(z, "--z", file)
        wanted = parse_at(at)
        path = out or Path(f"surface_{z}_{x}_{y}.png")
        check_figure(path, force)
        plots = figures()
        ratio = plots.LIFT_METRIC
        lift = [ratio] if z != ratio and ratio in analysis.file_metrics(file) else []
        grid = analysis.grid_layout(file, [z, *lift])  # the load ratio draws the lift-off boundary
        for name in (x, y):
            if name not in grid.swept:
                raise ParameterError(f"{name!r} was not swept in this file; swept: {', '.join(grid.swept)}")
        for name in wanted:
            if name in (x, y):
                raise ParameterError(f"--at {name}: {name} is already on an axis")
        centre = {p: analysis.middle_level(v) for p, v in grid.levels.items() if p not in (x, y)}
        chosen = {**centre, **analysis.nearest_levels(grid.levels, wanted)}
        number = plots.number
        moved = [f"{p}={number(wanted[p])} -> {number(chosen[p])}" for p in wanted if wanted[p] != chosen[p]]
        snapped = ("nearest grid level used: " + ", ".join(moved)) if moved else ""
        fig = plots.surface(analysis.load_slice(file, x, y, [z, *lift], chosen), x, y, z, chosen, requested=wanted)
        finish_plot(fig, path, force)
        if snapped:
            note(snapped)


@plot_app.command("effects")
def plot_effects(
    file: FileArg,
    metrics: Annotated[
        str | None,
        typer.Option(help="Comma-separated metrics [default: six main ones].", autocompletion=complete_metrics),
    ] = None,
    out: OutFig = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Main-effect curves: the mean of each metric at each level of each swept parameter.

    Examples:

    
      qcar-fast plot effects g.parquet
      qcar-fast plot effects g.parquet --metrics body_acc_rms,airborne_time --out effects.pdf
    """
    from qcar_fast import analysis

    with user_errors():
        chosen = split_list(metrics) or analysis.default_effect_metrics(file)
        for m in chosen:
            analysis.require_metric(m, "--metrics", file)
        path = out or Path("effects.png")
        check_figure(path, force)
        grid = analysis.load_effects(file, chosen)  # one streamed pass of level sums
        finish_plot(figures().effects(grid, chosen), path, force)


def _conflict_inputs(
    file: Path, x: str, y: str, lines: str | None, at: str | None, path: Path, force: bool, data: Path | None
) -> tuple[str, str, dict[str, float], Path]:
    """plot pareto's and plot carpet's inputs checked before any work: the two metrics of the
    file, the carpet's two parameters, --at, the figure and --data names; (a, b, at, figure)."""
    from qcar_fast import analysis

    if x == y:
        raise ParameterError(
            f"--x and --y are both {x!r}: comfort against road holding needs two different metrics, "
            f"e.g. --x {analysis.PARETO_X} --y tire_defl_rms"
        )
    analysis.require_metric(x, "--x", file)
    analysis.require_metric(y, "--y", file)
    a, b = _carpet_lines(lines)
    wanted = parse_at(at)
    check_figure(path, force)
    _check_data(data, force)
    return a, b, wanted, path


@plot_app.command("pareto")
def plot_pareto(
    file: FileArg,
    x: Annotated[str, typer.Option(help="Comfort metric (minimised).", autocompletion=complete_metric)] = PARETO_X,
    y: Annotated[
        str, typer.Option(help="Road-holding metric (minimised).", autocompletion=complete_metric)
    ] = "tire_defl_rms",
    lines: Annotated[
        str | None,
        typer.Option(
            help="Two swept parameters, A,B: the carpet's lines of constant A and of constant B [default: k1,b1, "
            "drawn when both are swept]."
        ),
    ] = None,
    at: Annotated[
        str | None,
        typer.Option(help="Levels of the other swept parameters for the carpet lines, e.g. mu=40 [default: centre]."),
    ] = None,
    out: OutFig = None,
    force: ForceOpt = False,
    data: DataOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """Comfort vs road holding for every combination (the paper's Figure 1 from data): a carpet
    of lines of constant k1 and constant b1 (the other swept parameters at their centre level,
    or --at), the Pareto front highlighted; points labelled with their parameters on small
    grids (<= 30 points), point density with a colourbar on large ones (> 20000 points).  Red
    marks lift-off only where some but not all combinations lift off; if all or none do, the
    title says so.  --data writes the points (parameters, x, y, on_front, lifts_off): every
    combination up to 20000; above that the front and the carpet's points only.  A large file
    or dataset is streamed in batches (memory: the front, the bins and the carpet's slice).
    A front is over design parameters: a file that sweeps operating conditions (step or bump
    height, speed, sine frequency, road roughness) gets one front per operating level (at most
    6; --at speed=20 keeps one level); above 20000 rows --at must give each its level.

    Examples:

    
      qcar-fast plot pareto g.parquet
      qcar-fast plot pareto g.parquet --y tire_load_ratio_peak --at mu=35 --data pareto.csv
      qcar-fast plot pareto g.parquet --y airborne_time --out pareto.png
    """
    with user_errors():
        if design.plot_front(file, x, y, out, force):  # an optimize file: its designs' front
            return
        a, b, wanted, path = _conflict_inputs(file, x, y, lines, at, out or Path(f"pareto_{x}_{y}.png"), force, data)
        from qcar_fast import conflict  # draws: matplotlib

        drawn = conflict.pareto_figure(file, x, y, a, b, wanted, lines is not None, data is not None)
        _finish_conflict(drawn, path, force, data, wanted)
        per_level = f", one front per level of {', '.join(drawn.per_level)}" if drawn.per_level else ""
        note(f"Pareto front: {drawn.on_front} of {drawn.among:,} combinations{per_level}")
        if drawn.held is not None:
            _echo_snapped(wanted, drawn.held)


@plot_app.command("carpet")
def plot_carpet(
    file: FileArg,
    x: Annotated[
        str, typer.Option(help="Comfort metric (minimised).", autocompletion=complete_metric)
    ] = "body_acc_wk_rms",
    y: Annotated[
        str, typer.Option(help="Road-holding metric (minimised).", autocompletion=complete_metric)
    ] = "tire_load_ratio_rms",
    lines: Annotated[
        str | None,
        typer.Option(help="Two swept parameters, A,B: lines of constant A and of constant B [default: k1,b1]."),
    ] = None,
    at: AtOpt = None,
    out: OutFig = None,
    force: ForceOpt = False,
    data: DataOpt = None,
    quiet: QuietOpt = False,
) -> None:
    """The conflict diagram as engineers draw it: comfort against road holding over two swept
    parameters, lines of constant k1 and of constant b1 through the points, each labelled with
    its level (at most 9 per family; finer grids show every k-th level, both ends kept), the
    slice's Pareto front highlighted, the other swept parameters at their centre level (--at).
    The default metrics are those of a frequency file (qcar-fast frequency); grid files have
    them with --metrics iso2631.  --data writes the plotted points.  Only the slice's rows are
    read (a large file or dataset is not held).

    Examples:

    
      qcar-fast plot carpet qcar_frequency_n100.parquet
      qcar-fast plot carpet f.parquet --at mu=35 --data carpet.csv --out carpet.png
      qcar-fast plot carpet g.parquet --x body_acc_rms --y tire_load_ratio_peak
    """
    with user_errors():
        a, b, wanted, path = _conflict_inputs(file, x, y, lines, at, out or Path(f"carpet_{x}_{y}.png"), force, data)
        from qcar_fast import conflict  # draws: matplotlib

        drawn = conflict.carpet_figure(file, x, y, a, b, wanted, data is not None)  # only the slice's rows are read
        _finish_conflict(drawn, path, force, data, wanted)
        note(f"Pareto front of the slice: {drawn.on_front} of {drawn.among:,} points")
        _echo_snapped(wanted, drawn.held or {})


def _finish_conflict(drawn: object, path: Path, force: bool, data: Path | None, wanted: dict[str, float]) -> None:
    """Save a conflict diagram, and its points to ``data`` if given."""
    from qcar_fast import tables

    finish_plot(drawn.fig, path, force)  # type: ignore[attr-defined]
    if data is not None and drawn.table is not None:  # type: ignore[attr-defined]
        tables.write_table(drawn.table, data, force)  # type: ignore[attr-defined]
        note(f"wrote {data}")


def _carpet_lines(text: str | None) -> tuple[str, str]:
    """``--lines A,B`` as two parameter names (default k1, b1)."""
    names = split_list(text) or ["k1", "b1"]
    if len(names) != 2 or names[0] not in PARAMETERS or names[1] not in PARAMETERS:
        raise ParameterError(f"--lines {text!r}: give two parameters as A,B, e.g. k1,b1")
    return names[0], names[1]


def _check_data(path: Path | None, force: bool) -> None:
    """Refuse a --data name before any work: wrong extension, existing file, missing folder."""
    from qcar_fast import store

    if path is not None:
        store.check_suffix(path, DATA_SUFFIXES, "figure data")
        store.check_writable(path, force)


def _echo_snapped(wanted: dict[str, float], held: dict[str, float]) -> None:
    moved = [f"{p}={wanted[p]:g} -> {held[p]:g}" for p in wanted if wanted[p] != held[p]]
    if moved:
        note("nearest grid level used: " + ", ".join(moved))


TRANSMISSIBILITY_MAX_CURVES = 16  # combinations plot transmissibility overlays at most


@plot_app.command("transmissibility")
@axis_options(vehicle_only=True, middle=True)
def plot_transmissibility(
    n: Annotated[int, typer.Option("-n", "--n", min=1, help="Points per swept range (ends included).")] = 3,
    axes: SweepOptions = AXES,
    f_min: Annotated[float, typer.Option(help="Lowest frequency [Hz].")] = 0.1,
    f_max: Annotated[float, typer.Option(help="Highest frequency [Hz].")] = 100.0,
    out: OutFig = None,
    force: ForceOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Bode magnitudes of body acceleration, suspension travel and tire load per road
    displacement (linear model) for a few combinations overlaid, with the ISO 2631-1 Wk
    weighting on a second axis.  Vehicle parameters take grid's forms (a value, a:b with -n
    points, a:b:n, a:b:n:log or a list); each defaults to the paper's middle case.  At most 16
    combinations.

    Examples:

    
      qcar-fast plot transmissibility --b1 1000,1800 --out bode.png
      qcar-fast plot transmissibility --k1 16000:24000 -n 4 --f-max 30
      qcar-fast plot transmissibility --mu 30:60:3:log --out wheel_mass.svg
    """
    import numpy as np

    from qcar_fast import analysis, iso2631
    from qcar_fast import frequency as freq_mod

    with user_errors():
        texts = {p: axes.texts[p] if axes.texts[p] is not None else repr(PAPER_MIDDLE[p]) for p in VEHICLE_AXES}
        spec = grid_mod.GridSpec.from_strings(texts, n, engine.Physics())
        freq_mod.check_damping(spec)  # what frequency refuses is refused here too
        if spec.size > TRANSMISSIBILITY_MAX_CURVES:
            raise ParameterError(
                f"{spec.size} combinations: plot transmissibility overlays at most {TRANSMISSIBILITY_MAX_CURVES}"
            )
        if not (math.isfinite(f_min) and math.isfinite(f_max) and 0.0 < f_min < f_max):
            raise ParameterError(f"--f-min {f_min:g} / --f-max {f_max:g} Hz: need 0 < f-min < f-max, both finite")
        path = out or Path("transmissibility.png")
        check_figure(path, force)
        f = np.geomspace(f_min, f_max, 800)
        cols = spec.columns(0, spec.size)
        combos = [{p: float(cols[p][i]) for p in VEHICLE_AXES} for i in range(spec.size)]
        curves = [freq_mod.transfer(c, f) for c in combos]
        swept = [p for p in spec.swept if p in VEHICLE_AXES]
        labels = [
            ", ".join(f"{p} = {c[p]:g} {analysis.unit(p)}" for p in swept) or "paper's middle case" for c in combos
        ]
        held = [a for a in spec.axes if not a.swept and a.name in VEHICLE_AXES]
        fixed = ", ".join(f"{a.name} = {a.values[0]:g} {analysis.unit(a.name)}" for a in held)
        fig = figures().transmissibility(f, curves, labels, iso2631.wk_magnitude(f), f"Linear quarter car ({fixed})")
        finish_plot(fig, path, force)
