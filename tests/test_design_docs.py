"""Every example of docs/design.md runs as written, in order, in one empty folder: the TOML
blocks (first line ``# file: NAME``) are written, the ``qcar-fast`` lines of the sh blocks run
through the CLI runner (exit 0), the Python blocks are executed."""

from __future__ import annotations

import importlib.util
import re
import shlex
from pathlib import Path

import pytest
from typer.testing import CliRunner

from qcar_fast.cli import app

DOC = Path(__file__).resolve().parents[1] / "docs" / "design.md"
BLOCK = re.compile(r"^```(\w*)\n(.*?)^```", re.MULTILINE | re.DOTALL)
MISSING = [m for m in ("SALib", "pymoo", "xarray") if importlib.util.find_spec(m) is None]


def blocks() -> list[tuple[str, str]]:
    return [(m.group(1), m.group(2)) for m in BLOCK.finditer(DOC.read_text())]


def test_the_doc_has_examples_of_every_command() -> None:
    text = " ".join(body for kind, body in blocks() if kind == "sh")
    for command in ("sample", "evaluate", "sensitivity", "optimize", "plot pareto", "--cases"):
        assert f"{command}" in text, command


@pytest.mark.slow
@pytest.mark.skipif(bool(MISSING), reason=f"pip install 'qcar-fast[design]' (missing {MISSING})")
def test_every_example_in_docs_design_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    ran = 0
    for kind, body in blocks():
        if kind == "toml":
            first, _, rest = body.partition("\n")
            name = first.removeprefix("# file:").strip()
            assert first.startswith("# file:") and name, first
            (tmp_path / name).write_text(body)
        elif kind == "sh":
            for line in body.splitlines():
                if not line.startswith("qcar-fast "):
                    continue
                result = runner.invoke(app, shlex.split(line)[1:])
                assert result.exit_code == 0, (line, result.output)
                ran += 1
        elif kind == "python":
            exec(compile(body, str(DOC), "exec"), {"__name__": "__doc_example__"})
            ran += 1
    assert ran >= 15
    assert (tmp_path / "front_laden.png").stat().st_size > 10_000
