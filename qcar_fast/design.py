"""Designs of experiments and global sensitivity on samples, by the field's own libraries.

``DESIGNS`` maps a design's name to the object that draws it: scipy.stats.qmc for Sobol',
Halton and Latin hypercube designs (scrambled, seeded), numpy's generator for plain random
points, and SALib's Saltelli scheme (``SALib.sample.sobol``) for Sobol' indices, whose problem
definition is stored in the design's metadata so that ``sobol_indices`` needs nothing else.
Every design is drawn in the unit cube and mapped onto the ranges (``Range.scale``): linearly,
or log-uniformly for a ``:log`` range.  No sampler or estimator is written here; SALib's
``sobol.analyze`` computes the indices and their bootstrap confidence intervals.

This module draws points and reads evaluated designs; it evaluates nothing (``points``) and
parses no CLI text beyond the range forms of ``grid`` (``grid.Axis.parse``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from qcar_fast.model import PARAMETERS, ParameterError

MAX_SAMPLES = 10_000_000  # rows a design may have
SOBOL_RESAMPLES = 100  # bootstrap resamples of SALib's confidence intervals
CONF_LEVEL = 0.95  # confidence level of the intervals


def require(module: str) -> Any:
    """Import an optional dependency, or refuse with one line saying what to install."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        raise ParameterError(f"this needs {top}: pip install '.[design]' in the qcar-fast clone") from None


@dataclass(frozen=True)
class Range:
    """A design variable: its name and the interval it spans [SI units], log-uniform if ``log``."""

    name: str
    lo: float
    hi: float
    log: bool = False

    @classmethod
    def parse(cls, name: str, text: str) -> Range | float:
        """``a:b`` (uniform), ``a:b:log`` or ``a:b:n:log`` (log-uniform; n is ignored) as a
        Range; one value as that float.  The forms and bounds of ``grid.Axis.parse``."""
        from qcar_fast.grid import Axis

        axis = Axis.parse(name, text, 2)  # syntax, bounds, log ends > 0
        if ":" not in text:
            if len(axis.values) != 1:
                raise ParameterError(f"{name}: a design variable is a range a:b (or a:b:log), not a list {text!r}")
            return axis.values[0]
        log = text.strip().lower().endswith("log")
        return cls(name, min(axis.values), max(axis.values), log)

    def scale(self, u: np.ndarray) -> np.ndarray:
        """Unit-cube coordinates u in [0, 1) -> values in [lo, hi]."""
        if self.log:
            a, b = math.log(self.lo), math.log(self.hi)
            return np.exp(a + u * (b - a))
        return self.lo + u * (self.hi - self.lo)

    def unit(self, x: np.ndarray) -> np.ndarray:
        """The inverse of ``scale``."""
        if self.log:
            a, b = math.log(self.lo), math.log(self.hi)
            return (np.log(x) - a) / (b - a)
        return (np.asarray(x) - self.lo) / (self.hi - self.lo)

    def describe(self) -> dict[str, Any]:
        return {
            "lo": self.lo,
            "hi": self.hi,
            "scale": "log" if self.log else "linear",
            "unit": PARAMETERS[self.name].unit,
        }


def _qmc(engine: Any, d: int, seed: int | None, **kwargs: Any) -> Any:
    try:
        return engine(d, rng=seed, **kwargs)
    except TypeError:  # scipy < 1.15 calls it seed
        return engine(d, seed=seed, **kwargs)


def _power_of_two(n: int) -> bool:
    return n > 0 and n & (n - 1) == 0


class QmcDesign:
    """A scipy.stats.qmc engine, scrambled and seeded."""

    def __init__(self, name: str, engine_name: str, note: str) -> None:
        self.name = name
        self.engine_name = engine_name
        self.note = note

    def rows(self, n: int, d: int) -> int:
        return n

    def unit_sample(self, n: int, d: int, seed: int | None, options: Mapping[str, Any]) -> np.ndarray:
        from scipy.stats import qmc

        engine = _qmc(getattr(qmc, self.engine_name), d, seed, scramble=True)
        if self.name == "sobol" and _power_of_two(n):
            return engine.random_base2(int(math.log2(n)))
        import warnings

        with warnings.catch_warnings():  # the balance note is the caller's (``check``)
            warnings.simplefilter("ignore", UserWarning)
            return engine.random(n)

    def record(self, ranges: Sequence[Range], n: int, options: Mapping[str, Any]) -> dict[str, Any]:
        return {"library": f"scipy.stats.qmc.{self.engine_name}(scramble=True)"}


class RandomDesign:
    """Independent uniform points (numpy's default generator, seeded)."""

    name = "random"
    note = "independent uniform points, numpy.random.default_rng(seed)"

    def rows(self, n: int, d: int) -> int:
        return n

    def unit_sample(self, n: int, d: int, seed: int | None, options: Mapping[str, Any]) -> np.ndarray:
        return np.random.default_rng(seed).random((n, d))

    def record(self, ranges: Sequence[Range], n: int, options: Mapping[str, Any]) -> dict[str, Any]:
        return {"library": "numpy.random.default_rng"}


