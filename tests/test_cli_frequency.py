"""The ``frequency`` and ``plot transmissibility`` commands through the CLI runner."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qcar_fast import frequency
from qcar_fast.cli import app
from qcar_fast.engine import Physics
from qcar_fast.grid import GridSpec

runner = CliRunner()


def test_frequency_command_writes_the_sweep(tmp_path: Path) -> None:
    out = tmp_path / "f.parquet"
    result = runner.invoke(app, ["frequency", "--n", "3", "--road-class", "C", "--speed", "20", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "27 combinations" in result.output and f"wrote {out}" in result.output
    df = pd.read_parquet(out)
    assert len(df) == 27 and set(frequency.FREQUENCY_METRICS) <= set(df.columns)
    run = json.loads(pq.read_schema(out).metadata[b"qcar_fast"])
    assert run["kind"] == "frequency" and run["road"]["road_class"] == "C"
    spec = GridSpec.from_strings({"gd0": "256e-6", "speed": "20"}, 3, Physics(road="iso8608", road_class="C"))
    want = frequency.columns(spec.columns(0, spec.size), random_road=True)
    np.testing.assert_array_equal(df["body_acc_wk_rms"].to_numpy(), want["body_acc_wk_rms"])
    again = runner.invoke(app, ["frequency", "--n", "3", "--out", str(out)])
    assert again.exit_code == 2 and "exists" in again.output


def test_frequency_on_a_step_road_has_modes_only(tmp_path: Path) -> None:
    out = tmp_path / "m.parquet"
    result = runner.invoke(app, ["frequency", "--road", "step", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "RMS columns need --road iso8608" in result.output
    names = pq.read_schema(out).names
    assert "wheel_freq" in names and "body_acc_wk_rms" not in names


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--tire", "contact"], "linear tire"),
        (["--rebound-ratio", "2"], "asymmetric damper"),
        (["--stop-gap", "0.05", "--stop-k", "1e5"], "bump stop"),
        (["--road", "step", "--road-class", "C"], "applies to --road iso8608 only"),
        (["--k1", "-5"], "k1"),
    ],
)
def test_frequency_refusals_are_one_line(tmp_path: Path, args: list[str], words: str) -> None:
    out = tmp_path / "r.parquet"
    result = runner.invoke(app, ["frequency", "--out", str(out), *args])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: ") and words in lines[0], result.output
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_plot_transmissibility(tmp_path: Path) -> None:
    out = tmp_path / "bode.png"
    result = runner.invoke(app, ["plot", "transmissibility", "--b1", "1000,1800", "--mu", "35,45", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.stat().st_size > 10_000
    bad = runner.invoke(
        app, ["plot", "transmissibility", "--f-min", "10", "--f-max", "1", "--out", str(out), "--force"]
    )
    assert bad.exit_code == 2 and "f-min" in bad.output
    many = runner.invoke(app, ["plot", "transmissibility", "--k1", "1e4:3e4:5", "--b1", "1e3:2e3:5", "--out", str(out)])
    assert many.exit_code == 2 and "at most 16" in many.output


@pytest.mark.parametrize("command", [["frequency"], ["plot", "transmissibility"]])
def test_help_text(command: list[str]) -> None:
    result = runner.invoke(app, [*command, "--help"])
    assert result.exit_code == 0 and "Example" in result.output
