"""A study in a file: the TOML that gives a sweep's settings, merged with the command line.

``grid --config study.toml`` and ``frequency --config study.toml`` read the same things the
options give: the number of points per range ``n``, the road and its extras, the tire law,
the axes (``[axes]``) and, for ``grid``, the solver (``[solver]``).  Layers are merged key by
key, each overriding the one before: a stored study (``--from-file OLD.parquet``), then the
config file, then the options given on the command line.  The merged study is written back as
TOML with every setting explicit (``Study.to_toml``) and stored in the output's metadata
(``Study.record``), so that ``--from-file`` can repeat the run.

The schema (every key optional)::

    n = 20                      # points per range without its own count
    road = "bump"               # step, bump, sine, iso8608, profile
    tire = "contact"            # linear, contact
    road_class = "C"            # iso8608 only (instead of axes.gd0)
    road_seed = 0               # iso8608 only, grid only
    road_file_sha256 = "..."    # profile only: the profile given with --road-file must hold these data
    [axes]                      # "a:b", "a:b:n", "a:b:n:log", "a,b,c", a list of numbers or a number
    k1 = "16000:24000:9"
    b1 = [1000, 1400, 1800]
    [solver]                    # grid only
    dt = 0.001                  # [s]
    t_end = 5.0                 # [s]
    method = "rk4"
    metrics = "basic"           # basic, iso2631, or a list of names

This module only reads, checks and merges settings: the CLI turns a ``Study`` into physics, a
grid and a solver (``cli._sweep_inputs``, ``grid.GridSpec.from_strings``); it computes and
writes nothing.  Every refusal is one ``ParameterError`` line naming the file and the key.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qcar_fast import damper_curve, engine, metrics, road, store, untrusted
from qcar_fast.grid import NUMBER, Axis
from qcar_fast.model import (
    DAMPER_LAWS,
    PAPER_DT,
    PAPER_T_END,
    PARAMETERS,
    ROAD_AXES,
    TIRE_LAWS,
    ParameterError,
    axis_names,
    default_values,
    law_axes,
    law_refusal,
    optional_laws_of,
)

COMMAND_LINE = "the command line"  # the source name of options given as options
TOP_KEYS = ("n", "road", "tire", "damper", "road_class", "road_seed", "road_file_sha256", "damper_file_sha256")
SOLVER_KEYS = ("dt", "t_end", "method", "metrics")  # keys of [solver]
# Keys a study file may not hold: a file never chooses where results go, nor a file to read
# (the road profile is named on the command line; the study may hold its sha256 to check it).
NOT_IN_FILES = {
    "out": "a study file does not choose where results go: give -o/--out on the command line",
    "road_file": "a study file names no file to read: give --road-file on the command line (the study may "
    'hold road_file_sha256 = "..." to check that it is the same profile)',
    "damper_file": "a study file names no file to read: give --damper-file on the command line (the study may "
    'hold damper_file_sha256 = "..." to check that it is the same curve)',
}


@dataclass(frozen=True)
class Command:
    """What one command takes from a study: its default road and the keys it can use."""

    name: str
    road: str  # default road
    top: tuple[str, ...]  # top-level keys it accepts
    solver: bool  # it has a [solver] table


COMMANDS: dict[str, Command] = {
    "grid": Command("grid", "step", TOP_KEYS, True),
    "frequency": Command("frequency", "iso8608", tuple(k for k in TOP_KEYS if k != "road_seed"), False),
}
DEFAULTS: dict[str, Any] = {
    "n": 3,
    "tire": "linear",
    "damper": "passive",
    "solver.dt": PAPER_DT,
    "solver.t_end": PAPER_T_END,
}
DEFAULTS |= {"solver.method": "auto", "solver.metrics": "basic"}


def _command(name: str) -> Command:
    if name not in COMMANDS:
        raise ParameterError(f"no study for command {name!r}; studies are for {', '.join(COMMANDS)}")
    return COMMANDS[name]


# ---------------------------------------------------------------------------------------------
# one layer: a TOML text, or the options given, as flat settings ("n", "axes.k1", "solver.dt")


def _kind(value: object) -> str:
    """A TOML value's type as the TOML spec names it, for messages."""
    names = {bool: "a boolean", int: "an integer", float: "a float", str: "a string", list: "an array"}
    return names.get(type(value), "a table" if isinstance(value, dict) else "a date or time")


