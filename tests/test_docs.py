"""The README and docs/ run: every ``bash`` and ``python`` block is executed, in order, in a
fresh folder per document (so a block may use what an earlier block of its document wrote).

Blocks are marked by an HTML comment on the line before them, which a Markdown viewer hides:

- ``<!-- doc-test: skip REASON -->``: not run (an install step, a placeholder such as s3:// or a
  tcp:// scheduler); the reason is required.
- ``<!-- doc-test: replace "A" "B" -->``: run with A replaced by B (a small n where the text says
  10^6 combinations); several may be given, separated by ``;``.
- ``<!-- doc-test: file NAME -->`` before a ``toml`` (or any) block: its text is written to NAME.

Every folder starts with ``qcar_grid_n100.parquet``, the main job's file, made small (n = 4):
the documents read it as the set-up command leaves it.  Blocks of other kinds (``text``, output)
are not run.  ``docs/columns.md`` must be what ``qcar_fast.columns`` generates.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"^(?:<!-- doc-test: (?P<marker>.*?) -->\n)?```(?P<info>[\w-]*)\n(?P<body>.*?)^```", re.S | re.M)
RUN = ("bash", "sh", "python")


def blocks(path: Path) -> list[tuple[int, str, str, str]]:
    """(line, info, body, marker) of every fenced block of ``path``."""
    text = path.read_text(encoding="utf-8")
    return [
        (text[: m.start()].count("\n") + 1, m.group("info"), m.group("body"), m.group("marker") or "")
        for m in BLOCK.finditer(text)
    ]


def _replacements(marker: str) -> list[tuple[str, str]]:
    out = []
    for part in marker.split(";"):
        words = shlex.split(part.strip())
        if words and words[0] == "replace":
            assert len(words) == 3, f"replace takes two strings: {part!r}"
            out.append((words[1], words[2]))
    return out


def test_every_marker_is_known_and_every_skip_says_why() -> None:
    for path in DOCS:
        for line, _, _, marker in blocks(path):
            for part in filter(None, (p.strip() for p in marker.split(";"))):
                kind = part.split()[0]
                assert kind in ("skip", "replace", "file"), f"{path.name}:{line}: unknown marker {part!r}"
                assert kind != "skip" or len(part.split()) > 1, f"{path.name}:{line}: a skip needs its reason"


def test_columns_doc_is_generated_from_the_registry() -> None:
    from qcar_fast import columns

    assert (ROOT / "docs" / "columns.md").read_text(encoding="utf-8") == columns.markdown(), (
        "docs/columns.md is out of date: python -m qcar_fast.columns > docs/columns.md"
    )


def test_every_document_links_to_files_that_exist() -> None:
    for path in DOCS:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", path.read_text(encoding="utf-8")):
            if "://" in target:
                continue
            assert (path.parent / target).exists(), f"{path.name}: link to missing {target}"


OWN_RUNNER = {"design.md"}  # tests/test_design_docs.py runs it, with checks of what each example prints


@pytest.mark.slow
@pytest.mark.parametrize("path", [p for p in DOCS if p.name not in OWN_RUNNER], ids=lambda p: p.name)
def test_every_block_runs(path: Path, tmp_path: Path) -> None:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    env["PYTHONPATH"] = str(ROOT)
    seed = ["qcar-fast", "grid", "--n", "4", "-q", "-o", "qcar_grid_n100.parquet"]
    subprocess.run(seed, cwd=tmp_path, env=env, check=True, capture_output=True, timeout=300)
    for line, info, body, marker in blocks(path):
        if marker.startswith("file "):
            (tmp_path / marker.split(None, 1)[1].strip()).write_text(body, encoding="utf-8")
            continue
        if info not in RUN or marker.startswith("skip"):
            continue
        if "--dask" in body and importlib.util.find_spec("distributed") is None:
            continue  # the Dask extra: not installed by the README's test command alone (CI installs it)
        for old, new in _replacements(marker):
            assert old in body, f"{path.name}:{line}: replace {old!r}: not in the block"
            body = body.replace(old, new)
        command = ["bash", "-euo", "pipefail", "-c", body] if info != "python" else [sys.executable, "-c", body]
        result = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
        assert result.returncode == 0, (
            f"{path.name}:{line} failed:\n{body}\n{result.stdout[-2000:]}{result.stderr[-3000:]}"
        )
