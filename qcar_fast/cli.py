"""The ``qcar-fast`` command line: parse, call the library, print.

Every command is a thin layer over a library function.  Bad input ends in one line on stderr
and exit code 2; no command prints a traceback for a mistake a user can make.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import re
import shlex
import signal
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager, redirect_stdout
from enum import Enum
from pathlib import Path
from typing import Annotated

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import typer
from typer.core import TyperGroup

from qcar_fast import _entry, analysis, dataset, engine, escape, remote, store, sweep
from qcar_fast import grid as grid_mod
from qcar_fast import metrics as metrics_mod
from qcar_fast import road as road_mod
from qcar_fast import study as study_mod
from qcar_fast._version import __version__
from qcar_fast.model import (
    LAW_AXES,
    PAPER_DT,
    PAPER_MIDDLE,
    PAPER_T_END,
    PARAMETERS,
    ROAD_AXES,
    TIRE_LAWS,
    VEHICLE_AXES,
    ParameterError,
)

try:  # typer >= 0.2x carries its own copy of click
    from typer import TyperException as UsageErrorBase
except ImportError:  # pragma: no cover - older typer on top of click
    from click import ClickException as UsageErrorBase

EXIT_BAD_INPUT = 2  # click's code for usage errors; ours for every refused input
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it
INTERRUPTED_NOTE = "no output file was written or changed"  # the end of an interrupted command's line
_interrupted: dict[str, str] = {}  # "note": what to say instead (a dataset keeps its finished partitions)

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
    """The top-level group: once it has split off the command's words, ``_check_command_line``
    looks at them before the command parses them (click itself keeps a repeated option's last
    value and words a bad number without its unit)."""

    def parse_args(self, ctx: typer.Context, args: list[str]) -> list[str]:  # type: ignore[override]
        rest = super().parse_args(ctx, args)
        if not ctx.resilient_parsing:  # not while the shell completes a word
            _check_command_line(self, [*ctx._protected_args, *ctx.args])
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


_quiet: list[bool] = [False]  # this command's -q/--quiet (QuietOpt's callback sets it as the line is parsed)


def _set_quiet(value: bool) -> bool:
    _quiet[0] = bool(value)
    return value


QuietOpt = Annotated[
    bool,
    typer.Option(
        "-q",
        "--quiet",
        callback=_set_quiet,
        help="No notes or progress (wrote ..., row counts, snapped levels); what the command prints as its result, "
        "warnings and errors stay.",
    ),
]


def _note(message: str, err: bool = False) -> None:
    """A line that says what happened (wrote FILE, N rows, a level snapped): left out with -q."""
    if not _quiet[0]:
        typer.echo(message, err=err)


def _error(message: str) -> None:
    """The one error line; what it quotes from a file or a typed argument is shown with its
    control characters escaped (``escape.one_line``)."""
    typer.echo(f"Error: {escape.one_line(message)}", err=True)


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
        typer.Option("-V", "--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = False,
) -> None:
    """Dense parameter sweeps of the 2-DOF quarter-car suspension: roads, tire and damper laws, metrics."""
    _quiet[0] = False  # a command's own -q sets it again


UNIT_WORDS = {"s": "seconds", "Hz": "hertz"}  # how a number option's unit is named in its refusal
PLAIN_INT = re.compile(r"[+-]?[0-9]+")


def _check_command_line(group: object, args: list[str]) -> None:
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
            _refuse_at_parse(
                f"{name} given twice ({seen[param.name]!r}, then {value!r}): give it once; an option keeps one value"
            )
        seen[param.name] = value
        kind = param.type_descriptor.annotation
        if kind is float and not grid_mod.NUMBER.fullmatch(value.strip()):
            unit = re.search(r"\[([^\]]+)\]\.?$", param.help or "")
            words = f"in {UNIT_WORDS.get(unit.group(1), unit.group(1))} " if unit else ""
            example = f" (e.g. {name} {param.default:g})" if isinstance(param.default, float) else ""
            _refuse_at_parse(f"{name} {value!r} is not a number: give it {words}as a plain number{example}")
        if kind is int and not PLAIN_INT.fullmatch(value.strip()):
            _refuse_at_parse(f"{name} {value!r} is not a whole number: write it with the digits 0-9, e.g. {name} 3")


# The integration methods the engine offers, as CLI choices (engine.METHODS is the one list).
Method = Enum("Method", {name.replace("-", "_"): name for name in engine.METHODS}, type=str)
Road = Enum("Road", {name: name for name in ROAD_AXES}, type=str)
Tire = Enum("Tire", {name: name for name in TIRE_LAWS}, type=str)


def _axis_help(name: str, default: str | None = None) -> str:
    spec = PARAMETERS[name]
    if default is None:
        values = spec.default
        default = f"{values[0]:g}:{values[1]:g}" if len(values) == 2 else f"{values[0]:g}"
    return f"{spec.description[0].upper()}{spec.description[1:]} [{spec.unit}]. Default {default}."


# One option set for every command that sweeps or simulates (grid, simulate).  Every axis takes
# a value (255), a range of --n points (16000:24000), of its own count (16000:24000:5) or
# log-spaced (1e4:1e6:5:log), or a list (16000,20000,24000).
RANGE = "RANGE"


def _refuse_at_parse(message: str) -> None:
    """A value refused while the command line is parsed: one line on stderr, exit 2, the same
    as a ParameterError later (click's own usage text would add a Usage line and a hint)."""
    _error(message)
    raise typer.Exit(EXIT_BAD_INPUT)


class RangeType:
    """The RANGE type of an axis option, checked at parse time: one value, ``a:b``, ``a:b:n``,
    ``a:b:n:log`` or a comma list (``grid.Axis.parse``, numbers as ``grid.NUMBER`` reads them),
    and the parameter's own bounds; a bad one ends the command (one line naming the forms,
    exit 2) before anything else runs.  The value stays the text the user gave: the axis is
    made from it later, with --n.

    click's ParamType shape (``name``, ``convert``, ``fail``), used as typer's ``parser``: the
    typer installed here (its own copy of click) has no ``click_type`` hook and gives a parser
    no click parameter, so each instance knows the parameter it reads."""

    name = RANGE

    def __init__(self, parameter: str) -> None:
        self.parameter = parameter

    def __call__(self, value: object) -> str:
        return self.convert(value)

    def convert(self, value: object, param: object = None, ctx: object = None) -> str:
        text = str(value)
        try:
            grid_mod.Axis.parse(self.parameter, text, 2)  # syntax, point count, ends and bounds
        except ParameterError as err:
            self.fail(str(err))  # a syntax error names the forms (grid.Axis.parse)
        return text

    def fail(self, message: str, param: object = None, ctx: object = None) -> None:
        option = "--" + self.parameter.replace("_", "-")
        _refuse_at_parse(f"{option} {message}" if not message.startswith(self.parameter) else message)


def _range_option(parameter: str, note: str = "", default: str | None = None) -> object:
    """A typer option of the axis form (RANGE) for ``parameter``: help ``_axis_help`` (its own
    ``default`` text if given), then ``note``."""
    help_text = _axis_help(parameter, default) + (f" {note}" if note else "")
    return typer.Option(metavar=RANGE, parser=RangeType(parameter), help=help_text)


MsOpt = Annotated[str | None, _range_option("ms")]
MuOpt = Annotated[str | None, _range_option("mu")]
K1Opt = Annotated[str | None, _range_option("k1")]
K2Opt = Annotated[str | None, _range_option("k2")]
B1Opt = Annotated[str | None, _range_option("b1")]
B2Opt = Annotated[str | None, _range_option("b2")]
RoadOpt = Annotated[Road, typer.Option(case_sensitive=False, help="Road input: " + ", ".join(ROAD_AXES) + ".")]  # type: ignore[valid-type]
StepOpt = Annotated[str | None, _range_option("step_height", "Road step.")]
BumpHOpt = Annotated[str | None, _range_option("bump_height", "Road bump.")]
BumpLOpt = Annotated[str | None, _range_option("bump_length", "Road bump.")]
SpeedOpt = Annotated[str | None, _range_option("speed", "Roads bump, iso8608, profile.", "10 (iso8608: 20)")]
DelayOpt = Annotated[str | None, _range_option("road_delay", "Road bump.")]
SineAOpt = Annotated[str | None, _range_option("sine_amplitude", "Road sine.")]
SineFOpt = Annotated[str | None, _range_option("sine_freq", "Road sine.")]
Gd0Opt = Annotated[str | None, _range_option("gd0", "Road iso8608.", "class C, 256e-6")]
ROAD_CLASSES = tuple("ABCDEFGH")  # ISO 8608 road classes (road.iso8608_gd0)


def road_class_choice(value: object) -> str:
    """--road-class as a choice of A..H, any case: the class, upper case; else a usage error."""
    text = str(value).strip().upper()
    if text not in ROAD_CLASSES:
        choices = ", ".join(ROAD_CLASSES)
        _refuse_at_parse(f"--road-class {value!r} is not an ISO 8608 road class; choose one of {choices}")
    return text


def complete_road_class(incomplete: str) -> list[str]:
    return [c for c in ROAD_CLASSES if c.startswith(incomplete.upper())]


ClassOpt = Annotated[
    str | None,
    typer.Option(
        metavar="[" + "|".join(ROAD_CLASSES) + "]",
        parser=road_class_choice,
        autocompletion=complete_road_class,
        help="ISO 8608 road class, any case (sets --gd0 to its geometric mean). Road iso8608.",
    ),
]
SeedOpt = Annotated[int | None, typer.Option(help="Seed of the ISO 8608 road's random phases [default: 0].")]
FileOpt = Annotated[Path | None, typer.Option(help="Measured road profile, CSV of x [m], z [m]. Road profile.")]
TireOpt = Annotated[
    Tire,
    typer.Option(case_sensitive=False, help="Tire law: linear (glued, the paper's) or contact (can leave the ground)."),
]  # type: ignore[valid-type]
ReboundOpt = Annotated[str | None, _range_option("rebound_ratio")]
GapOpt = Annotated[str | None, _range_option("stop_gap", "Needs --stop-k.", "no stop")]
StopKOpt = Annotated[str | None, _range_option("stop_k", "Needs --stop-gap.", "no stop")]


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
    import os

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


# The axis options grid, simulate and frequency share (the shared option set above), by name.
AXIS_OPTIONS = (
    "ms", "mu", "k1", "k2", "b1", "b2", "step_height", "bump_height", "bump_length", "speed", "road_delay",
    "sine_amplitude", "sine_freq", "gd0", "rebound_ratio", "stop_gap", "stop_k",
)  # fmt: skip


def _axis_options(ctx: typer.Context) -> dict[str, str | None]:
    """The shared axis options' texts as the command received them (None: not given)."""
    return {name: ctx.params[name] for name in AXIS_OPTIONS}


def _sweep_inputs(
    road: str,
    tire: str,
    given: dict[str, str | None],
    road_class: str | None,
    road_seed: int | None,
    road_file: Path | None,
) -> tuple[engine.Physics, dict[str, str | None]]:
    """Physics and axis strings from the shared options; options that do not apply to the road
    are refused with one line."""
    own = ROAD_AXES[road]
    for name, text in given.items():
        if text is not None and name in PARAMETERS and name not in own and name not in (*VEHICLE_AXES, *LAW_AXES):
            option = "--" + name.replace("_", "-")
            roads = [r for r, axes in ROAD_AXES.items() if name in axes]
            which = roads[0] + " road" if len(roads) == 1 else ", ".join(roads[:-1]) + f" and {roads[-1]} roads"
            raise ParameterError(f"{option} is an axis of the {which}, not of --road {road}")
    extras = {"--road-class": road_class, "--road-seed": road_seed}
    for option, value in extras.items():
        if value is not None and road != "iso8608":
            raise ParameterError(f"{option} applies to --road iso8608 only, not to --road {road}")
    if road_file is not None and road != "profile":
        raise ParameterError(f"--road-file applies to --road profile only, not to --road {road}")
    if (given.get("stop_gap") is None) != (given.get("stop_k") is None):
        raise ParameterError("a bump stop needs both --stop-gap [m] and --stop-k [N/m]")
    texts = dict(given)
    if road_class is not None:
        if given.get("gd0") is not None:
            raise ParameterError("give --road-class or --gd0, not both")
        texts["gd0"] = repr(road_mod.iso8608_gd0(road_class))
    physics = engine.Physics(
        road=road,
        tire=tire,
        road_seed=road_seed or 0,
        road_class=road_class.strip().upper() if road_class else None,
        road_file=str(road_file) if road_file is not None else None,
    )
    return physics, texts


# A study in a file (study.py): --config gives the options in TOML, --from-file repeats the study
# stored in an output; options given on the command line override both (the file, then the options).
ConfigOpt = Annotated[
    Path | None,
    typer.Option(
        "--config",
        metavar="TOML",
        help="Study file (TOML): n, road, tire, road_class, road_seed (grid), road_file_sha256, an [axes] table "
        "with the axis options' forms, and for grid a [solver] table (dt, t_end, method, metrics). Options given "
        "override it. A study never chooses the output (-o) or a file to read (--road-file).",
    ),
]
FromFileOpt = Annotated[
    Path | None,
    typer.Option(
        "--from-file",
        metavar="FILE",
        help="Repeat the study stored in this output file or dataset (its metadata), options given and "
        "--config overriding it; give a new --out (and --road-file for a measured road: its data are checked).",
    ),
]
STUDY_OPTIONS = ("n", "road", "tire", "road_class", "road_seed", "road_file", "out", "dt", "t_end", "method", "metrics")


def _study(
    ctx: typer.Context, command: str, axes: dict[str, str | None], config: Path | None, from_file: Path | None
) -> study_mod.Study:
    """The run's study: the stored one (--from-file), the --config file, then the options the
    user gave (click's parameter source tells a given option from its default)."""
    options = {name: ctx.params[name] for name in STUDY_OPTIONS if name in ctx.params}
    given = {
        name: value
        for name, value in options.items()
        if getattr(ctx.get_parameter_source(name), "name", "DEFAULT") not in ("DEFAULT", "DEFAULT_MAP")
    }
    return study_mod.resolve(command, study_mod.from_options({**given, **axes}), config, from_file)


@app.command()
def grid(
    ctx: typer.Context,
    n: Annotated[int, typer.Option("-n", "--n", min=1, help="Points per swept range (ends included).")] = 3,
    ms: MsOpt = None,
    mu: MuOpt = None,
    k1: K1Opt = None,
    k2: K2Opt = None,
    b1: B1Opt = None,
    b2: B2Opt = None,
    road: RoadOpt = Road.step,  # type: ignore[attr-defined]
    step_height: StepOpt = None,
    bump_height: BumpHOpt = None,
    bump_length: BumpLOpt = None,
    speed: SpeedOpt = None,
    road_delay: DelayOpt = None,
    sine_amplitude: SineAOpt = None,
    sine_freq: SineFOpt = None,
    gd0: Gd0Opt = None,
    road_class: ClassOpt = None,
    road_seed: SeedOpt = None,
    road_file: FileOpt = None,
    tire: TireOpt = Tire.linear,  # type: ignore[attr-defined]
    rebound_ratio: ReboundOpt = None,
    stop_gap: GapOpt = None,
    stop_k: StopKOpt = None,
    t_end: Annotated[float, typer.Option(help="Simulated time [s].")] = PAPER_T_END,
    dt: Annotated[float, typer.Option(help="Time step [s].")] = PAPER_DT,
    method: Annotated[
        Method,  # type: ignore[valid-type]
        typer.Option(
            case_sensitive=False, help="; ".join(f"{k}: {m.description}" for k, m in engine.METHODS.items()) + "."
        ),
    ] = Method.auto,  # type: ignore[attr-defined]
    metrics: Annotated[
        str,
        typer.Option(
            metavar="SET",
            autocompletion=complete_metrics,
            help="Metric columns: basic (the default set), iso2631 (basic plus the ISO 2631-1 weighted comfort "
            "metrics and RMS values, about 1.75x the run time) or a comma list of sets and names: "
            + ", ".join(metrics_mod.ISO2631)
            + ".",
        ),
    ] = "basic",
    out: Annotated[
        str | None,
        typer.Option(
            "-o",
            "--out",
            help="Parquet file to write [default: qcar_grid_n<N>.parquet], or a folder (DIR/, or an existing "
            "folder) for a partitioned dataset: one file per partition plus a manifest; or an fsspec URL "
            "(s3://bucket/sweep/, needs that store's package, e.g. s3fs) for a dataset written there.",
        ),
    ] = None,
    force: Annotated[bool, typer.Option("-f", "--force", help="Overwrite --out if it exists.")] = False,
    threads: Annotated[int | None, typer.Option(help="Worker threads [default: all cores].")] = None,
    progress: Annotated[
        bool | None, typer.Option(help="Progress bar on stderr [default: when stderr is a terminal].")
    ] = None,
    quiet: Annotated[bool, typer.Option("-q", "--quiet", help="No progress output; the summary only.")] = False,
    resume: Annotated[
        bool,
        typer.Option(help="Dataset: continue the one in --out DIR/ (the same grid), computing only what is missing."),
    ] = False,
    partition_rows: Annotated[
        int, typer.Option(help=f"Dataset: grid rows per partition file, a multiple of {sweep.CHUNK_ROWS}.")
    ] = dataset.PARTITION_ROWS,
    dask: Annotated[
        str | None,
        typer.Option(help="Dataset: compute partitions on Dask, local:N (N worker processes) or tcp://HOST:8786."),
    ] = None,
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
    with user_errors():
        given = _axis_options(ctx)
        study = _study(ctx, "grid", given, config, from_file)
        physics, texts = _sweep_inputs(
            study.road, study.tire, study.axis_texts(), study.road_class, study.road_seed, study.road_file
        )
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
        dataset_only = {
            "--resume": resume,
            "--dask": dask,
            "--partition-rows": partition_rows != dataset.PARTITION_ROWS,
        }
        for flag, value in dataset_only.items():
            if value:
                raise ParameterError(f"{flag} needs a dataset: give --out a folder, e.g. --out {path.stem}/")
        with _progress_bar(spec.size, show) as advance:
            summary = sweep.write_grid(
                spec, path, solver, force=force, threads=threads, command=_command_line(), progress=advance,
                study=record, starting=_long_run_notice(spec, solver, threads),
            )  # fmt: skip
    _print_summary(summary)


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
    if force:
        raise ParameterError("--force does not replace a dataset folder; use --resume, or another folder")
    if partition_rows % sweep.CHUNK_ROWS or partition_rows < 1:
        raise ParameterError(f"--partition-rows {partition_rows}: must be a positive multiple of {sweep.CHUNK_ROWS}")
    runner = None
    if dask is not None:
        from qcar_fast import dask_backend

        runner = dask_backend.DaskPartitions(dask)
    local = dask is None or dask.strip().startswith("local:")  # a remote cluster's speed is not known here
    _interrupted["note"] = f"the finished partitions of {path} are kept: finish with --resume"
    if isinstance(path, str) and remote.Folder(path).in_memory:  # nothing outlives this process
        _interrupted["note"] = dataset.resume_hint(remote.Folder(path))
    with _progress_bar(spec.size, show) as advance:
        summary = dataset.write_dataset(
            spec, path, solver, resume=resume, threads=threads, partition_rows=partition_rows,
            command=_command_line(), progress=advance, runner=runner, study=study,
            starting=_long_run_notice(spec, solver, threads) if local else None,
        )  # fmt: skip
    _interrupted.pop("note", None)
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


PROGRESS_LINES = 10  # without a terminal: a plain line at every 10 % of the combinations


@contextmanager
def _progress_bar(total: int, show: bool) -> Iterator[sweep.ProgressFn | None]:
    """Progress on stderr: a bar with %, combinations/s, elapsed time and ETA on a terminal, a
    plain line every 10 % otherwise (logs, CI), nothing if not ``show``."""
    if not show:
        yield None
        return
    if not sys.stderr.isatty():
        yield _progress_lines(total)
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
        task = bar.add_task("grid", total=total, rate="")
        t0 = time.perf_counter()

        def advance(done: int) -> None:
            elapsed = time.perf_counter() - t0
            bar.update(task, completed=done, rate=f"{done / elapsed:,.0f}/s" if elapsed > 0 else "")

        yield advance


def _progress_lines(total: int) -> sweep.ProgressFn:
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
            f"grid: {100 * done / max(total, 1):3.0f} % ({done:,} of {total:,} combinations), {elapsed:.1f} s "
            f"elapsed, ETA {eta:.1f} s, {rate:,.0f} combinations/s",
            err=True,
        )

    return advance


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


class Format(str, Enum):
    table = "table"
    csv = "csv"
    json = "json"
    ndjson = "ndjson"  # one JSON object per line (JSON Lines): jq, DuckDB's read_json, pandas lines=True


class PlotlyMode(str, Enum):  # explore --plotly (explore.PLOTLY_MODES)
    inline = "inline"
    cdn = "cdn"


def _split(text: str | None) -> list[str] | None:
    return [c.strip() for c in text.split(",") if c.strip()] if text else None


TABLE_ROWS = 50  # query --format table prints at most this many rows, then says how many more there are
TEXT_ROWS = 4096  # rows turned into CSV or JSON text at a time (bounds the text held in memory)


def _format_cell(value: object) -> str:
    """A value as the aligned table shows it: true/false, NaN, six significant digits."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "NaN" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def _csv_column(column: pa.Array) -> list[str]:
    """A column's CSV cells: floats as Python writes them (shortest exact form), NaN and nulls
    empty, booleans true/false, text quoted where CSV needs it and prefixed with ' where a
    spreadsheet would run it as a formula (``escape.csv_cell``)."""
    values = column.to_pylist()
    if pa.types.is_floating(column.type):
        return ["" if v is None or v != v else repr(v) for v in values]
    if pa.types.is_boolean(column.type):
        return ["" if v is None else "true" if v else "false" for v in values]
    return ["" if v is None else _csv_text(str(v)) for v in values]


def _csv_text(text: str) -> str:
    text = escape.csv_cell(text)
    return '"' + text.replace('"', '""') + '"' if any(c in text for c in ',"\r\n') else text


def _json_column(column: pa.Array) -> list[str]:
    """A column's JSON values: NaN, infinities and nulls as null, booleans true/false."""
    values = column.to_pylist()
    if pa.types.is_floating(column.type):
        return ["null" if v is None or not math.isfinite(v) else repr(v) for v in values]
    return [json.dumps(v) for v in values]


def _rows(batch: pa.RecordBatch) -> Iterator[tuple]:
    return zip(*(column.to_pylist() for column in batch.columns), strict=True)


def _pieces(batches: Iterable[pa.RecordBatch]) -> Iterator[pa.RecordBatch]:
    """The batches cut to at most ``TEXT_ROWS`` rows each, empty ones dropped."""
    for batch in batches:
        for start in range(0, batch.num_rows, TEXT_ROWS):
            yield batch.slice(start, TEXT_ROWS)


def _file_units(file: Path) -> dict[str, str]:
    """Column name -> unit, from the field metadata of a qcar-fast file (grid, frequency or
    simulate's histories)."""
    return {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in store.read_schema(file)}


def _units(names: Sequence[str], known: Mapping[str, str] | None) -> list[str | None]:
    """Each column's unit: from ``known`` (a file's own metadata), else qcar-fast's tables of
    parameters and metrics, else None (a column of a derived table, e.g. sensitivity's)."""
    out: list[str | None] = []
    for name in names:
        unit = (known or {}).get(name) or None
        if unit is None:
            try:
                unit = analysis.unit(name)
            except ParameterError:
                unit = None
        out.append(unit)
    return out


def _emit(
    batches: Iterable[pa.RecordBatch],
    names: Sequence[str],
    fmt: Format,
    table_rows: int | None = None,
    units: Mapping[str, str] | None = None,
    plain_header: bool = False,
) -> None:
    """Print rows batch by batch as they come, so memory does not grow with their number: CSV
    (units in the header, true/false, NaN as empty), JSON (one list of records written
    incrementally; NaN and infinities as null), or an aligned table with units in the header,
    of the first ``table_rows`` rows (all if None), followed by how many more there are.
    ``units`` (column -> unit, e.g. ``_file_units``) overrides the units qcar-fast knows."""
    try:
        if fmt is Format.json:
            _emit_json(batches, names)
        elif fmt is Format.ndjson:
            _emit_ndjson(batches, names)
        elif fmt is Format.csv:
            _emit_csv(batches, names, units, plain_header)
        else:
            _emit_table(batches, names, table_rows, units)
    except BrokenPipeError:  # the reader went away (| head): stop quietly, as Unix tools do
        import os

        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, io.UnsupportedOperation):
            pass