def _number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _axis_text(value: object) -> str | None:
    """An [axes] value as the CLI's axis text (``Axis.parse``); None if of the wrong type."""
    if isinstance(value, str):
        return value
    if _number(value):
        return repr(float(value))
    if isinstance(value, list) and value and all(_number(v) for v in value):
        return ",".join(repr(float(v)) for v in value)
    return None


def _check_value(key: str, value: object) -> object:
    """One setting checked on its own (its type and its value); returns it in the form the
    merge uses (axis texts, metrics as text).  Raises ParameterError without the source."""
    if key.startswith("axes."):
        text = _axis_text(value)
        if text is None:
            raise ParameterError(f"must be a range string, a number or an array of numbers, not {_kind(value)}")
        Axis.parse(key[5:], text, 2)  # its form and values (the range count with the merged n later)
        return text
    if key in ("n", "road_seed"):
        if not isinstance(value, int) or isinstance(value, bool):
            raise ParameterError(f"must be an integer, not {_kind(value)}")
        if value < (1 if key == "n" else 0):
            raise ParameterError(f"{value} must be {'>= 1' if key == 'n' else 'an integer >= 0'}")
        return value
    if key in ("solver.dt", "solver.t_end"):
        if not _number(value):
            raise ParameterError(f"must be a number of seconds, not {_kind(value)}")
        if not math.isfinite(float(value)) or float(value) <= 0:  # type: ignore[arg-type]
            raise ParameterError(f"{value} s: must be a finite number > 0")
        return float(value)  # type: ignore[arg-type]
    if key == "solver.metrics":
        if isinstance(value, list) and all(isinstance(v, str) for v in value):
            value = ",".join(value)
        if not isinstance(value, str):
            raise ParameterError(f"must be basic, iso2631 or an array of metric names, not {_kind(value)}")
        try:
            metrics.select(value)
        except ParameterError as err:
            raise ParameterError(str(err).removeprefix("--metrics: ")) from None
        return value
    if not isinstance(value, str):
        raise ParameterError(f"must be a string, not {_kind(value)}")
    choices = {
        "road": tuple(ROAD_AXES),
        "tire": TIRE_LAWS,
        "damper": DAMPER_LAWS,
        "solver.method": tuple(engine.METHODS),
    }
    if key in choices and value not in choices[key]:
        raise ParameterError(f"{value!r} is not one of {', '.join(choices[key])}")
    if key == "road_class":
        road.iso8608_gd0(value)
        return value.strip().upper()
    if key in ("road_file_sha256", "damper_file_sha256") and (
        len(value) != 64 or any(c not in "0123456789abcdef" for c in value)
    ):
        raise ParameterError("must be 64 lowercase hexadecimal digits (sha256sum's output)")
    return value


