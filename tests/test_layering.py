"""The import graph: commands that only read files never load the compiler (numba), and the
package's layers import one way (the import-linter contracts in pyproject.toml, run in CI)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from qcar_fast import _numba_env
from qcar_fast.cli import app, options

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


# Packages a light command must not load (each test says which of them its command may).
HEAVY = ("numba", "llvmlite", "pyarrow", "pandas", "duckdb", "matplotlib", "scipy", "qcar_fast.points")


def _modules_after(argv: list[str]) -> dict[str, bool]:
    """Run the console script's ``main`` on ``argv`` in a fresh interpreter; which of the heavy
    packages it imported."""
    code = (
        "import sys\nfrom qcar_fast.cli import main\n"
        f"status = main({argv!r})\n"
        "assert status in (0, None), status\n"
        f"print(*[name in sys.modules for name in {HEAVY!r}])\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    return dict(zip(HEAVY, [word == "True" for word in result.stdout.split()[-len(HEAVY) :]], strict=True))


def test_help_loads_no_data_or_compiler_packages() -> None:
    """The command list is built from the registries alone: no pyarrow, no compiler, no readers."""
    loaded = _modules_after(["--help"])
    expected = {name: False for name in HEAVY}
    if _numba_env.cpu_may_have_avx512():  # only llvmlite can tell whether to widen the vectors
        del expected["llvmlite"], loaded["llvmlite"]
    assert loaded == expected


def test_describe_reads_with_pyarrow_alone() -> None:
    """describe reads the metadata and counts the lift-off flags with pyarrow: pandas (which a
    boolean column's to_numpy loads), duckdb, matplotlib and the compiler stay out."""
    loaded = _modules_after(["describe", str(ROOT / "data" / "paper_grid.parquet")])
    assert loaded["pyarrow"]
    assert not any(loaded[name] for name in ("numba", "pandas", "duckdb", "matplotlib", "qcar_fast.points"))


def test_cli_constants_match_the_library() -> None:
    """The values the options state without importing their modules are those modules' values."""
    from qcar_fast import analysis, dataset, points, sweep

    assert options.DOMAINS == tuple(points.DOMAINS)
    assert options.PARETO_X == analysis.PARETO_X
    assert options.CHUNK_ROWS == sweep.CHUNK_ROWS
    assert options.PARTITION_ROWS == dataset.PARTITION_ROWS


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("processor\t: 0\nflags\t\t: fpu sse2 avx2 fma\n", False),
        ("processor\t: 0\nflags\t\t: fpu avx2 avx512f avx512bw\n", True),
        ("processor\t: 0\nflags\t\t: fpu avx512fake\n", False),  # a whole word, not a prefix
        ("Processor\t: ARMv8\nFeatures\t: fp asimd\n", True),  # no flags line: llvmlite decides
    ],
)
def test_cpuinfo_decides_whether_llvmlite_is_asked(tmp_path: Path, text: str, expected: bool) -> None:
    path = tmp_path / "cpuinfo"
    path.write_text(text)
    assert _numba_env.cpu_may_have_avx512(str(path)) is expected
    assert _numba_env.cpu_may_have_avx512(str(tmp_path / "missing")) is True


def test_cpuinfo_agrees_with_llvm_on_this_machine() -> None:
    """Skipping llvmlite is right only if LLVM would not have found AVX-512 either."""
    import llvmlite.binding as llvm

    llvm_has = "+avx512f" in llvm.get_host_cpu_features().flatten().split(",")
    assert _numba_env.cpu_may_have_avx512() or not llvm_has
