"""The commands that compute: grid, simulate and frequency (the sweeps, with the shared axis
options of ``options.axis_options``), paper (the seed study) and bench (the benchmark).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from qcar_fast import engine
from qcar_fast import grid as grid_mod
from qcar_fast import metrics as metrics_mod
from qcar_fast.cli.common import (
    QuietOpt,
    check_figure,
    command_line,
    complete_metrics,
    figures,
    finish_plot,
    interrupted,
    note,
    progress_bar,
    user_errors,
)
from qcar_fast.cli.options import (
    AXES,
    CHUNK_ROWS,
    PARTITION_ROWS,
    ConfigOpt,
    ForceOpt,
    FromFileOpt,
    Method,
    Road,
    SummaryQuietOpt,
    SweepOptions,
    axis_options,
    sweep_inputs,
)
from qcar_fast.model import (
    PAPER_DT,
    PAPER_MIDDLE,
    PAPER_T_END,
    ROAD_AXES,
    VEHICLE_AXES,
    ParameterError,
    law_refusal,
)

if TYPE_CHECKING:  # the sweep layers load inside the commands (a light --help)
    from qcar_fast import study as study_mod
    from qcar_fast import sweep

STUDY_OPTIONS = ("n", "road", "tire", "damper", "road_class", "road_seed", "road_file", "damper_file", "out", "dt",
                 "t_end", "method", "metrics")  # fmt: skip


def _study(
    ctx: typer.Context, command: str, axes: dict[str, str | None], config: Path | None, from_file: Path | None
) -> study_mod.Study:
    """The run's study: the stored one (--from-file), the --config file, then the options the
    user gave (click's parameter source tells a given option from its default)."""
    from qcar_fast import study as study_mod

    options = {name: ctx.params[name] for name in STUDY_OPTIONS if name in ctx.params}
    given = {
        name: value
        for name, value in options.items()
        if getattr(ctx.get_parameter_source(name), "name", "DEFAULT") not in ("DEFAULT", "DEFAULT_MAP")
    }
    return study_mod.resolve(command, study_mod.from_options({**given, **axes}), config, from_file)


NOpt = Annotated[int, typer.Option("-n", "--n", min=1, help="Points per swept range (ends included).")]
MethodOpt = Annotated[
    Method,  # type: ignore[valid-type]
    typer.Option(
        case_sensitive=False, help="; ".join(f"{k}: {m.description}" for k, m in engine.METHODS.items()) + "."
    ),
]
MetricsOpt = Annotated[
    str,
    typer.Option(
        metavar="SET",
        autocompletion=complete_metrics,
        help="Metric columns: basic (the default set), iso2631 (basic plus the ISO 2631-1 weighted comfort "
        "metrics and RMS values, about 1.75x the run time) or a comma list of sets and names: "
        + ", ".join(metrics_mod.ISO2631)
        + ".",
    ),
]
GridOutOpt = Annotated[
    str | None,
    typer.Option(
        "-o",
        "--out",
        help="Parquet file to write [default: qcar_grid_n<N>.parquet], or a folder (DIR/, or an existing "
        "folder) for a partitioned dataset: one file per partition plus a manifest; or an fsspec URL "
        "(s3://bucket/sweep/, needs that store's package, e.g. s3fs) for a dataset written there.",
    ),
]
ProgressOpt = Annotated[bool | None, typer.Option(help="Progress bar on stderr [default: when stderr is a terminal].")]
ResumeOpt = Annotated[
    bool,
    typer.Option(help="Dataset: continue the one in --out DIR/ (the same grid), computing only what is missing."),
]
PartitionRowsOpt = Annotated[
    int, typer.Option(help=f"Dataset: grid rows per partition file, a multiple of {CHUNK_ROWS}.")
]
DaskOpt = Annotated[
    str | None,
    typer.Option(help="Dataset: compute partitions on Dask, local:N (N worker processes) or tcp://HOST:8786."),
]


@axis_options()
def grid(
    ctx: typer.Context,
    n: NOpt = 3,
    axes: SweepOptions = AXES,
    t_end: Annotated[float, typer.Option(help="Simulated time [s].")] = PAPER_T_END,
    dt: Annotated[float, typer.Option(help="Time step [s].")] = PAPER_DT,
    method: MethodOpt = Method.auto,  # type: ignore[attr-defined]
    metrics: MetricsOpt = "basic",
    out: GridOutOpt = None,
    force: ForceOpt = False,
    threads: Annotated[int | None, typer.Option(help="Worker threads [default: all cores].")] = None,
    progress: ProgressOpt = None,
    quiet: SummaryQuietOpt = False,
    resume: ResumeOpt = False,
    partition_rows: PartitionRowsOpt = PARTITION_ROWS,
    dask: DaskOpt = None,
    config: ConfigOpt = None,
    from_file: FromFileOpt = None,
) -> None:
    """Sweep a full-factorial grid and write one row of metrics per combination to Parquet.

    Each parameter option takes one value (255), a range swept with --n points, ends included
    (16000:24000), a range with its own count (16000:24000:5), log-spaced (1e4:1e6:5:log) or a
    list (16000,20000,24000).
    With no options this is the seed paper's 27-case study: k1, b1 and mu swept, 3 points each,
    a 0.1 m step, the linear (glued) tire.  --config study.toml gives the same settings in a
    file; --from-file OLD.parquet repeats the run stored in OLD's metadata; options given on
    the command line override both.

    Examples:

    
      qcar-fast grid --road bump --bump-height=-0.05 --speed 2:20:10 --tire contact
      qcar-fast grid --road iso8608 --road-class C --speed 10:30:5 --t-end 20 -o iso.parquet
      qcar-fast grid --config study.toml -n 100 -o study.parquet
    """
    from qcar_fast import dataset, remote, sweep

    with user_errors():
        study = _study(ctx, "grid", axes.texts, config, from_file)
        physics, texts = sweep_inputs(
            study.road, study.tire, study.axis_texts(), study.road_class, study.road_seed, study.road_file,
            damper=study.damper, damper_file=study.damper_file,
        )  # fmt: skip
        n, out = study.n, study.out
        spec = grid_mod.GridSpec.from_strings(texts, n, physics)
        solver = study.solver()
        record = study.record()
        path = Path(out) if out is not None else Path(f"qcar_grid_n{n}.parquet")
        show = not quiet and (True if progress is None else progress)
        if out is not None and dataset.is_dataset_target(out):
            target = out if remote.is_url(out) else path
            _grid_dataset(spec, target, solver, force, threads, resume, partition_rows, dask, show, record)
            return
        _refuse_dataset_options(path, resume=resume, dask=dask, partition_rows=partition_rows)
        with progress_bar(spec.size, show) as advance:
            summary = sweep.write_grid(
                spec, path, solver, force=force, threads=threads, command=command_line(), progress=advance,
                study=record, starting=_long_run_notice(spec, solver, threads),
            )  # fmt: skip
    _print_summary(summary)


def _refuse_dataset_options(path: Path, **given: object) -> None:
    """The options of a dataset (``grid --out DIR/``) refused for one file."""
    from qcar_fast import dataset

    for name, value in given.items():
        if value if name != "partition_rows" else value != dataset.PARTITION_ROWS:
            flag = "--" + name.replace("_", "-")
            raise ParameterError(f"{flag} needs a dataset: give --out a folder, e.g. --out {path.stem}/")


def _grid_dataset(
    spec: grid_mod.GridSpec,
    path: Path | str,
    solver: engine.SolverConfig,
    force: bool,
    threads: int | None,
    resume: bool,
    partition_rows: int,
    dask: str | None,
    show: bool,
    study: dict | None = None,
) -> None:
    """``grid --out DIR/``: a partitioned dataset, computed here or on Dask (dataset.py)."""
    from qcar_fast import dataset, remote, sweep

    if force:
        raise ParameterError("--force does not replace a dataset folder; use --resume, or another folder")
    if partition_rows % sweep.CHUNK_ROWS or partition_rows < 1:
        raise ParameterError(f"--partition-rows {partition_rows}: must be a positive multiple of {sweep.CHUNK_ROWS}")
    runner = None
    if dask is not None:
        from qcar_fast import dask_backend

        runner = dask_backend.DaskPartitions(dask)
    local = dask is None or dask.strip().startswith("local:")  # a remote cluster's speed is not known here
    interrupted["note"] = f"the finished partitions of {path} are kept: finish with --resume"
    if isinstance(path, str) and remote.Folder(path).in_memory:  # nothing outlives this process
        interrupted["note"] = dataset.resume_hint(remote.Folder(path))
    with progress_bar(spec.size, show) as advance:
        summary = dataset.write_dataset(
            spec, path, solver, resume=resume, threads=threads, partition_rows=partition_rows,
            command=command_line(), progress=advance, runner=runner, study=study,
            starting=_long_run_notice(spec, solver, threads) if local else None,
        )  # fmt: skip
    interrupted.pop("note", None)
    _print_summary(summary)
    typer.echo(
        f"{summary.partitions} partition{'s' if summary.partitions != 1 else ''}: "
        f"{summary.computed} computed now ({summary.backend}), "
        f"{summary.partitions - summary.computed} done before"
    )


def _long_run_notice(spec: grid_mod.GridSpec, solver: engine.SolverConfig, threads: int | None) -> sweep.ProgressFn:
    """The ``starting`` callback of a sweep: once every check has passed, one line on stderr if
    the rows to compute are estimated (``sweep.estimate_seconds``) to take longer than
    ``sweep.LONG_RUN_S``; printed with --quiet too: it is a warning, not progress."""
    from qcar_fast import sweep

    def notice(rows: int) -> None:
        if not sweep.may_take_longer(rows, solver, sweep.LONG_RUN_S, threads):
            return  # short at any machine's speed: not worth timing the kernel
        seconds = sweep.estimate_seconds(spec, solver, threads, rows)
        if seconds > sweep.LONG_RUN_S:
            method = engine.method(solver.method).resolve(spec.physics, solver.weighted).name  # auto's choice
            typer.echo(
                f"estimated time: about {sweep.duration_words(seconds)} for {rows:,} combinations x "
                f"{solver.n_steps:,} {method} steps on this machine; Ctrl-C stops it",
                err=True,
            )

    return notice


def _print_summary(s: sweep.GridSummary) -> None:
    computed = getattr(s, "computed_rows", None)
    if computed == 0:  # a resumed dataset with nothing left to compute: no rate to report
        typer.echo(f"{s.rows:,} combinations: every partition was done already, verified in {s.wall_s:.2f} s")
    else:
        rows = s.rows if computed is None else computed
        before = "" if computed is None or computed == s.rows else f" (of {s.rows:,}; the rest done before)"
        typer.echo(
            f"{rows:,} combinations{before} x {s.n_steps:,} {s.method} steps in {s.wall_s:.2f} s: "
            f"{s.rows_per_s:,.0f} combinations/s, {s.steps_per_s:.3g} combination-steps/s "
            f"({s.threads} threads; kernel compile/cache load {s.compile_s:.2f} s included)"
        )
    typer.echo(f"wrote {s.path} ({s.file_bytes / 1e6:.1f} MB)")
    share = f"{s.lifts_off:,} of {s.rows:,} combinations ({100 * s.lifts_off / max(s.rows, 1):.1f} %)"
    if s.lifts_off and s.tire == "linear":
        typer.echo(
            f"WARNING: {share} lift the wheel off the ground (column lifts_off: the tire force would be "
            "negative, airborne_time > 0). The linear tire stays glued to the road, so their metrics after "
            "lift-off are not physical: rerun with --tire contact, whose wheel leaves the ground."
        )
    elif s.lifts_off:
        typer.echo(f"{share} leave the ground for a while (columns lifts_off, airborne_time; --tire contact)")
    else:
        typer.echo("no combination lifts the wheel off the ground (the tire force stays positive throughout)")


@axis_options(middle=True)
def simulate(
    n: Annotated[int, typer.Option("-n", "--n", min=1, help="Points per swept range.")] = 3,
    axes: SweepOptions = AXES,
    t_end: Annotated[float, typer.Option(help="Simulated time [s].")] = 2.0,
    dt: Annotated[float, typer.Option(help="RK4 step [s].")] = PAPER_DT,
    out: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--out",
            help="Time histories to .parquet (with the metadata of grid files: query and describe read it) or "
            ".csv (units in the header), by extension.",
        ),
    ] = None,
    plot: Annotated[Path | None, typer.Option(help="Figure of the histories (.png, .svg, .pdf).")] = None,
    force: Annotated[bool, typer.Option("-f", "--force", help="Overwrite --out and --plot if they exist.")] = False,
    quiet: QuietOpt = False,
) -> None:
    """Full time histories of one or a few combinations, overlaid (the paper's Figures 6-11).

    Parameters, roads and laws take the same forms as in grid (a value, a:b with --n points,
    a:b:n, a:b:n:log or a list); unlike grid, each vehicle parameter defaults to one value, the
    paper's middle case.  With neither --out nor --plot,
    writes simulate.png.

    Examples:

    
      qcar-fast simulate --k1 16000,20000,24000 --out histories.csv --plot histories.png
      qcar-fast simulate --road bump --bump-height=-0.05 --speed 8 --tire contact
      qcar-fast simulate -o h.parquet && qcar-fast query h.parquet --where "t < 0.01"
    """
    from qcar_fast import analysis, store
    from qcar_fast import simulate as sim

    with user_errors():
        physics, texts = axes.inputs()
        road, tire = physics.road, physics.tire
        # the paper's middle case; b1 only for the b1-and-r damper that has it
        middle = {p: repr(PAPER_MIDDLE[p]) for p in VEHICLE_AXES if not law_refusal(p, physics.damper_kind)}
        texts = {p: v if v is not None or p not in middle else middle[p] for p, v in texts.items()}
        spec = grid_mod.GridSpec.from_strings(texts, n, physics)
        if out is None and plot is None:
            plot = Path("simulate.png")
        if out is not None:
            store.check_suffix(out, sim.HISTORY_SUFFIXES, "histories")
            store.check_writable(out, force)
        if plot is not None:
            check_figure(plot, force)
        solver = engine.SolverConfig(dt=dt, t_end=t_end)
        t, runs = sim.simulate(spec, solver)
        if out is not None:
            sim.write_histories(sim.histories_table(t, runs, spec, solver, command_line()), out, force)
            note(f"wrote {out} ({len(runs)} runs x {len(t)} samples)")
        if plot is not None:
            swept = spec.swept
            labels = [", ".join(f"{p} = {r[p]:g} {analysis.unit(p)}" for p in swept) or "run" for r in runs]
            fixed = [a for a in spec.axes if not a.swept and (a.name in VEHICLE_AXES or a.name in ROAD_AXES[road])]
            words = figures().conditions_text({a.name: float(a.values[0]) for a in fixed})  # not the paper's ms, k2, b2
            title = f"{road.capitalize()} road, {tire} tire" + (f" ({words})" if words else "")
            fig = figures().histories(t, runs, labels, title, tire=tire)
            finish_plot(fig, plot, force)