def parse_toml(text: str, source: str, command: str = "grid") -> dict[str, Any]:
    """The settings of a study's TOML text, checked key by key.

    Parameters
    ----------
    text : str
        TOML (the schema in this module's docstring).
    source : str
        Names the text in messages (the file's path).
    command : str
        ``grid`` or ``frequency``: which keys are allowed.

    Returns
    -------
    settings : dict
        Flat keys (``n``, ``axes.k1``, ``solver.dt``); axis values as the CLI's axis text.
    """
    cmd = _command(command)
    doc = untrusted.load_toml(text, source)
    flat: dict[str, Any] = {}
    tables = ("axes", "solver") if cmd.solver else ("axes",)
    for key, value in doc.items():
        if key in tables:
            if not isinstance(value, dict):
                raise ParameterError(f"{source}: {key}: must be a table ([{key}]), not {_kind(value)}")
            for name, item in value.items():
                flat[f"{key}.{name}"] = item
        elif key in cmd.top:
            flat[key] = value
        elif key in NOT_IN_FILES:
            raise ParameterError(f"{source}: {key}: {NOT_IN_FILES[key]}")
        else:
            raise ParameterError(f"{source}: {_unknown(key, cmd)}")
    out: dict[str, Any] = {}
    for key, value in flat.items():
        table, _, name = key.partition(".")
        if table == "axes" and name not in PARAMETERS:
            raise ParameterError(f"{source}: unknown axis axes.{name}; axes: {', '.join(PARAMETERS)}")
        if table == "solver" and name not in SOLVER_KEYS:
            raise ParameterError(f"{source}: unknown key solver.{name}; [solver] takes {', '.join(SOLVER_KEYS)}")
        try:
            checked = _check_value(key, value)
        except ParameterError as err:
            raise ParameterError(f"{source}: {key}: {_without_name(str(err), name or key)}") from None
        out[key] = checked
    return out


def _unknown(key: str, cmd: Command) -> str:
    if key in PARAMETERS:
        return f"{key} is an axis: put it in the [axes] table"
    if key in SOLVER_KEYS and cmd.solver:
        return f"{key} is a solver setting: put it in the [solver] table"
    if key == "solver" or key in SOLVER_KEYS or key == "road_seed":
        return f"{key}: {cmd.name} has no such setting (the frequency sweep is closed form: no solver, no seed)"
    known = [*cmd.top, "[axes]", *(["[solver]"] if cmd.solver else [])]
    return f"unknown key {key!r}; a {cmd.name} study takes {', '.join(known)}"


def _without_name(message: str, name: str) -> str:
    """``k1: cannot read ...`` -> ``cannot read ...`` (the key is named once, in front)."""
    return message.removeprefix(f"{name}: ").removeprefix(f"{name} = ")


def load_config(path: str | os.PathLike[str], command: str = "grid") -> tuple[dict[str, Any], str]:
    """Read a ``--config`` file; return its settings (``parse_toml``) and its text."""
    path = Path(path)
    text = untrusted.read_text(path, "study", untrusted.MAX_STUDY_BYTES)
    return parse_toml(text, str(path), command), text


def stored_study(path: str | os.PathLike[str], command: str = "grid") -> dict[str, Any]:
    """The study stored in a qcar-fast file or dataset (``--from-file``), as settings; files
    without one (written before studies were stored, by a library call, or by another
    command) are refused with one line."""
    return _stored(Path(path), command)[0]


