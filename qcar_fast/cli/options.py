"""The options several commands share, and the one decorator that gives a command the axis,
road and law options of the parameter registry (``model.PARAMETERS``, ``VEHICLE_AXES``,
``ROAD_AXES``, ``LAW_AXES``).

A parameter added to the registry (with its road or law grouping) becomes an option of every
command that sweeps, simulates or evaluates (grid, simulate, frequency, sample, evaluate,
optimize) without an edit here: ``axis_options`` builds the options from the registry when the
command is defined, in the registry's order, and hands the command one ``SweepOptions``.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Annotated, Any

import typer

from qcar_fast import engine, grid, model
from qcar_fast import road as road_mod
from qcar_fast.cli.common import refuse_at_parse
from qcar_fast.laws import OPTIONAL_LAWS
from qcar_fast.model import PAPER_MIDDLE, ROAD_AXES, TIRE_LAWS, ParameterError

# The integration methods the engine offers, as CLI choices (engine.METHODS is the one list).
Method = Enum("Method", {name.replace("-", "_"): name for name in engine.METHODS}, type=str)
Road = Enum("Road", {name: name for name in ROAD_AXES}, type=str)
Tire = Enum("Tire", {name: name for name in TIRE_LAWS}, type=str)
Damper = Enum("Damper", {name: name for name in model.DAMPER_LAWS}, type=str)

# Library values the options' defaults and help state, written here so that building the
# command line loads neither pyarrow nor the sweep layers (tests/test_layering.py checks each
# against the module that owns it).
DOMAINS = ("time", "frequency")  # points.DOMAINS: what evaluate --domain computes
PARETO_X = "body_acc_rms"  # analysis.PARETO_X: plot conflict's default x metric
CHUNK_ROWS = 1 << 16  # sweep.CHUNK_ROWS: combinations per engine call and Parquet row group
PARTITION_ROWS = 1 << 20  # dataset.PARTITION_ROWS: grid rows per partition file by default

# Every axis option takes a value (255), a range of --n points (16000:24000), of its own count
# (16000:24000:5) or log-spaced (1e4:1e6:5:log), or a list (16000,20000,24000).
RANGE = "RANGE"
# Words the registry does not hold: an axis's default said otherwise than as its number, and a
# note after its help (the bump stop's two axes are given together or not at all).
DEFAULT_WORDS = {"gd0": "class C, 256e-6", "stop_gap": "no stop", "stop_k": "no stop"}
NOTES = {"stop_gap": "Needs --stop-k.", "stop_k": "Needs --stop-gap."}
NOTES |= {a: f"Needs {model.damper_options(a)}." for axes in model.DAMPER_AXES.values() for a in axes}
for _law in OPTIONAL_LAWS.values():  # the optional force laws declare their own
    DEFAULT_WORDS |= _law.default_words
    NOTES |= _law.notes


def law_option_axes() -> tuple[str, ...]:
    """Every law axis has an option: the registry's, read when the options are made."""
    return (*model.LAW_AXES, *model.OPTIONAL_LAW_AXES)


def option_name(name: str) -> str:
    """The option of axis ``name``: ``--step-height`` for step_height."""
    return "--" + name.replace("_", "-")


def _registry_default(name: str) -> str:
    values = model.PARAMETERS[name].default
    return f"{values[0]:g}:{values[1]:g}" if len(values) == 2 else f"{values[0]:g}"


def axis_help(name: str, default: str | None = None) -> str:
    """An axis option's help: the registry's description, unit and default (``default``: other
    words for it)."""
    spec = model.PARAMETERS[name]
    default = _registry_default(name) if default is None else default
    return f"{spec.description[0].upper()}{spec.description[1:]} [{spec.unit}]. Default {default}."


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
            grid.Axis.parse(self.parameter, text, 2)  # syntax, point count, ends and bounds
        except ParameterError as err:
            self.fail(str(err))  # a syntax error names the forms (grid.Axis.parse)
        return text

    def fail(self, message: str, param: object = None, ctx: object = None) -> None:
        option = option_name(self.parameter)
        refuse_at_parse(f"{option} {message}" if not message.startswith(self.parameter) else message)