class SaltelliDesign:
    """SALib's Saltelli scheme for Sobol' indices: N*(D + 2) rows, N*(2D + 2) with second order."""

    name = "saltelli"
    note = "SALib.sample.sobol (Saltelli's scheme) for sensitivity --method sobol; -n is the base sample N"

    def rows(self, n: int, d: int) -> int:
        return n * (2 * d + 2)  # upper bound; the exact count depends on second_order

    def unit_sample(self, n: int, d: int, seed: int | None, options: Mapping[str, Any]) -> np.ndarray:
        sobol = require("SALib.sample.sobol")
        import warnings

        problem = {"num_vars": d, "names": [f"x{i}" for i in range(d)], "bounds": [[0.0, 1.0]] * d}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return sobol.sample(problem, n, calc_second_order=bool(options.get("second_order")), scramble=True,
                                seed=seed)  # fmt: skip

    def record(self, ranges: Sequence[Range], n: int, options: Mapping[str, Any]) -> dict[str, Any]:
        second = bool(options.get("second_order"))
        return {
            "library": "SALib.sample.sobol.sample(scramble=True)",
            "salib_problem": {
                "num_vars": len(ranges),
                "names": [r.name for r in ranges],
                "bounds": [[r.lo, r.hi] for r in ranges],  # sampled in log space where scales says so
                "scales": ["log" if r.log else "linear" for r in ranges],
            },
            "base_samples": n,
            "calc_second_order": second,
            "rows_expected": n * (2 * len(ranges) + 2 if second else len(ranges) + 2),
        }


# Designs: name -> the object that draws it.
DESIGNS: dict[str, Any] = {
    d.name: d
    for d in (
        QmcDesign("sobol", "Sobol", "scrambled Sobol' sequence (balanced when -n is a power of 2)"),
        QmcDesign("halton", "Halton", "scrambled Halton sequence"),
        QmcDesign("lhs", "LatinHypercube", "Latin hypercube, scrambled"),
        RandomDesign(),
        SaltelliDesign(),
    )
}


@dataclass
class Sample:
    """A drawn design: its columns, and the record stored under ``design`` in its metadata."""

    columns: dict[str, np.ndarray]
    record: dict[str, Any]
    notes: list[str]


def sample(
    design: str,
    n: int,
    ranges: Sequence[Range],
    fixed: Mapping[str, float] | None = None,
    seed: int | None = 0,
    second_order: bool = False,
) -> Sample:
    """Draw ``design`` over ``ranges``; ``fixed`` columns are constant.

    Parameters
    ----------
    design : str
        A key of ``DESIGNS``.
    n : int
        Points (Saltelli: the base sample N; the design has N*(D + 2) rows, N*(2D + 2) with
        ``second_order``).
    ranges : sequence of Range
        The design variables, at least one.
    seed : int or None
        Seed of the scrambling or generator (None: fresh entropy, not repeatable).

    Returns
    -------
    Sample
        Columns (float64, shape (rows,)) of the variables, then the fixed values.
    """
    if design not in DESIGNS:
        raise ParameterError(f"unknown design {design!r}; designs: {', '.join(DESIGNS)}")
    if not ranges:
        raise ParameterError("a design needs at least one range, e.g. --k1 16000:24000")
    names = [r.name for r in ranges]
    if len(set(names)) != len(names):
        raise ParameterError(f"a design variable given twice: {names}")
    if n < 1:
        raise ParameterError(f"-n {n}: must be >= 1")
    d = len(ranges)
    maker = DESIGNS[design]
    if maker.rows(n, d) > MAX_SAMPLES:
        raise ParameterError(f"{maker.rows(n, d):,} rows is more than the {MAX_SAMPLES:,} a design may have")
    notes = []
    if design in ("sobol", "saltelli") and not _power_of_two(n):
        balanced = 1 << n.bit_length()
        notes.append(
            f"note: -n {n} is not a power of 2: a Sobol' sequence is balanced at powers of 2 (e.g. {balanced})"
        )
    options = {"second_order": second_order}
    u = np.asarray(maker.unit_sample(n, d, seed, options), dtype=np.float64)
    columns = {r.name: r.scale(u[:, i]) for i, r in enumerate(ranges)}
    for name, value in (fixed or {}).items():
        if name in columns:
            raise ParameterError(f"{name} is both a design variable and a fixed value")
        columns[name] = np.full(len(u), float(value))
    record = {
        "design": design,
        "description": maker.note,
        "n": n,
        "rows": len(u),
        "seed": seed,
        "variables": {r.name: r.describe() for r in ranges},
        "fixed": dict(fixed or {}),
        **maker.record(ranges, n, options),
    }
    return Sample(columns, record, notes)


def write_sample(s: Sample, path: Path, force: bool, command: str | None) -> None:
    """A design as a points file: Parquet (the design in the metadata under ``design``) or CSV
    (units in the header), written atomically."""
    import json

    from qcar_fast import store, tables

    store.check_writable(path, force)
    store.check_suffix(path, (".parquet", ".csv"), "designs")
    names = list(s.columns)
    fields = [store._field(n, PARAMETERS[n].unit, PARAMETERS[n].description) for n in names]
    run = {"kind": "design", "package": "qcar-fast", "design": s.record, "command": command}
    meta = {store.METADATA_KEY: json.dumps(run, sort_keys=True)}
    table = store.table(s.columns, pa.schema(fields, metadata=meta))
    tables.write_table(table, path, force)


