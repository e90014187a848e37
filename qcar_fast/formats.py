"""The text formats rows are printed in (``--format``), apart from the writers in ``tables``.

A module of its own with no imports beyond the standard library, so that the command line can
offer the choice in its options and help without loading pyarrow.
"""

from __future__ import annotations

from enum import Enum


class Format(str, Enum):
    """How rows are written as text."""

    table = "table"
    csv = "csv"
    json = "json"
    ndjson = "ndjson"  # one JSON object per line (JSON Lines): jq, DuckDB's read_json, pandas lines=True