def _stored(path: Path, command: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """``stored_study`` and the file's whole run description."""
    run = store.read_run(path)
    record = run.get("study")
    if not isinstance(record, dict) or not isinstance(record.get("toml"), str):
        kind = run.get("kind", "grid")
        how = "" if not run.get("command") else f"; its command line was: {run['command']}"
        raise ParameterError(f"{path}: this {kind} file has no stored study to repeat{how}")
    if record.get("command") != command:
        raise ParameterError(
            f"{path}: its study is a {record.get('command')} study; repeat it with "
            f"qcar-fast {record.get('command')} --from-file"
        )
    return parse_toml(record["toml"], str(path), command), run


def from_options(values: Mapping[str, Any]) -> dict[str, Any]:
    """The options given on the command line (parameter name -> value, None for not given)
    as settings: axes under ``axes.``, dt, t_end, method and metrics under ``solver.``."""
    out: dict[str, Any] = {}
    for name, value in values.items():
        if value is None:
            continue
        value = value.value if hasattr(value, "value") else value  # an Enum choice
        value = str(value) if isinstance(value, os.PathLike) else value
        if name in PARAMETERS:
            out[f"axes.{name}"] = value
        elif name in SOLVER_KEYS:
            out[f"solver.{name}"] = value
        else:
            out[name] = value
    return out


# ---------------------------------------------------------------------------------------------
# the merged study


@dataclass(frozen=True)
class Study:
    """The merged settings of one run, each with the source that gave it.

    ``settings`` holds what some layer gave (flat keys, as ``parse_toml`` returns them);
    everything else takes its default.  ``axis_texts`` and the properties are the inputs of
    ``cli._sweep_inputs`` and ``GridSpec.from_strings``; ``to_toml`` and ``record`` what the
    output stores.
    """

    command: str
    settings: dict[str, Any]
    sources: dict[str, str] = field(default_factory=dict)
    config_text: str | None = None
    config_file: str | None = None
    from_file: str | None = None

    def get(self, key: str) -> Any:
        if key == "road":
            return self.settings.get("road", _command(self.command).road)
        return self.settings.get(key, DEFAULTS.get(key))

    @property
    def n(self) -> int:
        return int(self.get("n"))

    @property
    def road(self) -> str:
        return str(self.get("road"))

    @property
    def tire(self) -> str:
        return str(self.get("tire"))

    @property
    def damper(self) -> str:
        return str(self.get("damper"))

    @property
    def damper_file(self) -> Path | None:
        value = self.get("damper_file")
        return None if value is None else Path(value)

    @property
    def damper_kind(self) -> str:
        """The damper law as the kernels know it (``engine.Physics.damper_kind``): a curve named
        on the command line or by its digest, else ``damper``."""
        return "curve" if self.damper_file is not None or "damper_file_sha256" in self.settings else self.damper

    @property
    def law_axes(self) -> tuple[str, ...]:
        """The optional law axes this study's run has (``model.law_axes``)."""
        given = [k.removeprefix("axes.") for k in self.settings if k.startswith("axes.")]
        return law_axes(self.damper_kind, optional_laws_of(given))

    @property
    def road_class(self) -> str | None:
        return self.get("road_class")

    @property
    def road_seed(self) -> int | None:
        return self.get("road_seed")

    @property
    def road_file(self) -> Path | None:
        value = self.get("road_file")
        return None if value is None else Path(value)

    @property
    def out(self) -> str | None:
        return self.get("out")

    def axis_texts(self) -> dict[str, str | None]:
        """Axis name -> its text as the options give it, None where no layer gave one."""
        return {name: self.settings.get(f"axes.{name}") for name in PARAMETERS}

    def solver(self) -> engine.SolverConfig:
        """The solver settings (grid); the engine checks them against the grid later."""
        return engine.SolverConfig(
            dt=float(self.get("solver.dt")),
            t_end=float(self.get("solver.t_end")),
            method=str(self.get("solver.method")),
            metrics=metrics.select(self.get("solver.metrics")),
        )

    def resolved(self) -> dict[str, Any]:
        """Every setting the run used, explicit (defaults filled in), without the output path:
        the study that repeats this run."""
        cmd = _command(self.command)
        out: dict[str, Any] = {"n": self.n, "road": self.road, "tire": self.tire}
        if self.damper != "passive":
            out["damper"] = self.damper
        if self.damper_file is not None:
            out["damper_file_sha256"] = damper_curve.DamperCurve.from_csv(self.damper_file).sha256
        if self.road == "iso8608":
            if self.road_class is not None:
                out["road_class"] = self.road_class
            if cmd.solver:
                out["road_seed"] = self.road_seed or 0
        if self.road == "profile" and self.road_file is not None:
            # the data, not the name: a study never names a file to read (the user gives it again)
            out["road_file_sha256"] = road.ProfileRoad.from_csv(self.road_file, speed=1.0).checksum()
        for name in axis_names(self.road, self.law_axes):
            if name == "gd0" and self.road_class is not None:
                continue  # the class gives it
            if law_refusal(name, self.damper_kind):
                continue  # b1 and r: not the run's damper's (their columns hold 0 and 1)
            text = self.settings.get(f"axes.{name}")
            if text is None:
                values = default_values(self.road, name)
                text = f"{values[0]!r}:{values[1]!r}" if len(values) == 2 else repr(values[0])
            out[f"axes.{name}"] = text
        if cmd.solver:
            out["solver.dt"] = float(self.get("solver.dt"))
            out["solver.t_end"] = float(self.get("solver.t_end"))
            out["solver.method"] = str(self.get("solver.method"))
            out["solver.metrics"] = metrics_text(metrics.select(self.get("solver.metrics")))
        return out

    def to_toml(self) -> str:
        """The resolved study as TOML that ``--config`` reads back to the same run."""
        return to_toml(self.resolved(), f"qcar-fast {self.command} study, every setting explicit")

    def record(self) -> dict[str, Any]:
        """What the output's metadata stores under ``study``."""
        return {
            "command": self.command,
            "toml": self.to_toml(),
            "config": self.config_text,
            "config_file": self.config_file,
            "from_file": self.from_file,
        }


def metrics_text(names: tuple[str, ...]) -> str:
    """A metric selection as ``metrics.select`` reads it back: basic, iso2631 or a comma list."""
    if names == metrics.BASIC:
        return "basic"
    if names == (*metrics.BASIC, *metrics.ISO2631):
        return "iso2631"
    return ",".join(n for n in names if n not in metrics.BASIC)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):  # never stored, but a bool is an int
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    text = json.dumps(str(value), ensure_ascii=False)  # a TOML basic string: JSON's escapes are TOML's
    return text.replace("\x7f", "\\u007f")