def paper(
    out: Annotated[Path, typer.Option("-o", "--out", help="Folder for the report, figures and tables.")] = Path(
        "paper_out"
    ),
    force: Annotated[bool, typer.Option("-f", "--force", help="Replace the folder if it exists.")] = False,
    quiet: QuietOpt = False,
) -> None:
    """Reproduce the seed study in one command: the 27-case grid, time-history figures for the
    three values of each parameter, the metrics table, sensitivity indices and a Markdown report.

    Examples:

    
      qcar-fast paper --out paper_out
      qcar-fast paper --out paper_out --force
    """
    from qcar_fast.paper import make_paper

    with user_errors():
        files = make_paper(out, force)
    for f in files:
        note(f"wrote {f}")


def bench(
    quick: Annotated[
        bool, typer.Option(help="Half a minute (idle) to a minute: fewer combinations, two rounds, 3 processes.")
    ] = False,
    out: Annotated[
        Path | None, typer.Option("-o", "--out", help="Write the records as JSON here (.json) as well as the table.")
    ] = None,
    force: ForceOpt = False,
    check: Annotated[
        bool,
        typer.Option(help="Exit 1 if engine-rk4 is below 5x numba-naive (median over the run's processes; CI)."),
    ] = False,
    quiet: QuietOpt = False,
) -> None:
    """Benchmark the engine beside scipy, numpy and a naive numba kernel on this machine.

    Same problem for every method (the paper's model, step input, 5 s at dt = 1 ms, all the
    engine's metrics), in one process, round-robin: rates, ratio to the engine, max relative
    error against the exact solution, first-call (compile) time, peak memory, and the
    machine's FLOP bound.  Slow peers run on few combinations and compare as rates.  Then the
    spread check: engine-rk4 and numba-naive again in several fresh processes (3 with
    --quick, 5 without), the engine's rate as min / median / max.

    Examples:

    
      qcar-fast bench --quick
      qcar-fast bench --quick -o bench.json --check
    """
    from qcar_fast import bench as bench_mod
    from qcar_fast import store

    with user_errors():
        json_path = out
        if out is not None:
            store.check_suffix(out, (".json",), "bench records")
        if json_path is not None:
            store.check_writable(json_path, force)
        result = bench_mod.run_suite(quick, progress=lambda what: note(f"  {what}", err=True))
        if json_path is not None:
            with store.atomic_path(json_path, force) as tmp:
                tmp.write_text(json.dumps(bench_mod.to_records(result), indent=1) + "\n")
    typer.echo(bench_mod.format_table(result))
    if json_path is not None:
        note(f"wrote {json_path}")
    failure = bench_mod.ratio_failure(result)
    if check and failure:
        typer.echo(f"FAIL: {failure}", err=True)
        raise typer.Exit(1)


