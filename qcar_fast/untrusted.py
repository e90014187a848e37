"""Reading what a file says: the one place where bytes from a file become values the tool uses.

Every file qcar-fast reads is untrusted input, as typed text is: a grid file's metadata, a stored
study, a dataset's manifest and partitions, a study (``--config``), a road profile, a points
file.  This module owns the three steps between such a file and the rest of the code:

1. **Opening**: only a regular file (a FIFO, a device or a socket would block ``open()`` or read
   forever), of at most a declared size, opened without blocking and checked again once open.
2. **Decoding**: UTF-8 (a byte-order mark allowed) with an error naming the byte; JSON and TOML
   parsed with a bounded nesting depth (deep nesting is refused, not a RecursionError).
3. **Validating**: the file-level metadata (``RUN``) and a dataset's manifest (``MANIFEST``)
   against declared schemas, before any other module sees a key; a value of the wrong type is one
   ``ParameterError`` line naming the file and the key.

What a file says is data only: no value read here is ever used as a path to write or to read,
nor run as code (see ``study``: a stored study holds inputs, never an output or a file name).
Escaping what is read for the places it is shown is ``escape``'s job.
"""

from __future__ import annotations

import json
import math
import os
import stat
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from qcar_fast.model import ParameterError

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

MAX_TEXT_BYTES = 64 << 20  # [bytes] a study, road profile or other text input (a 10^6-knot profile is ~30 MB)
MAX_STUDY_BYTES = 1 << 20  # [bytes] a study (--config): a few kB in practice
MAX_MANIFEST_BYTES = 64 << 20  # [bytes] a dataset manifest (10^5 partitions take ~6 MB)
MAX_METADATA_BYTES = 16 << 20  # [bytes] a Parquet file's qcar-fast metadata (axes of 10^5 levels take ~2 MB)
MAX_DEPTH = 32  # nesting depth of JSON and TOML documents (ours are at most 4 deep)
MAX_STRING = 1 << 20  # [characters] one string of metadata (a stored study's TOML is a few kB)
MAX_LIST = 1 << 22  # items of one list of metadata (the levels of an axis)
MAX_PARTITIONS = 1 << 24  # partitions of one dataset (10^12 rows at 2^20 rows a partition would be 10^6)


