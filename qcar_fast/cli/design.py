"""The design commands of the ``qcar-fast`` command line: evaluate, sample, optimize, and the
Sobol' branch of sensitivity.  Parse, call the library (``points``, ``design``, ``cases``,
``optimize``), print; the axis options are the shared ones (``options.axis_options``).

Every refusal is one line on stderr and exit code 2 (``cli.user_errors``), a missing optional
dependency included (``design.require``: "pip install '.[design]'").
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from qcar_fast.cli.common import QuietOpt as NoteQuietOpt
from qcar_fast.cli.common import check_figure, command_line, figures, finish_plot, note, progress_bar, user_errors
from qcar_fast.cli.options import AXES, DOMAINS, ForceOpt, Road, SweepOptions, axis_options
from qcar_fast.cli.options import SummaryQuietOpt as QuietOpt
from qcar_fast.model import PAPER_DT, PAPER_T_END, ParameterError

if TYPE_CHECKING:  # the library loads inside the commands (a light --help)
    from qcar_fast import points

Domain = Enum("Domain", {name: name for name in DOMAINS}, type=str)
DesignName = Enum("DesignName", {n: n for n in ("sobol", "halton", "lhs", "random", "saltelli")}, type=str)
RoadChoice = Enum("RoadChoice", {r.name: r.value for r in Road}, type=str)  # type: ignore[attr-defined]

DomainOpt = Annotated[
    Domain,  # type: ignore[valid-type]
    typer.Option(help="time: the RK4 engine (every road and law); frequency: the linear model's closed forms."),
]
DESIGN_ROAD = (  # --road of evaluate, sample and optimize: the domain chooses the default
    Annotated[
        RoadChoice | None,  # type: ignore[valid-type]
        typer.Option(help="Road input [default: step in the time domain, iso8608 in the frequency domain]."),
    ],
    None,
)
CasesOpt = Annotated[
    Path | None,
    typer.Option(
        "--cases",
        metavar="TOML",
        help="Load cases sharing the design variables (TOML: [axes], [[case]] tables, [objectives], "
        "[constraints]; docs/design.md): every case for every design, joined as CASE.metric columns.",
    ),
]
DtOpt = Annotated[float, typer.Option(help="Time step [s] (time domain).")]
TEndOpt = Annotated[float, typer.Option(help="Simulated time [s] (time domain).")]
MetricsOpt = Annotated[
    str, typer.Option(metavar="SET", help="Time-domain metric columns: basic, iso2631 or a comma list.")
]
MethodNameOpt = Annotated[str, typer.Option(help="Integration method (as grid --method; auto by default, as grid).")]


def _repeated(flag: str, metavar: str, help_text: str) -> Any:
    """An option given once per item (``--objective A --objective B``), None when not given."""
    return Annotated[list[str] | None, typer.Option(flag, metavar=metavar, help=help_text)]


ObjectiveOpt = _repeated(
    "--objective",
    "METRIC",
    "A metric to minimise (repeat for several: the Pareto set by NSGA-II); max:METRIC maximises; "
    "with --cases CASE.metric or worst:metric (the maximum over cases).",
)
ConstraintOpt = _repeated(
    "--constraint",
    "CONDITION",
    "A condition every design must meet, in the grammar of query --where, e.g. "
    "'susp_travel_rms <= 0.015' (repeat for several); with --cases they replace the study's, as "
    "--objective does.",
)


def _setting_inputs(
    axes: SweepOptions,
    domain: str,
    dt: float,
    t_end: float,
    method: str,
    metrics: str,
) -> tuple[points.Setting, list[Any]]:
    """The setting and the design variables from the shared options: one value fixes an axis,
    a range a:b (a:b:log) makes it a design variable (``design.Range``)."""
    from qcar_fast import metrics as metrics_mod
    from qcar_fast import points
    from qcar_fast.design import Range
    from qcar_fast.engine import SolverConfig

    physics, texts = axes.inputs(road=axes.road or ("iso8608" if domain == "frequency" else "step"))
    fixed: dict[str, float] = {}
    ranges = []
    for name, text in texts.items():
        if text is None:
            continue
        parsed = Range.parse(name, text)
        if isinstance(parsed, float):
            fixed[name] = parsed
        else:
            ranges.append(parsed)
    # a progressive or top-out stop is in the design when one of its axes is given
    physics = physics.with_given_axes(name for name, text in texts.items() if text is not None)
    solver = SolverConfig(dt=dt, t_end=t_end, method=method, metrics=metrics_mod.select(metrics))
    return points.Setting(domain, physics, solver, fixed), ranges


def _value(option: Any) -> Any:
    return option.value if isinstance(option, Enum) else option


@axis_options(DESIGN_ROAD)
def evaluate(
    points_file: Annotated[
        Path,
        typer.Argument(
            metavar="POINTS",
            help="Points to evaluate: .parquet or .csv with parameter columns (k1 or 'k1 [N/m]'); e.g. a design "
            "from qcar-fast sample.",
        ),
    ],
    domain: DomainOpt = Domain.time,  # type: ignore[attr-defined]
    cases_file: CasesOpt = None,
    axes: SweepOptions = AXES,
    t_end: TEndOpt = PAPER_T_END,
    dt: DtOpt = PAPER_DT,
    method: MethodNameOpt = "auto",
    metrics: MetricsOpt = "basic",
    out: Annotated[Path, typer.Option("-o", "--out", help="Parquet file to write.")] = Path("evaluated.parquet"),
    force: ForceOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Evaluate every point of a points file: one row of metrics per point, in the file's order.

    The same kernels as grid (time domain) and frequency (frequency domain): the same
    parameters give bit for bit the same metrics.  Axes missing from the file take the value
    an option gives (one value: --ms 320), else their default (the middle of the paper's range).
    A design from qcar-fast sample keeps its record in the output (sensitivity --method sobol
    reads it).  With --cases, every load case of the study for every point, joined as
    CASE.metric columns, worst.metric and feasible (the study's constraints).

    Examples:

    
      qcar-fast evaluate design.parquet -o evaluated.parquet
      qcar-fast evaluate design.parquet --domain frequency --road-class C --speed 25 -o f.parquet
      qcar-fast evaluate design.csv --cases study.toml -o cases.parquet
    """
    from qcar_fast import points

    with user_errors():
        if cases_file is not None:
            _evaluate_cases(points_file, cases_file, axes.given(), out, force)
            return
        setting, ranges = _setting_inputs(axes, _value(domain), dt, t_end, method, metrics)
        if ranges:
            raise ParameterError(f"--{ranges[0].name.replace('_', '-')}: evaluate takes one value per option (the "
                                 "points give the rest); ranges are for grid, sample and optimize")  # fmt: skip
        cols, run = points.read_points_file(points_file, setting.axes)
        clash = [name for name in cols if name in setting.fixed]
        if clash:
            raise ParameterError(f"{clash[0]} is a column of {points_file} and an option: give one")
        extra = {"design": run["design"], "points_file": str(points_file)} if "design" in run else None
        n = len(next(iter(cols.values())))
        with progress_bar(n, not quiet, "evaluate") as advance:
            summary = points.write_points(setting, cols, out, force=force, command=command_line(), extra=extra,
                                          progress=advance)  # fmt: skip
    typer.echo(f"{summary.rows:,} points in {summary.wall_s:.2f} s ({setting.domain} domain)")
    typer.echo(f"wrote {summary.path} ({summary.file_bytes / 1e6:.1f} MB)")


