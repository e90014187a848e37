"""The ``qcar-fast`` command line: parse, call the library, print.

Every command is a thin layer over a library function.  Bad input ends in one line on stderr
and exit code 2; no command prints a traceback for a mistake a user can make.  The commands
live by family: ``sweep`` (grid, simulate, frequency, paper, bench), ``read`` (query,
sensitivity, describe, report, explore), ``plot`` (the figures), ``design`` (sample, evaluate,
optimize); ``common`` and ``options`` hold what they share.  This module makes the app and
``main``.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Sequence
from typing import Annotated

import typer
from typer.core import TyperGroup

from qcar_fast import _entry
from qcar_fast._version import __version__
from qcar_fast.cli import design, plot, read, sweep
from qcar_fast.cli.common import EXIT_INTERRUPTED, INTERRUPTED_NOTE, check_command_line, error, interrupted, quiet_state

try:  # typer >= 0.2x carries its own copy of click
    from typer import TyperException as UsageErrorBase
except ImportError:  # pragma: no cover - older typer on top of click
    from click import ClickException as UsageErrorBase

# The one rule for outputs, said in `qcar-fast --help` and the README's "Command line" section.
OUT_RULE = (
    "Outputs: -o/--out FILE is the one thing a command makes (grid's table, query's rows, sensitivity's table, "
    "a plot's figure, simulate's histories, paper's folder, bench's records, explore's page) and its extension "
    "picks the format (.parquet, .csv, .json; .png, .svg, .pdf; a folder for grid's dataset and paper). query "
    "and sensitivity print their table unless -o writes it instead; bench prints its summary either way. A "
    "second product has a name "
    "of its own: simulate --plot FIGURE, plot --data FILE. -f/--force overwrites what -o names; --format "
    "(table, csv, json) is what is printed when there is no -o. CSV headers carry units, body_acc_rms [m/s^2] "
    "(dimensionless columns bare); booleans are true/false."
)


class _CheckedGroup(TyperGroup):
    """The top-level group: once it has split off the command's words, ``check_command_line``
    looks at them before the command parses them (click itself keeps a repeated option's last
    value and words a bad number without its unit)."""

    def parse_args(self, ctx: typer.Context, args: list[str]) -> list[str]:  # type: ignore[override]
        rest = super().parse_args(ctx, args)
        if not ctx.resilient_parsing:  # not while the shell completes a word
            check_command_line(self, [*ctx._protected_args, *ctx.args])
        return rest

    def format_commands(self, ctx: typer.Context, formatter: object) -> None:  # type: ignore[override]
        """The commands in ``COMMAND_GROUPS``' sections, each with the first sentence of its help
        in full (click cuts it at 45 characters); a command in no group is listed under Other."""
        names = [n for n in self.list_commands(ctx) if not getattr(self.get_command(ctx, n), "hidden", False)]
        grouped = {title: [n for n in members if n in names] for title, members in COMMAND_GROUPS.items()}
        grouped["Other"] = [n for n in names if not any(n in members for members in COMMAND_GROUPS.values())]
        for title, members in grouped.items():
            rows = []
            for name in members:
                command = self.get_command(ctx, name)
                subcommands = getattr(command, "commands", {})  # plot: one row per figure
                rows += [(f"{name} {n}", _first_sentence(c)) for n, c in subcommands.items()] or [
                    (name, _first_sentence(command))
                ]
            if rows:
                with formatter.section(title):  # type: ignore[attr-defined]
                    formatter.write_dl(rows)  # type: ignore[attr-defined]


# The top-level help's sections: what each command is for (a new command appears under Other).
COMMAND_GROUPS = {
    "Sweep": ("grid", "frequency", "simulate", "sample", "evaluate", "optimize"),
    "Analyse": ("query", "describe", "sensitivity", "report", "explore"),
    "Figures": ("plot",),
    "Reproduce": ("paper", "bench"),
}


def _first_sentence(command: object) -> str:
    """The first sentence of a command's help, on one line."""
    text = " ".join(((getattr(command, "help", None) or "").strip().split("\n\n") or [""])[0].split())
    head, dot, _ = text.partition(". ")
    sentence = head + "." if dot else text
    if len(sentence) > SUMMARY_CHARS and ": " in sentence:  # "A Markdown report of ...: what ..., ..."
        sentence = sentence.partition(": ")[0] + "."
    return sentence


SUMMARY_CHARS = 90  # a command's line in the top-level help: longer first sentences end at their colon


APP_HELP = "Dense parameter sweeps of the 2-DOF quarter-car suspension: roads, tire and damper laws, metrics."
app = typer.Typer(
    name="qcar-fast",
    cls=_CheckedGroup,
    help=APP_HELP + "\n\n" + OUT_RULE,
    no_args_is_help=True,
    add_completion=True,  # --install-completion / --show-completion for bash, zsh, fish
    context_settings={"help_option_names": ["-h", "--help"]},
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain help: units like [kg] must not be read as rich markup
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"qcar-fast {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("-V", "--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = False,
) -> None:
    """Dense parameter sweeps of the 2-DOF quarter-car suspension: roads, tire and damper laws, metrics."""
    quiet_state[0] = False  # a command's own -q sets it again


for command in (sweep.grid, sweep.simulate, sweep.frequency, sweep.paper, sweep.bench):
    app.command()(command)
for command in (read.query, read.sensitivity, read.describe, read.explore, read.report):
    app.command()(command)
for command in (design.evaluate, design.sample, design.optimize):
    app.command()(command)
app.add_typer(plot.plot_app, name="plot")


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command: click's usage errors shortened to one line as well; Ctrl-C, SIGTERM and
    SIGHUP end it with one line and exit code 128 + the signal (``_entry``), after every
    temporary file has been removed."""
    args = list(sys.argv[1:] if argv is None else argv)
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = {sig: signal.getsignal(sig) for sig in _entry.HANDLED} if in_main_thread else {}
    _entry.received.clear()
    interrupted.clear()
    if in_main_thread:
        _entry.install()
    try:
        code = app(args=args or ["--help"], prog_name="qcar-fast", standalone_mode=False)
    except UsageErrorBase as err:
        error(err.format_message())
        return err.exit_code
    except (typer.Abort, KeyboardInterrupt):
        error(f"{_entry.describe()}; {interrupted.pop('note', INTERRUPTED_NOTE)}")
        return _entry.exit_code()
    except OSError as err:
        error(f"{err.strerror or err}: {err.filename or ''}".rstrip(": "))
        return 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if code == EXIT_INTERRUPTED:  # typer turns Ctrl-C into this exit code itself
        error(f"{_entry.describe()}; {interrupted.pop('note', INTERRUPTED_NOTE)}")
        return _entry.exit_code()
    return code if isinstance(code, int) else 0


__all__ = ["app", "main"]
