"""What every command of the ``qcar-fast`` command line shares: the one error line and exit code
2, notes that -q silences, the checks of the command line before a command parses it, shell
completion of names, the progress bar, and the steps of a command that draws a figure.
"""

from __future__ import annotations

import io
import math
import os
import re
import shlex
import sys
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from qcar_fast import escape
from qcar_fast import grid as grid_mod
from qcar_fast import metrics as metrics_mod
from qcar_fast.formats import Format
from qcar_fast.model import PARAMETERS, ParameterError

if TYPE_CHECKING:  # the file layers load inside the commands that read or write (a light --help)
    import pyarrow as pa

    from qcar_fast import sweep

EXIT_BAD_INPUT = 2  # click's code for usage errors; ours for every refused input
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it
INTERRUPTED_NOTE = "no output file was written or changed"  # the end of an interrupted command's line
interrupted: dict[str, str] = {}  # "note": what to say instead (a dataset keeps its finished partitions)


quiet_state: list[bool] = [False]  # this command's -q/--quiet (QuietOpt's callback sets it as the line is parsed)


def set_quiet(value: bool) -> bool:
    quiet_state[0] = bool(value)
    return value


QuietOpt = Annotated[
    bool,
    typer.Option(
        "-q",
        "--quiet",
        callback=set_quiet,
        help="No notes or progress (wrote ..., row counts, snapped levels); what the command prints as its result, "
        "warnings and errors stay.",
    ),
]


def note(message: str, err: bool = False) -> None:
    """A line that says what happened (wrote FILE, N rows, a level snapped): left out with -q."""
    if not quiet_state[0]:
        typer.echo(message, err=err)


def error(message: str) -> None:
    """The one error line; what it quotes from a file or a typed argument is shown with its
    control characters escaped (``escape.one_line``)."""
    typer.echo(f"Error: {escape.one_line(message)}", err=True)


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn a refused input into one line on stderr and exit code 2."""
    try:
        yield
    except ParameterError as err:
        error(str(err))
        raise typer.Exit(EXIT_BAD_INPUT) from None


def command_line() -> str:
    return shlex.join(["qcar-fast", *sys.argv[1:]])


UNIT_WORDS = {"s": "seconds", "Hz": "hertz"}  # how a number option's unit is named in its refusal
PLAIN_INT = re.compile(r"[+-]?[0-9]+")


def check_command_line(group: object, args: list[str]) -> None:
    """Refuse, before the command parses its options, what click would take silently or word
    badly: a value option given twice (click keeps the last: ``--k1 16000:24000 --k1 20000``),
    and a number option's value that is not a plain number (``--dt 1ms``: the refusal names the
    unit, from the option's help ``[s]``).  Each: one line, exit 2."""
    command, rest = group, list(args)
    while hasattr(command, "commands") and rest and not rest[0].startswith("-"):
        command = command.commands.get(rest.pop(0))  # type: ignore[attr-defined]
    if command is None or hasattr(command, "commands"):
        return  # an unknown command or a group's own options: click's message
    options = {o: p for p in getattr(command, "params", []) if p.param_type_name == "option"
               for o in (*p.opts, *p.secondary_opts)}  # fmt: skip
    seen: dict[str, str] = {}
    tokens = iter(rest)
    for token in tokens:
        if token == "--":
            break
        name, eq, value = token.partition("=") if token.startswith("--") else (token, "", "")
        if not token.startswith("--") and len(token) > 2 and token[:2] in options:  # -n3: a short option's value
            name, eq, value = token[:2], "=", token[2:]
        param = options.get(name)
        if param is None or param.is_flag or param.count:
            continue
        if not eq:
            value = next(tokens, None)
            if value is None:
                return  # click says the value is missing
        if param.name in seen and not param.multiple:
            refuse_at_parse(
                f"{name} given twice ({seen[param.name]!r}, then {value!r}): give it once; an option keeps one value"
            )
        seen[param.name] = value
        kind = param.type_descriptor.annotation
        if kind is float and not grid_mod.NUMBER.fullmatch(value.strip()):
            unit = re.search(r"\[([^\]]+)\]\.?$", param.help or "")
            words = f"in {UNIT_WORDS.get(unit.group(1), unit.group(1))} " if unit else ""
            example = f" (e.g. {name} {param.default:g})" if isinstance(param.default, float) else ""
            refuse_at_parse(f"{name} {value!r} is not a number: give it {words}as a plain number{example}")
        if kind is int and not PLAIN_INT.fullmatch(value.strip()):
            refuse_at_parse(f"{name} {value!r} is not a whole number: write it with the digits 0-9, e.g. {name} 3")