def _emit_json(batches: Iterable[pa.RecordBatch], names: Sequence[str]) -> None:
    # The same text as json.dumps(list_of_records, indent=1), built a batch at a time.
    keys = ["  " + json.dumps(name) + ": " for name in names]
    opened = False
    for batch in _pieces(batches):
        columns = [_json_column(c) for c in batch.columns]
        rows = zip(*columns, strict=True)
        records = [" {\n" + ",\n".join(k + v for k, v in zip(keys, row, strict=True)) + "\n }" for row in rows]
        typer.echo(("[\n" if not opened else ",\n") + ",\n".join(records), nl=False)
        opened = True
    typer.echo("\n]" if opened else "[]")


def _emit_ndjson(batches: Iterable[pa.RecordBatch], names: Sequence[str]) -> None:
    """JSON Lines: one object per row on its own line, values as ``_json_column`` writes them."""
    keys = [json.dumps(name) + ": " for name in names]
    for batch in _pieces(batches):
        columns = [_json_column(c) for c in batch.columns]
        rows = zip(*columns, strict=True)
        typer.echo(
            "".join("{" + ", ".join(k + v for k, v in zip(keys, row, strict=True)) + "}\n" for row in rows), nl=False
        )


def _emit_csv(
    batches: Iterable[pa.RecordBatch],
    names: Sequence[str],
    units: Mapping[str, str] | None = None,
    plain_header: bool = False,
) -> None:
    """CSV: a header of names with units (``body_acc_rms [m/s^2]``; dimensionless and unit-less
    columns bare, ``store.csv_header``), or of the bare names with ``plain_header`` (for csvcut
    -c k1 and the like; ``describe --format json`` gives the units), then the rows as
    ``_csv_column`` writes them."""
    header = [store.csv_header(n, u) for n, u in zip(names, _units(names, units), strict=True)]
    if plain_header:
        header = list(names)
    typer.echo(",".join(_csv_text(h) for h in header))
    for batch in _pieces(batches):
        columns = [_csv_column(c) for c in batch.columns]
        typer.echo("".join(",".join(row) + "\n" for row in zip(*columns, strict=True)), nl=False)