def _axis_toml(text: str) -> str:
    """An axis text as TOML: a number as a float, a list as an array, a range as a string."""
    parts = [p.strip() for p in text.split(",")]
    if ":" not in text and all(NUMBER.fullmatch(p) for p in parts):
        numbers = [float(p) for p in parts]
        if all(math.isfinite(v) for v in numbers):
            return repr(numbers[0]) if len(numbers) == 1 else "[" + ", ".join(map(repr, numbers)) + "]"
    return _toml_value(text)


def to_toml(settings: Mapping[str, Any], title: str) -> str:
    """Flat settings as TOML text (top-level keys, then [axes], then [solver])."""
    lines = [f"# {title}"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in settings.items() if "." not in k]
    for table in ("axes", "solver"):
        items = [(k.partition(".")[2], v) for k, v in settings.items() if k.startswith(table + ".")]
        if items:
            lines += ["", f"[{table}]"]
            lines += [f"{k} = {_axis_toml(v) if table == 'axes' else _toml_value(v)}" for k, v in items]
    return "\n".join(lines) + "\n"


def resolve(
    command: str,
    options: Mapping[str, Any],
    config: str | os.PathLike[str] | None = None,
    from_file: str | os.PathLike[str] | None = None,
) -> Study:
    """Merge the layers of a run: the study stored in ``from_file``, then the ``config`` file,
    then the ``options`` given on the command line (``from_options`` form), each key of a later
    layer overriding the same key of an earlier one.

    Settings that came from a file are checked against the merged study here, naming the file
    and the key: an axis or road extra that does not belong to the road, a range that needs
    more points than ``n``, half a bump stop.  Options given on the command line are left to
    ``cli._sweep_inputs``, whose messages name the options.  ``road_class`` and ``axes.gd0``
    give the same thing: the later layer's wins.
    """
    _command(command)
    layers: list[tuple[str, dict[str, Any]]] = []
    config_text = None
    if from_file is not None:
        stored, _ = _stored(Path(from_file), command)
        layers.append((str(from_file), stored))
    if config is not None:
        settings, config_text = load_config(config, command)
        layers.append((str(config), settings))
    layers.append((COMMAND_LINE, dict(options)))
    merged: dict[str, Any] = {}
    sources: dict[str, str] = {}
    rank: dict[str, int] = {}
    for i, (source, settings) in enumerate(layers):
        for key, value in settings.items():
            merged[key], sources[key], rank[key] = value, source, i
    if "road_class" in merged and "axes.gd0" in merged:
        if rank["road_class"] == rank["axes.gd0"]:
            where = sources["road_class"]
            if where != COMMAND_LINE:
                raise ParameterError(f"{where}: give road_class or axes.gd0, not both")
        else:  # the later layer's choice replaces the earlier one
            drop = "road_class" if rank["road_class"] < rank["axes.gd0"] else "axes.gd0"
            del merged[drop], sources[drop]
    study = Study(
        command,
        merged,
        sources,
        config_text,
        None if config is None else str(config),
        None if from_file is None else str(from_file),
    )
    _check_files(study)
    if study.road == "profile":
        _check_profile(study)
    _check_damper_file(study)
    return study


