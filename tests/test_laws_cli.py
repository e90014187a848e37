"""The new force laws from the command line and from Python: measured damper curves, skyhook and
groundhook dampers, progressive and top-out stops.  Refusals are one line and exit 2; where a new
law reduces to an old one (a curve that is a line, a semi-active damper with c_min = c_max, a
top-out stop the travel never reaches) it must give the old law's numbers."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qcar_fast import points
from qcar_fast.cli import app
from qcar_fast.engine import Physics, SolverConfig
from qcar_fast.model import ParameterError

runner = CliRunner()
SHORT = ["--t-end", "1", "--n", "2"]
MIDDLE = {"ms": [255.0], "mu": [40.0], "k1": [20000.0], "k2": [170000.0], "b2": [0.0], "step_height": [0.1]}


def _curve(tmp_path: Path, rows: str = "-1.0,-1800\n-0.3,-900\n0,0\n0.3,600\n1.0,1400\n") -> Path:
    path = tmp_path / "curve.csv"
    path.write_text("velocity [m/s],force [N]\n" + rows)
    return path


def _refused(args: list[str], words: str) -> None:
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and words in lines[0], result.output
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["grid", "--damper", "skyhook", "--b1", "1000"], "b1 is the b1-and-r damper's"),
        (["grid", "--c-sky", "1000"], "needs --damper skyhook"),
        (["grid", "--damper", "skyhook", "--c-ground", "1000"], "needs --damper groundhook"),
        (["grid", "--damper-scale", "1.2"], "needs --damper-file CSV"),
        (["grid", "--damper", "skyhook", "--c-min", "3000", "--c-max", "1000"], "c_min = 3000 N*s/m exceeds"),
        (["grid", "--stop-k3", "1e7"], "is the bump stop's cubic term"),
        (["frequency", "--damper", "skyhook"], "a skyhook damper is not linear"),
        (["frequency", "--topout-gap", "0.03", "--topout-k", "3e4"], "a top-out stop is not linear"),
        (["simulate", "--damper", "groundhook", "--rebound-ratio", "2"], "rebound_ratio is the b1-and-r damper's"),
    ],
)
def test_law_options_that_do_not_fit_are_refused_in_one_line(
    args: list[str], words: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    _refused(args, words)
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_a_damper_file_that_is_not_a_curve_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    bad = _curve(tmp_path, "-1.0,-1800\n0.3,600\n0,0\n")  # velocity not increasing
    _refused(["grid", "--damper-file", str(bad), *SHORT], "velocity")
    _refused(["grid", "--damper-file", str(_curve(tmp_path)), "--rebound-ratio", "2"], "rebound_ratio")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curve.csv"]


def test_grid_with_a_damper_curve_records_its_digest_and_law(tmp_path: Path) -> None:
    curve = _curve(tmp_path)
    out = tmp_path / "c.parquet"
    args = ["grid", "--damper-file", str(curve), "--damper-scale", "0.8:1.2", "--tire", "contact", *SHORT, "-o"]
    result = runner.invoke(app, [*args, str(out)])
    assert result.exit_code == 0, result.output
    table = pq.read_table(out)
    assert sorted(set(table.column("damper_scale").to_pylist())) == [0.8, 1.2]
    assert set(table.column("b1").to_pylist()) == {0.0}  # the b1-and-r damper is not fitted
    run = json.loads(table.schema.metadata[b"qcar_fast"])
    assert run["solver"]["method"] == "rk4-located"  # auto: switching laws
    assert run["laws"]["damper"].startswith("measured curve")
    text = json.dumps(run)
    assert hashlib.sha256(curve.read_bytes()).hexdigest() in text
    power = np.array(table.column("damper_power_rms").to_pylist())
    assert np.all(power > 0)


def _evaluate(physics: Physics, cols: dict, method: str = "rk4-located") -> dict[str, float]:
    setting = points.Setting("time", physics, SolverConfig(dt=1e-3, t_end=1.5, method=method))
    table = points.evaluate_setting(setting, {**MIDDLE, **cols})
    return {name: table.column(name)[0].as_py() for name in setting.metrics}


def _close(got: dict[str, float], want: dict[str, float], rtol: float) -> None:
    for name, w in want.items():
        g = got[name]
        if isinstance(w, bool) or w is None or name == "settling_time":  # a flag, or a sample time
            assert g == w or (np.isnan(g) and np.isnan(w)), name
        elif name == "tire_load_ratio_peak" or not np.isnan(w):
            assert g == pytest.approx(w, rel=rtol, abs=1e-12), name


def test_skyhook_with_c_min_equal_c_max_is_the_passive_damper() -> None:
    # c is clipped to [c_min, c_max] = {b}: D = b*s' whatever x1' does; the switches still fire
    passive = _evaluate(Physics(), {"b1": [1400.0]}, method="exact")
    for damper, gain in (("skyhook", "c_sky"), ("groundhook", "c_ground")):
        semi = _evaluate(Physics(damper=damper), {gain: [2500.0], "c_min": [1400.0], "c_max": [1400.0]})
        _close(semi, passive, rtol=2e-6)  # RK4's error at 1 ms against the exact discretisation


def test_a_straight_damper_curve_is_the_passive_damper(tmp_path: Path) -> None:
    # slope 700 N*s/m scaled by 2: b1 = 1400; its knots are switches that change nothing
    curve = _curve(tmp_path, "-1.0,-700\n-0.2,-140\n0,0\n0.5,350\n2.0,1400\n")
    passive = _evaluate(Physics(), {"b1": [1400.0]}, method="exact")
    got = _evaluate(Physics(damper_file=str(curve)), {"damper_scale": [2.0]})
    _close(got, passive, rtol=2e-6)


def test_points_refuse_what_a_law_does_not_have() -> None:
    with pytest.raises(ParameterError, match="b1 is the b1-and-r damper's"):
        _evaluate(Physics(damper="skyhook"), {"b1": [1000.0]})
    with pytest.raises(ParameterError, match="point 1: c_min = 2000 N\\*s/m exceeds c_max = 1000"):
        setting = points.Setting("time", Physics(damper="skyhook"))
        setting.columns({"c_min": np.array([300.0, 2000.0]), "c_max": np.array([3000.0, 1000.0])})
    with pytest.raises(ParameterError, match="a skyhook damper is not linear"):
        setting = points.Setting("frequency", Physics(road="iso8608", damper="skyhook"))
        points.evaluate_setting(setting, {"c_sky": [1000.0]})


def test_a_stored_study_with_a_new_law_repeats_the_run(tmp_path: Path) -> None:
    # the study in the file holds no b1 or r for a damper that has none, and the curve by its
    # digest only: --from-file gives the same rows (the curve named again on the command line)
    curve = _curve(tmp_path)
    runs = [
        (["--damper", "skyhook", "--c-sky", "1000:3000"], []),
        (["--damper-file", str(curve), "--damper-scale", "0.8:1.2"], ["--damper-file", str(curve)]),
    ]
    for i, (law, again) in enumerate(runs):
        first, second = tmp_path / f"a{i}.parquet", tmp_path / f"b{i}.parquet"
        result = runner.invoke(app, ["grid", *law, *SHORT, "-o", str(first)])
        assert result.exit_code == 0, result.output
        result = runner.invoke(app, ["grid", "--from-file", str(first), *again, "-o", str(second)])
        assert result.exit_code == 0, result.output
        a, b = (pq.read_table(p).to_pandas() for p in (first, second))
        assert a.equals(b)  # NaN where NaN (settling_time)
        study = json.loads(pq.read_schema(first).metadata[b"qcar_fast"])["study"]
        assert "b1" not in json.dumps(study) and "rebound_ratio" not in json.dumps(study)