def _emit_table(
    batches: Iterable[pa.RecordBatch],
    names: Sequence[str],
    table_rows: int | None,
    units: Mapping[str, str] | None = None,
) -> None:
    shown = [None if u is None else store.unit_label(u) for u in _units(names, units)]  # dimensionless: [-]
    header = [name if u is None else f"{name} [{u}]" for name, u in zip(names, shown, strict=True)]
    cells: list[list[str]] = []
    total = 0
    for batch in batches:
        room = batch.num_rows if table_rows is None else max(table_rows - len(cells), 0)
        if room:
            cells += [[_format_cell(v) for v in row] for row in _rows(batch.slice(0, room))]
        total += batch.num_rows
    widths = [max([len(h)] + [len(c[i]) for c in cells]) for i, h in enumerate(header)]
    typer.echo("  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True)))
    for c in cells:
        typer.echo("  ".join(v.rjust(w) for v, w in zip(c, widths, strict=True)))
    if total > len(cells):
        typer.echo(
            f"... and {total - len(cells):,} more rows (the table shows the first {len(cells)}; "
            "--format csv or json prints every row, --limit fewer)"
        )
    _note(f"({total} rows)", err=True)


def _chain(first: pa.RecordBatch | None, rest: Iterator[pa.RecordBatch]) -> Iterator[pa.RecordBatch]:
    if first is not None:
        yield first
    yield from rest


FileArg = Annotated[
    Path,
    typer.Argument(
        metavar="FILE",
        help="A Parquet file written by qcar-fast grid, or a dataset folder (grid --out DIR/): one path, taken "
        "literally (never a pattern).",
    ),
]
FormatOpt = Annotated[
    Format | None,
    typer.Option(
        "--format",
        case_sensitive=False,
        help="What is printed: aligned table, CSV, JSON or ndjson (one JSON object per line) [default: table; "
        "with -o, the format its extension names].",
    ),
]
PlainHeaderOpt = Annotated[
    bool,
    typer.Option(
        "--plain-header",
        help="CSV header of bare column names (k1, body_acc_rms) instead of names with units "
        "(body_acc_rms [m/s^2]), for tools that select columns by name; describe --format json lists the units.",
    ),
]


def _out_format(out: Path | None, fmt: Format | None, suffixes: Sequence[str], what: str) -> Format | None:
    """The format of ``-o FILE`` by its extension (None for .parquet), refusing one that is not
    in ``suffixes`` or that contradicts an explicit ``--format``; with no ``-o``, ``--format``
    (table by default).  Asked before any work."""
    if out is None:
        return fmt or Format.table
    store.check_suffix(out, suffixes, what)
    named = {".csv": Format.csv, ".json": Format.json, ".ndjson": Format.ndjson, ".jsonl": Format.ndjson}.get(
        out.suffix.lower()
    )
    if fmt is not None and fmt is not named:
        raise ParameterError(
            f"--format {fmt.value} and -o {out.name} disagree: -o writes the format its extension names "
            f"({', '.join(suffixes)}); drop --format"
        )
    return named


@app.command()
def query(
    file: FileArg,
    where: Annotated[
        str | None,
        typer.Option(
            help='One condition over the file\'s columns, e.g. "k1 > 20000 and airborne_time < 0.025": '
            "comparisons, and/or/not, + - * / % **, between, in (...), is [not] null, case, casts to "
            "numbers, math functions (abs, sqrt, ln, ...). Nothing else: no statements, subqueries or "
            "table functions."
        ),
    ] = None,
    columns: Annotated[
        str | None,
        typer.Option(
            metavar="COLUMNS", help="Comma-separated columns to show [default: all].", autocompletion=complete_columns
        ),
    ] = None,
    sort: Annotated[
        str | None, typer.Option(metavar="COLUMN", help="Column to sort by.", autocompletion=complete_column)
    ] = None,
    desc: Annotated[bool, typer.Option(help="Sort descending.")] = False,
    limit: Annotated[int | None, typer.Option(min=0, help="Output at most this many rows.")] = None,
    best: Annotated[
        str | None,
        typer.Option(
            metavar="COLUMN",
            help="Metric to minimise subject to --where (one row unless --limit).",
            autocompletion=complete_column,
        ),
    ] = None,
    maximize: Annotated[bool, typer.Option(help="With --best: maximise instead.")] = False,
    fmt: FormatOpt = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--out",
            help="Write the rows here instead of printing them, as .csv, .json or .ndjson/.jsonl (by extension).",
        ),
    ] = None,
    force: Annotated[bool, typer.Option("-f", "--force", help="Overwrite --out if it exists.")] = False,
    plain_header: PlainHeaderOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Filter, sort and select rows of a grid file.

    CSV and JSON stream every row, in batches (memory stays bounded for any number of rows);
    the table shows the first 50 rows, then says how many more there are. FILE is one
    path, read as written (a name with * or ? is that name, not a pattern).

    Examples:

    
      qcar-fast query g.parquet --where "k1 > 20000 and not lifts_off" --sort body_acc_rms --limit 10
      qcar-fast query g.parquet --best body_acc_rms --where "tire_load_ratio_peak < 2" --format json
      qcar-fast query g.parquet --where "b1 >= 1400" -o rows.csv
    """
    with user_errors():
        chosen = _out_format(out, fmt, (".csv", ".json", ".ndjson", ".jsonl"), "query rows")  # before the query
        if out is not None:
            store.check_writable(out, force)
        with analysis.query_batches(file, where, _split(columns), sort, desc, limit, best, maximize) as result:
            batches = iter(result)
            first = next(batches, None)
            if first is None and best is not None:
                raise ParameterError(f"no row satisfies --where {where!r}")
            units = _file_units(file)
            if out is None:
                _emit(_chain(first, batches), result.schema.names, chosen, TABLE_ROWS, units, plain_header)
                return
            with store.atomic_path(out, force) as tmp, open(tmp, "w") as handle, redirect_stdout(handle):
                _emit(_chain(first, batches), result.schema.names, chosen, TABLE_ROWS, units, plain_header)
    _note(f"wrote {out}", err=True)


@app.command()
def sensitivity(
    file: FileArg,
    metrics: Annotated[
        str | None,
        typer.Option(
            metavar="METRICS", help="Comma-separated metrics [default: all].", autocompletion=complete_metrics
        ),
    ] = None,
    fmt: FormatOpt = None,
    curves: Annotated[
        bool, typer.Option(help="Show the main-effect curves (mean at every level) instead of the indices.")
    ] = False,
    out: Annotated[
        Path | None,
        typer.Option(
            "-o", "--out", help="Write the table here instead of printing it: .csv, .json or .parquet, by extension."
        ),
    ] = None,
    force: Annotated[bool, typer.Option("-f", "--force", help="Overwrite --out if it exists.")] = False,
    method: Annotated[
        str, typer.Option(help="anova (exact, grid files), sobol (SALib, evaluated Saltelli designs) or auto.")
    ] = "auto",
    second_order: Annotated[bool, typer.Option(help="--method sobol: second-order indices too.")] = False,
    plain_header: PlainHeaderOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """How much each swept parameter matters, per metric.

    First-order and total variance indices from the exact ANOVA decomposition of the
    full-factorial grid (no sampling noise), the main effect at the lowest and highest level,
    and the elasticity d ln(metric)/d ln(parameter) at the grid centre.  On an evaluated Saltelli
    design (sample --design saltelli, then evaluate; --method auto picks it) SALib's Sobol'
    first-order and total indices with 95 % bootstrap confidence intervals instead.

    Examples:

    
      qcar-fast sensitivity g.parquet
      qcar-fast sensitivity g.parquet --metrics body_acc_rms,airborne_time --format csv
      qcar-fast sensitivity g.parquet --curves -o curves.parquet
    """
    with user_errors():
        chosen = _split(metrics)
        fmt_out = _out_format(out, fmt, (".csv", ".json", ".parquet"), "sensitivity tables")  # before any work
        if out is not None:
            store.check_writable(out, force)
        table = cli_design.sensitivity_table(file, chosen, method, second_order, curves)  # sobol; None: anova
        if table is None:
            table = analysis.main_effect_curves(file, chosen) if curves else analysis.sensitivity(file, chosen)
        if out is None:
            _emit(table.to_batches(), table.column_names, fmt_out, plain_header=plain_header)
            return
        with store.atomic_path(out, force) as tmp:
            if fmt_out is None:  # .parquet
                pq.write_table(table, tmp)
            else:
                with open(tmp, "w") as handle, redirect_stdout(handle):
                    _emit(table.to_batches(), table.column_names, fmt_out, plain_header=plain_header)
    _note(f"wrote {out}", err=True)


plot_app = typer.Typer(
    help="Figures from a grid file (PNG, or SVG/PDF by extension).",
    no_args_is_help=True,
    context_settings={"help_option_names": ["-h", "--help"]},
)
app.add_typer(plot_app, name="plot")
OutFig = Annotated[Path | None, typer.Option("-o", "--out", help="Figure file (.png, .svg or .pdf, by extension).")]
ForceOpt = Annotated[bool, typer.Option("-f", "--force", help="Overwrite the figure if it exists.")]
DATA_SUFFIXES = (".csv", ".parquet")  # formats of a figure's --data, by extension
DataOpt = Annotated[
    Path | None, typer.Option(help="Also write the plotted points here (.csv or .parquet, by extension).")
]


def _parse_at(text: str | None) -> dict[str, float]:
    """``--at mu=40,k1=2e4`` as numbers: plain decimal numbers only (no digit-group
    underscores), finite."""
    out: dict[str, float] = {}
    for item in _split(text) or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not grid_mod.NUMBER.fullmatch(value.strip()):
            raise ParameterError(f"--at {item!r}: write name=value with a plain number, e.g. mu=40")
        number = float(value)
        if not math.isfinite(number):
            raise ParameterError(f"--at {item!r}: not a finite number")
        out[name.strip()] = number
    return out


def _plots():  # matplotlib is imported only by the commands that draw
    from qcar_fast import plots

    return plots


def _check_figure(out: Path, force: bool) -> None:
    """Refuse a figure name before any work: wrong extension, existing file, missing folder."""
    store.check_suffix(out, store.FIGURE_SUFFIXES, "figures")
    store.check_writable(out, force)


def _finish_plot(fig: object, out: Path, force: bool) -> None:
    _plots().save(fig, out, force)
    _note(f"wrote {out}")


@plot_app.command("surface")
def plot_surface(
    file: FileArg,
    x: Annotated[str, typer.Option(help="Parameter on the horizontal axis.", autocompletion=complete_parameter)] = "k1",
    y: Annotated[str, typer.Option(help="Parameter on the vertical axis.", autocompletion=complete_parameter)] = "b1",
    z: Annotated[str, typer.Option(help="Metric shown in colour.", autocompletion=complete_metric)] = "body_acc_rms",
    at: Annotated[
        str | None, typer.Option(help="Levels of the other swept parameters, e.g. mu=40 [default: centre].")
    ] = None,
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
    with user_errors():
        analysis.require_metric(z, "--z", file)
        wanted = _parse_at(at)
        path = out or Path(f"surface_{z}_{x}_{y}.png")
        _check_figure(path, force)
        plots = _plots()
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
        note = ("nearest grid level used: " + ", ".join(moved)) if moved else ""
        fig = plots.surface(analysis.load_slice(file, x, y, [z, *lift], chosen), x, y, z, chosen, requested=wanted)
        _finish_plot(fig, path, force)
        if note:
            _note(note)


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
    with user_errors():
        chosen = _split(metrics) or analysis.default_effect_metrics(file)
        for m in chosen:
            analysis.require_metric(m, "--metrics", file)
        path = out or Path("effects.png")
        _check_figure(path, force)
        grid = analysis.load_effects(file, chosen)  # one streamed pass of level sums
        _finish_plot(_plots().effects(grid, chosen), path, force)


def _conflict_inputs(
    file: Path, x: str, y: str, lines: str | None, at: str | None, path: Path, force: bool, data: Path | None
) -> tuple[str, str, dict[str, float], Path]:
    """plot pareto's and plot carpet's inputs checked before any work: the two metrics of the
    file, the carpet's two parameters, --at, the figure and --data names; (a, b, at, figure)."""
    if x == y:
        raise ParameterError(
            f"--x and --y are both {x!r}: comfort against road holding needs two different metrics, "
            f"e.g. --x {analysis.PARETO_X} --y tire_defl_rms"
        )
    analysis.require_metric(x, "--x", file)
    analysis.require_metric(y, "--y", file)
    a, b = _carpet_lines(lines)
    wanted = _parse_at(at)
    _check_figure(path, force)
    _check_data(data, force)
    return a, b, wanted, path


