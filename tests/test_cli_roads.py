"""The command line of roads and force laws: every road runs, options that do not apply are refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qcar_fast.cli import app
from qcar_fast.road import iso8608_gd0

runner = CliRunner()


def _grid(tmp_path: Path, *args: str) -> tuple[pd.DataFrame, dict]:
    out = tmp_path / "g.parquet"
    result = runner.invoke(app, ["grid", "--n", "2", "--t-end", "1", "--out", str(out), *args])
    assert result.exit_code == 0, result.output
    return pd.read_parquet(out), json.loads(pq.read_schema(out).metadata[b"qcar_fast"])


@pytest.mark.parametrize(
    ("args", "axes"),
    [
        (["--road", "bump", "--bump-height", "0.05,-0.05", "--speed", "5:15:3"], ["bump_height", "speed"]),
        (["--road", "sine", "--sine-freq", "1,8", "--sine-amplitude", "0.01"], ["sine_freq"]),
        (["--road", "iso8608", "--road-class", "B", "--speed", "15", "--road-seed", "7"], []),
    ],
    ids=["bump", "sine", "iso8608"],
)
def test_every_road_runs_and_its_axes_are_columns(tmp_path: Path, args: list[str], axes: list[str]) -> None:
    df, run = _grid(tmp_path, *args)
    kind = args[1]
    assert run["road"]["kind"] == kind
    n_axes = len(run["axis_order"])
    assert set(df.columns[:n_axes]) == set(run["axis_order"]) and list(df.columns[:2]) == ["ms", "mu"]
    for name in axes:
        assert df[name].nunique() > 1
    assert df["tire_defl_peak"].isna().all() and df["settling_time"].isna().all()  # step-only metrics
    assert (df["body_acc_rms"] > 0).all()
    if kind == "iso8608":
        assert (df["gd0"] == iso8608_gd0("B")).all() and run["road"]["road_seed"] == 7


def test_profile_road_from_a_csv(tmp_path: Path) -> None:
    csv = tmp_path / "road.csv"
    x = np.linspace(0, 40, 81)
    csv.write_text("x,z\n" + "\n".join(f"{a},{0.01 * np.sin(a)}" for a in x) + "\n")
    df, run = _grid(tmp_path, "--road", "profile", "--road-file", str(csv), "--speed", "10,20")
    assert sorted(df["speed"].unique()) == [10.0, 20.0]
    assert run["road"]["road_file"] == str(csv) and len(run["road"]["road_file_sha256"]) == 64
    short = runner.invoke(app, ["grid", "--road", "profile", "--road-file", str(csv), "--speed", "50", "--t-end", "1"])
    assert short.exit_code == 2 and "profile" in short.output and len(short.output.strip().splitlines()) == 1


def test_contact_tire_and_laws_are_columns_and_metadata(tmp_path: Path) -> None:
    df, run = _grid(tmp_path, "--tire", "contact", "--rebound-ratio", "1,3", "--stop-gap", "0.03", "--stop-k", "1e5")
    assert run["laws"]["tire"] == "contact" and run["laws"]["damper"].startswith("asymmetric")
    assert sorted(df["rebound_ratio"].unique()) == [1.0, 3.0] and (df["stop_k"] == 1e5).all()
    assert (df["tire_load_ratio_peak"] <= 1.0).all()
    assert df["lifts_off"].equals(df["airborne_time"] > 0)


def test_lift_off_warning_says_how_to_rerun(tmp_path: Path) -> None:
    result = runner.invoke(app, ["grid", "--n", "2", "--t-end", "0.5", "--out", str(tmp_path / "g.parquet")])
    assert "rerun with --tire contact" in result.output


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--speed", "10"], "--speed is an axis of the bump, iso8608 and profile roads, not of --road step"),
        (["--road", "sine", "--step-height", "0.1"], "--step-height is an axis of the step road, not of --road sine"),
        (["--road", "bump", "--gd0", "1e-4"], "--gd0 is an axis of the iso8608 road"),
        (["--road-class", "C"], "--road-class applies to --road iso8608 only"),
        (["--road", "iso8608", "--road-class", "C", "--gd0", "1e-4"], "give --road-class or --gd0, not both"),
        (["--road", "iso8608", "--road-class", "Z"], "Z"),
        (["--road-file", "x.csv"], "--road-file applies to --road profile only"),
        (["--road", "profile"], "--road profile needs --road-file"),
        (["--road", "profile", "--road-file", "/nonexistent.csv"], "/nonexistent.csv"),
        (["--stop-gap", "0.02"], "a bump stop needs both --stop-gap [m] and --stop-k [N/m]"),
        (["--rebound-ratio", "0"], "rebound_ratio = 0 1: rebound_ratio must be > 0"),
        (["--road", "bump", "--bump-height", "0"], "bump_height = 0 m: must be non-zero"),
        (["--road", "sine", "--method", "exact"], "integrates the step road only"),  # rk4-matrix takes roads
        (["--tire", "contact", "--method", "exact"], "needs linear laws"),
        (["--tire", "bouncy"], "Invalid value for '--tire'"),
        (["--stop-gap", "0.02", "--stop-k", "1e9"], "stop_k=1e+09"),
    ],
)
def test_inapplicable_or_bad_options_are_one_line(tmp_path: Path, args: list[str], words: str) -> None:
    result = runner.invoke(app, ["grid", "--t-end", "1", "--out", str(tmp_path / "x.parquet"), *args])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert lines[-1].startswith("Error") or "Usage" in lines[0], result.output
    assert words in result.output, result.output
    assert not (tmp_path / "x.parquet").exists()


@pytest.mark.slow
def test_simulate_every_road_with_the_airborne_column(tmp_path: Path) -> None:
    out = tmp_path / "h.csv"
    fig = tmp_path / "h.png"
    args = ["simulate", "--road", "bump", "--bump-height", "-0.05", "--bump-length", "0.5", "--speed", "8"]
    result = runner.invoke(app, [*args, "--tire", "contact", "--t-end", "1", "--out", str(out), "--plot", str(fig)])
    assert result.exit_code == 0, result.output
    df = pd.read_csv(out).rename(columns=lambda c: c.split(" [")[0])  # headers carry units
    assert df["airborne"].any() and {"w", "tire_force", "bump_height"} <= set(df.columns)
    assert (df.loc[df["airborne"], "tire_force"] <= 1e-9).all()  # off the ground: no force
    assert fig.stat().st_size > 10_000