def _evaluate_cases(points_file: Path, cases_file: Path, given: dict, out: Path, force: bool) -> None:
    import numpy as np

    from qcar_fast import cases, points, store, tables
    from qcar_fast.design import Range

    if given:
        raise ParameterError("with --cases the study gives every value: drop --" + next(iter(given)).replace("_", "-"))
    study = cases.load(cases_file)
    cols, _ = points.read_points_file(points_file)
    variables = tuple(Range(n, float(np.min(c)), float(np.max(c))) for n, c in cols.items())
    problem = cases.Problem(variables, study.cases, (), study.constraints)
    store.check_writable(out, force)
    store.check_suffix(out, (".parquet",), "evaluated cases")
    values = problem.evaluate(cols)
    with cases.Constraints(problem.constraints, problem.columns) as constraints:
        _, feasible = constraints.evaluate(values)
    run = cases.run_description(problem, values, "cases", command_line())
    table = cases.table(problem, values, feasible, run)
    tables.write_table(table, out, force)
    typer.echo(f"{table.num_rows:,} points x {len(problem.cases)} cases; {int(feasible.sum()):,} feasible")
    typer.echo(f"wrote {out}")


@axis_options(DESIGN_ROAD, extras=(), tire=False)
def sample(
    design: Annotated[
        DesignName,  # type: ignore[valid-type]
        typer.Option("--design", help="sobol, halton, lhs (scipy.stats.qmc, scrambled), random, saltelli (SALib)."),
    ] = DesignName.sobol,  # type: ignore[attr-defined]
    n: Annotated[
        int, typer.Option("-n", "--n", min=1, help="Points (saltelli: base sample N, N*(D + 2) rows).")
    ] = 1024,
    seed: Annotated[int, typer.Option(help="Seed of the scrambling / generator.")] = 0,
    second_order: Annotated[bool, typer.Option(help="saltelli: N*(2D + 2) rows, for second-order indices.")] = False,
    axes: SweepOptions = AXES,
    out: Annotated[Path, typer.Option("-o", "--out", help="Design to write: .parquet or .csv.")] = Path(
        "design.parquet"
    ),
    force: ForceOpt = False,
    quiet: NoteQuietOpt = False,
) -> None:
    """Draw a design over the ranges given: a points file for qcar-fast evaluate.

    Each range option a:b is a design variable, sampled uniformly (a:b:log: log-uniformly);
    one value is a fixed column.  Axes not given are not columns (evaluate gives them their
    defaults).  The design and its seed are stored in the file's metadata; saltelli stores
    SALib's problem definition, which sensitivity --method sobol reads.

    Examples:

    
      qcar-fast sample --design sobol -n 1024 --k1 16000:24000 --b1 1000:1800 -o design.parquet
      qcar-fast sample --design lhs -n 500 --seed 3 --k1 1e4:1e5:log --mu 35:45 -o design.csv
      qcar-fast sample --design saltelli -n 4096 --k1 16000:24000 --b1 1000:1800 --mu 35:45 -o s.parquet
    """
    from qcar_fast import design as design_mod

    with user_errors():
        setting, ranges = _setting_inputs(axes, "time", PAPER_DT, PAPER_T_END, "rk4", "basic")
        drawn = design_mod.sample(_value(design), n, ranges, setting.fixed, seed, second_order)
        if _value(design) == "saltelli" and out.suffix.lower() == ".csv":
            drawn.notes.append("note: a CSV has no metadata: sensitivity --method sobol needs the Parquet design")
        for line in drawn.notes:
            typer.echo(line, err=True)
        design_mod.write_sample(drawn, out, force, command_line())
    note(f"{drawn.record['rows']:,} points of a {_value(design)} design over {', '.join(r.name for r in ranges)}")
    note(f"wrote {out}")


