"""Writing text a person or another program will read: the one place that escapes strings for
the sinks qcar-fast writes to.

Every string that came from a file (a grid file's metadata, a file name, a column's unit or
description, a stored study) is untrusted (see ``untrusted``); it goes through one of these on
its way out:

- ``terminal``: C0 and C1 control characters, DEL and the Unicode bidirectional overrides
  shown as ``\\x1b``-style escapes, so no file can clear the screen, set the window title or
  reorder what is printed.
- ``markdown`` (text) and ``markdown_code`` (a code span): no backtick breaks out of a code
  span, no ``<img onerror>`` or ``<script>`` survives as live HTML in a CommonMark viewer.
- ``html`` (element text and attribute values) and ``script_json`` (JSON inside ``<script>``).
- ``csv_cell``: a text cell that a spreadsheet would run as a formula (it starts with ``=``,
  ``+``, ``-``, ``@``, a tab or a carriage return) gets a leading ``'`` (OWASP's advice); numbers
  are numeric cells and are never changed.

The functions are pure and total: any ``str`` in, safe text out.
"""

from __future__ import annotations

import html as _html
import json
import re
from typing import Any

# C0 controls but newline (and tab where allowed), DEL, C1 controls, bidi embeddings, overrides
# and isolates (U+202A-U+202E, U+2066-U+2069; "Trojan Source"), line and paragraph separators
_CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069\u2028\u2029]")
_CONTROL_ALL = re.compile("[\x00-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069\u2028\u2029]")
# Markdown's punctuation that can open or close inline markup in running text (CommonMark 6;
# GFM's | and ~ too): emphasis, code, links, images, tables.  An underscore inside a word
# (road_class) opens nothing and stays as it is; one at a word's edge is escaped.  Text is
# always placed inline (never at a line's start), so #, -, + and digits need no escape.
MARKDOWN_SPECIAL = re.compile(r"([\\`*\[\]|~]|(?<![A-Za-z0-9])_|_(?![A-Za-z0-9]))")
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")  # spreadsheet formula triggers (OWASP CSV injection)


def _visible(match: re.Match[str]) -> str:
    code = ord(match.group(0))
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def terminal(text: Any, newlines: bool = False) -> str:
    """``text`` with every control character shown as an escape (``\\x1b``); a newline kept
    only with ``newlines`` (multi-line output), a tab kept in either case."""
    text = str(text)
    return (_CONTROL if newlines else _CONTROL_ALL).sub(_visible, text).replace("\t", "\t" if newlines else " ")


def one_line(text: Any) -> str:
    """``terminal`` with newlines shown as ``\\n``: a value printed inside one line."""
    return terminal(str(text).replace("\r\n", "\n"), newlines=False)


def markdown(text: Any) -> str:
    """``text`` as literal Markdown text: HTML's ``& < >`` as entities, Markdown's punctuation
    backslash-escaped, controls shown as escapes, on one line."""
    text = one_line(text)
    text = text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return MARKDOWN_SPECIAL.sub(r"\\\1", text)


def markdown_code(text: Any) -> str:
    """``text`` as a Markdown code span: delimited by one more backtick than its longest run of
    backticks (CommonMark 6.1), padded with a space where it starts or ends with one, on one
    line.  Nothing inside a code span is markup or HTML."""
    text = one_line(text)
    longest = max((len(run) for run in re.findall(r"`+", text)), default=0)
    fence = "`" * (longest + 1)
    pad = " " if text.startswith(("`", " ")) or text.endswith(("`", " ")) or not text else ""
    return f"{fence}{pad}{text}{pad}{fence}"


def html(text: Any) -> str:
    """``text`` as HTML element text or a quoted attribute value (``& < > " '`` as entities,
    controls shown as escapes)."""
    return _html.escape(terminal(text, newlines=True), quote=True)


def script_json(value: Any) -> str:
    """``value`` as JSON safe inside an HTML ``<script>`` element: ``<``, ``>``, ``&`` and the
    line separators as ``\\u`` escapes, so no string ends the script (``</script>``) or opens a
    comment (``<!--``)."""
    text = json.dumps(value, ensure_ascii=False, allow_nan=False)
    for char, code in (
        ("<", "\\u003c"),
        (">", "\\u003e"),
        ("&", "\\u0026"),
        ("\u2028", "\\u2028"),
        ("\u2029", "\\u2029"),
    ):
        text = text.replace(char, code)
    return text


def csv_cell(text: str) -> str:
    """A text cell for CSV: one that starts as a spreadsheet formula gets a leading ``'``."""
    return "'" + text if text.startswith(FORMULA_START) else text