def _kind_of(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "not a regular file"


def regular_file(path: str | os.PathLike[str], what: str, limit: int | None = None) -> int:
    """Check that ``path`` is a regular file (symbolic links followed) of at most ``limit``
    bytes, without opening it; return its size.  ``what`` names it in the one-line error
    (``"study"``, ``"road profile"``)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ParameterError(f"{what} {path}: no such file") from None
    except OSError as err:
        raise ParameterError(f"{what} {path}: cannot be read ({err.strerror or err})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ParameterError(f"{what} {path}: is {_kind_of(st.st_mode)}, not a file; give a regular file")
    if limit is not None and st.st_size > limit:
        raise ParameterError(
            f"{what} {path}: {st.st_size:,} bytes is larger than the {limit:,} bytes such a file may have"
        )
    return st.st_size


def is_regular(path: str | os.PathLike[str], follow: bool = True) -> bool:
    """Whether ``path`` is a regular file (symbolic links followed unless not ``follow``: a
    dataset's own files are never links); no error, no open."""
    try:
        return stat.S_ISREG((os.stat if follow else os.lstat)(path).st_mode)
    except OSError:
        return False


def read_bytes(path: str | os.PathLike[str], what: str, limit: int = MAX_TEXT_BYTES) -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them.

    Opened with ``O_NONBLOCK`` and checked again once open (the name may have been swapped for a
    FIFO between the check and the open), so no file makes this call wait."""
    regular_file(path, what, limit)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as err:
        raise ParameterError(f"{what} {path}: cannot be read ({err.strerror or err})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ParameterError(f"{what} {path}: is {_kind_of(st.st_mode)}, not a file; give a regular file")
        chunks, total = [], 0
        while True:
            chunk = os.read(fd, min(1 << 20, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > limit:
                raise ParameterError(f"{what} {path}: larger than the {limit:,} bytes such a file may have")
    except OSError as err:
        raise ParameterError(f"{what} {path}: cannot be read ({err.strerror or err})") from None
    finally:
        os.close(fd)
    return b"".join(chunks)


def decode(data: bytes, where: str) -> str:
    """``data`` as UTF-8 text (a leading byte-order mark dropped); one line naming the first
    byte that is not UTF-8."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise ParameterError(
            f"{where}: not UTF-8 text (byte {err.start} on line {line} is 0x{data[err.start]:02x}); save it as UTF-8"
        ) from None


def read_text(path: str | os.PathLike[str], what: str, limit: int = MAX_TEXT_BYTES) -> str:
    """``read_bytes`` then ``decode``."""
    return decode(read_bytes(path, what, limit), f"{what} {path}")


def _depth(text: str, opening: str, closing: str) -> int:
    """The deepest nesting of ``opening`` brackets outside strings (an upper bound is enough:
    brackets inside strings may count, which only makes the bound stricter for odd text)."""
    depth = deepest = 0
    for ch in text:
        if ch in opening:
            depth += 1
            deepest = max(deepest, depth)
        elif ch in closing:
            depth -= 1
    return deepest


def load_json(text: str | bytes, where: str) -> Any:
    """Parse JSON of at most ``MAX_DEPTH`` levels; one line for anything else."""
    if isinstance(text, bytes):
        text = decode(text, where)
    if _depth(text, "[{", "]}") > MAX_DEPTH:
        raise ParameterError(f"{where}: nested more than {MAX_DEPTH} levels deep; not a qcar-fast file")
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as err:
        raise ParameterError(f"{where}: not JSON ({str(err).splitlines()[0] if str(err) else err})") from None


def load_toml(text: str, where: str) -> dict[str, Any]:
    """Parse TOML of at most ``MAX_DEPTH`` levels (arrays and inline tables); one line for
    anything else, naming the line where the parser stopped."""
    if _depth(text, "[{", "]}") > MAX_DEPTH * 2:  # [[table]] headers count twice
        raise ParameterError(f"{where}: not valid TOML for a study: nested more than {MAX_DEPTH} levels deep")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ParameterError(f"{where}: not valid TOML: {err}") from None
    except RecursionError:
        raise ParameterError(f"{where}: not valid TOML for a study: nested too deeply") from None


# ---------------------------------------------------------------------------------------------
# declared schemas: a small vocabulary of types, each with a description for the error line


class Invalid(Exception):
    """A value that does not match its schema: ``key`` (dotted) and what it should be."""

    def __init__(self, key: str, expected: str, value: Any) -> None:
        super().__init__(key, expected)
        self.key, self.expected, self.value = key, expected, value


def kind(value: Any) -> str:
    """A JSON value's kind in words, for messages."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, float) and not math.isfinite(value):
        return "NaN" if value != value else "infinite"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return value if value.endswith(" characters") else "a string"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


class Spec:
    """The type of one value of a declared schema."""

    expected = "a value"

    def check(self, value: Any, key: str) -> None:  # pragma: no cover - every spec overrides it
        raise NotImplementedError


@dataclass(frozen=True)
class Str(Spec):
    max_len: int = MAX_STRING
    choices: tuple[str, ...] | None = None

    @property
    def expected(self) -> str:  # type: ignore[override]
        return "one of " + ", ".join(self.choices) if self.choices else "a string"

    def check(self, value: Any, key: str) -> None:
        if not isinstance(value, str):
            raise Invalid(key, self.expected, value)
        if len(value) > self.max_len:
            raise Invalid(key, f"a string of at most {self.max_len:,} characters", f"{len(value):,} characters")
        if self.choices is not None and value not in self.choices:
            raise Invalid(key, self.expected, value)


@dataclass(frozen=True)
class Num(Spec):
    """A finite number (an integer is a number); ``low``/``high`` bound it."""

    low: float = -math.inf
    high: float = math.inf
    integer: bool = False

    @property
    def expected(self) -> str:  # type: ignore[override]
        word = "a whole number" if self.integer else "a finite number"
        if self.low > -math.inf and self.high < math.inf:
            return f"{word} from {self.low:g} to {self.high:g}"
        if self.low > -math.inf:
            return f"{word} >= {self.low:g}"
        return word

    def check(self, value: Any, key: str) -> None:
        ok = isinstance(value, int) if self.integer else isinstance(value, (int, float))
        if not ok or isinstance(value, bool) or not (self.low <= value <= self.high):  # NaN fails the range
            raise Invalid(key, self.expected, value)


@dataclass(frozen=True)
class Null(Spec):
    expected = "null"

    def check(self, value: Any, key: str) -> None:
        if value is not None:
            raise Invalid(key, self.expected, value)


@dataclass(frozen=True)
class Either(Spec):
    options: tuple[Spec, ...]

    @property
    def expected(self) -> str:  # type: ignore[override]
        return " or ".join(o.expected for o in self.options)

    def check(self, value: Any, key: str) -> None:
        for option in self.options:
            try:
                option.check(value, key)
                return
            except Invalid:
                continue
        raise Invalid(key, self.expected, value)


def optional(spec: Spec) -> Spec:
    """``spec`` or null."""
    return Either((spec, Null()))


@dataclass(frozen=True)
class ListOf(Spec):
    item: Spec
    min_len: int = 0
    max_len: int = MAX_LIST

    @property
    def expected(self) -> str:  # type: ignore[override]
        what = "a non-empty list" if self.min_len else "a list"
        return f"{what} of {self.item.expected.removeprefix('a ').removeprefix('an ')}s"

    def check(self, value: Any, key: str) -> None:
        if not isinstance(value, list) or not self.min_len <= len(value) <= self.max_len:
            raise Invalid(key, self.expected, value)
        for i, item in enumerate(value):
            self.item.check(item, f"{key}[{i}]")


@dataclass(frozen=True)
class MapOf(Spec):
    """An object whose keys match ``keys`` (a predicate, described by ``keys_are``)."""

    value: Spec
    keys: Callable[[str], bool] = lambda k: True
    keys_are: str = "names"
    max_len: int = MAX_LIST

    @property
    def expected(self) -> str:  # type: ignore[override]
        return f"an object of {self.keys_are}"

    def check(self, value: Any, key: str) -> None:
        if not isinstance(value, dict) or len(value) > self.max_len:
            raise Invalid(key, self.expected, value)
        for name, item in value.items():
            if not self.keys(name):
                raise Invalid(f"{key}.{name}" if key else name, f"a key that is one of the {self.keys_are}", name)
            self.value.check(item, f"{key}.{name}" if key else name)


@dataclass(frozen=True)
class Obj(Spec):
    """An object with these ``fields`` (those in ``required`` must be there); other keys are
    allowed (a newer version's) but never read."""

    fields: Mapping[str, Spec] = field(default_factory=dict)
    required: tuple[str, ...] = ()
    expected = "an object"

    def check(self, value: Any, key: str) -> None:
        if not isinstance(value, dict):
            raise Invalid(key, self.expected, value)
        for name in self.required:
            if name not in value:
                raise Invalid(f"{key}.{name}" if key else name, "present", None)
        for name, spec in self.fields.items():
            if name in value:
                spec.check(value[name], f"{key}.{name}" if key else name)


def validate(value: Any, spec: Spec, where: str) -> Any:
    """``value`` if it matches ``spec``; else one ParameterError line: ``where`` (the file, and
    what of it), the key and what it must be."""
    try:
        spec.check(value, "")
    except Invalid as bad:
        if bad.expected == "present":
            raise ParameterError(f"{where} has no key {bad.key!r}") from None
        got = kind(bad.value)
        if bad.key:
            raise ParameterError(f"{where}: key {bad.key!r} must be {bad.expected}, not {got}") from None
        raise ParameterError(f"{where} must be {bad.expected}, not {got}") from None
    return value


# ---------------------------------------------------------------------------------------------
# the schemas of qcar-fast's own files


def _parameter(name: str) -> bool:
    from qcar_fast.model import PARAMETERS

    return name in PARAMETERS


def column_name(name: str) -> bool:
    """A column name as qcar-fast writes them: an ASCII identifier, or ``CASE.metric`` (two
    identifiers and a dot: a load case's column).  Safe in every sink as it is."""
    parts = name.split(".")
    return 0 < len(name) <= 128 and name.isascii() and len(parts) <= 2 and all(p.isidentifier() for p in parts)


def _partition_index(name: str) -> bool:
    return name.isascii() and name.isdigit() and (name == "0" or not name.startswith("0")) and len(name) <= 9


TEXT = Str(64 << 10)  # a short descriptive string (a command line, a description)
SCALAR = Either((Num(), Str(64 << 10), Null()))  # a road's descriptive values
LEVELS = ListOf(Num(), min_len=1)  # an axis: its levels, finite numbers

STUDY = Obj(
    {
        "command": Str(32, ("grid", "frequency")),
        "toml": Str(),
        "config": optional(Str()),
        "config_file": optional(TEXT),
        "from_file": optional(TEXT),
    },
    required=("command", "toml"),
)

RUN = Obj(
    {
        "format_version": Num(1, 1e6, integer=True),
        "package": TEXT,
        "version": Str(64),
        "kind": Str(32, ("grid", "frequency", "histories", "points", "cases", "optimize", "design")),
        "command": optional(TEXT),
        "model": TEXT,
        "method": TEXT,
        "gravity_m_s2": Num(0, 1e3),
        "settling_band": Num(0, 1),
        "grid_order": TEXT,
        "axes": MapOf(LEVELS, _parameter, "parameter names", 256),
        "axis_order": ListOf(Str(64), max_len=256),
        "metrics": ListOf(Str(128), max_len=4096),
        "columns": MapOf(Obj({"unit": Str(64), "description": TEXT}), column_name, "column names", 4096),
        "solver": Obj(
            {
                "method": Str(256),
                "dt_s": Num(0),
                "t_end_s": Num(0),
                "n_steps": Num(0, integer=True),
                "precision": Str(32),
                "method_description": TEXT,
                "samples": TEXT,
            }
        ),
        "road": MapOf(SCALAR, column_name, "road settings", 256),
        "laws": MapOf(Str(256), column_name, "law names", 64),
        "random_road": MapOf(Either((SCALAR, ListOf(Str(256), max_len=256))), column_name, "settings", 64),
        "study": STUDY,
        "runs": Num(0, integer=True),
    },
    required=("axes",),
)

PLAN = Obj(
    {
        "rows": Num(0, 2**62, integer=True),
        "partition_rows": Num(1, 2**62, integer=True),
        "partitions": Num(0, MAX_PARTITIONS, integer=True),
        "chunk_rows": Num(1, 2**62, integer=True),
        "compression": Str(32),
        "file_names": Str(64),
    },
    required=("rows", "partition_rows", "partitions"),
)

MANIFEST = Obj(
    {
        "format": Num(1, 1, integer=True),
        "run": RUN,
        "plan": PLAN,
        "done": MapOf(
            Obj({"rows": Num(0, 2**62, integer=True), "lifts_off": Num(0, 2**62, integer=True)}, required=("rows",)),
            _partition_index,
            "partition numbers (0, 1, 2, ...)",
            MAX_PARTITIONS,
        ),
    },
    required=("format", "run", "plan", "done"),
)


def read_json_file(path: Path, what: str, spec: Spec, limit: int) -> Any:
    """A JSON file read, parsed and validated against ``spec`` (``what`` names it)."""
    value = load_json(read_bytes(path, what, limit), f"{what} {path}")
    return validate(value, spec, f"{what} {path}")


def available_memory() -> int | None:
    """Memory the system can give without swapping [bytes] (``MemAvailable`` of /proc/meminfo),
    None where that is not known."""
    try:
        with open("/proc/meminfo", "rb") as f:
            for line in f:
                if line.startswith(b"MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def check_memory(nbytes: int, what: str, where: object) -> None:
    """Refuse, before allocating, a buffer of ``nbytes`` that a file's counts ask for when the
    machine cannot hold it: a file's footer or axes are untrusted, so no count sizes memory
    unchecked.  ``what`` says what the buffer is for; ``where`` names the file."""
    free = available_memory()
    if free is not None and nbytes > 0.8 * free:
        raise ParameterError(
            f"{where}: {what} would need {nbytes / 2**30:,.1f} GiB of memory, more than the "
            f"{free / 2**30:,.1f} GiB available; the file's row counts are not what this machine can read "
            "(a damaged or forged footer?)"
        )