@axis_options(DESIGN_ROAD)
def optimize(
    ctx: typer.Context,
    objective: ObjectiveOpt = None,
    constraint: ConstraintOpt = None,
    domain: DomainOpt = Domain.time,  # type: ignore[attr-defined]
    cases_file: CasesOpt = None,
    evaluations: Annotated[int, typer.Option(min=1, help="Designs the search evaluates.")] = 20_000,
    seed: Annotated[int, typer.Option(help="Seed of the search (the same seed, the same designs).")] = 0,
    algorithm: Annotated[
        str, typer.Option(help="auto (de for one objective, nsga2 for several), de, ga or nsga2.")
    ] = "auto",
    pop_size: Annotated[int, typer.Option(min=4, help="Population size.")] = 100,
    axes: SweepOptions = AXES,
    t_end: TEndOpt = PAPER_T_END,
    dt: DtOpt = PAPER_DT,
    method: MethodNameOpt = "auto",
    metrics: MetricsOpt = "basic",
    out: Annotated[Path, typer.Option("-o", "--out", help="Parquet file of the designs found.")] = Path(
        "designs.parquet"
    ),
    force: ForceOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Optimise the design variables (the range options, a:b or a:b:log) for the objectives,
    subject to the constraints: the best feasible design for one objective (pymoo DE, then an
    SLSQP polish), the Pareto set for several (pymoo NSGA-II).  Each population is evaluated
    by the engine in one vectorised call per load case.  Progress on stderr: generation,
    evaluations, best objective or hypervolume, ETA.  The output has every design found with
    its variables, every metric, feasible; the metadata records the problem, algorithm,
    settings, seed and evaluation count.

    Examples:

    
      qcar-fast optimize --k1 1e4:4e4 --b1 500:4000 --objective body_acc_rms --constraint "susp_travel_peak <= 0.12"
      qcar-fast optimize --domain frequency --k1 1e4:4e4 --objective body_acc_wk_rms --objective tire_load_ratio_rms
      qcar-fast optimize --cases study.toml -o designs.parquet
    """
    from qcar_fast import optimize as optimize_mod
    from qcar_fast import store, tables

    with user_errors():
        store.check_writable(out, force)
        store.check_suffix(out, (".parquet",), "designs")
        problem, options = _problem(axes, cases_file, objective, constraint, _value(domain), dt, t_end, method, metrics)
        chosen = {"evaluations": evaluations, "seed": seed, "algorithm": algorithm, "pop_size": pop_size}
        for key, value in options.items():  # the study's [optimize] unless the option was given
            if getattr(ctx.get_parameter_source(key), "name", "DEFAULT") in ("DEFAULT", "DEFAULT_MAP"):
                chosen[key] = value
        emit = None if quiet else (lambda line: typer.echo(line, err=True))
        result = optimize_mod.run(problem, progress=emit, command=command_line(), **chosen)
        tables.write_table(result.table, out, force)
    _print_found(result, problem, out)


def _problem(
    axes: SweepOptions,
    cases_file: Path | None,
    objective: list[str] | None,
    constraint: list[str] | None,
    domain: str,
    dt: float,
    t_end: float,
    method: str,
    metrics: str,
) -> tuple[Any, dict[str, Any]]:
    """optimize's problem and the search settings its study gives: from --cases, or from the
    range options (the design variables) and the options' setting."""
    from qcar_fast import cases

    if cases_file is not None:
        given = list(axes.given())
        if given:
            raise ParameterError(
                f"with --cases the study gives the variables and values: drop --{given[0].replace('_', '-')}"
            )
        study = cases.load(cases_file)
        texts = tuple(objective) if objective else study.objectives  # options given replace the study's
        limits = tuple(constraint) if constraint else study.constraints
        return cases.Problem(study.variables, study.cases, texts, limits), dict(study.options)
    setting, ranges = _setting_inputs(axes, domain, dt, t_end, method, metrics)
    if not ranges:
        raise ParameterError("give at least one design variable as a range, e.g. --k1 10000:40000")
    case = cases.Case(None, setting)
    return cases.Problem(tuple(ranges), (case,), tuple(objective or ()), tuple(constraint or ())), {}


def _print_found(result: Any, problem: Any, out: Path) -> None:
    """optimize's summary: what was found, how many are feasible, the best design's values."""
    feasible = result.table.column("feasible").to_pylist()
    what = "best design" if len(problem.parsed) == 1 else f"{len(feasible)} designs on the front"
    typer.echo(f"{what} ({sum(feasible)} feasible) after {result.evaluations:,} evaluations in {result.wall_s:.1f} s "
               f"({result.algorithm})")  # fmt: skip
    if len(problem.parsed) == 1 and not any(feasible):
        typer.echo("  no design meets every constraint: the row written is the least infeasible one found")
    if len(problem.parsed) == 1:
        row = {name: result.table.column(name)[0].as_py() for name in (*problem.names, problem.parsed[0].column)}
        typer.echo("  " + ", ".join(f"{k} = {v:.6g}" for k, v in row.items()))
    typer.echo(f"wrote {out}")


SensitivityMethod = Enum("SensitivityMethod", {n: n for n in ("auto", "anova", "sobol")}, type=str)


def sensitivity_table(file: Path, metrics: list[str] | None, method: Any, second_order: bool, curves: bool) -> Any:
    """``sensitivity --method``: SALib's Sobol' indices (a table) for an evaluated Saltelli design,
    None for the exact ANOVA of a grid file (the command's own path).  ``auto`` picks by the file."""
    from qcar_fast import design, store

    name = _value(method)
    if name not in SensitivityMethod.__members__:
        raise ParameterError(f"--method {name!r}: choose one of {', '.join(SensitivityMethod.__members__)}")
    if name == "auto":
        run = store.read_run(file) if not file.is_dir() else {}
        name = "sobol" if isinstance(run.get("design"), dict) and run["design"].get("design") == "saltelli" else "anova"
    if name == "anova":
        if second_order:
            raise ParameterError("--second-order is for --method sobol (the ANOVA table has first-order and total)")
        return None
    if curves:
        raise ParameterError("--curves needs a grid file (--method anova)")
    return design.sobol_indices(file, metrics, second_order)


def plot_front(file: Path, x: str, y: str, out: Path | None, force: bool) -> bool:
    """``plot pareto`` on an optimize file: its designs, the non-dominated ones highlighted, on
    its first two objectives unless --x/--y name other columns; False for any other file."""
    import numpy as np
    import pyarrow.parquet as pq

    from qcar_fast import analysis, store

    if file.is_dir() or file.suffix.lower() != ".parquet" or not file.is_file():
        return False
    run = store.read_run(file)
    if run.get("kind") != "optimize":
        return False
    objectives = [o["column"] for o in run.get("problem", {}).get("objectives", [])]
    names = store.read_schema(file).names
    if x == analysis.PARETO_X and y == "tire_defl_rms" and len(objectives) >= 2:  # the defaults: the objectives
        x, y = objectives[0], objectives[1]
    for option, name in (("--x", x), ("--y", y)):
        if name not in names:
            metrics = [n for n in names if "." in n or n in objectives]
            raise ParameterError(f"{option} {name!r} is not a column of {file}; its metrics: {', '.join(metrics)}")
    path = out or Path(f"pareto_{x}_{y}.png".replace("/", "_"))
    check_figure(path, force)
    table = pq.read_table(file).select([x, y, "feasible"])  # not columns=: pyarrow reads a dot as a nested field
    fx, fy = (table.column(c).to_numpy().astype(float) for c in (x, y))
    front = analysis.pareto_mask(fx, fy) & table.column("feasible").to_numpy()
    plots = figures()
    title = f"{file.name}, {table.num_rows} designs of {run.get('optimize', {}).get('algorithm', 'optimize')}"
    bare = [name.split(".", 1)[-1] for name in (x, y)]  # CASE.metric: the metric's label and unit
    if bare != [x, y]:
        title += f"; x = {x}, y = {y}"
    fig = plots.pareto(fx, fy, front, None, bare[0], bare[1], title)
    finish_plot(fig, path, force)
    typer.echo(f"Pareto front: {int(np.sum(front))} of {table.num_rows} designs")
    return True
