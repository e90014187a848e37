"""Questions asked of a grid file: queries, sensitivity indices, Pareto fronts.

Reads result files through ``store``, computes, returns pyarrow tables and plain dicts; it
never integrates (``grid``) and never draws (``plots``).  Memory stays bounded whatever the
file's size: a query streams row groups through DuckDB and hands its result on in batches;
sensitivity, main effects and the report's optima stream the rows in blocks and keep only the
sums of the exact ANOVA (``stream_sums``: 16 * sum_i N / n_i bytes per metric for N rows and
n_i levels of axis i); a surface reads only its slice (``load_slice``).  ``load_grid``'s arrays
(one whole column on access) are for grids that fit in memory.

A query's ``where`` is user text, treated as data: DuckDB's parser turns it into a tree, every
node of which must be one of a short list of expression kinds over the file's own columns
(``WHERE_FUNCTIONS`` and the comparisons, connectives and arithmetic of ``_where_sql``); the SQL
that runs is rebuilt from that tree, never the text itself, in a DuckDB connection whose file,
network and extension access is off and whose settings are locked before the text is seen,
under a memory limit (``QUERY_MEMORY_LIMIT``) and a time limit (``QUERY_TIME_LIMIT_S``).
"""

from __future__ import annotations

import json
import math
import os
import re
import secrets
import shutil
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from qcar_fast import store, untrusted
from qcar_fast.metrics import FREQUENCY_METRICS, ISO2631, METRIC_NAMES, METRICS
from qcar_fast.model import PARAMETERS, ROAD_AXES, ParameterError

# Metrics that sensitivity analysis covers: continuous ones (lifts_off is a flag).
# continuous metrics of grid files and of frequency files (the flag lifts_off is not one)
SENSITIVITY_METRICS = tuple(dict.fromkeys([*(m for m in METRIC_NAMES if m != "lifts_off"), *FREQUENCY_METRICS]))
PARETO_X = "body_acc_rms"  # comfort axis of the conflict diagram (the paper's Figure 1)
EFFECT_METRICS = (
    "body_acc_peak",
    "body_acc_rms",
    "susp_travel_peak",
    "tire_rebound_peak",
    "tire_defl_rms",
    "tire_load_ratio_peak",
)  # default panels of `plot effects`
FREQUENCY_EFFECT_METRICS = (
    "body_freq",
    "wheel_freq",
    "body_acc_wk_rms",
    "susp_travel_rms",
    "tire_load_ratio_rms",
    "lift_off_fraction",
)  # default panels of `plot effects` on a frequency file (those of them it has)