def _check_damper_file(study: Study) -> None:
    """A measured damper curve comes from --damper-file, typed by the user, never from a file;
    where a layer holds ``damper_file_sha256``, the curve given must hold the same data."""
    want = study.settings.get("damper_file_sha256")
    source = study.sources.get("damper_file_sha256", "")
    if want is None:
        return
    if study.damper_file is None:
        raise ParameterError(
            f"{source}: the study's damper is a measured curve: give it with --damper-file PATH (a study names no "
            f"file to read; the curve's data must have sha256 {want})"
        )
    if damper_curve.DamperCurve.from_csv(study.damper_file).sha256 != want:
        raise ParameterError(
            f"--damper-file {study.damper_file}: holds other data than the study's curve (damper_file_sha256 from "
            f"{source}): the run would not be the same; give the same curve, or drop the sha256 from the study"
        )


def _check_profile(study: Study) -> None:
    """A measured road: the profile comes from --road-file, typed by the user, never from a file;
    where a layer holds ``road_file_sha256`` (a stored study, a config), the profile given must
    hold the same data."""
    want = study.settings.get("road_file_sha256")
    source = study.sources.get("road_file_sha256", "")
    if study.road_file is None:
        if want is not None:
            raise ParameterError(
                f"{source}: road = profile, a measured road: give its profile with --road-file PATH (a study names "
                f"no file to read; the profile's data must have sha256 {want})"
            )
        return  # the road's own check says --road-file is missing
    if want is not None and road.ProfileRoad.from_csv(study.road_file, speed=1.0).checksum() != want:
        raise ParameterError(
            f"--road-file {study.road_file}: holds other data than the study's profile (road_file_sha256 from "
            f"{source}): the run would not be the same; give the same profile, or drop the sha256 from the study"
        )


def _check_files(study: Study) -> None:
    """The settings that came from a file, checked against the merged study."""
    road_kind = study.road
    own = axis_names(road_kind, study.law_axes)
    road_from = study.sources.get("road", "the default")
    said = f"road = {road_kind}" + ("" if road_from == "the default" else f" (from {road_from})")
    extras = {"road_class": "iso8608", "road_seed": "iso8608", "road_file_sha256": "profile"}
    for key, source in study.sources.items():
        if source == COMMAND_LINE:
            continue
        name = key.partition(".")[2]
        if key.startswith("axes.") and name not in own:
            roads = [r for r, axes in ROAD_AXES.items() if name in axes]
            which = roads[0] + " road" if len(roads) == 1 else ", ".join(roads[:-1]) + f" and {roads[-1]} roads"
            raise ParameterError(f"{source}: {key} is an axis of the {which}, not of {said}")
        if key in extras and extras[key] != road_kind:
            raise ParameterError(f"{source}: {key} applies to road = {extras[key]} only, not to {said}")
        if key.startswith("axes."):
            try:
                Axis.parse(name, study.settings[key], study.n)
            except ParameterError as err:
                raise ParameterError(f"{source}: {key}: {_without_name(str(err), name)} (n = {study.n})") from None
    gap, stop = ("axes.stop_gap" in study.settings), ("axes.stop_k" in study.settings)
    if gap != stop:
        key = "axes.stop_gap" if gap else "axes.stop_k"
        if study.sources[key] != COMMAND_LINE:
            raise ParameterError(f"{study.sources[key]}: {key}: a bump stop needs both axes.stop_gap and axes.stop_k")