# --- Sobol' indices of an evaluated Saltelli design ----------------------------------------------


def design_record(run: Mapping[str, Any], path: Path) -> dict[str, Any]:
    """The Saltelli design an evaluated file came from (its metadata), or a one-line refusal."""
    record = run.get("design")
    if not isinstance(record, dict) or record.get("design") != "saltelli" or "salib_problem" not in record:
        raise ParameterError(
            f"{path}: --method sobol needs an evaluated Saltelli design (qcar-fast sample --design saltelli, then "
            "qcar-fast evaluate); this file has no Saltelli design in its metadata"
        )
    problem = record["salib_problem"]  # metadata is untrusted: check what SALib will be given
    names = problem.get("names") if isinstance(problem, dict) else None
    bounds = problem.get("bounds") if isinstance(problem, dict) else None
    ok = (
        isinstance(names, list)
        and 0 < len(names) <= len(PARAMETERS)
        and all(isinstance(n, str) and n in PARAMETERS for n in names)
        and problem.get("num_vars") == len(names)
        and isinstance(bounds, list)
        and len(bounds) == len(names)
        and all(isinstance(b, list) and len(b) == 2 and all(_finite(v) for v in b) for b in bounds)
        and isinstance(record.get("calc_second_order"), bool)
        and isinstance(record.get("rows_expected"), int)
        and not isinstance(record.get("rows_expected"), bool)
    )
    if not ok:
        raise ParameterError(f"{path}: damaged Saltelli design record in its metadata")
    return record


def _finite(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def sobol_indices(
    path: str | Path,
    metrics: Sequence[str] | None = None,
    second_order: bool = False,
    seed: int | None = 0,
    num_resamples: int = SOBOL_RESAMPLES,
) -> pa.Table:
    """First-order and total Sobol' indices with bootstrap confidence intervals (SALib
    ``sobol.analyze``), per metric of an evaluated Saltelli design, and second-order ones when
    asked (the design must have been drawn with them).

    Returns
    -------
    pyarrow.Table
        One row per (metric, parameter): ``first_order``, ``first_order_conf``, ``total``,
        ``total_conf`` (half-widths of the ``CONF_LEVEL`` intervals); with ``second_order``,
        rows for each pair ``a,b`` with ``second_order`` and ``second_order_conf``.
    """
    from qcar_fast import analysis, store

    sa = require("SALib.analyze.sobol")
    path = Path(path)
    run = store.read_run(path)
    record = design_record(run, path)
    problem = {k: record["salib_problem"][k] for k in ("num_vars", "names", "bounds")}
    if second_order and not record.get("calc_second_order"):
        raise ParameterError(f"{path}: second-order indices need a design drawn with them (sample --second-order)")
    rows = store.count_rows(path)
    if rows != record.get("rows_expected"):
        raise ParameterError(
            f"{path}: {rows:,} rows, but its Saltelli design has {record.get('rows_expected')}: rows lost or added"
        )
    chosen = list(metrics) if metrics else [m for m in analysis.file_metrics(path)]
    for m in chosen:
        analysis.require_metric(m, "--metrics", path)
    table = store.read_table(path, chosen)
    out: dict[str, list] = {
        k: [] for k in ("metric", "parameter", "first_order", "first_order_conf", "total", "total_conf")
    }
    if second_order:
        out |= {"second_order": [], "second_order_conf": []}
    names = problem["names"]
    import warnings

    for m in chosen:
        y = table.column(m).to_numpy().astype(np.float64)
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            if np.all(np.isfinite(y)) and np.var(y) > 0:
                res = sa.analyze(problem, y, calc_second_order=bool(record.get("calc_second_order")),
                                 num_resamples=num_resamples, conf_level=CONF_LEVEL, seed=seed)  # fmt: skip
            else:  # NaN somewhere (settling never reached) or a constant metric: no indices
                res = None
        nan = np.full(len(names), np.nan)
        for i, p in enumerate(names):
            out["metric"].append(m)
            out["parameter"].append(p)
            for key, col in (
                ("S1", "first_order"),
                ("S1_conf", "first_order_conf"),
                ("ST", "total"),
                ("ST_conf", "total_conf"),
            ):
                out[col].append(float((res[key] if res is not None else nan)[i]))
            if second_order:
                out["second_order"].append(math.nan)
                out["second_order_conf"].append(math.nan)
        if second_order:
            for i in range(len(names)):
                for j in range(i + 1, len(names)):
                    out["metric"].append(m)
                    out["parameter"].append(f"{names[i]},{names[j]}")
                    for col in ("first_order", "first_order_conf", "total", "total_conf"):
                        out[col].append(math.nan)
                    out["second_order"].append(float(res["S2"][i, j]) if res is not None else math.nan)
                    out["second_order_conf"].append(float(res["S2_conf"][i, j]) if res is not None else math.nan)
    return pa.table(out)
