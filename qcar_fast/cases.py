"""Load cases sharing design variables, and the objectives and constraints asked of them.

A ``Problem`` is the design variables (``design.Range``), values fixed for every case, one or
more ``Case`` (a name and a ``points.Setting``: domain, road, tire, solver, the case's own
fixed values such as a laden ``ms``), objectives and constraints.  ``Problem.evaluate`` runs
every case for every design (one engine call per case) and joins them by design: a case's
metrics are ``CASE.metric`` columns (plain names for the one unnamed case of a command line),
``worst.metric`` the maximum over the cases that have it.  Objectives name a column
(``max:`` maximises; ``worst:metric`` is ``worst.metric``); constraints are conditions in the
grammar of ``query --where`` (``analysis.constraint_sql``: the same allowlist and errors),
evaluated by the same locked DuckDB engine on the population's table.

A study of cases is TOML (``load``; the file is untrusted: ``points.read_text``)::

    [axes]                  # design variables "a:b" (":log" for log-uniform), or fixed numbers
    k1 = "10000:40000"
    b1 = "500:4000"
    [[case]]                # as many as needed; name: letters, digits, _
    name = "comfort"
    domain = "frequency"    # time (default) or frequency
    road_class = "C"        # road = "iso8608" implied; road, tire, road_seed, dt, t_end, method, metrics
    speed = 25              # any parameter: this case's value
    ms = 320
    [objectives]
    minimize = ["comfort.body_acc_wk_rms"]
    maximize = []
    [constraints]
    all = ["comfort.susp_travel_rms <= 0.015", "pothole.airborne_time <= 0"]
    [optimize]              # optional: evaluations, seed, algorithm, pop_size
    evaluations = 20000

This module evaluates and checks; the search itself is ``optimize``'s, the CLI ``cli_design``'s.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from qcar_fast import points
from qcar_fast.design import Range
from qcar_fast.engine import Physics, SolverConfig
from qcar_fast.metrics import FREQUENCY_METRICS, METRICS
from qcar_fast.model import PAPER_DT, PAPER_T_END, PARAMETERS, ROAD_AXES, TIRE_LAWS, ParameterError

MAX_STUDY_BYTES = 1 << 20  # [bytes] largest case study read
MAX_CASES = 32  # load cases one study may have
CASE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")  # a case's name: an SQL identifier
WORST = "worst"  # the pseudo-case of the maximum over cases
CASE_KEYS = ("name", "domain", "road", "tire", "road_class", "road_seed", "dt", "t_end", "method", "metrics")
TOP_TABLES = ("axes", "case", "objectives", "constraints", "optimize")
OPTIMIZE_KEYS = ("evaluations", "seed", "algorithm", "pop_size")
VIOLATED = 1e30  # the violation given to a constraint whose value is NaN or NULL (never feasible)
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(?:[.:][A-Za-z_][A-Za-z0-9_]*)*")  # names in objectives/constraints
_WORST_PREFIX = re.compile(r"\bworst:(?=[A-Za-z_])")  # worst:metric, the spelling, in a condition


@dataclass(frozen=True)
class Case:
    """One load case: its name (None: the single case of a command line) and its setting."""

    name: str | None
    setting: points.Setting

    def column(self, metric: str) -> str:
        return metric if self.name is None else f"{self.name}.{metric}"


@dataclass(frozen=True)
class Objective:
    """A column to minimise (``sign`` 1) or maximise (``sign`` -1), as the user wrote it."""

    text: str
    column: str
    sign: float

    @classmethod
    def parse(cls, text: str, columns: Sequence[str]) -> Objective:
        name, sign = text.strip(), 1.0
        if name.startswith("max:"):
            name, sign = name[4:].strip(), -1.0
        elif name.startswith("min:"):
            name = name[4:].strip()
        if name.startswith(WORST + ":"):
            name = WORST + "." + name[len(WORST) + 1 :].strip()
        if name.startswith(WORST + ".") and name not in columns and name[len(WORST) + 1 :] in columns:
            name = name[len(WORST) + 1 :]  # one case: its own column is the worst
        if name not in columns:
            metrics = [c for c in columns if c not in PARAMETERS and c != "feasible"]
            bare = name.rpartition(".")[2]
            hint = ""
            if bare in FREQUENCY_METRICS and bare not in METRICS:
                hint = f" ({bare} is a frequency-domain metric: --domain frequency)"
            raise ParameterError(f"objective {text!r}: no such metric{hint}; metrics: {', '.join(metrics)}")
        return cls(text, name, sign)


@dataclass
class Problem:
    """Design variables, fixed values, load cases, objectives and constraints."""

    variables: tuple[Range, ...]
    cases: tuple[Case, ...]
    objectives: tuple[str, ...] = ()
    constraints: tuple[str, ...] = ()
    options: dict[str, Any] = field(default_factory=dict)  # [optimize] of a study

    def __post_init__(self) -> None:
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            raise ParameterError(f"a design variable given twice: {names}")
        seen = set()
        for case in self.cases:
            if case.name in seen:
                raise ParameterError(f"two load cases are called {case.name!r}")
            seen.add(case.name)
            for v in self.variables:
                if v.name not in case.setting.axes:
                    raise ParameterError(
                        f"{v.name} is not an axis of case {case.name or ''}'s {case.setting.physics.road} road"
                    )
                if v.name in case.setting.fixed:
                    raise ParameterError(f"{v.name} is a design variable and case {case.name}'s fixed value: give one")
        self.cases = self._with_box_flags(self._with_named_metrics())
        self.columns = self._columns()
        self.parsed = tuple(Objective.parse(t, self.columns) for t in self.objectives)

    def _with_box_flags(self, cases: tuple[Case, ...]) -> tuple[Case, ...]:
        """Each time-domain case with the kernel variant its whole box needs (an asymmetric
        damper if rebound_ratio can differ from 1, the stop if stop_k can be > 0), so that every
        population of a search runs the same kernel (``points._with_flags``)."""
        from dataclasses import replace

        out = []
        for case in cases:
            if case.setting.domain == "time":
                corners = case.setting.columns({v.name: np.array([v.lo, v.hi]) for v in self.variables})
                physics = points._with_flags(case.setting.physics, corners)
                case = Case(case.name, replace(case.setting, physics=physics))
            out.append(case)
        return tuple(out)

    def _with_named_metrics(self) -> tuple[Case, ...]:
        """The cases, each time-domain case also computing the ISO 2631-1 metrics the objectives
        and constraints name for it (CASE.metric, worst.metric, or the bare name of the one
        unnamed case): ``--objective body_acc_wk_rms`` needs no ``--metrics iso2631``.  A scan
        for names only; the conditions themselves are checked by ``analysis.constraint_sql``."""
        from dataclasses import replace

        from qcar_fast import metrics as metrics_mod

        names = _NAME.findall(" ".join((*self.objectives, *self.constraints)))
        out = []
        for case in self.cases:
            solver = case.setting.solver
            wanted = set()
            for name in names:
                owner, _, metric = name.replace(":", ".").rpartition(".")
                owner = owner.removeprefix("max.").removeprefix("min.")
                mine = owner in (case.name, WORST) if owner else case.name is None
                if mine and metric in metrics_mod.ISO2631 and metric not in solver.metrics:
                    wanted.add(metric)
            if case.setting.domain == "time" and wanted:
                metrics = metrics_mod.select(",".join((*solver.metrics, *sorted(wanted))))
                case = Case(case.name, replace(case.setting, solver=replace(solver, metrics=metrics)))
            out.append(case)
        return tuple(out)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables)

    def _worst(self) -> dict[str, list[str]]:
        """metric -> its columns in the cases that have it (with two or more cases)."""
        if len(self.cases) < 2:
            return {}
        having: dict[str, list[str]] = {}
        for case in self.cases:
            for m in case.setting.metrics:
                having.setdefault(m, []).append(case.column(m))
        return having

    def _columns(self) -> tuple[str, ...]:
        out = [*self.names]
        for case in self.cases:
            out += [case.column(m) for m in case.setting.metrics]
        out += [f"{WORST}.{m}" for m in self._worst()]
        return tuple(out)

    def units(self) -> dict[str, tuple[str, str]]:
        """column -> (unit, description)."""
        out = {n: (PARAMETERS[n].unit, PARAMETERS[n].description) for n in self.names}
        for case in self.cases:
            for m, d in case.setting.definitions.items():
                where = f"load case {case.name}: " if case.name else ""
                out[case.column(m)] = (d.unit, where + d.description)
        for m in self._worst():
            d = METRICS.get(m) or FREQUENCY_METRICS[m]
            out[f"{WORST}.{m}"] = (d.unit, f"maximum over the load cases of {m}")
        return out

    def check(self) -> None:
        """Refuse, before any search, a box some case cannot run anywhere in: the solver and
        physics against the box's corners (``points.check_box``), one line naming the corner."""
        corners = {v.name: np.array([v.lo, v.hi]) for v in self.variables}
        for case in self.cases:
            try:
                points.check_box(case.setting, case.setting.columns(corners))
            except ParameterError as err:
                raise ParameterError(f"case {case.name}: {err}" if case.name else str(err)) from None

    def evaluate(self, design: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Every case for every design (rows of ``design``, one column per variable): the
        variables, each case's metrics and the worst over cases."""
        variables = {n: np.asarray(design[n], dtype=np.float64) for n in self.names}
        out = dict(variables)
        for case in self.cases:
            cols = case.setting.columns(variables)
            for m, values in case.setting.compute(cols).items():
                out[case.column(m)] = values
        for m, cols in self._worst().items():
            out[f"{WORST}.{m}"] = np.maximum.reduce([out[c] for c in cols])
        return out

    def objective_matrix(self, cols: Mapping[str, np.ndarray]) -> np.ndarray:
        """F, shape (n, n_objectives): minimised; NaN -> +inf (never preferred)."""
        f = np.stack([o.sign * np.asarray(cols[o.column], dtype=np.float64) for o in self.parsed], axis=1)
        return np.where(np.isnan(f), np.inf, f)

    def describe(self) -> dict[str, Any]:
        return {
            "variables": {v.name: v.describe() for v in self.variables},
            "cases": [{"name": c.name, **c.setting.describe()} for c in self.cases],
            "objectives": [
                {"text": o.text, "column": o.column, "sense": "min" if o.sign > 0 else "max"} for o in self.parsed
            ],
            "constraints": list(self.constraints),
        }


class Constraints:
    """The constraints of a problem, checked once and evaluated on each population's table by
    the locked DuckDB engine of ``query`` (``analysis.queries._engine``).  Use as a context manager."""

    def __init__(self, texts: Sequence[str], columns: Sequence[str]) -> None:
        self.texts = [_WORST_PREFIX.sub(WORST + ".", t) for t in texts]
        self.columns = list(columns)
        self._stack: Any = None

    def __enter__(self) -> Constraints:
        from contextlib import ExitStack

        from qcar_fast import analysis
        from qcar_fast.analysis import queries

        self._stack = ExitStack()
        self.con = self._stack.enter_context(queries._engine())
        self.sql: list[tuple[str, str]] = []
        for text in self.texts:
            try:
                self.sql.append(analysis.constraint_sql(self.con, text, self.columns))
            except ParameterError as err:
                raise ParameterError(str(err).replace("--where", "--constraint")) from None
        return self

    def __exit__(self, *exc: object) -> None:
        self._stack.close()

    def __len__(self) -> int:
        return len(self.sql)

    def evaluate(self, cols: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Violations G, shape (n, n_constraints) (<= 0 where a constraint holds), and the
        ``feasible`` flag of every row (every condition true)."""
        n = len(next(iter(cols.values())))
        if not self.sql:
            return np.zeros((n, 0)), np.ones(n, dtype=bool)
        table = pa.table({c: np.asarray(cols[c]) for c in self.columns})
        self.con.register("pop", table)
        try:
            select = ", ".join(f"COALESCE({cond}, FALSE), {viol}" for cond, viol in self.sql)
            result = self.con.execute(f"SELECT {select} FROM pop").fetchnumpy()
        finally:
            self.con.unregister("pop")
        values = list(result.values())
        conds = np.stack([np.asarray(values[2 * i], dtype=bool) for i in range(len(self.sql))], axis=1)
        g = np.stack([_floats(values[2 * i + 1]) for i in range(len(self.sql))], axis=1)
        g = np.where(np.isnan(g), VIOLATED, g)
        g = np.where(conds & (g > 0), 0.0, g)  # a strict comparison at equality and the like: the condition decides
        g = np.where(~conds & (g <= 0), np.finfo(float).tiny, g)
        return g, conds.all(axis=1)


def _floats(values: Any) -> np.ndarray:
    """A DuckDB result column as float64, NULL -> NaN."""
    if np.ma.isMaskedArray(values):
        return np.ma.filled(values.astype(np.float64), np.nan)
    return np.asarray(values, dtype=np.float64)


# --- a study of cases in TOML --------------------------------------------------------------------


def _kind(value: object) -> str:
    names = {bool: "a boolean", int: "an integer", float: "a float", str: "a string", list: "an array"}
    return names.get(type(value), "a table" if isinstance(value, dict) else "a date or time")


def _number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _strings(value: object, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        return (value,)
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ParameterError(f"{where} must be an array of strings, not {_kind(value)}")
    return tuple(value)


def make_case(name: str | None, values: Mapping[str, Any], where: str, shared: Mapping[str, float]) -> Case:
    """A Case from a [[case]] table's values (or the CLI's: the same keys)."""
    from qcar_fast import metrics as metrics_mod
    from qcar_fast import road as road_mod

    domain = values.get("domain", "time")
    if domain not in points.DOMAINS:
        raise ParameterError(f"{where}.domain: {domain!r} is not one of {', '.join(points.DOMAINS)}")
    road_class = values.get("road_class")
    default_road = "iso8608" if road_class is not None or domain == "frequency" else "step"
    road = values.get("road", default_road)
    if road not in ROAD_AXES:
        raise ParameterError(f"{where}.road: {road!r} is not one of {', '.join(ROAD_AXES)}")
    if road == "profile":
        raise ParameterError(f"{where}.road: a measured profile is not available in a case study; use the command line")
    tire = values.get("tire", "linear")
    if tire not in TIRE_LAWS:
        raise ParameterError(f"{where}.tire: {tire!r} is not one of {', '.join(TIRE_LAWS)}")
    fixed = dict(shared)
    for key, value in values.items():
        if key in CASE_KEYS:
            continue
        if key not in PARAMETERS:
            raise ParameterError(f"{where}: unknown key {key!r}; keys: {', '.join(CASE_KEYS)} and parameter names")
        if not _number(value):
            raise ParameterError(f"{where}.{key}: must be a number [{PARAMETERS[key].unit}], not {_kind(value)}")
        fixed[key] = float(value)
    if road_class is not None:
        if not isinstance(road_class, str):
            raise ParameterError(f"{where}.road_class: must be a string A..H, not {_kind(road_class)}")
        if "gd0" in values:
            raise ParameterError(f"{where}: give road_class or gd0, not both")
        fixed["gd0"] = road_mod.iso8608_gd0(road_class)
    for key in ("dt", "t_end"):
        if key in values and (not _number(values[key]) or not math.isfinite(values[key]) or values[key] <= 0):
            raise ParameterError(f"{where}.{key}: must be a number of seconds > 0")
    seed = values.get("road_seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ParameterError(f"{where}.road_seed: must be an integer >= 0")
    metrics_text = values.get("metrics", "basic")
    if isinstance(metrics_text, list):
        metrics_text = ",".join(map(str, metrics_text))
    if not isinstance(metrics_text, str):
        raise ParameterError(f"{where}.metrics: must be basic, iso2631 or a list of names")
    solver = SolverConfig(
        dt=float(values.get("dt", PAPER_DT)),
        t_end=float(values.get("t_end", PAPER_T_END)),
        method=str(values.get("method", "rk4")),
        metrics=metrics_mod.select(metrics_text),
    )
    physics = Physics(road=road, tire=tire, road_seed=seed, road_class=road_class.upper() if road_class else None)
    axes = set(points.Setting(domain, physics, solver).axes)
    foreign = [k for k in fixed if k not in axes]
    if foreign:
        raise ParameterError(f"{where}.{foreign[0]}: not a parameter of the {road} road")
    return Case(name, points.Setting(domain, physics, solver, fixed))


def load(path: str | Path) -> Problem:
    """A ``Problem`` from a study of cases (TOML, untrusted: ``points.read_text``); one line
    naming the file and key for anything it cannot use."""
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib

    path = Path(path)
    text = points.read_text(path, MAX_STUDY_BYTES)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ParameterError(f"{path}: not TOML: {err}") from None
    try:
        return _problem(data)
    except ParameterError as err:
        raise ParameterError(f"{path}: {err}") from None


def _problem(data: Mapping[str, Any]) -> Problem:
    for key in data:
        if key not in TOP_TABLES:
            raise ParameterError(f"unknown key {key!r}; a case study has {', '.join(TOP_TABLES)}")
    axes = data.get("axes", {})
    if not isinstance(axes, dict) or not axes:
        raise ParameterError('[axes] must give the design variables, e.g. k1 = "10000:40000"')
    variables, shared = [], {}
    for name, value in axes.items():
        if name not in PARAMETERS:
            raise ParameterError(f"axes.{name}: not a parameter; parameters: {', '.join(PARAMETERS)}")
        if _number(value):
            shared[name] = float(value)
            continue
        if not isinstance(value, str):
            raise ParameterError(f'axes.{name}: must be a range string "a:b" or a number, not {_kind(value)}')
        parsed = Range.parse(name, value)
        if isinstance(parsed, float):
            shared[name] = parsed
        else:
            variables.append(parsed)
    if not variables:
        raise ParameterError('[axes] has no range: a design variable is "a:b"')
    tables = data.get("case")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise ParameterError("give at least one [[case]] table")
    if len(tables) > MAX_CASES:
        raise ParameterError(f"{len(tables)} cases; at most {MAX_CASES}")
    cases = []
    for i, table in enumerate(tables):
        name = table.get("name")
        if not isinstance(name, str) or not CASE_NAME.fullmatch(name) or name == WORST:
            raise ParameterError(f"case {i + 1}: name must be letters, digits and _ (not {WORST!r}), got {name!r}")
        case_shared = {k: v for k, v in shared.items() if k not in table}
        cases.append(make_case(name, table, f"case {name}", case_shared))
    objectives = data.get("objectives", {})
    if not isinstance(objectives, dict) or any(k not in ("minimize", "maximize") for k in objectives):
        raise ParameterError("[objectives] has minimize = [...] and maximize = [...]")
    texts = [*_strings(objectives.get("minimize", []), "objectives.minimize")]
    texts += ["max:" + t for t in _strings(objectives.get("maximize", []), "objectives.maximize")]
    constraints = data.get("constraints", {})
    if not isinstance(constraints, dict) or any(k != "all" for k in constraints):
        raise ParameterError('[constraints] has all = ["...", ...]')
    options = data.get("optimize", {})
    if not isinstance(options, dict) or any(k not in OPTIMIZE_KEYS for k in options):
        raise ParameterError(f"[optimize] may have {', '.join(OPTIMIZE_KEYS)}")
    limits = _strings(constraints.get("all", []), "constraints.all")
    return Problem(tuple(variables), tuple(cases), tuple(texts), limits, dict(options))


# --- evaluated tables ---------------------------------------------------------------------------


def table(problem: Problem, cols: Mapping[str, np.ndarray], feasible: np.ndarray, run: Mapping[str, Any]) -> pa.Table:
    """The evaluated designs as a table: variables, case metrics, worst, ``feasible``; units
    and descriptions in field metadata, ``run`` in the file's."""
    import json

    from qcar_fast import store

    units = problem.units()
    fields, arrays = [], []
    for name in problem.columns:
        values = np.asarray(cols[name])
        kind = pa.bool_() if values.dtype == bool else pa.float64()
        unit, description = units[name]
        fields.append(pa.field(name, kind, nullable=False, metadata={"unit": unit, "description": description}))
        arrays.append(pa.array(values, type=kind))
    fields.append(
        pa.field(
            "feasible", pa.bool_(), nullable=False, metadata={"unit": "1", "description": "every constraint holds"}
        )
    )
    arrays.append(pa.array(np.asarray(feasible, dtype=bool)))
    meta = {store.METADATA_KEY: json.dumps(dict(run), sort_keys=True, default=float)}
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))


def run_description(problem: Problem, cols: Mapping[str, np.ndarray], kind: str, command: str | None) -> dict[str, Any]:
    """Metadata of an evaluated-cases or optimisation file; ``axes`` as ``store.read_run`` checks them."""
    from qcar_fast import store
    from qcar_fast._version import __version__

    axes = {}
    for name in problem.names:
        col = np.asarray(cols[name])
        lo, hi = (
            (float(col.min()), float(col.max())) if len(col) else (problem.variables[0].lo, problem.variables[0].hi)
        )
        axes[name] = [lo] if lo == hi else [lo, hi]
    return {
        "format_version": store.FORMAT_VERSION,
        "package": "qcar-fast",
        "version": __version__,
        "kind": kind,
        "axes": axes,
        "axis_order": list(problem.names),
        "problem": problem.describe(),
        "columns": {n: {"unit": u, "description": d} for n, (u, d) in problem.units().items()},
        "command": command,
    }
