"""The command line, through typer's runner and through the console-script entry point."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from qcar_fast.cli import app, main

runner = CliRunner()


def test_grid_writes_the_papers_27_cases(tmp_path: Path) -> None:
    out = tmp_path / "p.parquet"
    result = runner.invoke(app, ["grid", "--n", "3", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "27 combinations x 5,000 exact steps" in result.output  # --method auto: linear laws, step road
    assert f"wrote {out}" in result.output
    assert "WARNING: 27 of 27 combinations (100.0 %) lift the wheel off" in result.output
    df = pd.read_parquet(out)
    assert len(df) == 27 and sorted(df["k1"].unique()) == [16000.0, 20000.0, 24000.0]


def test_grid_default_name_and_no_lift_off_message(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["grid", "--n", "2", "--step-height", "0.01", "--t-end", "1"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "qcar_grid_n2.parquet").exists()
    assert "no combination lifts the wheel off" in result.output
    again = runner.invoke(app, ["grid", "--n", "2", "--step-height", "0.01", "--t-end", "1"])
    assert again.exit_code == 2 and "exists; pass --force" in again.output


def test_grid_axes_threads_and_progress(tmp_path: Path) -> None:
    out = tmp_path / "g.parquet"
    args = [
        "grid",
        "--n",
        "4",
        "--k1",
        "20000",
        "--b1",
        "1000,2000",
        "--mu",
        "30:50:3",
        "--b2",
        "0:200",
        "--t-end",
        "0.5",
        "--dt",
        "5e-4",
        "--threads",
        "1",
        "--progress",
        "--out",
        str(out),
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    df = pd.read_parquet(out)
    assert len(df) == 1 * 3 * 1 * 1 * 2 * 4 * 1
    assert "(1 threads;" in result.output


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--k1", "abc"], "k1: cannot read 'abc'"),
        (["--ms", "-255"], "ms = -255 kg: masses and stiffnesses must be > 0"),
        (["--b1", "-1:10"], "damping must be >= 0"),
        (["--step-height", "0"], "step height must be > 0"),
        (["--dt", "0.05", "--method", "rk4"], "RK4 is unstable"),
        (["--dt", "0.05"], "needs 20 steps per period"),  # --method auto: exact here, no stability limit
        (["--dt", "0.01"], "steps per period"),
        (["--dt", "0"], "dt = 0.0 s: must be a finite number > 0"),
        (["--t-end", "1e-4"], "shorter than one step"),
        (["--n", "1"], "a range needs at least 2 points"),
        (["--threads", "0"], "threads = 0"),
        (["--out", "/nonexistent-folder/x.parquet"], "does not exist"),
        (["--k1", "1:2:1000", "--b1", "1:2:1000", "--mu", "1:2:1000", "--ms", "1:2:100000"], "more than the"),
        (["--step-height", "1e300"], "step_height = 1e+300 m is outside the physical range"),
        (["--step-height", "1e-320"], "step_height = 9.99989e-321 m is outside the physical range"),
        (["--ms", "2e7"], "ms = 2e+07 kg is outside the physical range qcar-fast accepts, 0.001 to 1e+06 kg"),
        (["--b1", "1e10"], "b1 = 1e+10 N*s/m is outside the physical range"),
        (["--k1", "1_6000"], "k1: cannot read '1_6000'"),
        (["--k1", "16000:24000:1e12"], "k1: 1,000,000,000,000 points on one axis; at most 1,000,000"),
        (["--n", "1000000000"], "points on one axis"),
        (["--t-end", "0.0015"], "t_end = 0.0015 s is not a whole number of steps dt = 0.001 s (1.5 steps)"),
        (["--k1", "nan"], "k1: nan is not a finite number"),
        (["--out", "x.csv"], "x.csv: grids are written as .parquet"),
    ],
)
def test_grid_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, args: list[str], words: str
) -> None:
    monkeypatch.chdir(tmp_path)
    out = [] if "--out" in args else ["--out", str(tmp_path / "x.parquet")]  # an option is given once
    result = runner.invoke(app, ["grid", *out, *args])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and words in lines[0], result.output
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["grid", "--bogus"], "No such option"),
        (["grid", "--n", "abc"], "--n 'abc' is not a whole number"),
        (["nosuchcommand"], "No such command"),
    ],
)
def test_usage_errors_are_one_line(capsys: pytest.CaptureFixture[str], argv: list[str], words: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("Error: ") and words in err[0], err


def test_main_runs_a_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["grid", "--n", "2", "--t-end", "0.1", "--out", str(tmp_path / "m.parquet")]) == 0
    assert "8 combinations" in capsys.readouterr().out


@pytest.mark.parametrize("method", ["rk4-f32", "rk4-matrix", "exact"])
def test_grid_methods(tmp_path: Path, method: str) -> None:
    out = tmp_path / "m.parquet"
    result = runner.invoke(app, ["grid", "--method", method, "--t-end", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert f"27 combinations x 1,000 {method} steps" in result.output
    ref = pd.read_parquet(tmp_path / "m.parquet")
    assert len(ref) == 27 and ref["body_acc_rms"].notna().all()


def test_version() -> None:
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0 and result.output.startswith("qcar-fast ")


@pytest.mark.slow
def test_every_command_has_help() -> None:
    import typer.main

    group = typer.main.get_command(app)
    assert group.commands, "no commands registered"
    for name, command in group.commands.items():
        assert command.help and command.help.strip(), name
        result = runner.invoke(app, [name, "--help"])
        assert result.exit_code == 0 and "Usage" in result.output, name
        for param in command.params:
            if param.name != "help":
                assert getattr(param, "help", None), f"{name} --{param.name} has no help"


@pytest.mark.slow
def test_ctrl_c_leaves_no_file_and_says_so(tmp_path: Path) -> None:
    # a real SIGINT to a real process, mid-run
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "big.parquet"
    code = "import sys; from qcar_fast.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "grid", "--n", "60", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.time() + 60
    while not list(tmp_path.glob(".big.parquet.partial-*")) and time.time() < deadline:
        time.sleep(0.05)  # wait until the run is writing
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert err.strip().splitlines()[-1] == "Error: interrupted; no output file was written or changed"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_short_help_and_completion() -> None:
    import typer.main

    group = typer.main.get_command(app)
    for argv in (
        ["-h"],
        ["grid", "-h"],
        ["plot", "-h"],
        ["plot", "surface", "-h"],
        *([n, "-h"] for n in group.commands),
    ):
        result = runner.invoke(app, argv)
        assert result.exit_code == 0 and result.output.startswith("Usage: "), argv
    top = runner.invoke(app, ["--help"]).output
    assert "--install-completion" in top and "-h, --help" in top
    assert "FILE" in runner.invoke(app, ["query", "-h"]).output.splitlines()[0]


def test_describe_tells_what_a_file_holds(tmp_path: Path) -> None:
    out = tmp_path / "d.parquet"
    args = ["grid", "--n", "2", "--t-end", "0.5", "--road", "bump", "--speed", "5,10", "--tire", "contact"]
    assert runner.invoke(app, [*args, "--out", str(out)]).exit_code == 0
    df = pd.read_parquet(out)
    result = runner.invoke(app, ["describe", str(out)])
    assert result.exit_code == 0, result.output
    text = result.output
    assert f"{out}: {len(df)} rows" in text and "tire = contact" in text and "kind = bump" in text
    assert "swept  speed [m/s]: 2 levels, 5 .. 10 (5, 10)" in text
    assert f"lift-off: {int(df['lifts_off'].sum())} of {len(df)} rows" in text
    assert "rebound_ratio = 1," in text  # no unit for a ratio
    for column in df.columns:
        assert f"  {column}" in text
    assert "body_acc_rms          [m/s^2]" in text
    bad = runner.invoke(app, ["describe", str(tmp_path / "missing.parquet")])
    assert bad.exit_code == 2 and len(bad.output.strip().splitlines()) == 1


@pytest.mark.slow
def test_grid_imports_no_analysis_or_plotting_package(tmp_path: Path) -> None:
    # grid's start-up is part of every sweep: it needs numba, numpy, pyarrow and typer only
    import json
    import subprocess
    import sys

    code = (
        "import json, sys; from qcar_fast.cli import main; "
        f"main(['grid', '--n', '2', '--t-end', '0.1', '--out', {str(tmp_path / 'g.parquet')!r}]); "
        "print(json.dumps([m for m in ('pandas', 'duckdb', 'matplotlib', 'polars') if m in sys.modules]))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


@pytest.mark.slow
def test_progress_without_a_terminal_is_a_line_every_ten_percent(tmp_path: Path) -> None:
    # stderr is not a terminal under the runner: plain lines with %, elapsed, ETA and rate
    result = runner.invoke(app, ["grid", "-n", "64", "--t-end", "0.05", "-o", str(tmp_path / "g.parquet")])
    assert result.exit_code == 0, result.output
    lines = [line for line in result.output.splitlines() if line.startswith("grid: ")]
    percents = [int(line.split("%")[0].split()[-1]) for line in lines]
    assert percents == sorted(percents) and percents[-1] == 100 and 2 <= len(lines) <= 11
    assert "ETA" in lines[0] and "combinations/s" in lines[0] and "elapsed" in lines[0]
    quiet = runner.invoke(app, ["grid", "-n", "8", "--t-end", "0.05", "-o", str(tmp_path / "q.parquet"), "-q"])
    assert not [line for line in quiet.output.splitlines() if line.startswith("grid: ")]
    again = runner.invoke(app, ["grid", "-n", "8", "--t-end", "0.05", "-o", str(tmp_path / "q.parquet"), "-f"])
    assert again.exit_code == 0 and "wrote" in again.output


def test_progress_lines_name_their_command(capsys: pytest.CaptureFixture[str]) -> None:
    from qcar_fast.cli.common import progress_lines

    advance = progress_lines(20, "evaluate")
    for done in (10, 20):
        advance(done)
    lines = capsys.readouterr().err.splitlines()
    assert [line.split("%")[0] for line in lines] == ["evaluate:  50 ", "evaluate: 100 "]
    assert "of 20 combinations" in lines[-1]