def _conflict_context(file: Path) -> tuple[str, str]:
    """The file's tire law (the words of lift-off) and the title line of its operating conditions
    and of what differs from the paper (``plots.conditions_text``), from its metadata."""
    laws = store.read_run(file).get("laws", {})
    tire = laws.get("tire", "linear") if isinstance(laws, dict) else "linear"
    return tire, _plots().conditions_text(analysis.grid_layout(file).fixed)


@plot_app.command("pareto")
def plot_pareto(
    file: FileArg,
    x: Annotated[
        str, typer.Option(help="Comfort metric (minimised).", autocompletion=complete_metric)
    ] = analysis.PARETO_X,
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
        if cli_design.plot_front(file, x, y, out, force):  # an optimize file: its designs' front
            return
        a, b, wanted, path = _conflict_inputs(file, x, y, lines, at, out or Path(f"pareto_{x}_{y}.png"), force, data)
        plots = _plots()
        n = store.count_rows(file)
        title = f"{file.name}, {n:,} combinations"
        tire, conditions = _conflict_context(file)
        operating = analysis.operating_swept(analysis.swept_levels(file))
        design = [p for p in wanted if p not in analysis.OPERATING]  # --at for the carpet, not an operating level
        fronts = None
        if n <= plots.SCATTER_MAX_POINTS:  # every point is drawn: read whole (20000 rows at most)
            points = analysis.at_operating_level(analysis.conflict_points(file, x, y), wanted)
            if len(points.x) < n:
                title = f"{file.name}, {len(points.x):,} of {n:,} combinations"
            found = analysis.operating_fronts(points)  # one front per operating level, if more than one
            if found:
                union = np.logical_or.reduce([mask for _, mask in found])
                points = dataclasses.replace(points, front=union)
                fronts = [("at " + plots.fixed_text(levels, plots.HELD_DIGITS), mask) for levels, mask in found]
            carpet = None
            if lines is not None or design or (a in points.levels and b in points.levels):
                carpet = analysis.carpet_slice(points, a, b, wanted)
            labels, key = None, ""
            if n <= plots.LABEL_MAX_POINTS:  # the carpet's parameters first: k1/b1/mu
                first = [p for p in (a, b) if p in points.params]
                order = {p: points.params[p] for p in [*first, *(q for q in points.params if q not in first)]}
                labels, key = plots.point_labels(order)
            fig = plots.pareto(points.x, points.y, points.front, points.lifts_off, x, y, title,
                               carpet=carpet, labels=labels, labels_key=key, held_levels=points.levels,
                               fronts=fronts, tire=tire, conditions=conditions)  # fmt: skip
            table = analysis.conflict_table(points) if data is not None else None
            on_front, among = int(points.front.sum()), len(points.x)
        else:  # streamed: the front, the bins of the density view, and the carpet's slice read alone
            loose = [p for p in operating if p not in wanted]
            if loose:  # a streamed front across operating levels would mean nothing; one front per level is too many
                raise ParameterError(
                    f"{', '.join(loose)} swept: operating conditions, and a Pareto front is over design parameters "
                    f"at one operating level; above {plots.SCATTER_MAX_POINTS:,} rows give each a level with --at, "
                    f"e.g. --at {loose[0]}={analysis.swept_levels(file)[loose[0]][0]:g}"
                )
            level = analysis.nearest_levels(analysis.swept_levels(file), {p: wanted[p] for p in operating})
            part = carpet = None
            levels = analysis.swept_levels(file)
            if lines is not None or design or (a in levels and b in levels):  # before the pass: refusals first
                part, held = analysis.slice_points(file, x, y, a, b, wanted)
                carpet = analysis.carpet_slice(part, a, b, held)
            found = analysis.stream_front(file, x, y, gridsize=plots.HEXBIN_GRIDSIZE, at=level)
            front = found.points
            if level:
                title = f"{file.name}, {found.density.seen:,} of {n:,} combinations"
            fig = plots.pareto(front.x, front.y, front.front, front.lifts_off, x, y, title, carpet=carpet,
                               density=found.density, held_levels=levels, tire=tire,
                               conditions=conditions)  # fmt: skip
            table = None
            if data is not None:
                table = analysis.conflict_table(front) if part is None else analysis.front_and_slice_table(front, part)
            on_front, among = len(front.x), found.density.seen
        _finish_plot(fig, path, force)
        if table is not None:
            _write_data(table, data, force)
        per_level = f", one front per level of {', '.join(operating)}" if fronts else ""
        _note(f"Pareto front: {on_front} of {among:,} combinations{per_level}")
        if carpet is not None:
            _echo_snapped(wanted, carpet.held)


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
    at: Annotated[
        str | None, typer.Option(help="Levels of the other swept parameters, e.g. mu=40 [default: centre].")
    ] = None,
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
        points, held = analysis.slice_points(file, x, y, a, b, wanted)  # only the slice's rows are read
        carpet = analysis.carpet_slice(points, a, b, held)
        present = carpet.rows >= 0
        rows = carpet.rows[present]
        front = np.zeros(present.shape, dtype=bool)
        front[present] = analysis.pareto_mask(points.x[rows], points.y[rows])
        lifts = None
        if points.lifts_off is not None:
            lifts = np.zeros(present.shape, dtype=bool)
            lifts[present] = points.lifts_off[rows]
        plots = _plots()
        note = ("other swept parameters held at " + plots.held_text(carpet.held, points.levels)) if carpet.held else ""
        total = store.count_rows(file)
        tire, conditions = _conflict_context(file)
        fig = plots.carpet(carpet.x, carpet.y, carpet.a_levels, carpet.b_levels, (x, y, a, b),
                           f"Comfort vs road holding: {file.name}, {len(rows):,} of {total:,} combinations",
                           front=front, lifts_off=lifts, note=note, tire=tire,
                           conditions=conditions)  # fmt: skip
        _finish_plot(fig, path, force)
        if data is not None:
            _write_data(analysis.conflict_table(points, rows, front[present]), data, force)
        _note(f"Pareto front of the slice: {int(front.sum())} of {len(rows):,} points")
        _echo_snapped(wanted, carpet.held)


def _carpet_lines(text: str | None) -> tuple[str, str]:
    """``--lines A,B`` as two parameter names (default k1, b1)."""
    names = _split(text) or ["k1", "b1"]
    if len(names) != 2 or names[0] not in PARAMETERS or names[1] not in PARAMETERS:
        raise ParameterError(f"--lines {text!r}: give two parameters as A,B, e.g. k1,b1")
    return names[0], names[1]


def _check_data(path: Path | None, force: bool) -> None:
    """Refuse a --data name before any work: wrong extension, existing file, missing folder."""
    if path is not None:
        store.check_suffix(path, DATA_SUFFIXES, "figure data")
        store.check_writable(path, force)


def _write_data(table: pa.Table, path: Path, force: bool) -> None:
    """Write a figure's points to .parquet (units in the field metadata) or .csv as ``query``
    writes it (units in the header, ``body_acc_rms [m/s^2]``; booleans true/false)."""
    with store.atomic_path(path, force) as tmp:
        if path.suffix.lower() == ".parquet":
            pq.write_table(table, tmp)
        else:
            units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in table.schema}
            with open(tmp, "w") as handle, redirect_stdout(handle):
                _emit_csv(table.to_batches(), table.column_names, units)
    _note(f"wrote {path}")