# frequency's --road: the iso8608 road by default, the one with stationary RMS columns
FREQUENCY_ROAD = (
    Annotated[
        Road,  # type: ignore[valid-type]
        typer.Option(
            case_sensitive=False,
            help="Road: iso8608 (default) adds the stationary RMS columns; any other, modes and peaks only.",
        ),
    ],
    Road.iso8608,  # type: ignore[attr-defined]
)


@axis_options(FREQUENCY_ROAD, extras=("road_class", "road_file"))
def frequency(
    ctx: typer.Context,
    n: NOpt = 3,
    axes: SweepOptions = AXES,
    out: Annotated[
        Path | None, typer.Option("-o", "--out", help="Parquet file to write [default: qcar_frequency_n<N>.parquet].")
    ] = None,
    force: ForceOpt = False,
    progress: ProgressOpt = None,
    quiet: SummaryQuietOpt = False,
    config: ConfigOpt = None,
    from_file: FromFileOpt = None,
) -> None:
    """The grid sweep in the frequency domain, in closed form (linear model only).

    Per combination: body and wheel-hop modes (frequency, damping ratio), the peaks of the
    body-acceleration and tire-load transmissibilities and their frequencies, and on an ISO
    8608 road (--road-class or --gd0, --speed) the exact stationary RMS of body acceleration,
    ISO 2631-1 Wk-weighted body acceleration, suspension travel, tire deflection and tire load,
    and the Gaussian lift-off fraction.  Axis options as in grid.  Nonlinear laws (--tire
    contact, --rebound-ratio other than 1, a bump stop) are refused.  --config and --from-file
    as in grid (a frequency study has no [solver] table and no road_seed).  Axis options take
    one value, a:b (--n points), a:b:n, a:b:n:log (log-spaced) or a list.

    Examples:

    
      qcar-fast frequency -n 100 --road-class C --speed 20
      qcar-fast frequency --k1 1e4:1e5:50:log --b1 500:3000 -n 50 -q -o freq.parquet
      qcar-fast frequency --config study.toml -o study_frequency.parquet
    """
    from qcar_fast import frequency as freq_mod

    with user_errors():
        study = _study(ctx, "frequency", axes.texts, config, from_file)
        physics, texts = sweep_inputs(
            study.road, study.tire, study.axis_texts(), study.road_class, None, study.road_file,
            damper=study.damper, damper_file=study.damper_file,
        )  # fmt: skip
        n = study.n
        spec = grid_mod.GridSpec.from_strings(texts, n, physics)
        freq_mod.check(spec)
        path = Path(study.out) if study.out is not None else Path(f"qcar_frequency_n{n}.parquet")
        show = not quiet and (sys.stderr.isatty() if progress is None else progress)
        with progress_bar(spec.size, show, "frequency") as advance:
            summary = freq_mod.write_frequency(
                spec, path, force=force, command=command_line(), progress=advance, study=study.record()
            )
    typer.echo(
        f"{summary.rows:,} combinations in {summary.wall_s:.2f} s: {summary.rows_per_s:,.0f} combinations/s "
        "(frequency domain, closed form, linear model)"
    )
    typer.echo(f"wrote {summary.path} ({summary.file_bytes / 1e6:.1f} MB)")
    if not summary.random_road:
        typer.echo("modes and transmissibility peaks only: the RMS columns need --road iso8608")