def range_option(parameter: str, note: str = "", default: str | None = None) -> object:
    """A typer option of the axis form (RANGE) for ``parameter``: help ``axis_help`` (its own
    ``default`` text if given), then ``note``."""
    help_text = axis_help(parameter, default) + (f" {note}" if note else "")
    return typer.Option(metavar=RANGE, parser=RangeType(parameter), help=help_text)


def _roads_of(name: str) -> list[str]:
    return [r for r, axes in model.ROAD_AXES.items() if name in axes]


def _road_note(name: str) -> str:
    """``Road step.``, ``Roads bump, iso8608, profile.``: the roads an axis belongs to."""
    roads = _roads_of(name)
    return ("Road " if len(roads) == 1 else "Roads ") + ", ".join(roads) + "."


def _default_words(name: str, middle: bool) -> str | None:
    """An axis's default as its help says it: the registry's, a road's own default in brackets
    (``10 (iso8608: 20)``), the paper's middle case for a vehicle axis with ``middle``."""
    if name in DEFAULT_WORDS:
        return DEFAULT_WORDS[name]
    if middle and name in model.VEHICLE_AXES and name in PAPER_MIDDLE:
        return f"{PAPER_MIDDLE[name]:g}"
    base = model.PARAMETERS[name].default
    own = {r: model.default_values(r, name) for r in _roads_of(name)}
    other = [f"{r}: {v[0]:g}" for r, v in own.items() if v != base and len(v) == 1]
    if not other:
        return None
    return _registry_default(name) + " (" + ", ".join(other) + ")"


def road_axes() -> tuple[str, ...]:
    """Every road's axes, each once, in the order the roads list them."""
    return tuple(dict.fromkeys(a for axes in model.ROAD_AXES.values() for a in axes))


def _axis_annotation(name: str, middle: bool = False) -> object:
    note = _road_note(name) if name in road_axes() and name not in model.VEHICLE_AXES else NOTES.get(name, "")
    return Annotated[str | None, range_option(name, note, _default_words(name, middle))]


ROAD_CLASSES = tuple("ABCDEFGH")  # ISO 8608 road classes (road.iso8608_gd0)


def road_class_choice(value: object) -> str:
    """--road-class as a choice of A..H, any case: the class, upper case; else a usage error."""
    text = str(value).strip().upper()
    if text not in ROAD_CLASSES:
        choices = ", ".join(ROAD_CLASSES)
        refuse_at_parse(f"--road-class {value!r} is not an ISO 8608 road class; choose one of {choices}")
    return text


def complete_road_class(incomplete: str) -> list[str]:
    return [c for c in ROAD_CLASSES if c.startswith(incomplete.upper())]


RoadOpt = Annotated[Road, typer.Option(case_sensitive=False, help="Road input: " + ", ".join(model.ROAD_AXES) + ".")]  # type: ignore[valid-type]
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
RoadFileOpt = Annotated[Path | None, typer.Option(help="Measured road profile, CSV of x [m], z [m]. Road profile.")]
TireOpt = Annotated[
    Tire,
    typer.Option(case_sensitive=False, help="Tire law: linear (glued, the paper's) or contact (can leave the ground)."),
]  # type: ignore[valid-type]
DamperOpt = Annotated[
    Damper,  # type: ignore[valid-type]
    typer.Option(
        case_sensitive=False,
        help="Damper law: passive (b1 and --rebound-ratio, or --damper-file), skyhook or groundhook (Karnopp's "
        "semi-active laws, clipped to --c-min .. --c-max; b1 is then 0).",
    ),
]
DamperFileOpt = Annotated[
    Path | None,
    typer.Option(
        help="Measured damper curve, CSV of velocity [m/s], force [N] (compression negative, through (0, 0)); "
        "replaces b1 and --rebound-ratio, scaled by --damper-scale.",
    ),
]
LAW_EXTRAS: dict[str, tuple[object, object]] = {
    "damper": (DamperOpt, Damper.passive),
    "damper_file": (DamperFileOpt, None),
}  # type: ignore[attr-defined]
# The options of a road that are not axes: the road each belongs to, and its typer option.
ROAD_EXTRAS: dict[str, tuple[str, object]] = {
    "road_class": ("iso8608", ClassOpt),
    "road_seed": ("iso8608", SeedOpt),
    "road_file": ("profile", RoadFileOpt),
}


