"""The safe query engine: rows of a grid file that satisfy a checked ``--where``, sorted and limited.

A query streams row groups through DuckDB and hands its result on in batches, so memory stays
bounded whatever the file's size.  Its ``where`` is user text, treated as data: DuckDB's parser
turns it into a tree, every node of which must be one of a short list of expression kinds over
the file's own columns (``WHERE_FUNCTIONS`` and the comparisons, connectives and arithmetic of
``where_sql``); the SQL that runs is rebuilt from that tree, never the text itself, in a DuckDB
connection whose file, network and extension access is off and whose settings are locked
before the text is seen, under a memory limit (``QUERY_MEMORY_LIMIT``) and a time limit
(``QUERY_TIME_LIMIT_S``).
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa

from qcar_fast import store
from qcar_fast.analysis.layout import _known_columns, _one_line
from qcar_fast.model import ParameterError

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


def _ident(name: str) -> str:
    """A quoted SQL identifier (sqlite-utils quotes every identifier it builds; so do we)."""
    return '"' + name.replace('"', '""') + '"'


def _short(text: str, n: int = 60) -> str:
    return repr(text if len(text) <= n else text[: n - 3] + "...")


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
    sort, descending, limit = _order_and_limit(names, columns, sort, descending, limit, best, maximize)
    with _engine() as con:
        needed = set(columns) if columns else set(names)
        sql_where = None
        if where:
            sql_where, used = where_sql(con, where, names)
            needed |= used
        if sort is not None:
            needed.add(sort)
        read = [n for n in names if n in needed]  # in file order
        sql = _select_sql(columns or names, sql_where, sort, descending, limit)
        clock = _Clock(con, time_limit_s)
        con.register(_SOURCE, _file_stream(path, read, batch_rows, clock))
        with clock.running():
            reader = con.sql(sql).to_arrow_reader(batch_rows)
        yield QueryResult(reader.schema, reader, clock)


def _order_and_limit(
    names: Sequence[str],
    columns: Sequence[str] | None,
    sort: str | None,
    descending: bool,
    limit: int | None,
    best: str | None,
    maximize: bool,
) -> tuple[str | None, bool, int | None]:
    """The sort column, direction and limit of a query (``best`` turned into a sort and a limit
    of one row unless one is given), every column named checked to be one of ``names``."""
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
    return sort, descending, limit


def _select_sql(select: Sequence[str], where: str | None, sort: str | None, descending: bool, limit: int | None) -> str:
    """The statement a query runs over the file's stream: ``where`` is SQL rebuilt by ``where_sql``
    (never the user's text), every identifier quoted."""
    sql = f"SELECT {', '.join(_ident(c) for c in select)} FROM {_SOURCE}"
    if where is not None:
        sql += f" WHERE {where}"
    if sort is not None:
        sql += f" ORDER BY {_ident(sort)} {'DESC' if descending else 'ASC'}"
    if limit is not None:
        sql += f" LIMIT {int(limit)}"
    return sql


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
