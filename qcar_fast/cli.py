"""The ``qcar-fast`` command line: parse, call the library, print.

Every command is a thin layer over a library function.  Bad input ends in one line on stderr
and exit code 2; no command prints a traceback for a mistake a user can make.
"""

from __future__ import annotations

import shlex
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from qcar_fast import grid as grid_mod
from qcar_fast._version import __version__
from qcar_fast.model import PAPER_DT, PAPER_T_END, ParameterError

try:  # typer >= 0.2x carries its own copy of click
    from typer import TyperException as UsageErrorBase
except ImportError:  # pragma: no cover - older typer on top of click
    from click import ClickException as UsageErrorBase

EXIT_BAD_INPUT = 2  # click's code for usage errors; ours for every refused input
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it

app = typer.Typer(
    name="qcar-fast",
    help="Dense parameter sweeps of the 2-DOF quarter-car passive suspension (step input).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain help: units like [kg] must not be read as rich markup
)


def _error(message: str) -> None:
    typer.echo(f"Error: {message}", err=True)


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn a refused input into one line on stderr and exit code 2."""
    try:
        yield
    except ParameterError as err:
        _error(str(err))
        raise typer.Exit(EXIT_BAD_INPUT) from None


def _command_line() -> str:
    return shlex.join(["qcar-fast", *sys.argv[1:]])


def _version(value: bool) -> None:
    if value:
        typer.echo(f"qcar-fast {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = False,
) -> None:
    """Dense parameter sweeps of the 2-DOF quarter-car passive suspension (step input)."""


@app.command()
def grid(
    n: Annotated[int, typer.Option(min=1, help="Points per swept range (linspace, ends included).")] = 3,
    ms: Annotated[str | None, typer.Option(help="Sprung mass [kg]. Default 255.")] = None,
    mu: Annotated[str | None, typer.Option(help="Unsprung mass [kg]. Default 35:45.")] = None,
    k1: Annotated[str | None, typer.Option(help="Suspension stiffness [N/m]. Default 16000:24000.")] = None,
    k2: Annotated[str | None, typer.Option(help="Tire stiffness [N/m]. Default 170000.")] = None,
    b1: Annotated[str | None, typer.Option(help="Suspension damping [N*s/m]. Default 1000:1800.")] = None,
    b2: Annotated[str | None, typer.Option(help="Tire damping [N*s/m]. Default 0.")] = None,
    step_height: Annotated[str | None, typer.Option(help="Road step height [m]. Default 0.1.")] = None,
    t_end: Annotated[float, typer.Option(help="Simulated time [s].")] = PAPER_T_END,
    dt: Annotated[float, typer.Option(help="RK4 step [s].")] = PAPER_DT,
    out: Annotated[
        Path | None, typer.Option(help="Parquet file to write [default: qcar_grid_n<N>.parquet].")
    ] = None,
    force: Annotated[bool, typer.Option(help="Overwrite --out if it exists.")] = False,
    threads: Annotated[int | None, typer.Option(help="Worker threads [default: all cores].")] = None,
    progress: Annotated[
        bool | None, typer.Option(help="Progress bar on stderr [default: when stderr is a terminal].")
    ] = None,
) -> None:
    """Sweep a full-factorial grid and write one row of metrics per combination to Parquet.

    Each parameter option takes one value (255), a range swept with --n points, ends included
    (16000:24000), a range with its own count (16000:24000:5) or a list (16000,20000,24000).
    With no options this is the seed paper's 27-case study: k1, b1 and mu swept, 3 points each.
    """
    with user_errors():
        spec = grid_mod.GridSpec.from_strings(
            {"ms": ms, "mu": mu, "k1": k1, "k2": k2, "b1": b1, "b2": b2, "step_height": step_height},
            n,
        )
        solver = grid_mod.SolverConfig(dt=dt, t_end=t_end)
        path = out if out is not None else Path(f"qcar_grid_n{n}.parquet")
        show = sys.stderr.isatty() if progress is None else progress
        with _progress_bar(spec.size, show) as advance:
            summary = grid_mod.write_grid(
                spec, path, solver, force=force, threads=threads, command=_command_line(), progress=advance
            )
    _print_summary(summary)


@contextmanager
def _progress_bar(total: int, show: bool) -> Iterator[grid_mod.ProgressFn | None]:
    if not show:
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(
        TextColumn("combinations"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task("grid", total=total)
        yield lambda done: bar.update(task, completed=done)


def _print_summary(s: grid_mod.GridSummary) -> None:
    typer.echo(
        f"{s.rows:,} combinations x {s.n_steps:,} RK4 steps in {s.wall_s:.2f} s: "
        f"{s.rows_per_s:,.0f} combinations/s, {s.steps_per_s:.3g} combination-steps/s "
        f"({s.threads} threads; kernel compile/cache load {s.compile_s:.2f} s included)"
    )
    typer.echo(f"wrote {s.path} ({s.file_bytes / 1e6:.1f} MB)")
    if s.lifts_off:
        typer.echo(
            f"WARNING: {s.lifts_off:,} of {s.rows:,} combinations ({100 * s.lifts_off / s.rows:.1f} %) "
            "lift the wheel off the ground (column lifts_off: tire_load_ratio_peak >= 1). The linear "
            "model keeps the tire glued to the road, so their metrics after lift-off are not physical."
        )
    else:
        typer.echo("no combination lifts the wheel off the ground (tire_load_ratio_peak < 1 throughout)")


def main(argv: Sequence[str] | None = None) -> int:
    """Console-script entry point: click's usage errors shortened to one line as well."""
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        code = app(args=args or ["--help"], prog_name="qcar-fast", standalone_mode=False)
    except UsageErrorBase as err:
        _error(err.format_message())
        return err.exit_code
    except (typer.Abort, KeyboardInterrupt):
        _error("interrupted; no output file was written or changed")
        return EXIT_INTERRUPTED
    except OSError as err:
        _error(f"{err.strerror or err}: {err.filename or ''}".rstrip(": "))
        return 1
    return code if isinstance(code, int) else 0


def run() -> None:
    """The ``qcar-fast`` console script."""
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    run()