@dataclass(frozen=True)
class SweepOptions:
    """What the shared options received: each registry axis's text (None: not given), the road,
    the tire law and the road's other options (None where the command has no such option)."""

    texts: dict[str, str | None]
    road: str | None = None
    tire: str = "linear"
    road_class: str | None = None
    road_seed: int | None = None
    road_file: Path | None = None
    damper: str = "passive"
    damper_file: Path | None = None

    def given(self) -> dict[str, str]:
        """The axis options given on the command line, name -> text."""
        return {name: text for name, text in self.texts.items() if text is not None}

    def inputs(
        self,
        road: str | None = None,
        tire: str | None = None,
        texts: Mapping[str, str | None] | None = None,
        road_class: str | None = None,
        road_seed: int | None = None,
        road_file: Path | None = None,
    ) -> tuple[engine.Physics, dict[str, str | None]]:
        """Physics and axis strings (``sweep_inputs``), from these options or, where given, the
        values a study resolved from them."""
        return sweep_inputs(
            road or self.road or "step",
            tire or self.tire,
            dict(self.texts if texts is None else texts),
            road_class if road_class is not None else self.road_class,
            road_seed if road_seed is not None else self.road_seed,
            road_file if road_file is not None else self.road_file,
            damper=self.damper,
            damper_file=self.damper_file,
        )


def sweep_inputs(
    road: str,
    tire: str,
    given: dict[str, str | None],
    road_class: str | None,
    road_seed: int | None,
    road_file: Path | None,
    damper: str = "passive",
    damper_file: Path | None = None,
) -> tuple[engine.Physics, dict[str, str | None]]:
    """Physics and axis strings from the shared options; options that do not apply to the road
    are refused with one line."""
    own = model.ROAD_AXES[road]
    for name, text in given.items():
        if (
            text is not None
            and name in model.PARAMETERS
            and name not in own
            and name not in (*model.VEHICLE_AXES, *law_option_axes())
        ):
            roads = _roads_of(name)
            which = roads[0] + " road" if len(roads) == 1 else ", ".join(roads[:-1]) + f" and {roads[-1]} roads"
            raise ParameterError(f"{option_name(name)} is an axis of the {which}, not of --road {road}")
    extras = {"road_class": road_class, "road_seed": road_seed, "road_file": road_file}
    for name, value in extras.items():
        where = ROAD_EXTRAS[name][0]
        if value is not None and road != where:
            raise ParameterError(f"{option_name(name)} applies to --road {where} only, not to --road {road}")
    if (given.get("stop_gap") is None) != (given.get("stop_k") is None):
        raise ParameterError("a bump stop needs both --stop-gap [m] and --stop-k [N/m]")
    for law in OPTIONAL_LAWS.values():
        if any(given.get(axis) is not None and given.get(other) is None for axis, other in law.needs):
            raise ParameterError(law.needs_words)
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
        damper=damper,
        damper_file=str(damper_file) if damper_file is not None else None,
    )
    return physics, texts


AXES_PARAMETER = "axes"  # the parameter of a command that axis_options replaces by the generated options
AXES: Any = ...  # that parameter's default in the command's own signature (the wrapper always passes it)


