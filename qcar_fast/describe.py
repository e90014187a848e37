"""What a qcar-fast file holds, for people and for scripts: its rows, kind, version and command,
solver, road and laws, swept and fixed axes with units and levels, lift-off, its columns with
units and descriptions, and the study it repeats (``qcar-fast describe``).

``read_description`` reads the file once (its metadata, schema, row count and lift-off flag);
``Description.as_dict`` is the JSON object, ``Description.lines`` the text.  The strings come
from the file: a caller that prints them escapes them (``escape.one_line``; json.dumps escapes
its own).  Reads only: never loads the compiler.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from qcar_fast import analysis, report, store

DEFAULT_LAWS = {"tire": "linear", "damper": "symmetric", "bump_stop": "none"}  # a file that names no laws
LIFT_FLAGS = ("lifts_off", "airborne")  # lift-off per combination (grid), per sample (simulate's histories)
LISTED_LEVELS = 8  # a swept axis of at most this many levels lists them in the text


@dataclass(frozen=True)
class Description:
    """A file as ``read_description`` read it."""

    file: Path
    run: Mapping  # the file's run description (store.read_run)
    schema: pa.Schema
    rows: int
    flag: str | None  # its lift-off column, if it has one
    lifts: int  # rows with the flag set

    def as_dict(self) -> dict[str, object]:
        """``describe --format json``: what the text lists, as one JSON-ready object."""
        run, study, flag = self.run, self.run.get("study"), self.flag
        road = run.get("road") if isinstance(run.get("road"), dict) else {}
        return {
            "file": str(self.file),
            "rows": self.rows,
            "kind": run.get("kind") if isinstance(run.get("kind"), str) else "grid",
            "version": run.get("version"),
            "command": run.get("command"),
            "solver": run.get("solver"),
            "road": {"words": report.road_words(run), **road},
            "laws": run.get("laws", DEFAULT_LAWS),
            "axes": {name: self._axis(name) for name in store.axis_order(run)},
            "lift_off": {"column": flag, "rows": self.lifts}
            if flag
            else {"column": None, "rows": None, "words": report.gaussian_lift_off(self.file)},
            "columns": [
                {"name": f.name, "unit": _meta(f, b"unit"), "description": _meta(f, b"description")}
                for f in self.schema
            ],
            "study": study.get("toml") if isinstance(study, dict) and isinstance(study.get("toml"), str) else None,
        }

    def _axis(self, name: str) -> dict[str, object]:
        """One axis for ``as_dict``: a grid's levels, or the [min, max] a points file's values span."""
        values = list(self.run["axes"][name])
        if self.run.get("kind") == "points" and len(values) > 1:
            return {"unit": analysis.unit(name), "swept": True, "levels": None, "range": values}
        return {"unit": analysis.unit(name), "swept": len(values) > 1, "levels": values}

    def lines(self) -> list[str]:
        """The text for people, one line each (unescaped)."""
        run, axes, rows = self.run, self.run["axes"], self.rows
        kind = f" ({run['kind']})" if isinstance(run.get("kind"), str) else ""  # frequency, histories (simulate)
        out = [f"{self.file}: {rows:,} rows{kind}, written by qcar-fast {run.get('version', '?')}"]
        out.append(f"command: {run.get('command') or '(library call)'}")
        if (words := report.solver_words(run, precision=True)) is not None:  # none for a frequency file
            out.append(f"solver: {words}")
        out.append("road: " + report.road_words(run))
        out.append("laws: " + ", ".join(f"{k} = {v}" for k, v in run.get("laws", DEFAULT_LAWS).items()))
        order = store.axis_order(run)
        for name in (n for n in order if len(axes[n]) > 1):
            values = axes[name]
            label = f"{name} [{store.unit_label(analysis.unit(name))}]"
            if run.get("kind") == "points":  # evaluate's axes are each variable's [min, max], not levels
                out.append(f"varied {label}: {values[0]:g} .. {values[-1]:g} over the {rows:,} points")
                continue
            listed = f" ({', '.join(f'{v:g}' for v in values)})" if len(values) <= LISTED_LEVELS else ""
            out.append(f"swept  {label}: {len(values)} levels, {values[0]:g} .. {values[-1]:g}{listed}")
        out.append("fixed  " + ", ".join(f"{n} = {axes[n][0]:g}{_unit_suffix(n)}" for n in order if len(axes[n]) == 1))
        share = f"{self.lifts:,} of {rows:,} rows ({100 * self.lifts / max(rows, 1):.1f} %)"
        gaussian = None if self.flag else report.gaussian_lift_off(self.file)  # a frequency file's lift_off_fraction
        out.append(f"lift-off: {gaussian or share}" + (f" (column {self.flag})" if self.lifts else ""))
        out.append("columns:")
        width = max(len(n) for n in self.schema.names)
        for f in self.schema:
            out.append(f"  {f.name.ljust(width)}  [{store.unit_label(_meta(f, b'unit'))}]  {_meta(f, b'description')}")
        return out + study_lines(self.file, run.get("study"))


def _meta(field: pa.Field, key: bytes) -> str:
    return (field.metadata or {}).get(key, b"").decode("utf-8", "replace")


def _unit_suffix(name: str) -> str:
    unit = analysis.unit(name)
    return "" if unit == "1" else f" {unit}"


def study_lines(file: Path, study: object) -> list[str]:
    """The study stored in a file (study.py): the settings as TOML, and where they came from."""
    if not isinstance(study, dict) or not isinstance(study.get("toml"), str):
        return ["study: none stored (the file cannot be repeated with --from-file)"]
    source = [f"--config {study['config_file']}"] if study.get("config_file") else []
    source += [f"--from-file {study['from_file']}"] if study.get("from_file") else []
    out = [
        f"study ({', '.join(source) or 'options only'}; repeat it with: "
        f"qcar-fast {study.get('command', 'grid')} --from-file {file} -o NEW):"
    ]
    out += [f"  {line}" if line else "" for line in study["toml"].splitlines()]  # a newline in a value cannot fake one
    if isinstance(study.get("config"), str):
        out.append(f"  # the config file's own text is stored too ({len(study['config'].splitlines())} lines)")
    return out


def read_description(file: Path) -> Description:
    """Read what ``describe`` reports of ``file`` (a grid, frequency or histories file, or a
    dataset folder): its metadata, schema, row count and the rows that lift off."""
    run = store.read_run(file)
    schema = store.read_schema(file)
    flag = next((name for name in LIFT_FLAGS if name in schema.names), None)
    lifts = 0
    for batch in store.iter_batches(file, [flag]) if flag else ():
        column = batch.column(0)  # a boolean column counted by pyarrow: its to_numpy would load pandas
        lifts += column.true_count if pa.types.is_boolean(column.type) else int(np.count_nonzero(column))
    return Description(Path(file), run, schema, store.count_rows(file), flag, lifts)


def describe(file: Path) -> dict[str, object]:
    """What ``file`` holds, as one JSON-ready object (``Description.as_dict``)."""
    return read_description(file).as_dict()