def _echo_snapped(wanted: dict[str, float], held: dict[str, float]) -> None:
    moved = [f"{p}={wanted[p]:g} -> {held[p]:g}" for p in wanted if wanted[p] != held[p]]
    if moved:
        _note("nearest grid level used: " + ", ".join(moved))


TRANSMISSIBILITY_MAX_CURVES = 16  # combinations plot transmissibility overlays at most


@plot_app.command("transmissibility")
def plot_transmissibility(
    n: Annotated[int, typer.Option("-n", "--n", min=1, help="Points per swept range (ends included).")] = 3,
    ms: MsOpt = None,
    mu: Annotated[str | None, _range_option("mu", default="40")] = None,
    k1: Annotated[str | None, _range_option("k1", default="20000")] = None,
    k2: K2Opt = None,
    b1: Annotated[str | None, _range_option("b1", default="1400")] = None,
    b2: B2Opt = None,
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

    from qcar_fast import frequency as freq_mod
    from qcar_fast import iso2631

    with user_errors():
        given = {"ms": ms, "mu": mu, "k1": k1, "k2": k2, "b1": b1, "b2": b2}
        middle = {p: repr(PAPER_MIDDLE[p]) for p in VEHICLE_AXES}
        texts = {p: v if v is not None else middle[p] for p, v in given.items()}
        spec = grid_mod.GridSpec.from_strings(texts, n, engine.Physics())
        freq_mod.check_damping(spec)  # what frequency refuses is refused here too
        if spec.size > TRANSMISSIBILITY_MAX_CURVES:
            raise ParameterError(
                f"{spec.size} combinations: plot transmissibility overlays at most {TRANSMISSIBILITY_MAX_CURVES}"
            )
        if not (math.isfinite(f_min) and math.isfinite(f_max) and 0.0 < f_min < f_max):
            raise ParameterError(f"--f-min {f_min:g} / --f-max {f_max:g} Hz: need 0 < f-min < f-max, both finite")
        path = out or Path("transmissibility.png")
        _check_figure(path, force)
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
        fig = _plots().transmissibility(f, curves, labels, iso2631.wk_magnitude(f), f"Linear quarter car ({fixed})")
        _finish_plot(fig, path, force)


@app.command()
def simulate(
    ctx: typer.Context,
    n: Annotated[int, typer.Option("-n", "--n", min=1, help="Points per swept range.")] = 3,
    ms: MsOpt = None,
    mu: Annotated[str | None, _range_option("mu", default="40")] = None,
    k1: Annotated[str | None, _range_option("k1", default="20000")] = None,
    k2: K2Opt = None,
    b1: Annotated[str | None, _range_option("b1", default="1400")] = None,
    b2: B2Opt = None,
    road: RoadOpt = Road.step,  # type: ignore[attr-defined]
    step_height: StepOpt = None,
    bump_height: BumpHOpt = None,
    bump_length: BumpLOpt = None,
    speed: SpeedOpt = None,
    road_delay: DelayOpt = None,
    sine_amplitude: SineAOpt = None,
    sine_freq: SineFOpt = None,
    gd0: Gd0Opt = None,
    road_class: ClassOpt = None,
    road_seed: SeedOpt = None,
    road_file: FileOpt = None,
    tire: TireOpt = Tire.linear,  # type: ignore[attr-defined]
    rebound_ratio: ReboundOpt = None,
    stop_gap: GapOpt = None,
    stop_k: StopKOpt = None,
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
    from qcar_fast import simulate as sim

    with user_errors():
        given = _axis_options(ctx)
        physics, texts = _sweep_inputs(road.value, tire.value, given, road_class, road_seed, road_file)
        middle = {p: repr(PAPER_MIDDLE[p]) for p in VEHICLE_AXES}
        texts = {p: v if v is not None or p not in middle else middle[p] for p, v in texts.items()}
        spec = grid_mod.GridSpec.from_strings(texts, n, physics)
        if out is None and plot is None:
            plot = Path("simulate.png")
        if out is not None:
            store.check_suffix(out, sim.HISTORY_SUFFIXES, "histories")
            store.check_writable(out, force)
        if plot is not None:
            _check_figure(plot, force)
        solver = engine.SolverConfig(dt=dt, t_end=t_end)
        t, runs = sim.simulate(spec, solver)
        if out is not None:
            sim.write_histories(sim.histories_table(t, runs, spec, solver, _command_line()), out, force)
            _note(f"wrote {out} ({len(runs)} runs x {len(t)} samples)")
        if plot is not None:
            swept = spec.swept
            labels = [", ".join(f"{p} = {r[p]:g} {analysis.unit(p)}" for p in swept) or "run" for r in runs]
            fixed = [
                a for a in spec.axes if not a.swept and (a.name in VEHICLE_AXES or a.name in ROAD_AXES[road.value])
            ]
            words = _plots().conditions_text({a.name: float(a.values[0]) for a in fixed})  # not the paper's ms, k2, b2
            title = f"{road.value.capitalize()} road, {tire.value} tire" + (f" ({words})" if words else "")
            fig = _plots().histories(t, runs, labels, title, tire=tire.value)
            _finish_plot(fig, plot, force)


@app.command()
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
        _note(f"wrote {f}")


@app.command()
def bench(
    quick: Annotated[
        bool, typer.Option(help="Half a minute (idle) to a minute: fewer combinations, two rounds, 3 processes.")
    ] = False,
    out: Annotated[
        Path | None, typer.Option("-o", "--out", help="Write the records as JSON here (.json) as well as the table.")
    ] = None,
    force: Annotated[bool, typer.Option("-f", "--force", help="Overwrite --out if it exists.")] = False,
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

    with user_errors():
        json_path = out
        if out is not None:
            store.check_suffix(out, (".json",), "bench records")
        if json_path is not None:
            store.check_writable(json_path, force)
        result = bench_mod.run_suite(quick, progress=lambda what: _note(f"  {what}", err=True))
        if json_path is not None:
            with store.atomic_path(json_path, force) as tmp:
                tmp.write_text(json.dumps(bench_mod.to_records(result), indent=1) + "\n")
    typer.echo(bench_mod.format_table(result))
    if json_path is not None:
        _note(f"wrote {json_path}")
    failure = bench_mod.ratio_failure(result)
    if check and failure:
        typer.echo(f"FAIL: {failure}", err=True)
        raise typer.Exit(1)


def _unit_suffix(name: str) -> str:
    unit = analysis.unit(name)
    return "" if unit == "1" else f" {unit}"


def _say(text: str) -> None:
    """One line of output that may hold strings from a file: control characters shown as
    escapes (``escape.terminal``), so no file clears the screen or sets the window title."""
    typer.echo(escape.one_line(text))


def _describe_study(file: Path, study: object) -> None:
    """The study stored in a file (study.py): the settings as TOML, and where they came from."""
    if not isinstance(study, dict) or not isinstance(study.get("toml"), str):
        _say("study: none stored (the file cannot be repeated with --from-file)")
        return
    source = [f"--config {study['config_file']}"] if study.get("config_file") else []
    source += [f"--from-file {study['from_file']}"] if study.get("from_file") else []
    _say(
        f"study ({', '.join(source) or 'options only'}; repeat it with: "
        f"qcar-fast {study.get('command', 'grid')} --from-file {file} -o NEW):"
    )
    for line in study["toml"].splitlines():
        _say(f"  {line}" if line else "")  # each line on its own: a newline in a value cannot fake one
    if isinstance(study.get("config"), str):
        _say(f"  # the config file's own text is stored too ({len(study['config'].splitlines())} lines)")


@app.command()
def describe(
    file: FileArg,
    fmt: Annotated[
        Format,
        typer.Option(
            "--format",
            case_sensitive=False,
            help="table: the text for people; json: one object (rows, kind, version, command, solver, road, laws, "
            "axes with units and levels, lift-off, columns with units and descriptions, study), for jq and scripts; "
            "ndjson: that object on one line; csv: the columns, their units and descriptions.",
        ),
    ] = Format.table,
    quiet: QuietOpt = False,
) -> None:
    """What a grid file holds (or a frequency file, or simulate's histories): its columns with
    units, the swept axes and their levels, the solver, road and laws, the version and command
    that wrote it, its rows, and lift-off.

    Examples:

    
      qcar-fast describe qcar_grid_n100.parquet
      qcar-fast describe g.parquet --format json | jq '.columns[] | [.name, .unit]'
      qcar-fast simulate -o h.parquet && qcar-fast describe h.parquet
    """
    with user_errors():
        run = store.read_run(file)
        schema = store.read_schema(file)
        rows = store.count_rows(file)
        # the lift-off flag: lifts_off per combination (grid), airborne per sample (simulate's histories)
        flag = next((name for name in ("lifts_off", "airborne") if name in schema.names), None)
        lifts = 0
        for batch in store.iter_batches(file, [flag]) if flag else ():
            lifts += int(np.count_nonzero(batch.column(0).to_numpy(zero_copy_only=False)))
    axes = run["axes"]
    if fmt is not Format.table:
        doc = _description(file, run, schema, rows, flag, lifts)
        if fmt is Format.csv:  # a file's text through the CSV sink's escaping (_csv_column)
            names = ["name", "unit", "description"]
            table = pa.table({n: [c[n] for c in doc["columns"]] for n in names})  # type: ignore[index]
            _emit(table.to_batches(), names, fmt, plain_header=True)
        else:
            typer.echo(json.dumps(doc, indent=1 if fmt is Format.json else None, ensure_ascii=True))
        return
    kind = f" ({run['kind']})" if isinstance(run.get("kind"), str) else ""  # frequency, histories (simulate)
    _say(f"{file}: {rows:,} rows{kind}, written by qcar-fast {run.get('version', '?')}")
    _say(f"command: {run.get('command') or '(library call)'}")
    from qcar_fast import report as report_mod  # the same words as report's

    if (words := report_mod.solver_words(run, precision=True)) is not None:  # none for a frequency file
        _say(f"solver: {words}")
    laws = run.get("laws", {"tire": "linear", "damper": "symmetric", "bump_stop": "none"})
    _say("road: " + report_mod.road_words(run))
    _say("laws: " + ", ".join(f"{k} = {v}" for k, v in laws.items()))
    swept = [n for n in store.axis_order(run) if len(axes[n]) > 1]
    fixed = [n for n in store.axis_order(run) if len(axes[n]) == 1]
    for name in swept:
        values = axes[name]
        _say(
            f"swept  {name} [{store.unit_label(analysis.unit(name))}]: "
            f"{len(values)} levels, {values[0]:g} .. {values[-1]:g}"
            + (f" ({', '.join(f'{v:g}' for v in values)})" if len(values) <= 8 else "")
        )
    _say("fixed  " + ", ".join(f"{n} = {axes[n][0]:g}{_unit_suffix(n)}" for n in fixed))
    share = f"{lifts:,} of {rows:,} rows ({100 * lifts / max(rows, 1):.1f} %)"
    gaussian = None if flag else report_mod.gaussian_lift_off(file)  # a frequency file's lift_off_fraction
    _say(f"lift-off: {gaussian or share}" + (f" (column {flag})" if lifts else ""))
    _say("columns:")
    width = max(len(n) for n in schema.names)
    for field in schema:
        meta = field.metadata or {}
        unit = meta.get(b"unit", b"").decode("utf-8", "replace")
        text = meta.get(b"description", b"").decode("utf-8", "replace")
        _say(f"  {field.name.ljust(width)}  [{store.unit_label(unit)}]  {text}")
    _describe_study(file, run.get("study"))


def _description(
    file: Path, run: Mapping, schema: pa.Schema, rows: int, flag: str | None, lifts: int
) -> dict[str, object]:
    """``describe --format json``: what the text lists, as one JSON object (ASCII; a file's
    strings escaped by json.dumps, so no control character reaches the terminal)."""
    from qcar_fast import report as report_mod

    def text(meta: Mapping[bytes, bytes], key: bytes) -> str:
        return meta.get(key, b"").decode("utf-8", "replace")

    axes = run["axes"]
    study = run.get("study")
    return {
        "file": str(file),
        "rows": rows,
        "kind": run.get("kind") if isinstance(run.get("kind"), str) else "grid",
        "version": run.get("version"),
        "command": run.get("command"),
        "solver": run.get("solver"),
        "road": {"words": report_mod.road_words(run), **(run.get("road") if isinstance(run.get("road"), dict) else {})},
        "laws": run.get("laws", {"tire": "linear", "damper": "symmetric", "bump_stop": "none"}),
        "axes": {
            name: {"unit": analysis.unit(name), "swept": len(axes[name]) > 1, "levels": list(axes[name])}
            for name in store.axis_order(run)
        },
        "lift_off": {"column": flag, "rows": lifts if flag else None, "words": report_mod.gaussian_lift_off(file)}
        if not flag
        else {"column": flag, "rows": lifts},
        "columns": [
            {
                "name": f.name,
                "unit": text(f.metadata or {}, b"unit"),
                "description": text(f.metadata or {}, b"description"),
            }
            for f in schema
        ],
        "study": study.get("toml") if isinstance(study, dict) and isinstance(study.get("toml"), str) else None,
    }


@app.command()
def frequency(
    ctx: typer.Context,
    n: Annotated[int, typer.Option("-n", "--n", min=1, help="Points per swept range (ends included).")] = 3,
    ms: MsOpt = None,
    mu: MuOpt = None,
    k1: K1Opt = None,
    k2: K2Opt = None,
    b1: B1Opt = None,
    b2: B2Opt = None,
    road: Annotated[
        Road,  # type: ignore[valid-type]
        typer.Option(
            case_sensitive=False,
            help="Road: iso8608 (default) adds the stationary RMS columns; any other, modes and peaks only.",
        ),
    ] = Road.iso8608,  # type: ignore[attr-defined]
    step_height: StepOpt = None,
    bump_height: BumpHOpt = None,
    bump_length: BumpLOpt = None,
    speed: SpeedOpt = None,
    road_delay: DelayOpt = None,
    sine_amplitude: SineAOpt = None,
    sine_freq: SineFOpt = None,
    gd0: Gd0Opt = None,
    road_class: ClassOpt = None,
    road_file: FileOpt = None,
    tire: TireOpt = Tire.linear,  # type: ignore[attr-defined]
    rebound_ratio: ReboundOpt = None,
    stop_gap: GapOpt = None,
    stop_k: StopKOpt = None,
    out: Annotated[
        Path | None, typer.Option("-o", "--out", help="Parquet file to write [default: qcar_frequency_n<N>.parquet].")
    ] = None,
    force: Annotated[bool, typer.Option("-f", "--force", help="Overwrite --out if it exists.")] = False,
    progress: Annotated[
        bool | None, typer.Option(help="Progress bar on stderr [default: when stderr is a terminal].")
    ] = None,
    quiet: Annotated[bool, typer.Option("-q", "--quiet", help="No progress output; the summary only.")] = False,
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
        given = _axis_options(ctx)
        study = _study(ctx, "frequency", given, config, from_file)
        physics, texts = _sweep_inputs(
            study.road, study.tire, study.axis_texts(), study.road_class, None, study.road_file
        )
        n = study.n
        spec = grid_mod.GridSpec.from_strings(texts, n, physics)
        freq_mod.check(spec)
        path = Path(study.out) if study.out is not None else Path(f"qcar_frequency_n{n}.parquet")
        show = not quiet and (sys.stderr.isatty() if progress is None else progress)
        with _progress_bar(spec.size, show) as advance:
            summary = freq_mod.write_frequency(
                spec, path, force=force, command=_command_line(), progress=advance, study=study.record()
            )
    typer.echo(
        f"{summary.rows:,} combinations in {summary.wall_s:.2f} s: {summary.rows_per_s:,.0f} combinations/s "
        "(frequency domain, closed form, linear model)"
    )
    typer.echo(f"wrote {summary.path} ({summary.file_bytes / 1e6:.1f} MB)")
    if not summary.random_road:
        typer.echo("modes and transmissibility peaks only: the RMS columns need --road iso8608")


@app.command()
def explore(
    file: FileArg,
    out: Annotated[
        Path, typer.Option("-o", "--out", help="The page to write (.html, self-contained: no server, no network).")
    ] = Path("explore.html"),
    force: Annotated[bool, typer.Option("-f", "--force", help="Overwrite --out if it exists.")] = False,
    max_points: Annotated[
        int,
        typer.Option(
            min=2,
            help="Most levels kept per swept parameter (evenly spaced in index, both ends kept); fewer if the "
            "page would exceed its 10 MB budget.",
        ),
    ] = 25,
    plotly: Annotated[
        PlotlyMode,
        typer.Option(
            case_sensitive=False,
            help="inline: plotly.js inside the page (self-contained, about 4.7 MB); cdn: a link to plotly's CDN "
            "(a small page that needs the network when opened).",
        ),
    ] = PlotlyMode.inline,
    quiet: QuietOpt = False,
) -> None:
    """An interactive explorer of a grid file in one HTML page (self-contained by default).

    Pick a metric and the two swept parameters on the axes, move a slider for each other swept
    parameter, and see the heat map with contours, the side where the wheel lifts off shaded
    red behind its boundary (tire_load_ratio_peak = 1, or the lifts_off flag); hover for values
    with units. The plot fills the window; its axes span exactly the swept range, log-spaced
    levels on log axes. The page holds plotly.js (or, with --plotly cdn, links to it) and the
    file's values at the kept levels (float32), which it lists; it stays within 10 MB.

    Examples:

    
      qcar-fast explore qcar_grid_n100.parquet -o explore.html
      qcar-fast explore big/ -o big.html --max-points 15
      qcar-fast explore g.parquet -o small.html --plotly cdn --force
    """
    from qcar_fast import explore as explore_mod

    with user_errors():
        summary = explore_mod.write_explorer(file, out, max_points, force, plotly.value)
    kept = ", ".join(f"{p} {k} of {n}" for p, (k, n) in summary.kept.items())
    size = f"{summary.page_bytes / 1e6:.1f} MB" if summary.page_bytes >= 1e6 else f"{summary.page_bytes / 1e3:.0f} kB"
    _note(f"wrote {summary.path} ({size}; levels kept: {kept})")


@app.command()
def report(
    file: FileArg,
    out: Annotated[
        Path | None,
        typer.Option("-o", "--out", help="Report folder [default: report_<name of FILE>]."),
    ] = None,
    force: Annotated[
        bool, typer.Option("-f", "--force", help="Replace the folder if an earlier report wrote it.")
    ] = False,
    quiet: QuietOpt = False,
) -> None:
    """A Markdown report of a grid file or dataset: what was swept (with units), the row count,
    whether and where the wheel lifts off, the best combination for the main metrics, the
    sensitivity table, a main-effects and a surface figure.

    Out of core: one streamed pass over the file and one slice read; the folder is written
    whole or not at all, and --force replaces only an earlier report.

    Examples:

    
      qcar-fast report g.parquet
      qcar-fast report big_sweep/ -o big_report --force
    """
    from qcar_fast import report as report_mod

    with user_errors():
        folder = report_mod.make_report(file, out, force)
    _note(f"wrote {folder / report_mod.REPORT_NAME}")


if __name__ != "__main__":  # python -m qcar_fast.cli: registered on the imported module, run below
    from qcar_fast import cli_design  # evaluate, sample, optimize: they use the options above

    cli_design.register(app)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command: click's usage errors shortened to one line as well; Ctrl-C, SIGTERM and
    SIGHUP end it with one line and exit code 128 + the signal (``_entry``), after every
    temporary file has been removed."""
    args = list(sys.argv[1:] if argv is None else argv)
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = {sig: signal.getsignal(sig) for sig in _entry.HANDLED} if in_main_thread else {}
    _entry.received.clear()
    _interrupted.clear()
    if in_main_thread:
        _entry.install()
    try:
        code = app(args=args or ["--help"], prog_name="qcar-fast", standalone_mode=False)
    except UsageErrorBase as err:
        _error(err.format_message())
        return err.exit_code
    except (typer.Abort, KeyboardInterrupt):
        _error(f"{_entry.describe()}; {_interrupted.pop('note', INTERRUPTED_NOTE)}")
        return _entry.exit_code()
    except OSError as err:
        _error(f"{err.strerror or err}: {err.filename or ''}".rstrip(": "))
        return 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if code == EXIT_INTERRUPTED:  # typer turns Ctrl-C into this exit code itself
        _error(f"{_entry.describe()}; {_interrupted.pop('note', INTERRUPTED_NOTE)}")
        return _entry.exit_code()
    return code if isinstance(code, int) else 0


def run() -> None:
    """The ``qcar-fast`` console script (``_entry.run`` is the installed one: it sets the signal
    handlers before this module's imports)."""
    code = main()
    _entry.exit_now_if_a_kernel_runs(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    from qcar_fast import cli as _imported  # cli_design imports qcar_fast.cli: run that module, commands and all

    _imported.run()