def axis_options(
    road: tuple[object, object] | None = (RoadOpt, Road.step),  # type: ignore[attr-defined]
    *,
    extras: tuple[str, ...] = tuple(ROAD_EXTRAS),
    tire: bool = True,
    middle: bool = False,
    vehicle_only: bool = False,
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Give a command the shared axis options of the parameter registry, in its place.

    The command declares a parameter ``axes`` where the options go; it is replaced by, in this
    order, an option per vehicle axis (``model.VEHICLE_AXES``), ``--road`` (``road``: the annotation
    and default of the command's own road option; None for none), an option per road axis
    (every ``model.ROAD_AXES`` entry, each axis once), the road options ``extras`` of ``ROAD_EXTRAS``,
    ``--tire`` (``tire``) and an option per law axis (``law_option_axes``); with ``vehicle_only`` the
    vehicle axes alone.  ``middle``: the vehicle axes' help names the paper's middle case as
    their default (what simulate takes for an axis not given).  typer reads the options from
    the wrapper's ``__signature__`` and annotations; the wrapper calls the command with
    ``axes`` a ``SweepOptions`` of what they received."""
    laws = law_option_axes()
    names = model.VEHICLE_AXES if vehicle_only else (*model.VEHICLE_AXES, *road_axes(), *laws)
    names = tuple(dict.fromkeys(names))
    generated: dict[str, tuple[object, object]] = {n: (_axis_annotation(n, middle), None) for n in names}
    if not vehicle_only:
        block = {n: generated[n] for n in model.VEHICLE_AXES}
        if road is not None:
            block["road"] = road
        block.update({n: generated[n] for n in names if n not in model.VEHICLE_AXES and n not in laws})
        block.update({n: (ROAD_EXTRAS[n][1], None) for n in extras})
        if tire:
            block["tire"] = (TireOpt, Tire.linear)  # type: ignore[attr-defined]
            block.update(LAW_EXTRAS)
        block.update({n: generated[n] for n in laws})
        generated = block

    def decorate(command: Callable[..., Any]) -> Callable[..., Any]:
        signature = inspect.signature(command)
        before, after, found = [], [], False
        for p in signature.parameters.values():
            if p.name == AXES_PARAMETER:
                found = True
            else:
                (after if found else before).append(p)
        if not found:
            raise TypeError(f"{command.__name__} has no parameter {AXES_PARAMETER!r} for the axis options")
        kind = inspect.Parameter.KEYWORD_ONLY
        block = [inspect.Parameter(n, kind, default=d, annotation=a) for n, (a, d) in generated.items()]
        keyword = [p.replace(kind=kind) for p in (*before, *after)]

        @functools.wraps(command)
        def wrapper(**kwargs: Any) -> Any:
            values = {n: kwargs.pop(n) for n in generated}
            plain = {k: v.value if isinstance(v, Enum) else v for k, v in values.items()}
            texts = {n: plain.get(n) for n in model.PARAMETERS}
            others = {k: plain[k] for k in ("road", "tire", *extras, *LAW_EXTRAS) if k in plain}
            return command(**kwargs, axes=SweepOptions(texts, **others))

        wrapper.__signature__ = signature.replace(parameters=[*keyword[: len(before)], *block, *keyword[len(before) :]])  # type: ignore[attr-defined]
        hints = dict(getattr(command, "__annotations__", {}))
        hints.pop(AXES_PARAMETER, None)
        wrapper.__annotations__ = {**hints, **{n: a for n, (a, _) in generated.items()}}
        return wrapper

    return decorate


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
FileArg = Annotated[
    Path,
    typer.Argument(
        metavar="FILE",
        help="A Parquet file written by qcar-fast grid, or a dataset folder (grid --out DIR/): one path, taken "
        "literally (never a pattern).",
    ),
]
ForceOpt = Annotated[bool, typer.Option("-f", "--force", help="Overwrite --out if it exists.")]
SummaryQuietOpt = Annotated[bool, typer.Option("-q", "--quiet", help="No progress output; the summary only.")]