QUERY_BATCH_ROWS = 1 << 16  # rows per batch read from the file and handed on (one row group)
QUERY_MEMORY_LIMIT = "256MiB"  # DuckDB's memory_limit; a sort beyond it spills to a private temp folder
QUERY_THREADS = 2  # DuckDB worker threads (the file comes in as one stream; more do not help)
QUERY_TIME_LIMIT_S = 300.0  # [s] engine time one query may take (reading, filtering, sorting)
WHERE_MAX_CHARS = 10_000  # longer --where text is refused before it is parsed
# Scalar functions --where may call: arithmetic and comparisons of numbers, nothing that reads,
# writes, sleeps, makes strings or tables.
WHERE_FUNCTIONS = frozenset(
    {
        "abs", "sign", "sqrt", "cbrt", "exp", "ln", "log", "log2", "log10", "pow", "power",
        "floor", "ceil", "ceiling", "round", "trunc", "sin", "cos", "tan", "asin", "acos",
        "atan", "atan2", "sinh", "cosh", "tanh", "degrees", "radians", "pi", "greatest",
        "least", "isnan", "isinf", "isfinite", "nullif",
    }
)  # fmt: skip
_ARITHMETIC = frozenset({"+", "-", "*", "/", "//", "%", "**", "^"})  # infix operators, as DuckDB names them
_COMPARISONS = {
    "COMPARE_EQUAL": "=",
    "COMPARE_NOTEQUAL": "<>",
    "COMPARE_LESSTHAN": "<",
    "COMPARE_GREATERTHAN": ">",
    "COMPARE_LESSTHANOREQUALTO": "<=",
    "COMPARE_GREATERTHANOREQUALTO": ">=",
    "COMPARE_DISTINCT_FROM": "IS DISTINCT FROM",
    "COMPARE_NOT_DISTINCT_FROM": "IS NOT DISTINCT FROM",
}
_CAST_TYPES = frozenset({"double", "float", "float8", "float4", "real", "boolean", "bool", "integer", "int", "bigint"})
# A number literal as DuckDB's parser passes it on (a leading minus folded in); no underscores.
_DECIMAL = re.compile(r"-?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_SOURCE = "grid"  # the name the file's stream is registered under in the query engine
_WHERE_PREFIX = "SELECT 1 WHERE "  # the text is parsed as the condition of this statement
MAX_LIMIT = 2**63 - 1  # the largest --limit: DuckDB's LIMIT takes a BIGINT
# literals DuckDB parses as a function call of its own: named for what the user typed
_LITERALS = {
    "struct_pack": "a struct literal ({'a': 1})",
    "row": "a row or struct value (row(...), (a, b))",
    "list_value": "a list literal ([1, 2])",
    "map": "a map literal (map {...})",
}
_WHERE_ALLOWED = (
    "--where is one condition over the file's columns: comparisons, and/or/not, + - * / % **, "
    "between, in (...), is [not] null, case, casts to numbers, and functions such as abs, sqrt, ln"
)


def unit(column: str) -> str:
    """SI unit of a column of a grid file."""
    spec = PARAMETERS.get(column) or METRICS.get(column) or FREQUENCY_METRICS.get(column)
    if spec is None:
        raise ParameterError(f"unknown column {column!r}")
    return spec.unit


def middle_level(levels: Sequence[float] | np.ndarray) -> float:
    """The one default level of a swept parameter: of its n sorted levels the ((n - 1) // 2)-th,
    the middle for odd n and the lower of the two middle ones for even n (100 levels over
    35..45 kg: 39.9495 kg).  Always a real level.  ``plot surface``, ``plot pareto``, ``plot
    carpet``, ``report`` and the explorer's sliders all start there."""
    values = np.sort(np.asarray(levels, dtype=np.float64))
    if values.size == 0:
        raise ParameterError("a parameter without levels has no middle level")
    return float(values[(values.size - 1) // 2])


def log_spaced(levels: Sequence[float] | np.ndarray) -> bool:
    """True for an axis of >= 3 positive levels spaced evenly in log, not in linear scale (a
    ``a:b:n:log`` range): figures and the explorer draw it on a log axis."""
    v = np.sort(np.asarray(levels, dtype=np.float64))
    if len(v) < 3 or v[0] <= 0:
        return False
    return bool(np.allclose(np.diff(np.log(v)), np.log(v[1] / v[0])) and not np.allclose(np.diff(v), v[1] - v[0]))


def require_metric(name: str, what: str = "metric", path: str | Path | None = None) -> None:
    """Refuse a name that is not one of the continuous metrics, or with ``path`` not one of
    that file's (``file_metrics``); the error lists the valid names (the file's own)."""
    if path is not None:
        _refuse_histories(Path(path), store.read_run(path))
        valid = file_metrics(path)
        if name not in valid:
            why = "is not a metric of this file" if name in SENSITIVITY_METRICS else "is not a metric"
            hint = " (grid files have it with --metrics iso2631)" if name in ISO2631 else ""
            raise ParameterError(f"{what} {name!r} {why}{hint}; its metrics: {', '.join(valid) or 'none'}")
    elif name not in SENSITIVITY_METRICS:
        raise ParameterError(f"{what} {name!r} is not a metric; metrics: {', '.join(SENSITIVITY_METRICS)}")


def _ident(name: str) -> str:
    """A quoted SQL identifier (sqlite-utils quotes every identifier it builds; so do we)."""
    return '"' + name.replace('"', '""') + '"'


def _short(text: str, n: int = 60) -> str:
    return repr(text if len(text) <= n else text[: n - 3] + "...")


def _one_line(err: BaseException) -> str:
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    first = lines[0] if lines else type(err).__name__
    return first if len(first) <= 300 else first[:297] + "..."


# --- --where: one boolean expression, parsed, checked node by node and rebuilt -------------------


def _strip_locations(node: Any) -> Any:
    if isinstance(node, dict):
        return {k: _strip_locations(v) for k, v in node.items() if not k.startswith("query_location")}
    if isinstance(node, list):
        return [_strip_locations(v) for v in node]
    return node


def _serialize(con: Any, sql: str) -> dict[str, Any]:
    """DuckDB's parse tree of ``sql`` as JSON (parsed only, never run); the text is a bound
    parameter of the call, so it cannot change the call itself."""
    raw = con.execute("SELECT json_serialize_sql(?)", [sql]).fetchall()[0][0]
    return json.loads(raw)


def where_sql(con: Any, text: str, columns: Sequence[str]) -> tuple[str, set[str]]:
    """Check ``text`` is one boolean expression over ``columns`` and rebuild it as SQL.

    Parameters
    ----------
    con : duckdb.DuckDBPyConnection
        Used for its parser only.
    text : str
        The user's condition, e.g. ``k1 > 20000 and lifts_off == false``.
    columns : sequence of str
        The file's columns; names match case-insensitively, as in SQL.

    Returns
    -------
    sql : str
        The condition rebuilt from its parse tree, every identifier quoted.
    used : set of str
        The columns it reads.
    """
    if len(text) > WHERE_MAX_CHARS:
        raise ParameterError(f"--where is {len(text):,} characters long; at most {WHERE_MAX_CHARS:,}")
    try:
        tree = _serialize(con, _WHERE_PREFIX + text)
        skeleton = _serialize(con, _WHERE_PREFIX + "TRUE")
    except RecursionError:
        raise ParameterError(f"--where {_short(text)}: nested too deeply") from None
    if tree.get("error"):
        if tree.get("error_type") == "parser":
            raise ParameterError(f"--where {_short(text)}: {_parser_words(str(tree.get('error_message', '')))}")
        raise ParameterError(
            f"--where {_short(text)}: not one expression (statements are not allowed); {_WHERE_ALLOWED}"
        )
    statements = tree.get("statements") or []
    if len(statements) != 1:
        raise ParameterError(f"--where {_short(text)}: one expression only, not several statements (';')")
    statement = _strip_locations(statements[0])
    node = statement.get("node") or {}
    if node.get("type") != "SELECT_NODE":
        raise ParameterError(f"--where {_short(text)}: UNION, EXCEPT and the like are not allowed; {_WHERE_ALLOWED}")
    condition = node.get("where_clause")
    names = {c.lower(): c for c in columns}
    used: set[str] = set()
    try:
        sql = _Rebuild(names, used, columns).expr(condition)
    except RecursionError:
        raise ParameterError(f"--where {_short(text)}: nested too deeply") from None
    rest = {**statement, "node": {k: v for k, v in node.items() if k != "where_clause"}}
    want = _strip_locations(skeleton["statements"][0])
    want = {**want, "node": {k: v for k, v in want["node"].items() if k != "where_clause"}}
    if rest != want:  # anything after the condition: ORDER BY, LIMIT, GROUP BY, WINDOW, ...
        raise ParameterError(
            f"--where {_short(text)}: only a condition, no clauses after it (use --sort and --limit); " + _WHERE_ALLOWED
        )
    return sql, used


def constraint_sql(con: Any, text: str, columns: Sequence[str]) -> tuple[str, str]:
    """A constraint of ``optimize`` in the grammar of ``--where`` (``where_sql``: the same checks
    and errors): the condition, and an expression > 0 by how much it is violated, <= 0 where it
    holds (pymoo's convention).  ``a <= b`` and ``a < b`` give a - b, ``a >= b`` and ``a > b``
    give b - a, an ``and`` of such the greatest of theirs; any other condition 0 or 1."""
    sql, _ = where_sql(con, text, columns)
    condition = _strip_locations(_serialize(con, _WHERE_PREFIX + text)["statements"][0])["node"]["where_clause"]
    rebuild = _Rebuild({c.lower(): c for c in columns}, set(), columns)

    def violation(node: dict) -> str | None:
        op = _COMPARISONS.get(node.get("type", ""))
        if node.get("class") == "COMPARISON" and op in ("<", "<=", ">", ">="):
            left, right = rebuild.expr(node.get("left")), rebuild.expr(node.get("right"))
            return f"(CAST({left} AS DOUBLE) - {right})" if op in ("<", "<=") else f"(CAST({right} AS DOUBLE) - {left})"
        if node.get("class") == "CONJUNCTION" and node.get("type") == "CONJUNCTION_AND":
            parts = [violation(c) for c in node.get("children") or []]
            return None if None in parts else "greatest(" + ", ".join(parts) + ")"  # type: ignore[arg-type]
        return None

    return sql, violation(condition) or f"(CASE WHEN {sql} THEN 0.0 ELSE 1.0 END)"


def _parser_words(message: str) -> str:
    """DuckDB's parser message as words for a --where: what is wrong with the text, and what to
    write instead (not a setting the user cannot change, nor the statement the text is put in)."""
    if "expression depth" in message.lower():
        return (
            "nested too deeply (more than 1000 brackets, signs or operators inside one another); write the "
            'condition flatter, e.g. "k1 > 20000 and (b1 < 1500 or mu > 40)"'
        )
    message = message.split("\n")[0].removeprefix("Parser Error: ")
    message = message.replace('at or near "WHERE"', "at its start").replace("at end of input", "at its end")
    return f'cannot read it ({message}); write one condition, e.g. "k1 > 20000 and not lifts_off"'


class _Rebuild:
    """SQL text from an allowed parse tree; anything not allowed is a one-line refusal."""

    def __init__(self, names: Mapping[str, str], used: set[str], columns: Sequence[str]) -> None:
        self.names = names
        self.used = used
        self.columns = columns

    def refuse(self, what: str) -> ParameterError:
        return ParameterError(f"--where: {what} is not allowed; {_WHERE_ALLOWED}")

    def expr(self, node: Any) -> str:
        if not isinstance(node, dict):
            raise self.refuse("this expression")
        if node.get("alias"):
            raise self.refuse("an alias")
        kind = node.get("class")
        method = getattr(self, f"_{str(kind).lower()}", None)
        if kind not in _NODE_CLASSES or method is None:
            raise self.refuse(_NODE_WORDS.get(str(kind), f"a {str(kind).lower()} expression"))
        return method(node)

    def _column_ref(self, node: dict) -> str:
        parts = node.get("column_names") or []
        dotted = self.names.get(".".join(map(str, parts)).lower())  # a load case's CASE.metric column
        if len(parts) != 1 and dotted is None:
            raise self.refuse(f"the qualified name {'.'.join(map(str, parts))!r}")
        name = dotted or self.names.get(str(parts[0]).lower())
        if name is None:
            raise ParameterError(f'--where: column "{parts[0]}" not found; columns are: {", ".join(self.columns)}')
        self.used.add(name)
        return _ident(name)

    def _constant(self, node: dict) -> str:
        literal = node.get("literal") or {}
        kind, text = literal.get("kind"), str(literal.get("text", ""))
        if kind in ("INTEGER", "NUMERIC") and _DECIMAL.fullmatch(text):
            return text
        if kind in ("INTEGER", "NUMERIC") and "_" in text:
            raise self.refuse(f"the number {text!r} (digit-group underscores)")
        if kind == "BOOLEAN" and text.lower() in ("true", "false"):
            return text.upper()
        if kind == "NULL_LITERAL":
            return "NULL"
        if kind == "STRING":
            return "'" + text.replace("'", "''") + "'"
        raise self.refuse(f"the constant {text!r}")

    def _comparison(self, node: dict) -> str:
        op = _COMPARISONS.get(node.get("type", ""))
        if op is None:
            raise self.refuse(f"the comparison {node.get('type')}")
        return f"({self.expr(node.get('left'))} {op} {self.expr(node.get('right'))})"

    def _conjunction(self, node: dict) -> str:
        op = {"CONJUNCTION_AND": " AND ", "CONJUNCTION_OR": " OR "}.get(node.get("type", ""))
        children = node.get("children") or []
        if op is None or len(children) < 2:
            raise self.refuse(f"the connective {node.get('type')}")
        return "(" + op.join(self.expr(c) for c in children) + ")"

    def _operator(self, node: dict) -> str:
        kind = node.get("type")
        children = node.get("children") or []
        args = [self.expr(c) for c in children]
        if kind == "OPERATOR_NOT" and len(args) == 1:
            return f"(NOT {args[0]})"
        if kind == "OPERATOR_IS_NULL" and len(args) == 1:
            return f"({args[0]} IS NULL)"
        if kind == "OPERATOR_IS_NOT_NULL" and len(args) == 1:
            return f"({args[0]} IS NOT NULL)"
        if kind in ("COMPARE_IN", "COMPARE_NOT_IN") and len(args) >= 2:
            word = "IN" if kind == "COMPARE_IN" else "NOT IN"
            return f"({args[0]} {word} ({', '.join(args[1:])}))"
        if kind == "OPERATOR_COALESCE" and args:
            return f"COALESCE({', '.join(args)})"
        raise self.refuse(f"the operator {kind}")

    def _between(self, node: dict) -> str:
        parts = [self.expr(node.get(k)) for k in ("input", "lower", "upper")]
        return f"({parts[0]} BETWEEN {parts[1]} AND {parts[2]})"

    def _case(self, node: dict) -> str:
        checks = node.get("case_checks") or []
        if not checks:
            raise self.refuse("an empty CASE")
        text = "(CASE"
        for check in checks:
            if not isinstance(check, dict):
                raise self.refuse("this CASE")
            text += f" WHEN {self.expr(check.get('when_expr'))} THEN {self.expr(check.get('then_expr'))}"
        else_expr = node.get("else_expr")
        if else_expr is not None:
            text += f" ELSE {self.expr(else_expr)}"
        return text + " END)"

    def _cast(self, node: dict) -> str:
        target = node.get("type_expr") or {}
        name = str(target.get("type_name", "")).lower()
        plain = not target.get("children") and not target.get("catalog") and not target.get("schema")
        if target.get("class") != "TYPE" or name not in _CAST_TYPES or not plain:
            raise self.refuse(f"a cast to {name or 'this type'} (casts to numbers and booleans only)")
        word = "TRY_CAST" if node.get("try_cast") else "CAST"
        return f"{word}({self.expr(node.get('child'))} AS {name.upper()})"

    def _function(self, node: dict) -> str:
        name = str(node.get("function_name", "")).lower()
        plain = (
            not node.get("schema")
            and not node.get("catalog")
            and not node.get("distinct")
            and node.get("filter") is None
            and not (node.get("order_bys") or {}).get("orders")
            and not node.get("export_state")
        )
        arguments = node.get("arguments") or []
        if name in _LITERALS:
            raise ParameterError(
                f"--where: {_LITERALS[name]} is not allowed: a condition compares the file's numbers, e.g. "
                '"k1 > 20000"; ' + _WHERE_ALLOWED
            )
        named = any(not isinstance(a, dict) or a.get("name") for a in arguments)
        if not plain or named:
            what = (
                "DISTINCT" if node.get("distinct")
                else "FILTER (...)" if node.get("filter") is not None
                else "ORDER BY inside the call" if (node.get("order_bys") or {}).get("orders")
                else "named arguments (a := 1)" if named
                else "a schema or catalog (x.f(...))" if node.get("schema") or node.get("catalog")
                else "an aggregate's state"
            )  # fmt: skip
            raise ParameterError(
                f"--where: {name}() with {what} is not allowed: call a function on plain arguments, e.g. "
                f"abs(b1 - 1400) < 200; {_WHERE_ALLOWED}"
            )
        args = [self.expr(a.get("expression")) for a in arguments]
        if node.get("is_operator"):
            if name not in _ARITHMETIC or len(args) not in (1, 2) or (len(args) == 1 and name not in "+-"):
                raise self.refuse(f"the operator {name!r}")
            return f"({name}{args[0]})" if len(args) == 1 else f"({args[0]} {name} {args[1]})"
        if name not in WHERE_FUNCTIONS:
            allowed = ", ".join(sorted(WHERE_FUNCTIONS))
            raise ParameterError(f"--where: the function {name}() is not allowed; functions allowed: {allowed}")
        return f"{name}({', '.join(args)})"


_NODE_CLASSES = frozenset({"COLUMN_REF", "CONSTANT", "COMPARISON", "CONJUNCTION", "OPERATOR", "BETWEEN", "CASE"})
_NODE_CLASSES |= {"CAST", "FUNCTION"}
_NODE_WORDS = {  # how a refusal names what it refused
    "SUBQUERY": "a subquery",
    "STAR": "*",
    "COLUMNS": "COLUMNS(...)",
    "WINDOW": "a window function",
    "PARAMETER": "a parameter",
    "LAMBDA": "a lambda",
    "COLLATE": "COLLATE",
    "DEFAULT": "DEFAULT",
    "POSITIONAL_REFERENCE": "a positional reference",
    "LAMBDA_REF": "a lambda",
}


# --- the engine: DuckDB with no file, network or settings access ---------------------------------


SPILL_PREFIX = "qcar-fast-query-"  # a query's private spill folder: qcar-fast-query-<pid>-<token>


def _remove_stale_spills() -> None:
    """Delete spill folders of queries killed mid-sort (SIGKILL): those whose PID is gone."""
    import re
    import shutil

    pattern = re.compile(re.escape(SPILL_PREFIX) + r"(\d+)-[0-9a-f]+$")
    try:
        entries = list(Path(tempfile.gettempdir()).iterdir())
    except OSError:
        return
    for entry in entries:
        match = pattern.match(entry.name)
        if match is None or int(match.group(1)) == os.getpid() or not entry.is_dir() or entry.is_symlink():
            continue
        try:
            os.kill(int(match.group(1)), 0)
        except ProcessLookupError:
            shutil.rmtree(entry, ignore_errors=True)
        except PermissionError:
            continue


@contextmanager
def _engine() -> Iterator[Any]:
    """A DuckDB connection that cannot read or write files (other than its own spill folder),
    reach the network, load extensions or change its settings: all set, then locked, at
    connect time, before any user text is seen."""
    import duckdb

    _remove_stale_spills()
    spill = Path(tempfile.gettempdir()) / f"{SPILL_PREFIX}{os.getpid()}-{secrets.token_hex(4)}"
    con = duckdb.connect(
        ":memory:",
        config={
            "enable_external_access": False,
            "autoinstall_known_extensions": False,
            "autoload_known_extensions": False,
            "allow_community_extensions": False,
            "allow_unsigned_extensions": False,
            "python_enable_replacements": False,
            "memory_limit": QUERY_MEMORY_LIMIT,
            "threads": QUERY_THREADS,
            "temp_directory": str(spill),  # created by DuckDB only if a sort must spill
            "lock_configuration": True,
        },
    )
    try:
        yield con
    finally:
        con.close()
        shutil.rmtree(spill, ignore_errors=True)


class _Clock:
    """Engine time left for one query: every call into DuckDB runs under a timer that
    interrupts the connection when the budget is spent."""

    def __init__(self, con: Any, seconds: float) -> None:
        self.con = con
        self.limit = seconds
        self.left = seconds
        self.source_error: ParameterError | None = None  # why reading the file failed, if it did
        self.fired = False  # whether the timer, rather than Ctrl-C, interrupted the engine

    def _interrupt(self) -> None:
        self.fired = True
        try:
            self.con.interrupt()
        except Exception:  # the query ended meanwhile: nothing to stop
            pass

    @contextmanager
    def running(self) -> Iterator[None]:
        import duckdb

        timer = threading.Timer(max(self.left, 0.0), self._interrupt)
        timer.daemon = True
        start = time.monotonic()
        timer.start()
        try:
            yield
        except (duckdb.Error, pa.ArrowException, OSError, RuntimeError) as err:
            if self.source_error is not None:  # the file failed, not the query: say so, naming it
                raise self.source_error from None
            if isinstance(err, duckdb.InterruptException) or "interrupt" in str(err).lower():
                if not self.fired:  # Ctrl-C, which DuckDB caught: an interrupt like any other
                    raise KeyboardInterrupt from None
                raise ParameterError(f"query stopped: it ran past its time limit of {self.limit:g} s") from None
            raise ParameterError(f"query failed: {_one_line(err)}") from None
        finally:
            timer.cancel()
            self.left -= time.monotonic() - start


def _file_stream(path: Path, columns: Sequence[str], batch_rows: int, clock: _Clock) -> pa.RecordBatchReader:
    """The file's ``columns`` as one stream for the engine, a row group at a time (a parallel
    dataset scan was as fast here and doubled the peak memory of a full sort); a reading error
    is kept on ``clock`` so that the refusal names the file."""
    schema = store.read_schema(path)

    def batches() -> Iterator[pa.RecordBatch]:
        try:
            yield from store.iter_batches(path, columns, batch_rows)
        except ParameterError as err:
            clock.source_error = err
            raise

    return pa.RecordBatchReader.from_batches(pa.schema([schema.field(c).remove_metadata() for c in columns]), batches())


@dataclass
class QueryResult:
    """The rows of a query, as record batches of at most ``QUERY_BATCH_ROWS`` rows (none empty)."""

    schema: pa.Schema
    _reader: Any
    _clock: _Clock

    def __iter__(self) -> Iterator[pa.RecordBatch]:
        while True:
            with self._clock.running():
                try:
                    batch = self._reader.read_next_batch()
                except StopIteration:
                    return
            if batch.num_rows:
                yield batch


def _known_columns(names: Sequence[str], columns: Sequence[str]) -> None:
    for c in columns:
        if c not in names:
            raise ParameterError(f"unknown column {c!r}; columns are: {', '.join(names)}")


@contextmanager
def query_batches(
    path: str | Path,
    where: str | None = None,
    columns: Sequence[str] | None = None,
    sort: str | None = None,
    descending: bool = False,
    limit: int | None = None,
    best: str | None = None,
    maximize: bool = False,
    *,
    batch_rows: int = QUERY_BATCH_ROWS,
    time_limit_s: float = QUERY_TIME_LIMIT_S,
) -> Iterator[QueryResult]:
    """Rows of a grid file that satisfy ``where``, sorted and limited, streamed in batches.

    Parameters
    ----------
    path : str or Path
        One qcar-fast Parquet file, read as that path (a name with ``*`` or ``?`` is that
        name, never a pattern).
    where : str, optional
        One boolean expression over the file's columns, e.g. ``k1 > 20000 and lifts_off ==
        false``: see ``where_sql`` for what it may contain.
    columns : sequence of str, optional
        Columns to return [default: all].
    sort, descending : str, bool
        Column to sort by, and the direction.
    limit : int, optional
        At most this many rows.
    best, maximize : str, bool
        ``best=METRIC`` sorts by that metric (ascending, or descending with ``maximize``) and
        keeps one row unless ``limit`` says otherwise: the optimum subject to ``where``.
    batch_rows : int
        Rows read from the file per batch and rows per batch handed on.
    time_limit_s : float
        Engine time [s] the query may take, the consumer's time not counted.

    Yields
    ------
    result : QueryResult
        Its ``schema``, and iterating gives the batches.  Memory stays bounded: the file is
        read one row group at a time, only the columns the query needs; a sort without a
        limit spills beyond ``QUERY_MEMORY_LIMIT`` to a private temporary folder.
    """
    path = Path(path)
    names = store.read_schema(path).names
    if best is not None:
        if sort is not None:
            raise ParameterError("give --best or --sort, not both")
        _known_columns(names, [best])
        sort, descending = best, maximize
        limit = 1 if limit is None else limit
    if sort is not None:
        _known_columns(names, [sort])
    if columns:
        _known_columns(names, columns)
    if limit is not None and limit < 0:
        raise ParameterError(f"limit = {limit}: must be >= 0")
    if limit is not None and limit > MAX_LIMIT:  # DuckDB's LIMIT is a BIGINT
        raise ParameterError(
            f"--limit {limit}: at most {MAX_LIMIT:,} rows (no file holds more); leave --limit out for every row"
        )
    with _engine() as con:
        needed = set(columns) if columns else set(names)
        sql_where = None
        if where:
            sql_where, used = where_sql(con, where, names)
            needed |= used
        if sort is not None:
            needed.add(sort)
        read = [n for n in names if n in needed]  # in file order
        select = ", ".join(_ident(c) for c in columns) if columns else ", ".join(_ident(c) for c in names)
        sql = f"SELECT {select} FROM {_SOURCE}"
        if sql_where is not None:
            sql += f" WHERE {sql_where}"
        if sort is not None:
            sql += f" ORDER BY {_ident(sort)} {'DESC' if descending else 'ASC'}"
        if limit is not None:
            sql += f" LIMIT {int(limit)}"
        clock = _Clock(con, time_limit_s)
        con.register(_SOURCE, _file_stream(path, read, batch_rows, clock))
        with clock.running():
            reader = con.sql(sql).to_arrow_reader(batch_rows)
        yield QueryResult(reader.schema, reader, clock)


def query(
    path: str | Path,
    where: str | None = None,
    columns: Sequence[str] | None = None,
    sort: str | None = None,
    descending: bool = False,
    limit: int | None = None,
    best: str | None = None,
    maximize: bool = False,
) -> pa.Table:
    """``query_batches`` gathered into one table: for results that fit in memory."""
    with query_batches(path, where, columns, sort, descending, limit, best, maximize) as result:
        return pa.Table.from_batches(list(result), schema=result.schema)


# --- grid-shaped arrays, one column at a time --------------------------------------------------


class _MetricColumns(Mapping):
    """Metric name -> grid-shaped array, read from the file when asked for (not kept): holding
    a ``GridArrays`` costs nothing, and each access costs one column."""

    def __init__(self, path: Path, names: Sequence[str], shape: tuple[int, ...]) -> None:
        self._path = path
        self._names = tuple(names)
        self._shape = shape

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._names:
            raise KeyError(name)
        return store.read_column(self._path, name).reshape(self._shape)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


@dataclass(frozen=True)
class GridArrays:
    """A grid file's metrics as arrays shaped like the grid of its swept parameters."""

    swept: tuple[str, ...]  # swept parameter names, in grid order
    levels: dict[str, np.ndarray]  # values of each swept parameter
    fixed: dict[str, float]  # parameters held at one value
    metrics: Mapping[str, np.ndarray]  # each of shape tuple(len(levels[p]) for p in swept), read on access


def _check_order_batch(
    path: Path, layout: GridLayout, start: int, columns: Sequence[np.ndarray], rows: np.ndarray | None = None
) -> None:
    """Each swept column of one batch (rows ``start ...``) equals its axis at the levels the row
    index gives in row-major grid order."""
    if rows is None:
        rows = np.arange(start, start + len(columns[0]), dtype=np.int64)
    for i, name in enumerate(layout.swept):
        want = layout.levels[name][layout.level_index(rows, i)]
        if not np.array_equal(columns[i], want):
            raise ParameterError(f"{path}: column {name} is not in full-factorial grid order")


def _check_grid_order(path: Path, swept: Sequence[str], axes: Mapping[str, np.ndarray], shape: tuple[int, ...]) -> None:
    """Each swept column equals its axis repeated in row-major grid order, batch by batch (the
    full-size index grids are never built)."""
    layout = GridLayout(tuple(swept), {n: np.asarray(axes[n]) for n in swept}, {}, tuple(shape))
    start = 0
    for batch in store.iter_batches(path, list(swept)):
        columns = [batch.column(i).to_numpy(zero_copy_only=False) for i in range(len(swept))]
        _check_order_batch(path, layout, start, columns)
        start += batch.num_rows


def file_metrics(path: str | Path) -> tuple[str, ...]:
    """The continuous metrics a file holds (the basic set, and the ISO 2631-1 ones if it was
    written with them), in ``SENSITIVITY_METRICS`` order."""
    names = set(store.read_schema(path).names)
    return tuple(m for m in SENSITIVITY_METRICS if m in names)


@dataclass(frozen=True)
class GridLayout:
    """Where each row of a full-factorial grid file sits: rows are in row-major (C) order over
    the swept axes, so a row index gives its level indices by arithmetic."""

    swept: tuple[str, ...]  # swept parameter names, in grid order
    levels: dict[str, np.ndarray]  # values of each swept parameter
    fixed: dict[str, float]  # parameters held at one value
    shape: tuple[int, ...]  # levels per swept axis

    @property
    def rows(self) -> int:
        return math.prod(self.shape)

    def stride(self, i: int) -> int:
        """Rows between neighbouring levels of axis ``i``."""
        return math.prod(self.shape[i + 1 :])

    def level_index(self, rows: np.ndarray, i: int) -> np.ndarray:
        """Level index of axis ``i`` of each row."""
        return (rows // self.stride(i)) % self.shape[i]

    def cell_index(self, rows: np.ndarray, i: int) -> np.ndarray:
        """Index, in ``[0, rows / shape[i])``, of each row's levels of all the other axes (its
        cell for axis ``i``: the rows that differ from it in axis ``i`` only)."""
        s = self.stride(i)
        return (rows // (self.shape[i] * s)) * s + rows % s

    def row(self, index: Sequence[int]) -> int:
        """Row of the grid point with these level indices."""
        return sum(int(k) * self.stride(i) for i, k in enumerate(index))

    def combination(self, row: int) -> dict[str, float]:
        """The swept parameters' values at ``row``."""
        return {p: float(self.levels[p][(row // self.stride(i)) % self.shape[i]]) for i, p in enumerate(self.swept)}

    def grid_arrays(self, metrics: Mapping[str, Any]) -> GridArrays:
        return GridArrays(swept=self.swept, levels=dict(self.levels), fixed=dict(self.fixed), metrics=metrics)


def _refuse_histories(path: Path, run: Mapping[str, Any]) -> None:
    """Refuse simulate's time histories where a grid of combinations is needed (one line)."""
    if run.get("kind") == "histories":  # simulate --out: rows are time samples, not combinations
        raise ParameterError(
            f"{path}: time histories (simulate --out), one row per sample, not a grid of combinations; "
            "query and describe read it, the grid commands need a grid file or dataset"
        )


def grid_layout(path: str | Path, metrics: Sequence[str] = ()) -> GridLayout:
    """The layout of a full-factorial grid file or dataset from its metadata and footers only
    (nothing else is read): its axes, the columns ``metrics`` checked to exist, and its row
    count checked against the axes."""
    path = Path(path)
    run = store.read_run(path)
    _refuse_histories(path, run)
    names = store.axis_order(run)
    axes = {name: np.asarray(run["axes"][name], dtype=np.float64) for name in names}
    swept = tuple(n for n in names if len(axes[n]) > 1)
    if not swept:
        raise ParameterError(f"{path}: no parameter was swept; nothing to compare")
    shape = tuple(len(axes[n]) for n in swept)
    _known_columns(store.read_schema(path).names, [*swept, *metrics])
    n_rows = math.prod(shape)
    rows = store.count_rows(path)
    if rows != n_rows:
        raise ParameterError(f"{path}: {rows} rows, but its axes describe {n_rows}")
    fixed = {n: float(axes[n][0]) for n in names if n not in swept}
    return GridLayout(swept, {n: axes[n] for n in swept}, fixed, shape)


def load_grid(path: str | Path, metrics: Sequence[str] | None = None) -> GridArrays:
    """A full-factorial grid file as grid-shaped arrays, checking that its rows are the grid its
    metadata describes; the metrics are read when asked for, one column at a time (8 bytes a
    row each: for files that fit; ``stream_sums`` and ``load_slice`` never hold a column)."""
    path = Path(path)
    metrics = file_metrics(path) if metrics is None else metrics
    layout = grid_layout(path, metrics)
    _check_grid_order(path, layout.swept, layout.levels, layout.shape)
    return layout.grid_arrays(_MetricColumns(path, metrics, layout.shape))


@dataclass(frozen=True)
class MainEffects:
    """Main-effect curves computed already (by a streamed pass, ``stream_sums``): one array of
    means per swept axis.  ``main_effects`` returns them as they are, so a ``GridArrays`` holding
    these instead of arrays draws ``plots.effects`` without a metric column in memory."""

    curves: tuple[np.ndarray, ...]


def main_effects(y: np.ndarray | MainEffects) -> list[np.ndarray]:
    """Mean of ``y`` at each level of each axis, averaged over all the other axes (``y`` of grid
    shape, or the ``MainEffects`` of a streamed pass, returned as they are)."""
    if isinstance(y, MainEffects):
        return list(y.curves)
    return [y.mean(axis=tuple(j for j in range(y.ndim) if j != i)) for i in range(y.ndim)]


def variance_indices(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First-order and total Sobol indices of a full-factorial grid, exactly.

    On a full-factorial grid with equal weights the ANOVA (Hoeffding) decomposition is finite
    and exact, so the indices carry no sampling noise: S_i = Var(E[y | x_i]) / Var(y) and
    S_Ti = E[Var(y | x_~i)] / Var(y), with every expectation a plain mean over the grid.
    In memory (the test oracle and small grids); ``MetricSums.indices`` is the streamed twin.
    """
    var = y.var()
    if var == 0.0:
        zero = np.zeros(y.ndim)
        return zero, zero
    first = np.array([m.var() for m in main_effects(y)]) / var
    total = np.array([y.var(axis=i).mean() for i in range(y.ndim)]) / var
    return first, total


def centre_elasticities(y: Any, levels: Sequence[np.ndarray]) -> np.ndarray:
    """d ln y / d ln p for each axis at the grid centre (level n//2 of every axis), by a
    central difference over its neighbouring levels (one-sided at an edge); NaN where y <= 0.
    ``y`` is indexed by level-index tuples only (an array, or the points a streamed pass kept)."""
    centre = tuple(len(v) // 2 for v in levels)
    out = np.full(len(levels), np.nan)
    for i, values in enumerate(levels):
        lo = max(centre[i] - 1, 0)
        hi = min(centre[i] + 1, len(values) - 1)
        a = list(centre)
        b = list(centre)
        a[i], b[i] = lo, hi
        ya, yb = y[tuple(a)], y[tuple(b)]
        if ya > 0 and yb > 0 and values[lo] > 0:
            out[i] = (math.log(yb) - math.log(ya)) / (math.log(values[hi]) - math.log(values[lo]))
    return out


def _elasticity_points(shape: Sequence[int]) -> list[tuple[int, ...]]:
    """The grid points ``centre_elasticities`` reads: the centre and its neighbours per axis."""
    centre = tuple(n // 2 for n in shape)
    points = {centre}
    for i, n in enumerate(shape):
        for k in (max(centre[i] - 1, 0), min(centre[i] + 1, n - 1)):
            points.add(centre[:i] + (k,) + centre[i + 1 :])
    return sorted(points)


# --- out of core: the exact ANOVA of a full-factorial grid from sums gathered batch by batch ------

STREAM_BATCH_ROWS = 1 << 16  # rows per batch streamed through the sums (one row group of a grid file)
# [bytes] per-cell sums (``MetricSums.within``) one pass may hold: 16 * sum_i N / n_i per metric;
# metrics beyond it are summed in further passes over the file (each reads only its own columns).
ACCUMULATOR_BYTES = 768 << 20


@dataclass
class MetricSums:
    """What a streamed pass keeps of one metric y over a full-factorial grid of N rows: enough
    for its exact ANOVA, main effects, centre elasticities and optimum.

    Every sum is of y - c with c the metric's value in row 0 (variances do not depend on the
    shift, and it keeps E[(y - c)^2] - E[y - c]^2 from cancelling).
    """

    name: str
    rows: int  # N
    shift: float  # c [unit of the metric]
    total: float  # sum of (y - c) over all rows
    square: float  # sum of (y - c)^2 over all rows
    level_sums: list[np.ndarray]  # per axis i, shape (n_i,): sum of (y - c) over the rows at each level
    within: np.ndarray | None  # per axis i: sum over rows of (y - mean of its cell)^2 (cell: GridLayout.cell_index)
    points: dict[tuple[int, ...], float]  # y at the grid points centre_elasticities reads
    finite: bool  # no NaN or infinity anywhere
    best: float = math.nan  # smallest value (NaN: none), and its row
    best_row: int = -1
    best_ground: float = math.nan  # smallest value among rows that keep the ground (lifts_off false)
    best_ground_row: int = -1

    def main_effects(self) -> MainEffects:
        return MainEffects(tuple(self.shift + s / (self.rows / len(s)) for s in self.level_sums))

    def variance(self) -> float:
        """Var(y) over the grid (population variance)."""
        mean = self.total / self.rows
        return max(self.square / self.rows - mean * mean, 0.0)

    def indices(self) -> tuple[np.ndarray, np.ndarray]:
        """First-order and total indices, as ``variance_indices`` of the whole array: S_i =
        Var(E[y | x_i]) / Var(y) from the level sums, S_Ti = E[Var(y | x_~i)] / Var(y) from the
        within-cell sums of squares; NaN where y is not finite everywhere."""
        d = len(self.level_sums)
        if not self.finite or self.within is None:
            return np.full(d, np.nan), np.full(d, np.nan)
        var = self.variance()
        if var == 0.0:
            return np.zeros(d), np.zeros(d)
        first = np.array([np.var(s / (self.rows / len(s))) for s in self.level_sums]) / var
        total = np.maximum(self.within, 0.0) / self.rows / var
        return first, total


LEVEL_RUN = 1024  # rows summed in plain order per level sum; the runs' sums are then added pairwise


class _Compensated:
    """A running sum (of floats, or of arrays elementwise) with Neumaier's compensation: its
    error stays at a few roundings whatever the number of terms, where a plain running sum
    gains one rounding per term."""

    def __init__(self, shape: int | tuple[int, ...] = ()) -> None:
        self.sum = np.zeros(shape)
        self.err = np.zeros(shape)

    def add(self, x: Any) -> None:
        t = self.sum + x
        self.err += np.where(np.abs(self.sum) >= np.abs(x), (self.sum - t) + x, (x - t) + self.sum)
        self.sum = t

    @property
    def value(self) -> np.ndarray:
        return self.sum + self.err


def _level_sums(bins: np.ndarray, runs: int, n: int, z: np.ndarray) -> np.ndarray:
    """Sum of ``z`` at each of ``n`` levels; ``bins`` is run * n + level, so each level's
    rows are summed in runs of ``LEVEL_RUN`` rows (np.bincount adds in plain order, and a plain
    sum of 65,536 equal values is off by about 65,536 roundings) and the runs pairwise."""
    part = np.bincount(bins, weights=z, minlength=runs * n).reshape(runs, n)
    return np.ascontiguousarray(part.T).sum(axis=1)


class _Sums:
    """The running sums of one metric during a pass (``MetricSums`` when finished)."""

    def __init__(self, name: str, shape: tuple[int, ...], totals: bool, points: Sequence[tuple[int, ...]]) -> None:
        self.name = name
        self.shape = shape
        self.totals = totals
        self.shift = math.nan
        self.total = _Compensated()
        self.square = _Compensated()
        self.finite = True
        self.level_sums = [_Compensated(n) for n in shape]
        rows = math.prod(shape)
        # per axis: the first value of each cell (its level-0 row, read before the others), and
        # the sums of y minus it over the cell and of its square over all rows
        self.cell_shift = [np.zeros(rows // n) for n in shape] if totals else []
        self.cell_sum = [np.zeros(rows // n) for n in shape] if totals else []
        self.cell_square = [_Compensated() for _ in shape]
        self.want = {point: None for point in points}
        self.points: dict[tuple[int, ...], float] = {}
        self.best, self.best_row, self.best_ground, self.best_ground_row = math.inf, -1, math.inf, -1

    def add(
        self,
        y: np.ndarray,
        start: int,
        levels: list[tuple[np.ndarray, int]],
        cells: list[tuple],
        optimum: bool,
        lifts: np.ndarray | None,
    ) -> None:
        if start == 0:
            self.shift = float(y[0])
        if self.finite and not np.isfinite(y).all():
            self.finite = False
            self.cell_shift, self.cell_sum = [], []  # the indices are NaN now: stop summing for them
        z = y - self.shift
        self.total.add(z.sum())
        self.square.add(np.square(z).sum())
        for i, n in enumerate(self.shape):
            self.level_sums[i].add(_level_sums(*levels[i], n, z))
        if self.totals and self.finite:
            for i, (cell, low, rel, span, first) in enumerate(cells):
                shift = self.cell_shift[i]
                shift[cell[first]] = y[first]
                d = y - shift[cell]
                self.cell_square[i].add(np.square(d).sum())
                self.cell_sum[i][low : low + span] += np.bincount(rel, weights=d, minlength=span)
        if optimum:  # the optimum, and the optimum among rows that keep the ground
            safe = np.where(np.isnan(y), np.inf, y)
            j = int(np.argmin(safe))
            if safe[j] < self.best:
                self.best, self.best_row = float(safe[j]), start + j
            ground = safe if lifts is None else np.where(lifts, np.inf, safe)
            j = int(np.argmin(ground))
            if ground[j] < self.best_ground:
                self.best_ground, self.best_ground_row = float(ground[j]), start + j

    def finish(self) -> MetricSums:
        within = None
        if self.totals and self.finite:
            within = np.array(
                [
                    float(sq.value) - float(np.square(s).sum()) / n
                    for sq, s, n in zip(self.cell_square, self.cell_sum, self.shape, strict=True)
                ]
            )
        best = (self.best, self.best_row) if math.isfinite(self.best) else (math.nan, -1)
        ground = (self.best_ground, self.best_ground_row) if math.isfinite(self.best_ground) else (math.nan, -1)
        return MetricSums(
            self.name,
            math.prod(self.shape),
            self.shift,
            float(self.total.value),
            float(self.square.value),
            [s.value for s in self.level_sums],
            within,
            self.points,
            self.finite,
            *best,
            *ground,
        )


@dataclass
class GridSums:
    """A streamed pass over a grid file or dataset: its layout, each metric's ``MetricSums``,
    and the lift-off count per level of each swept axis (when asked for)."""

    layout: GridLayout
    metrics: dict[str, MetricSums]
    lifts_off: int = 0  # rows that lift off
    lift_levels: list[np.ndarray] | None = None  # per axis i, shape (n_i,): rows lifting off at each level


def pass_groups(shape: Sequence[int], metrics: Sequence[str], totals: bool) -> list[tuple[str, ...]]:
    """Metrics summed together in each pass: as many as fit in ``ACCUMULATOR_BYTES`` (at least one)."""
    per_metric = 16 * sum(math.prod(shape) // n for n in shape) if totals else 0
    k = max(1, ACCUMULATOR_BYTES // per_metric) if per_metric else max(1, len(metrics))
    return [tuple(metrics[j : j + k]) for j in range(0, len(metrics), k)] or [()]


def stream_sums(
    path: str | Path,
    metrics: Sequence[str],
    *,
    totals: bool = True,
    optimum: bool = False,
    batch_rows: int = STREAM_BATCH_ROWS,
) -> GridSums:
    """Sums for the exact ANOVA of a full-factorial grid file or dataset, read batch by batch.

    Rows are in row-major order over the swept axes (``GridLayout``), so each row's level of axis
    i and its cell for axis i (its levels of all the other axes) follow from its index; the grid
    order is checked against the swept columns on the way (first pass).

    Parameters
    ----------
    path : str or Path
        A grid file or a dataset folder.
    metrics : sequence of str
        Metric columns to sum.
    totals : bool
        Also gather the within-cell sums of squares the total indices need.
    optimum : bool
        Also find each metric's smallest value (and among rows that keep the ground), and count
        lift-off per level of each axis (reads ``lifts_off``).
    batch_rows : int
        Rows read per batch.

    Returns
    -------
    sums : GridSums

    Notes
    -----
    Memory, for N rows and n_i levels of swept axis i: with ``totals``, 16 * sum_i N / n_i bytes
    per metric summed in one pass (a first value and a sum per cell and axis), the metrics split
    into passes so that a pass holds at most ``ACCUMULATOR_BYTES`` (one metric at least); without
    it 8 * sum_i n_i bytes per metric.  Beside that, one batch of the columns read and a few
    int64 arrays of ``batch_rows`` per axis.  No metric column is ever held whole (8 N bytes).
    """
    path = Path(path)
    layout = grid_layout(path, metrics)
    shape = layout.shape
    d = len(shape)
    per_metric = 16 * sum(layout.rows // n for n in shape) if totals else 8 * sum(shape)
    untrusted.check_memory(per_metric, "the sums of one metric", path)
    points = _elasticity_points(shape)
    point_rows = {layout.row(p): p for p in points}
    names = store.read_schema(path).names
    counting = optimum and "lifts_off" in names
    result = GridSums(layout, {}, 0, [np.zeros(n, dtype=np.int64) for n in shape] if counting else None)
    for number, group in enumerate(pass_groups(shape, list(metrics), totals)):
        first_pass = number == 0
        extra = [*layout.swept] if first_pass else []
        flags = ["lifts_off"] if counting else []
        columns = [*extra, *flags, *group]
        if not columns:
            break
        sums = {m: _Sums(m, shape, totals, points) for m in group}
        start = 0
        for values in _row_blocks(path, columns, batch_rows):
            stop = start + len(values[0])
            if stop > layout.rows:
                raise ParameterError(f"{path}: damaged file: more rows than its footer says")
            rows = np.arange(start, stop, dtype=np.int64)
            if first_pass:
                _check_order_batch(path, layout, start, values[:d], rows)
            levels = [layout.level_index(rows, i) for i in range(d)]
            run = np.arange(stop - start, dtype=np.int64) // LEVEL_RUN
            runs = int(run[-1]) + 1
            level_bins = [(run * shape[i] + levels[i], runs) for i in range(d)]
            cells = []
            if totals:
                for i in range(d):
                    cell = layout.cell_index(rows, i)
                    low = int(cell.min())
                    cells.append((cell, low, cell - low, int(cell.max()) - low + 1, levels[i] == 0))
            lifts = values[len(extra)].astype(bool) if flags else None
            if lifts is not None and first_pass:
                result.lifts_off += int(np.count_nonzero(lifts))
                for i in range(d):
                    result.lift_levels[i] += np.bincount(levels[i][lifts], minlength=shape[i])
            here = [(r, p) for r, p in point_rows.items() if start <= r < stop]
            for j, m in enumerate(group):
                y = np.asarray(values[len(extra) + len(flags) + j], dtype=np.float64)
                sums[m].add(y, start, level_bins, cells, optimum, lifts)
                for r, p in here:
                    sums[m].points[p] = float(y[r - start])
            start = stop
        if start != layout.rows:
            raise ParameterError(f"{path}: damaged file: its footer says {layout.rows} rows, the columns have {start}")
        for m in group:
            result.metrics[m] = sums[m].finish()
            del sums[m]
    return result


def _row_blocks(path: Path, columns: Sequence[str], block_rows: int) -> Iterator[list[np.ndarray]]:
    """The ``columns`` as numpy arrays in blocks of exactly ``block_rows`` rows (the last one
    shorter), whatever the row groups and partitions: the sums of ``stream_sums`` are then the
    same to the bit for a file and a dataset of the same grid."""
    pending: list[list[np.ndarray]] = [[] for _ in columns]
    have = 0
    for batch in store.iter_batches(path, columns, block_rows):
        for j in range(len(columns)):
            pending[j].append(batch.column(j).to_numpy(zero_copy_only=False))
        have += batch.num_rows
        while have >= block_rows:
            joined = [np.concatenate(p) if len(p) > 1 else p[0] for p in pending]
            yield [c[:block_rows] for c in joined]
            pending = [[c[block_rows:]] for c in joined]
            have -= block_rows
    if have:
        yield [np.concatenate(p) if len(p) > 1 else p[0] for p in pending]


def _chosen_metrics(path: str | Path, metrics: Sequence[str] | None) -> tuple[str, ...]:
    chosen = tuple(metrics) if metrics else file_metrics(path)
    for m in chosen:
        require_metric(m, "--metrics", path)
    return chosen


def sensitivity_table(sums: GridSums) -> pa.Table:
    """The ``sensitivity`` table from the sums of a streamed pass."""
    layout = sums.layout
    levels = [layout.levels[p] for p in layout.swept]
    rows: dict[str, list] = {
        k: []
        for k in ("metric", "parameter", "first_order", "total", "main_effect_low", "main_effect_high", "elasticity")
    }
    for m, s in sums.metrics.items():
        first, total = s.indices()
        effects = s.main_effects().curves
        elastic = centre_elasticities(s.points, levels) if s.finite else np.full(len(levels), np.nan)
        for i, p in enumerate(layout.swept):
            rows["metric"].append(m)
            rows["parameter"].append(p)
            rows["first_order"].append(float(first[i]))
            rows["total"].append(float(total[i]))
            rows["main_effect_low"].append(float(effects[i][0]))
            rows["main_effect_high"].append(float(effects[i][-1]))
            rows["elasticity"].append(float(elastic[i]))
    return pa.table(rows)


def sensitivity(path: str | Path, metrics: Sequence[str] | None = None) -> pa.Table:
    """Per metric and swept parameter: first-order and total variance indices (exact on the
    grid), the main effect's range, and the elasticity at the grid centre.

    Out of core: the file or dataset is streamed in batches (``stream_sums``), never a metric
    column held.  Memory for N rows and n_i levels of swept axis i: at most
    max(``ACCUMULATOR_BYTES``, 16 * sum_i N / n_i) bytes of sums plus one batch (4 axes of 100
    levels, N = 10^8: 64 MB per metric, all eleven basic metrics in one pass).

    Returns
    -------
    table : pyarrow.Table
        One row per (metric, parameter); metrics with NaN values (settling never reached
        somewhere) get NaN indices.
    """
    chosen = _chosen_metrics(path, metrics)
    return sensitivity_table(stream_sums(path, chosen, totals=True))


def main_effect_curves(path: str | Path, metrics: Sequence[str] | None = None) -> pa.Table:
    """Main-effect curves as a long table: per metric, swept parameter and level, the mean of
    the metric over all the other swept parameters at that level.  One streamed pass of level
    sums (8 * sum_i n_i bytes per metric beside one batch; no column held)."""
    chosen = tuple(metrics) if metrics else file_metrics(path)
    for m in chosen:
        require_metric(m, "--metrics", path)
    sums = stream_sums(path, chosen, totals=False)
    layout = sums.layout
    rows: dict[str, list] = {"metric": [], "parameter": [], "level": [], "mean": []}
    for m in chosen:
        for p, curve in zip(layout.swept, sums.metrics[m].main_effects().curves, strict=True):
            for level, mean in zip(layout.levels[p], curve, strict=True):
                rows["metric"].append(m)
                rows["parameter"].append(p)
                rows["level"].append(float(level))
                rows["mean"].append(float(mean))
    return pa.table(rows)


def load_effects(path: str | Path, metrics: Sequence[str]) -> GridArrays:
    """A ``GridArrays`` whose metrics are ``MainEffects`` from one streamed pass of level sums:
    what ``plots.effects`` draws, with no metric column in memory."""
    for m in metrics:
        require_metric(m, "--metrics", path)
    sums = stream_sums(path, metrics, totals=False)
    return sums.layout.grid_arrays({m: sums.metrics[m].main_effects() for m in metrics})


SLICE_EXTRA = "tire_load_ratio_peak"  # read beside the drawn metric when the file has it (lift-off contour)


class SlicedMetric:
    """One metric of a slice read by ``load_slice``: indexed like the whole grid-shaped array,
    but only at the slice (the held axes at their levels, x and y whole), which gives the
    (n_a, n_b) array in file order."""

    def __init__(self, values: np.ndarray, index: tuple[int | slice, ...]) -> None:
        self.values = values
        self.index = index
        self.ndim = len(index)

    def __getitem__(self, index: Any) -> np.ndarray:
        key = index if isinstance(index, tuple) else (index,)
        same = len(key) == self.ndim and all(
            (k == slice(None)) if isinstance(w, slice) else (not isinstance(k, slice) and int(k) == w)
            for k, w in zip(key, self.index, strict=False)
        )
        if not same:
            raise ParameterError("this metric was read for one slice of the grid only (analysis.load_slice)")
        return self.values


def load_slice(path: str | Path, x: str, y: str, metrics: Sequence[str], at: Mapping[str, float]) -> GridArrays:
    """The x-y slice of a grid file or dataset, the other swept axes held at the levels ``at``
    (a held axis not in ``at`` at its middle level, the ((n - 1) // 2)-th of its sorted levels):
    only those rows and only the columns x, y, ``metrics`` (and ``SLICE_EXTRA`` if present) are
    read, row groups outside the slice skipped by their statistics (pyarrow.dataset with a
    filter on the held axes).

    Returns
    -------
    grid : GridArrays
        The file's swept axes, levels and fixed values; each metric a ``SlicedMetric`` that gives
        the (n_a, n_b) slice (a, b = x, y in file order) when indexed at it, as ``plots.surface``
        does.  Memory: the slice, n_x * n_y rows of the columns read.
    """
    import pyarrow.compute as pc
    import pyarrow.dataset as ds
    import pyarrow.fs

    path = Path(path)
    layout = grid_layout(path, [*metrics])
    for name in (x, y):
        if name not in layout.swept:
            raise ParameterError(f"{name!r} was not swept in this file; swept: {', '.join(layout.swept)}")
    if x == y:
        raise ParameterError("--x and --y must be different parameters")
    held: dict[str, float] = {}
    index: list[int | slice] = []
    for p in layout.swept:
        values = layout.levels[p]
        if p in (x, y):
            index.append(slice(None))
            continue
        value = float(at[p]) if p in at else float(np.sort(values)[(len(values) - 1) // 2])
        hits = np.flatnonzero(values == value)
        if not hits.size:
            raise ParameterError(f"{p} = {value:g} is not a level of this grid; snap it with nearest_levels first")
        held[p] = value
        index.append(int(hits[0]))
    names = store.read_schema(path).names
    read = [*dict.fromkeys([*metrics, *([SLICE_EXTRA] if SLICE_EXTRA in names else [])])]
    a, b = (x, y) if layout.swept.index(x) < layout.swept.index(y) else (y, x)
    files = [str(p) for p in store.dataset_parts(path)] if path.is_dir() else [str(path)]
    source = ds.dataset(files, format="parquet", filesystem=pyarrow.fs.LocalFileSystem())
    condition = None
    for p, value in held.items():
        term = pc.field(p) == value
        condition = term if condition is None else condition & term
    try:
        table = source.to_table(columns=[a, b, *read], filter=condition)
    except (pa.ArrowException, OSError) as err:
        raise ParameterError(f"{path}: damaged file, reading it failed ({_one_line(err)})") from None
    shape = (len(layout.levels[a]), len(layout.levels[b]))
    if table.num_rows != shape[0] * shape[1]:
        raise ParameterError(f"{path}: the slice has {table.num_rows} rows, its axes describe {shape[0] * shape[1]}")
    position = []
    for p in (a, b):  # each row's level index of a and b, from its values (in whatever order they came)
        values = layout.levels[p]
        order = np.argsort(values, kind="stable")
        got = table[p].to_numpy()
        k = np.clip(np.searchsorted(values[order], got), 0, len(values) - 1)
        if not np.array_equal(values[order][k], got):
            raise ParameterError(f"{path}: column {p} holds values that are not its levels")
        position.append(order[k])
    flat = position[0] * shape[1] + position[1]
    if not np.array_equal(np.sort(flat), np.arange(len(flat))):
        raise ParameterError(f"{path}: the slice is not a full grid of {a} and {b}")
    arrays = {}
    for m in read:
        out = np.empty(len(flat))
        out[flat] = table[m].to_numpy(zero_copy_only=False)
        arrays[m] = SlicedMetric(out.reshape(shape), tuple(index))
    return layout.grid_arrays(arrays)


def pareto_mask(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """True where (x, y) is not dominated when both are minimised.

    A point dominates another if it is no worse in both and better in one; equal points do not
    dominate each other; a point with NaN in x or y is never on the front and dominates
    nothing.  O(n log n) and vectorised: sort by x, then y; within each run of equal x only the
    smallest y can be on the front, and it is if it beats every point with smaller x (the
    running minimum of the runs before).
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    mask = np.zeros(len(x), dtype=bool)
    valid = np.flatnonzero(~(np.isnan(x) | np.isnan(y)))
    if len(valid) == 0:
        return mask
    order = valid[np.lexsort((y[valid], x[valid]))]
    xs, ys = x[order], y[order]
    new_x = np.concatenate([[True], xs[1:] != xs[:-1]])  # first point of each run of equal x
    run = np.cumsum(new_x) - 1  # run index of every sorted point
    run_min = ys[new_x]  # smallest y of each run (sorted by y within a run)
    before = np.concatenate([[math.inf], np.minimum.accumulate(run_min)[:-1]])  # min y over smaller x
    mask[order] = (run_min < before)[run] & (ys == run_min[run])
    return mask


def pareto_front(path: str | Path, x: str = PARETO_X, y: str = "tire_defl_rms") -> pa.Table:
    """The comfort vs road-holding trade-off of a grid file or dataset: its non-dominated rows
    (every axis column, x, y, ``lifts_off``), sorted by x (ties in file order).  Two streamed
    passes: the front's row numbers (``stream_front``, no density), then those rows; memory the
    front and one batch, no column held whole."""
    path = Path(path)
    found = stream_front(path, x, y, density=False).rows
    columns = [*store.axis_order(store.read_run(path)), x, y, "lifts_off"]
    parts = []
    start = 0
    for batch in store.iter_batches(path, columns):
        keep = np.isin(np.arange(start, start + batch.num_rows), found)
        if keep.any():
            parts.append(batch.filter(pa.array(keep)))
        start += batch.num_rows
    front = pa.Table.from_batches(parts) if parts else store.read_table(path, columns).slice(0, 0)
    return front.sort_by(x)


def default_effect_metrics(path: str | Path) -> list[str]:
    """The panels `plot effects` draws without --metrics: ``EFFECT_METRICS`` for a grid file,
    ``FREQUENCY_EFFECT_METRICS`` for a frequency file (one with ``body_freq``), those the file has."""
    names = set(store.read_schema(path).names)
    wanted = FREQUENCY_EFFECT_METRICS if "body_freq" in names else EFFECT_METRICS
    return [m for m in wanted if m in names] or list(EFFECT_METRICS)


@dataclass(frozen=True)
class ConflictPoints:
    """The rows of a comfort vs road-holding diagram: two metrics, the swept parameters and the
    Pareto front, one entry per row of the file (file order)."""

    x_name: str  # comfort metric column (minimised)
    y_name: str  # road-holding metric column (minimised)
    x: np.ndarray  # shape (n,), the x column [its unit]
    y: np.ndarray  # shape (n,), the y column [its unit]
    params: dict[str, np.ndarray]  # swept parameter name -> column of shape (n,) [its unit]
    levels: dict[str, np.ndarray]  # swept parameter name -> its grid levels (the file's axes)
    front: np.ndarray  # shape (n,), bool: not dominated (``pareto_mask(x, y)``)
    lifts_off: np.ndarray | None  # shape (n,), bool; None where the file has no such column (frequency files)


@dataclass(frozen=True)
class Carpet:
    """Lines of constant a and of constant b through the (x, y) points of a two-parameter slice
    of a grid, the other swept parameters held at one level each (the paper's Figure 1)."""

    a: str  # parameter of the first family of lines (constant a), e.g. "k1"
    b: str  # parameter of the second family (constant b), e.g. "b1"
    a_levels: np.ndarray  # shape (n_a,), increasing [unit of a]
    b_levels: np.ndarray  # shape (n_b,), increasing [unit of b]
    x: np.ndarray  # shape (n_a, n_b): x at (a_levels[i], b_levels[j]); NaN where the file has no row
    y: np.ndarray  # shape (n_a, n_b), likewise
    rows: np.ndarray  # shape (n_a, n_b), int: the row of each point in ``ConflictPoints``; -1 where none
    held: dict[str, float]  # the other swept parameters and the level each is held at


def conflict_points(path: str | Path, x: str, y: str) -> ConflictPoints:
    """Read the two metrics, the swept parameter columns and ``lifts_off`` (if the file has it)
    of a grid or frequency file, and mark the Pareto front of (x, y), both minimised.

    Only these columns are read (8 bytes a row each).  Rows are taken as they are: the file's
    axes give the levels, but the rows are not checked against them.
    """
    path = Path(path)
    levels, has_lifts = _conflict_columns(path, x, y)
    xs, ys = store.read_column(path, x), store.read_column(path, y)
    return ConflictPoints(
        x_name=x,
        y_name=y,
        x=xs,
        y=ys,
        params={n: store.read_column(path, n) for n in levels},
        levels=levels,
        front=pareto_mask(xs, ys),
        lifts_off=store.read_column(path, "lifts_off") if has_lifts else None,
    )


OPERATING = frozenset(p for axes in ROAD_AXES.values() for p in axes)  # road and speed: conditions, not design
MAX_OPERATING_FRONTS = 6  # plot pareto draws one front per operating level up to this many levels


def operating_swept(names: Iterable[str]) -> list[str]:
    """The swept parameters among ``names`` that are operating conditions (the road's axes,
    ``model.ROAD_AXES``: step or bump height, speed, sine frequency, road roughness), not design
    parameters: a Pareto front is a choice over design parameters at one operating level."""
    return [p for p in names if p in OPERATING]


def at_operating_level(points: ConflictPoints, at: Mapping[str, float]) -> ConflictPoints:
    """The rows of ``points`` at the operating levels in ``at`` (snapped to the nearest level,
    ``nearest_levels``), their Pareto front recomputed; ``at``'s other entries are ignored."""
    chosen = nearest_levels(points.levels, {p: v for p, v in at.items() if p in OPERATING})
    if not chosen:
        return points
    keep = np.logical_and.reduce([points.params[p] == v for p, v in chosen.items()])
    x, y = points.x[keep], points.y[keep]
    return replace(
        points,
        x=x,
        y=y,
        params={p: v[keep] for p, v in points.params.items()},
        front=pareto_mask(x, y),
        lifts_off=None if points.lifts_off is None else points.lifts_off[keep],
    )


def operating_fronts(points: ConflictPoints) -> list[tuple[dict[str, float], np.ndarray]]:
    """One Pareto front per combination of the operating levels the rows hold (a front across
    operating conditions only picks the mildest excitation): per combination its levels and the
    mask over all rows, true where a row is on its own level's front.  Empty when no operating
    condition varies among the rows.  Refuses more than ``MAX_OPERATING_FRONTS`` combinations."""
    ops = [p for p in operating_swept(points.params) if len(np.unique(points.params[p])) > 1]
    if not ops:
        return []
    keys = np.column_stack([points.params[p] for p in ops])
    combos, inverse = np.unique(keys, axis=0, return_inverse=True)
    if len(combos) > MAX_OPERATING_FRONTS:
        raise ParameterError(
            f"{', '.join(ops)} swept: operating conditions, and a Pareto front is over design parameters at one "
            f"operating level; {len(combos)} levels are more than the {MAX_OPERATING_FRONTS} fronts one figure "
            f"shows: pick one with --at, e.g. --at {ops[0]}={np.unique(points.params[ops[0]])[0]:g}"
        )
    out = []
    for k, combo in enumerate(combos):
        rows = np.flatnonzero(inverse.ravel() == k)
        mask = np.zeros(len(points.x), dtype=bool)
        mask[rows] = pareto_mask(points.x[rows], points.y[rows])
        out.append(({p: float(v) for p, v in zip(ops, combo, strict=True)}, mask))
    return out


def swept_levels(path: str | Path) -> dict[str, np.ndarray]:
    """The swept parameters of a file or dataset (grid order) and their sorted levels, from its
    metadata alone."""
    run = store.read_run(path)
    axes = {n: np.asarray(run["axes"][n], dtype=np.float64) for n in store.axis_order(run)}
    return {n: np.unique(v) for n, v in axes.items() if len(v) > 1}


def _conflict_columns(path: Path, x: str, y: str) -> tuple[dict[str, np.ndarray], bool]:
    """The swept parameters of a grid or frequency file (grid order) with their sorted levels,
    and whether it has ``lifts_off``; x and y checked to be columns of it (one-line errors)."""
    names = store.read_schema(path).names
    metrics = [m for m in SENSITIVITY_METRICS if m in names]
    for name, what in ((x, "--x"), (y, "--y")):
        if name not in names:
            hint = " (grid files have it with --metrics iso2631)" if name in ISO2631 else ""
            raise ParameterError(f"{what} {name!r} is not a column of {path}{hint}; its metrics: {', '.join(metrics)}")
    return swept_levels(path), "lifts_off" in names


def carpet_held(
    levels: Mapping[str, np.ndarray], a: str, b: str, at: Mapping[str, float] | None = None
) -> dict[str, float]:
    """The level at which a carpet of ``a`` and ``b`` holds each other swept parameter: its value
    in ``at`` snapped to the nearest level (``nearest_levels``), else its middle level
    (``middle_level``).  Refuses a or b not swept, a == b, and ``at`` naming a or b."""
    for name in (a, b):
        if name not in levels:
            raise ParameterError(f"{name!r} was not swept in this file; swept: {', '.join(levels) or 'none'}")
    if a == b:
        raise ParameterError(f"the carpet needs two different parameters, not {a} twice")
    at = dict(at or {})
    for name in at:
        if name in (a, b):
            raise ParameterError(f"--at {name}: {name} is already a family of carpet lines")
    centre = {p: middle_level(v) for p, v in levels.items() if p not in (a, b)}
    return {**centre, **nearest_levels(levels, at)}


def carpet_slice(points: ConflictPoints, a: str, b: str, at: Mapping[str, float] | None = None) -> Carpet:
    """The carpet of lines of constant ``a`` and constant ``b`` through ``points``, every other
    swept parameter held at its level in ``at`` (snapped to the nearest grid level,
    ``nearest_levels``) or, if not given, at its middle level (``middle_level``, as ``plot surface``).

    Raises ParameterError if a or b was not swept, if they are the same, if ``at`` names a or b,
    or if two rows of the slice share an (a, b) pair (the file sweeps something else as well).
    """
    held = carpet_held(points.levels, a, b, at)
    mask = np.ones(len(points.x), dtype=bool)
    for p, level in held.items():
        mask &= points.params[p] == level
    idx = np.flatnonzero(mask)
    a_levels, b_levels = points.levels[a], points.levels[b]
    ia = np.searchsorted(a_levels, points.params[a][idx]).clip(0, len(a_levels) - 1)
    ib = np.searchsorted(b_levels, points.params[b][idx]).clip(0, len(b_levels) - 1)
    on_level = (a_levels[ia] == points.params[a][idx]) & (b_levels[ib] == points.params[b][idx])
    idx, ia, ib = idx[on_level], ia[on_level], ib[on_level]
    rows = np.full((len(a_levels), len(b_levels)), -1, dtype=np.int64)
    if len(np.unique(ia * len(b_levels) + ib)) != len(idx):
        raise ParameterError(f"several rows share one ({a}, {b}) pair at {held}: the carpet needs one row per pair")
    rows[ia, ib] = idx
    present = rows >= 0
    x = np.where(present, points.x[rows.clip(0)], np.nan)
    y = np.where(present, points.y[rows.clip(0)], np.nan)
    return Carpet(a=a, b=b, a_levels=a_levels, b_levels=b_levels, x=x, y=y, rows=rows, held=held)


def conflict_table(points: ConflictPoints, rows: np.ndarray | None = None, front: np.ndarray | None = None) -> pa.Table:
    """The plotted points as a table: the swept parameters, x, y, ``on_front`` and ``lifts_off``
    (where the file has it), with each column's unit in its field metadata.

    ``rows`` selects (and orders) the rows written, all of them by default; ``front``, of the
    same length, replaces ``points.front`` (the front of those rows alone, for a slice).
    """
    take = slice(None) if rows is None else np.asarray(rows, dtype=np.int64)
    columns: dict[str, np.ndarray] = {p: v[take] for p, v in points.params.items()}
    columns[points.x_name] = points.x[take]
    columns[points.y_name] = points.y[take]
    columns["on_front"] = points.front[take] if front is None else np.asarray(front, dtype=bool)
    if points.lifts_off is not None:
        columns["lifts_off"] = points.lifts_off[take]
    fields = []
    for name, values in columns.items():
        unit_text = "1" if name == "on_front" else unit(name)
        kind = pa.bool_() if values.dtype == bool else pa.float64()
        fields.append(pa.field(name, kind, nullable=False, metadata={"unit": unit_text}))
    schema = pa.schema(fields, metadata={b"qcar_fast_conflict": json.dumps({"x": points.x_name, "y": points.y_name})})
    return pa.Table.from_arrays([pa.array(v) for v in columns.values()], schema=schema)


DENSITY_GRIDSIZE = 47  # hexagons across the x range of the density view (plots.HEXBIN_GRIDSIZE: prime, no beat)


def _nonsingular(lo: float, hi: float, expander: float = 0.1, tiny: float = 1e-15) -> tuple[float, float]:
    """A range widened as matplotlib's ``transforms.nonsingular`` widens it for ``hexbin``
    (an empty or non-finite range), so that the bins here are the ones hexbin would lay."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return -expander, expander
    lo, hi = min(lo, hi), max(lo, hi)
    biggest = max(abs(lo), abs(hi))
    if biggest < (1e6 / tiny) * np.finfo(float).tiny or (hi == 0 and lo == 0):
        return -expander, expander
    if hi - lo <= biggest * tiny:
        return lo - expander * abs(lo), hi + expander * abs(hi)
    return lo, hi


class DensityBins:
    """Counts of a conflict diagram's points in fixed bins, added batch by batch.

    Two sets of bins over one range (the finite minimum and maximum of x and y, found before
    the first batch: ``finite_ranges``): the hexagons of matplotlib's ``hexbin`` with
    ``gridsize`` across and ``extent`` this range, in its order and by its arithmetic (so
    ``plots.pareto`` draws from the counts the image hexbin draws from the points), and a square
    ``gridsize`` x ``gridsize`` histogram (``np.histogram2d``'s bins) of all points and of those
    that lift off (the red region).  Points with a non-finite x or y are not counted.
    Memory: 8 * (2 * gridsize^2 / sqrt(3) + 2 * gridsize^2) bytes (about 60 kB at 47), whatever the rows.
    """

    def __init__(
        self, x_range: tuple[float, float], y_range: tuple[float, float], gridsize: int = DENSITY_GRIDSIZE,
        lifts: bool = False,
    ) -> None:  # fmt: skip
        xmin, xmax = _nonsingular(*x_range)
        ymin, ymax = _nonsingular(*y_range)
        self.gridsize = gridsize
        self.extent = (xmin, xmax, ymin, ymax)  # hexbin's extent [units of x and y]
        self.nx, self.ny = gridsize, int(gridsize / math.sqrt(3))
        padding = 1.0e-9 * (xmax - xmin)  # as hexbin pads x
        self._x0 = xmin - padding
        self._sx = ((xmax + padding) - self._x0) / self.nx
        self._sy = (ymax - ymin) / self.ny
        self._n1 = (self.nx + 1) * (self.ny + 1)  # hexagons of the first lattice
        self.hexes = np.zeros(self._n1 + self.nx * self.ny, dtype=np.int64)  # counts, hexbin's order
        self.x_edges = np.linspace(xmin, xmax, gridsize + 1)
        self.y_edges = np.linspace(ymin, ymax, gridsize + 1)
        self.total = np.zeros((gridsize, gridsize), dtype=np.int64)  # [i, j]: x bin i, y bin j
        self.lifted = np.zeros((gridsize, gridsize), dtype=np.int64) if lifts else None
        self.seen = 0  # points given to add
        self.rows = 0  # finite points counted
        self.lifted_rows = 0  # of which lift off

    def add(self, x: np.ndarray, y: np.ndarray, lifts: np.ndarray | None = None) -> None:
        """Count one batch of points (``lifts``: their lift-off flags, if counted)."""
        ok = np.isfinite(x) & np.isfinite(y)
        self.seen += len(x)
        x, y = x[ok], y[ok]
        self.rows += len(x)
        nx, ny = self.nx, self.ny
        ix = (x - self._x0) / self._sx
        iy = (y - self.extent[2]) / self._sy
        ix1, iy1 = np.round(ix).astype(np.int64), np.round(iy).astype(np.int64)
        ix2, iy2 = np.floor(ix).astype(np.int64), np.floor(iy).astype(np.int64)
        i1 = np.where((ix1 >= 0) & (ix1 < nx + 1) & (iy1 >= 0) & (iy1 < ny + 1), ix1 * (ny + 1) + iy1 + 1, 0)
        i2 = np.where((ix2 >= 0) & (ix2 < nx) & (iy2 >= 0) & (iy2 < ny), ix2 * ny + iy2 + 1, 0)
        first = (ix - ix1) ** 2 + 3.0 * (iy - iy1) ** 2 < (ix - ix2 - 0.5) ** 2 + 3.0 * (iy - iy2 - 0.5) ** 2
        self.hexes[: self._n1] += np.bincount(i1[first], minlength=1 + self._n1)[1:]
        self.hexes[self._n1 :] += np.bincount(i2[~first], minlength=1 + nx * ny)[1:]
        g = self.gridsize
        i, j = self._square(x, self.x_edges), self._square(y, self.y_edges)
        inside = (i >= 0) & (i < g) & (j >= 0) & (j < g)
        flat = i[inside] * g + j[inside]
        self.total += np.bincount(flat, minlength=g * g).reshape(g, g)
        if self.lifted is not None and lifts is not None:
            hit = np.asarray(lifts, dtype=bool)[ok]
            self.lifted_rows += int(np.count_nonzero(hit))
            self.lifted += np.bincount(flat[hit[inside]], minlength=g * g).reshape(g, g)

    @staticmethod
    def _square(v: np.ndarray, edges: np.ndarray) -> np.ndarray:
        """Bin index of each value as ``np.histogram2d`` finds it (the last edge closes the last bin)."""
        k = np.searchsorted(edges, v, side="right")
        k[v == edges[-1]] -= 1
        return k - 1

    def hexagons(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centres x, y [units of x and y] and counts of the hexagons holding a point."""
        nx, ny = self.nx, self.ny
        cx = np.concatenate([np.repeat(np.arange(nx + 1.0), ny + 1), np.repeat(np.arange(nx) + 0.5, ny)])
        cy = np.concatenate([np.tile(np.arange(ny + 1.0), nx + 1), np.tile(np.arange(ny) + 0.5, nx)])
        full = self.hexes > 0
        return cx[full] * self._sx + self._x0, cy[full] * self._sy + self.extent[2], self.hexes[full]

    @classmethod
    def of(
        cls, x: np.ndarray, y: np.ndarray, lifts: np.ndarray | None = None, gridsize: int = DENSITY_GRIDSIZE
    ) -> DensityBins:
        """The bins of points held in memory (one batch)."""
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        ok = np.isfinite(x) & np.isfinite(y)
        ranges = [(float(v[ok].min()), float(v[ok].max())) if ok.any() else (math.nan, math.nan) for v in (x, y)]
        bins = cls(ranges[0], ranges[1], gridsize, lifts is not None)
        bins.add(x, y, lifts)
        return bins


def _statistics_range(path: Path, name: str) -> tuple[float, float] | None:
    """The finite minimum and maximum of a float column from the Parquet statistics of every row
    group (NaN is left out of them); None where a row group has none, or they are not finite."""
    import pyarrow.parquet as pq

    lo, hi = math.inf, -math.inf
    try:
        for part in store.dataset_parts(path) if path.is_dir() else [path]:
            with pa.OSFile(str(part)) as source:
                meta = pq.ParquetFile(source).metadata
                j = meta.schema.to_arrow_schema().get_field_index(name)
                for g in range(meta.num_row_groups):
                    column = meta.row_group(g).column(j)
                    if meta.row_group(g).num_rows == 0:
                        continue
                    stats = column.statistics
                    if column.path_in_schema != name or stats is None or not stats.has_min_max:
                        return None
                    low, high = float(stats.min), float(stats.max)
                    if not (math.isfinite(low) and math.isfinite(high)):
                        return None
                    lo, hi = min(lo, low), max(hi, high)
    except (pa.ArrowException, OSError, ValueError, TypeError):
        return None  # the streamed pass reads it, and says what is wrong
    return (lo, hi) if lo <= hi else None


def finite_ranges(
    path: str | Path, names: Sequence[str], batch_rows: int = STREAM_BATCH_ROWS
) -> dict[str, tuple[float, float]]:
    """The smallest and largest finite value of each column: from the Parquet column statistics
    where every row group has them (the footers only), else from one streamed pass over the
    columns lacking them (one batch in memory).  (NaN, NaN) for a column with no finite value."""
    path = Path(path)
    out = {n: r for n in names if (r := _statistics_range(path, n)) is not None}
    rest = [n for n in names if n not in out]
    if rest:
        lo, hi = dict.fromkeys(rest, math.inf), dict.fromkeys(rest, -math.inf)
        for batch in store.iter_batches(path, rest, batch_rows):
            for j, n in enumerate(rest):
                v = batch.column(j).to_numpy(zero_copy_only=False)
                v = v[np.isfinite(v)]
                if len(v):
                    lo[n], hi[n] = min(lo[n], float(v.min())), max(hi[n], float(v.max()))
        out |= {n: (lo[n], hi[n]) if lo[n] <= hi[n] else (math.nan, math.nan) for n in rest}
    return {n: out[n] for n in names}


@dataclass(frozen=True)
class ConflictFront:
    """A conflict diagram of a file too large to hold: its Pareto front with the front rows'
    parameters, the density of all its points in fixed bins, and counts (``stream_front``)."""

    points: ConflictPoints  # the front's rows only, in file order (``front`` all True)
    rows: np.ndarray  # int64, shape (k,): their row numbers in the file (dataset: across its partitions)
    n_rows: int  # rows of the file
    density: DensityBins | None  # None unless asked for
    lifts_off: int | None  # rows that lift off; None where the file has no such column


def stream_front(
    path: str | Path,
    x: str,
    y: str,
    *,
    density: bool = True,
    gridsize: int = DENSITY_GRIDSIZE,
    batch_rows: int = STREAM_BATCH_ROWS,
    at: Mapping[str, float] | None = None,
) -> ConflictFront:
    """The Pareto front of (x, y), both minimised, of a grid or frequency file or a dataset,
    read batch by batch, and (``density``) the points' counts in fixed bins.

    The front of a union is the front of the union of the parts' fronts (a dominated point is
    dominated by a point of some part's front: dominance is transitive), so each batch's own
    front (``pareto_mask``) is merged into the running one and only that is kept, with each
    row's parameters, lift-off flag and row number.  Ties and NaN as ``pareto_mask`` treats
    them: equal points are all kept, a row with NaN in x or y is never on the front.  The bins'
    range comes first (``finite_ranges``: the column statistics, else one streamed pass).

    Parameters
    ----------
    path : str or Path
        A grid or frequency file or a dataset folder.
    x, y : str
        The comfort and the road-holding metric (columns of the file).
    density : bool
        Also count every point in ``DensityBins`` of ``gridsize``.
    batch_rows : int
        Rows read per batch.
    at : mapping, optional
        Swept parameters and the level (exactly a grid level) each must have: only those rows
        are binned and can be on the front (one operating level of a file that sweeps the road
        or the speed, ``operating_swept``); the bins' range stays the whole file's.

    Returns
    -------
    front : ConflictFront

    Notes
    -----
    Memory, for k rows on the front, d swept parameters and b = ``batch_rows``: 8 * (d + 4) * k
    bytes for the front, one batch of the d + 3 columns read and the temporaries of its front
    and its bins, at most ``FRONT_BYTES_PER_BATCH_ROW`` * b bytes together, and the bins
    (about 60 kB).  No column is ever held whole (8 bytes a row).
    """
    path = Path(path)
    levels, has_lifts = _conflict_columns(path, x, y)
    swept = list(levels)
    bins = None
    if density:
        ranges = finite_ranges(path, [x, y], batch_rows)
        bins = DensityBins(ranges[x], ranges[y], gridsize, has_lifts)
    columns = [x, y, *(["lifts_off"] if has_lifts else []), *swept]
    first = 3 if has_lifts else 2  # index of the first parameter column
    keep: list[np.ndarray] = [np.empty(0), np.empty(0), np.empty(0, dtype=bool), np.empty(0, dtype=np.int64)]
    keep += [np.empty(0) for _ in swept]  # x, y, lifts, row, parameters of the running front
    start = lifted = 0
    at = dict(at or {})
    for name in at:
        if name not in swept:
            raise ParameterError(f"{name!r} was not swept in this file; swept: {', '.join(swept)}")
    for batch in store.iter_batches(path, columns, batch_rows):
        values = [batch.column(i).to_numpy(zero_copy_only=False) for i in range(len(columns))]
        rows = np.arange(start, start + batch.num_rows, dtype=np.int64)
        start += batch.num_rows
        if at:  # only the rows at the given levels
            sel = np.logical_and.reduce([np.asarray(values[first + swept.index(p)]) == v for p, v in at.items()])
            values, rows = [np.asarray(v)[sel] for v in values], rows[sel]
        bx, by = np.asarray(values[0], dtype=np.float64), np.asarray(values[1], dtype=np.float64)
        lifts = np.asarray(values[2], dtype=bool) if has_lifts else np.zeros(len(bx), dtype=bool)
        if has_lifts:
            lifted += int(np.count_nonzero(lifts))
        if bins is not None:
            bins.add(bx, by, lifts if has_lifts else None)
        take = np.flatnonzero(pareto_mask(bx, by))
        here = [bx[take], by[take], lifts[take], rows[take], *(np.asarray(v[take], float) for v in values[first:])]
        merged = [np.concatenate([k, h]) for k, h in zip(keep, here, strict=True)]
        on = pareto_mask(merged[0], merged[1])
        keep = [m[on] for m in merged]
    points = ConflictPoints(
        x_name=x,
        y_name=y,
        x=keep[0],
        y=keep[1],
        params=dict(zip(swept, keep[4:], strict=True)),
        levels=levels,
        front=np.ones(len(keep[0]), dtype=bool),
        lifts_off=keep[2] if has_lifts else None,
    )
    return ConflictFront(points, keep[3], start, bins, lifted if has_lifts else None)


FRONT_BYTES_PER_BATCH_ROW = 400  # [bytes] stream_front's bound on a batch and its temporaries, per row read


def slice_points(
    path: str | Path, x: str, y: str, a: str, b: str, at: Mapping[str, float] | None = None
) -> tuple[ConflictPoints, dict[str, float]]:
    """The rows of the carpet of ``a`` and ``b``: every other swept parameter held at its level
    (``carpet_held``: ``at`` snapped, else the centre), read alone, as ``load_slice`` reads a
    surface (pyarrow.dataset with a filter on the held levels: row groups outside skipped by
    their statistics; only the parameters, x, y and ``lifts_off`` read).

    Returns
    -------
    points : ConflictPoints
        The slice's rows in file order; ``front`` is the slice's own front.  ``carpet_slice(points,
        a, b, held)`` gives the carpet ``carpet_slice`` gives from the whole file.
    held : dict
        The level of each held parameter.  Memory: the slice's rows (n_a * n_b for a full grid).
    """
    import pyarrow.compute as pc
    import pyarrow.dataset as ds
    import pyarrow.fs

    path = Path(path)
    levels, has_lifts = _conflict_columns(path, x, y)
    held = carpet_held(levels, a, b, at)
    columns = [*levels, *dict.fromkeys([x, y]), *(["lifts_off"] if has_lifts else [])]
    files = [str(p) for p in store.dataset_parts(path)] if path.is_dir() else [str(path)]
    condition = None
    for p, value in held.items():
        term = pc.field(p) == value
        condition = term if condition is None else condition & term
    try:
        source = ds.dataset(files, format="parquet", filesystem=pyarrow.fs.LocalFileSystem())
        table = source.to_table(columns=columns, filter=condition)
    except (pa.ArrowException, OSError) as err:
        raise ParameterError(f"{path}: damaged file, reading it failed ({_one_line(err)})") from None
    if table.num_rows == 0:  # the levels come from the metadata: rows that do not hold them are not the grid it says
        levels = ", ".join(f"{p} = {v:g}" for p, v in held.items())
        raise ParameterError(
            f"{path}: no rows at the levels its metadata lists for the slice ({levels}); "
            "the file's rows and its axes disagree (a damaged file?)"
        )
    xs = table[x].to_numpy(zero_copy_only=False).astype(np.float64)
    ys = table[y].to_numpy(zero_copy_only=False).astype(np.float64)
    points = ConflictPoints(
        x_name=x,
        y_name=y,
        x=xs,
        y=ys,
        params={p: table[p].to_numpy(zero_copy_only=False).astype(np.float64) for p in levels},
        levels=levels,
        front=pareto_mask(xs, ys),
        lifts_off=table["lifts_off"].to_numpy(zero_copy_only=False).astype(bool) if has_lifts else None,
    )
    return points, held


def front_and_slice_table(front: ConflictPoints, part: ConflictPoints) -> pa.Table:
    """``--data`` of a large grid: the front's rows (``on_front`` true) and the rows of a slice
    (``slice_points``) not on it (false), each once, sorted by the swept parameters in grid order
    (the file's order for a grid file), as ``conflict_table``."""
    names = list(front.params)
    on = {tuple(v) for v in zip(*(front.params[p] for p in names), strict=True)}
    extra = np.array([tuple(v) not in on for v in zip(*(part.params[p] for p in names), strict=True)], dtype=bool)
    extra = extra.reshape(len(part.x))

    def join(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.concatenate([u, v[extra]])

    both = ConflictPoints(
        x_name=front.x_name,
        y_name=front.y_name,
        x=join(front.x, part.x),
        y=join(front.y, part.y),
        params={p: join(front.params[p], part.params[p]) for p in names},
        levels=front.levels,
        front=np.concatenate([np.ones(len(front.x), dtype=bool), np.zeros(int(extra.sum()), dtype=bool)]),
        lifts_off=None if front.lifts_off is None else join(front.lifts_off, part.lifts_off),
    )
    order = np.lexsort([both.params[p] for p in reversed(names)]) if names else np.arange(len(both.x))
    return conflict_table(both, order, both.front[order])


def nearest_levels(levels: Mapping[str, np.ndarray], at: Mapping[str, float]) -> dict[str, float]:
    """Snap requested parameter values to the nearest grid level; a value that is not a finite
    number, or lies outside the swept range [min, max], is refused (naming the range)."""
    out = {}
    for name, value in at.items():
        if name not in levels:
            raise ParameterError(f"{name!r} was not swept in this file; swept: {', '.join(levels)}")
        values = levels[name]
        if not math.isfinite(value):
            raise ParameterError(f"--at {name}={value}: not a finite number")
        lo, hi = float(values.min()), float(values.max())
        if not lo <= value <= hi:
            raise ParameterError(
                f"--at {name}={value:g} is outside the swept range of {name}, {lo:g} to {hi:g} {unit(name)}"
            )
        out[name] = float(values[np.abs(values - value).argmin()])
    return out