def refuse_at_parse(message: str) -> None:
    """A value refused while the command line is parsed: one line on stderr, exit 2, the same
    as a ParameterError later (click's own usage text would add a Usage line and a hint)."""
    error(message)
    raise typer.Exit(EXIT_BAD_INPUT)


def split_list(text: str | None) -> list[str] | None:
    return [c.strip() for c in text.split(",") if c.strip()] if text else None


def parse_at(text: str | None) -> dict[str, float]:
    """``--at mu=40,k1=2e4`` as numbers: plain decimal numbers only (no digit-group
    underscores), finite."""
    out: dict[str, float] = {}
    for item in split_list(text) or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not grid_mod.NUMBER.fullmatch(value.strip()):
            raise ParameterError(f"--at {item!r}: write name=value with a plain number, e.g. mu=40")
        number = float(value)
        if not math.isfinite(number):
            raise ParameterError(f"--at {item!r}: not a finite number")
        out[name.strip()] = number
    return out


def figures():  # matplotlib is imported only by the commands that draw
    from qcar_fast import plots as plots_mod

    return plots_mod


def check_figure(out: Path, force: bool) -> None:
    """Refuse a figure name before any work: wrong extension, existing file, missing folder."""
    from qcar_fast import store

    store.check_suffix(out, store.FIGURE_SUFFIXES, "figures")
    store.check_writable(out, force)


def finish_plot(fig: object, out: Path, force: bool) -> None:
    figures().save(fig, out, force)
    note(f"wrote {out}")


# --- names that list themselves: shell completion of metric, parameter and column options --------
# Each is a typer autocompletion callback (ctx, incomplete; typer wraps it as click's shell_complete,
# whose own spelling typer deprecates): the names of the FILE already
# on the command line where there is one (ctx.params["file"]), else every name qcar-fast knows.
# A wrong name is refused by the library with one line that lists the valid ones (exit 2).
KNOWN_METRICS = tuple(dict.fromkeys([*metrics_mod.METRICS, *metrics_mod.FREQUENCY_METRICS]))


COMPLETION_WORDS = ("COMP_WORDS", "_TYPER_COMPLETE_ARGS")  # the command line as bash / zsh, fish give it


def _completion_files(ctx: typer.Context) -> list[Path]:
    """Candidates for the FILE argument given so far: ``ctx.params["file"]``, else the existing
    paths among the shell's words (while an option's value is being completed, click's
    resilient parse stops at that option, before it assigns the positional arguments)."""
    if ctx.params.get("file") is not None:
        return [Path(ctx.params["file"])]
    for var in COMPLETION_WORDS:
        if var in os.environ:
            try:
                words = shlex.split(os.environ[var])
            except ValueError:  # an open quote in the word being completed
                words = os.environ[var].split()
            return [Path(w) for w in words[1:] if not w.startswith("-") and Path(w).exists()]
    return []


def _file_names(ctx: typer.Context, pick: str) -> tuple[str, ...] | None:
    """``pick`` ("columns", "metrics" or "swept") of the file on the command line; None without
    one, or if it cannot be read (completion must never fail)."""
    from qcar_fast import analysis, store

    for file in _completion_files(ctx):
        try:
            if pick == "metrics":
                return analysis.file_metrics(file)
            if pick == "swept":
                run = store.read_run(file)
                return tuple(n for n in store.axis_order(run) if len(run["axes"][n]) > 1)
            return tuple(store.read_schema(file).names)
        except (ParameterError, OSError, ValueError, KeyError, TypeError):
            continue
    return None


def _matching(names: Iterable[str], incomplete: str, comma_list: bool = False) -> list[str]:
    """The ``names`` that start with ``incomplete``; for a comma list, the last item completed
    and the items before it kept (``body_acc_rms,ti`` -> ``body_acc_rms,tire_defl_rms``, ...)."""
    head, sep, last = incomplete.rpartition(",") if comma_list else ("", "", incomplete)
    done = set(head.split(",")) if sep else set()
    prefix = head + sep
    return [prefix + n for n in names if n.startswith(last) and n not in done]


