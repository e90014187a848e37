"""describe and report on frequency files (no solver, the road class from gd0, lift-off from
the Gaussian lift_off_fraction), report's folder name, a coarse dt refused by grid with the
weighted metrics, and the build requirement of the PEP 639 licence."""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import scipy.special
from typer.testing import CliRunner

from qcar_fast import road
from qcar_fast.cli import app

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture(scope="module")
def freq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("f") / "f.parquet"  # the class C road given by its gd0, not by name
    code, _, err = _run("frequency", "--n", "3", "--gd0", "0.000256", "--speed", "15,25", "-o", str(path))
    assert code == 0, err
    return path


def _gaussian_words(path: Path) -> tuple[str, str]:
    """The worst share [%] and the count above 0, from the load ratio (erfc here, not the file's column)."""
    sigma = pq.read_table(path)["tire_load_ratio_rms"].to_numpy()
    share = 0.5 * scipy.special.erfc(1.0 / (math.sqrt(2.0) * sigma))
    return f"{100 * share.max():.3g} %", f"{np.count_nonzero(share > 0)} of {len(sigma)} combinations above 0"


def test_iso8608_class_inverts_iso8608_gd0() -> None:
    for name in "ABCDEFGH":
        assert road.iso8608_class(road.iso8608_gd0(name)) == name
        assert road.iso8608_class(16e-6 * 4.0 ** "ABCDEFGH".index(name)) == name
    for gd0 in (1e-3, 2.5e-4, 0.0, 4e-6):
        assert road.iso8608_class(gd0) is None


def test_describe_a_frequency_file(freq: Path) -> None:
    code, out, _ = _run("describe", str(freq))
    assert code == 0
    assert "?" not in out and "solver:" not in out and "road_seed" not in out
    assert re.search(r"^road: kind = iso8608, road_class = C$", out, flags=re.M)
    worst, count = _gaussian_words(freq)
    assert f"lift-off: the Gaussian model predicts lift-off for {worst} of the time in the worst combination" in out
    assert count in out


def test_describe_a_grid_file_keeps_its_solver(tmp_path: Path) -> None:
    path = tmp_path / "g.parquet"
    assert _run("grid", "--n", "2", "--road", "iso8608", "--road-class", "B", "--t-end", "1", "-o", str(path))[0] == 0
    code, out, _ = _run("describe", str(path))
    assert code == 0 and "solver: rk4-matrix, dt = 0.001 s, t_end = 1.0 s, float64" in out
    assert "road: kind = iso8608, road_seed = 0, road_class = B" in out  # a realisation: its seed matters
    assert "lift-off: 8 of 8 rows" in out or "lift-off: 0 of 8 rows" in out


@pytest.mark.slow
def test_report_on_a_frequency_file(freq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = _run("report", str(freq), "-o", "rep")
    assert code == 0, err
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "?" not in text and "solver:" not in text and "road_seed" not in text
    assert "- road: kind = iso8608, road_class = C\n" in text
    worst, count = _gaussian_words(freq)
    assert f"The Gaussian model predicts lift-off for {worst} of the time in the worst combination; {count}" in text
    assert "no `lifts_off` column" not in text


@pytest.mark.parametrize("name", ["rep.md", "rep.html", "out/REP.MD"])
def test_report_refuses_a_file_name(freq: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()
    code, out, err = _run("report", str(freq), "-o", name)
    assert code == 2 and out == ""
    stem = Path(name).stem
    assert err == f"Error: -o {name}: report writes a folder: give a name without an extension, e.g. -o {stem}\n"
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["out"]  # nothing made


def test_grid_refuses_a_coarse_dt_with_the_weighted_metrics(tmp_path: Path) -> None:
    path = tmp_path / "g.parquet"
    code, _, err = _run("grid", "--n", "2", "--dt", "0.004", "--t-end", "1", "--metrics", "basic,mtvv", "-o", str(path))
    assert code == 2 and not path.exists()
    assert err.startswith("Error: dt = 4 ms: the discretised Wk is 26.4% off at 80 Hz; the ISO 2631-1 metrics need")
    assert err.count("\n") == 1
    assert _run("grid", "--n", "2", "--dt", "0.004", "--t-end", "1", "-o", str(path))[0] == 0  # basic: fine
    code, _, err = _run("grid", "--n", "2", "--metrics", "iso2631", "--t-end", "1", "-o", str(path), "-f")
    assert code == 0, err  # the default dt = 1 ms
    code, _, err = _run("grid", "--n", "2", "--metrics", "", "-o", str(tmp_path / "e.parquet"))
    assert code == 2 and err == "Error: --metrics: empty; give basic, iso2631 or a comma list of metric names\n"


def test_build_backend_knows_the_spdx_licence() -> None:
    # PEP 639: license = "MIT" (a string, not a table) needs setuptools >= 77
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert isinstance(meta["project"]["license"], str)
    (req,) = [r for r in meta["build-system"]["requires"] if r.startswith("setuptools")]
    assert int(re.fullmatch(r"setuptools>=(\d+)(\.\d+)*", req).group(1)) >= 77
