"""The import graph: commands that only read files never load the compiler (numba), and the
package's layers import one way (the import-linter contracts in pyproject.toml, run in CI)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from qcar_fast.cli import app

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("layer") / "g.parquet"
    result = CliRunner().invoke(app, ["grid", "-n", "2", "--t-end", "0.1", "-q", "-o", str(path)])
    assert result.exit_code == 0, result.output
    return path


@pytest.mark.slow
@pytest.mark.parametrize(
    "args",
    [
        ["describe", "{f}"],
        ["query", "{f}", "--limit", "2"],
        ["sensitivity", "{f}"],
        ["report", "{f}", "-o", "{d}/rep"],
        ["plot", "surface", "{f}", "-o", "{d}/s.png"],
    ],
    ids=lambda a: " ".join(a[:2]),
)
def test_reading_commands_never_import_numba(grid_file: Path, tmp_path: Path, args: list[str]) -> None:
    argv = [a.format(f=grid_file, d=tmp_path) for a in args]
    code = (
        "import sys\nfrom qcar_fast.cli import main\n"
        f"status = main({argv!r})\n"
        "assert status in (0, None), status\n"
        "print('numba' in sys.modules, any(m.startswith('qcar_fast.kernels') for m in sys.modules))\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "False False", result.stdout