def complete_metric(ctx: typer.Context, incomplete: str) -> list[str]:
    """A metric: the file's continuous metrics, or every metric and frequency column."""
    return _matching(_file_names(ctx, "metrics") or KNOWN_METRICS, incomplete)


def complete_metrics(ctx: typer.Context, incomplete: str) -> list[str]:
    """A comma list of metrics (``--metrics``); grid's also takes the sets basic and iso2631."""
    if "file" not in ctx.params:  # grid --metrics SET: a set's name, or the optional metrics
        return _matching(("basic", "iso2631", *metrics_mod.ISO2631), incomplete, comma_list=True)
    return _matching(_file_names(ctx, "metrics") or KNOWN_METRICS, incomplete, comma_list=True)


def complete_column(ctx: typer.Context, incomplete: str) -> list[str]:
    """A column of the file (``--sort``, ``--best``), or every metric without one."""
    return _matching(_file_names(ctx, "columns") or (*PARAMETERS, *KNOWN_METRICS), incomplete)


def complete_columns(ctx: typer.Context, incomplete: str) -> list[str]:
    """A comma list of the file's columns (``--columns``)."""
    return _matching(_file_names(ctx, "columns") or (*PARAMETERS, *KNOWN_METRICS), incomplete, comma_list=True)


def complete_parameter(ctx: typer.Context, incomplete: str) -> list[str]:
    """A swept parameter of the file (plot surface --x, --y), or every parameter without one."""
    return _matching(_file_names(ctx, "swept") or tuple(PARAMETERS), incomplete)


PROGRESS_LINES = 10  # without a terminal: a plain line at every 10 % of the combinations


@contextmanager
def progress_bar(total: int, show: bool, command: str = "grid") -> Iterator[sweep.ProgressFn | None]:
    """Progress on stderr: a bar with %, combinations/s, elapsed time and ETA on a terminal, a
    plain line every 10 % otherwise (logs, CI) starting with the ``command``'s name, nothing if
    not ``show``."""
    if not show:
        yield None
        return
    if not sys.stderr.isatty():
        yield progress_lines(total, command)
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("combinations"),
        BarColumn(),
        TaskProgressColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task(command, total=total, rate="")
        t0 = time.perf_counter()

        def advance(done: int) -> None:
            elapsed = time.perf_counter() - t0
            bar.update(task, completed=done, rate=f"{done / elapsed:,.0f}/s" if elapsed > 0 else "")

        yield advance


def progress_lines(total: int, command: str = "grid") -> sweep.ProgressFn:
    t0 = time.perf_counter()
    shown = [0]

    def advance(done: int) -> None:
        step = done * PROGRESS_LINES // max(total, 1)
        if step <= shown[0] and done < total:
            return
        shown[0] = step
        elapsed = time.perf_counter() - t0
        rate = done / elapsed if elapsed > 0 else math.inf
        eta = (total - done) / rate if rate > 0 else math.inf
        typer.echo(
            f"{command}: {100 * done / max(total, 1):3.0f} % ({done:,} of {total:,} combinations), {elapsed:.1f} s "
            f"elapsed, ETA {eta:.1f} s, {rate:,.0f} combinations/s",
            err=True,
        )

    return advance


def _echo(text: str) -> None:
    typer.echo(text, nl=False)


def emit(
    batches: Iterable[pa.RecordBatch],
    names: list[str],
    fmt: Format,
    table_rows: int | None = None,
    units: dict[str, str] | None = None,
    plain_header: bool = False,
) -> None:
    """Print rows as ``tables.emit`` writes them (their count as a note after a table); a
    reader that goes away (``| head``) ends the output quietly, as Unix tools do."""
    from qcar_fast import tables

    try:
        total = tables.emit(batches, names, fmt, table_rows, units, plain_header, write=_echo)
    except BrokenPipeError:
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, io.UnsupportedOperation):
            pass
        return
    if fmt is Format.table:
        note(f"({total} rows)", err=True)
