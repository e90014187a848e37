"""query, sensitivity, plot, simulate and paper through the CLI runner."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest
from typer.testing import CliRunner

from qcar_fast import tables
from qcar_fast.analysis import file_metrics
from qcar_fast.cli import app, common, read
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.sweep import write_grid

runner = CliRunner()


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("c") / "g.parquet"
    write_grid(
        GridSpec.from_strings({"mu": "35:45:3", "k1": "16000:24000:4", "b1": "1000:1800:5", "step_height": "0.02"}, 3),
        path,
        SolverConfig(t_end=1.0),
    )
    return path


def ok(args: list[str]) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    return result.stdout


def test_query_formats(grid_file: Path) -> None:
    df = pd.read_parquet(grid_file)
    rows = json.loads(
        ok(
            [
                "query",
                str(grid_file),
                "--where",
                "k1 > 20000",
                "--columns",
                "k1,b1,body_acc_rms",
                "--sort",
                "body_acc_rms",
                "--limit",
                "3",
                "--format",
                "json",
            ]
        )
    )
    want = df[df.k1 > 20000].sort_values("body_acc_rms").head(3)
    assert [r["body_acc_rms"] for r in rows] == want.body_acc_rms.tolist()
    csv_out = ok(["query", str(grid_file), "--best", "body_acc_rms", "--columns", "k1,body_acc_rms", "--format", "csv"])
    assert csv_out.splitlines()[0] == "k1 [N/m],body_acc_rms [m/s^2]"
    assert float(csv_out.splitlines()[1].split(",")[1]) == df.body_acc_rms.min()
    table = ok(["query", str(grid_file), "--columns", "k1,body_acc_rms", "--limit", "2"])
    assert "k1 [N/m]" in table.splitlines()[0] and "body_acc_rms [m/s^2]" in table.splitlines()[0]


def groupby_sensitivity(df: pd.DataFrame, y: str, p: str, params: list[str]) -> dict[str, float]:
    """Independent: pandas group means, S_Ti through S_Ti = 1 - Var(E[y | x_~i]) / Var(y), and
    the centre elasticity by a central difference of the rows at the grid centre."""
    var = df[y].var(ddof=0)
    rest = [q for q in params if q != p]
    means = df.groupby(p)[y].mean()
    levels = {q: sorted(df[q].unique()) for q in params}
    centre = {q: v[len(v) // 2] for q, v in levels.items()}
    i = levels[p].index(centre[p])
    lo, hi = levels[p][i - 1], levels[p][i + 1]
    at = df[(df[rest] == pd.Series({q: centre[q] for q in rest})).all(axis=1)].set_index(p)[y]
    return {
        "first_order": df.groupby(p)[y].transform("mean").var(ddof=0) / var,
        "total": 1.0 - df.groupby(rest)[y].transform("mean").var(ddof=0) / var,
        "main_effect_low": means.iloc[0],
        "main_effect_high": means.iloc[-1],
        "elasticity": (np.log(at[hi]) - np.log(at[lo])) / (np.log(hi) - np.log(lo)),
    }


def test_sensitivity_outputs(grid_file: Path, tmp_path: Path) -> None:
    df = pd.read_parquet(grid_file)
    params = ["mu", "k1", "b1"]
    rows = json.loads(ok(["sensitivity", str(grid_file), "--format", "json"]))
    assert {(r["metric"], r["parameter"]) for r in rows} == {(m, p) for m in file_metrics(grid_file) for p in params}
    for r in rows:
        if df[r["metric"]].isna().any():  # settling never reached somewhere: no indices
            assert r["first_order"] is None and r["total"] is None
            continue
        if df[r["metric"]].nunique() == 1:  # a constant (no stop: stop_contact_time = 0): nothing varies
            value = df[r["metric"]].iloc[0]
            assert r["first_order"] == r["total"] == 0.0
            assert r["main_effect_low"] == r["main_effect_high"] == value
            continue
        want = groupby_sensitivity(df, r["metric"], r["parameter"], params)
        for key, value in want.items():
            assert r[key] == pytest.approx(value, rel=1e-9, abs=1e-12), (r["metric"], r["parameter"], key)
    body = {r["parameter"]: r for r in rows if r["metric"] == "body_acc_rms"}
    assert sum(body[p]["first_order"] for p in params) <= 1.0 + 1e-12  # a variance decomposition
    assert all(body[p]["first_order"] <= body[p]["total"] + 1e-12 for p in params)

    out = tmp_path / "s.json"
    text = ok(["sensitivity", str(grid_file), "--metrics", "body_acc_rms", "--out", str(out)])
    assert "first_order" not in text  # -o writes the table instead of printing it
    assert json.loads(out.read_text()) == [r for r in rows if r["metric"] == "body_acc_rms"]
    pq_out = tmp_path / "s.parquet"
    ok(["sensitivity", str(grid_file), "--out", str(pq_out)])
    saved = pd.read_parquet(pq_out)
    assert len(saved) == len(rows) and saved.first_order.tolist()[:3] == [r["first_order"] for r in rows[:3]]
    curves = json.loads(
        ok(["sensitivity", str(grid_file), "--curves", "--metrics", "body_acc_rms", "--format", "json"])
    )
    assert len(curves) == 3 + 4 + 5  # levels of mu, k1, b1
    for c in curves:
        want = df[df[c["parameter"]] == c["level"]]["body_acc_rms"].mean()
        assert c["mean"] == pytest.approx(want, rel=1e-12)


def test_sensitivity_out_is_refused_before_any_work(grid_file: Path, tmp_path: Path) -> None:
    result = runner.invoke(app, ["sensitivity", str(tmp_path / "missing.parquet"), "--out", str(tmp_path / "s.txt")])
    assert result.exit_code == 2 and "s.txt" in result.output and not (tmp_path / "s.txt").exists()


@pytest.mark.slow
def test_plot_commands(grid_file: Path, tmp_path: Path) -> None:
    text = ok(
        [
            "plot",
            "surface",
            str(grid_file),
            "--x",
            "k1",
            "--y",
            "b1",
            "--z",
            "tire_rebound_peak",
            "--at",
            "mu=41",
            "--out",
            str(tmp_path / "s.png"),
        ]
    )
    assert "nearest grid level used: mu=41 -> 40" in text
    ok(["plot", "effects", str(grid_file), "--out", str(tmp_path / "e.svg")])
    text = ok(["plot", "pareto", str(grid_file), "--y", "tire_load_ratio_peak", "--out", str(tmp_path / "p.pdf")])
    assert "Pareto front:" in text
    for name in ("s.png", "e.svg", "p.pdf"):
        assert (tmp_path / name).stat().st_size > 1000


@pytest.mark.slow
def test_simulate_writes_histories(tmp_path: Path) -> None:
    out = tmp_path / "h.csv"
    ok(["simulate", "--k1", "16000,24000", "--t-end", "0.5", "--out", str(out), "--plot", str(tmp_path / "h.png")])
    df = pd.read_csv(out).rename(columns=lambda c: c.split(" [")[0])  # headers carry units
    assert len(df) == 2 * 501 and set(df.k1) == {16000.0, 24000.0}
    assert {"t", "x1", "x2", "w", "body_acc", "tire_defl", "susp_travel"} <= set(df.columns)
    assert (tmp_path / "h.png").stat().st_size > 10_000
    pq_out = tmp_path / "h.parquet"
    ok(["simulate", "--out", str(pq_out)])
    assert pd.read_parquet(pq_out).run.nunique() == 1


@pytest.mark.slow
def test_paper_command(tmp_path: Path) -> None:
    out = tmp_path / "paper"
    ok(["paper", "--out", str(out)])
    names = {p.name for p in out.iterdir()}
    assert {
        "report.md",
        "paper_grid.parquet",
        "metrics.csv",
        "sensitivity.json",
        "history_k1.png",
        "history_b1.png",
        "history_mu.png",
        "pareto.png",
        "effects.png",
    } <= names
    report = (out / "report.md").read_text()
    assert "slight" in report and "27 of the 27 cases" in report
    again = runner.invoke(app, ["paper", "--out", str(out)])
    assert again.exit_code == 2 and "exists; pass --force" in again.output
    ok(["paper", "--out", str(out), "--force"])
    assert not list(tmp_path.glob(".paper.partial*"))


def one_line_error(args: list[str], words: str) -> None:
    result = runner.invoke(app, args)
    lines = result.output.strip().splitlines()
    assert result.exit_code == 2, result.output
    assert len(lines) == 1 and lines[0].startswith("Error: ") and words in lines[0], result.output


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["query", "{missing}"], "no such file"),
        (["query", "{text}"], "not a Parquet file"),
        (["query", "{foreign}"], "not a qcar-fast file"),
        (["query", "{grid}", "--columns", "k1,zz"], "unknown column 'zz'"),
        (["query", "{grid}", "--where", "k1 >"], "cannot read it (syntax error"),
        (["query", "{grid}", "--where", "bogus < 1"], 'column "bogus" not found'),
        (["query", "{grid}", "--best", "body_acc_rms", "--where", "k1 < 0"], "no row satisfies"),
        (["sensitivity", "{grid}", "--metrics", "k1"], "'k1' is not a metric"),
        (["sensitivity", "{foreign}"], "not a qcar-fast file"),
        (["plot", "surface", "{grid}", "--x", "ms"], "'ms' was not swept"),
        (["plot", "surface", "{grid}", "--at", "ms=250"], "'ms' was not swept"),
        (["plot", "surface", "{grid}", "--at", "mu"], "write name=value"),
        (["plot", "surface", "{grid}", "--z", "k1"], "--z 'k1' is not a metric"),
        (["plot", "surface", "{grid}", "--out", "{tmp}/x.jpg"], ".png, .svg or .pdf"),
        (["plot", "effects", "{grid}", "--metrics", "nope"], "'nope' is not a metric"),
        (["plot", "pareto", "{grid}", "--x", "nope"], "--x 'nope' is not a metric"),
        (["simulate", "--k1", "1:2:100"], "at most 64"),
        (["simulate", "--mu", "-1"], "must be > 0"),
        (["simulate", "--out", "{tmp}/h.txt"], ".parquet or .csv"),
    ],
)
def test_bad_input_exits_2_with_one_line(args: list[str], words: str, grid_file: Path, tmp_path: Path) -> None:
    text = tmp_path / "t.parquet"
    text.write_text("hello")
    foreign = tmp_path / "f.parquet"
    pd.DataFrame({"a": [1.0]}).to_parquet(foreign)
    subs = {
        "{missing}": str(tmp_path / "none.parquet"),
        "{text}": str(text),
        "{foreign}": str(foreign),
        "{grid}": str(grid_file),
    }
    filled = [subs.get(a, a).replace("{tmp}", str(tmp_path)) for a in args]
    one_line_error(filled, words)


@pytest.mark.parametrize(
    ("at", "words"),
    [
        ("mu=nan", "--at 'mu=nan': not a finite number"),
        ("mu=inf", "--at 'mu=inf': not a finite number"),
        ("mu=-inf", "not a finite number"),
        ("mu=1e300", "--at mu=1e+300 is outside the swept range of mu, 35 to 45 kg"),
        ("mu=34.9", "--at mu=34.9 is outside the swept range of mu, 35 to 45 kg"),
        ("mu=45.01", "outside the swept range of mu, 35 to 45 kg"),
        ("mu=4_0", "write name=value with a plain number"),
        ("mu=40kg", "write name=value with a plain number"),
        ("=40", "write name=value"),
    ],
)
def test_plot_surface_refuses_at_values(grid_file: Path, tmp_path: Path, at: str, words: str) -> None:
    out = tmp_path / "s.png"
    one_line_error(["plot", "surface", str(grid_file), "--at", at, "--out", str(out)], words)
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize(("at", "level", "note"), [("mu=35", 35, False), ("mu=45", 45, False), ("mu=36", 35, True)])
def test_plot_surface_snaps_inside_the_range(grid_file: Path, tmp_path: Path, at: str, level: int, note: bool) -> None:
    text = ok(["plot", "surface", str(grid_file), "--at", at, "--out", str(tmp_path / "s.png")])
    assert ("nearest grid level used: " + at + f" -> {level}" in text) is note
    assert (tmp_path / "s.png").stat().st_size > 1000


def test_query_table_shows_the_first_rows_and_counts_the_rest(grid_file: Path) -> None:
    assert str(read.TABLE_ROWS) in runner.invoke(app, ["query", "--help"]).stdout  # documented in --help
    result = runner.invoke(app, ["query", str(grid_file), "--columns", "k1,b1,lifts_off"])
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert len(lines) == 1 + read.TABLE_ROWS + 1  # header, rows, the count of the others
    assert lines[-1].startswith(f"... and {60 - read.TABLE_ROWS:,} more rows")
    assert lines[1].split() == ["16000", "1000", "false"]  # booleans as --where writes them
    short = runner.invoke(app, ["query", str(grid_file), "--limit", "3"]).stdout.splitlines()
    assert len(short) == 4 and "more rows" not in short[-1]


def test_query_streams_valid_json_and_csv_in_pieces(grid_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tables, "TEXT_ROWS", 7)  # 60 rows in 9 pieces
    df = pd.read_parquet(grid_file)
    rows = json.loads(ok(["query", str(grid_file), "--format", "json"]))
    assert len(rows) == 60 and [r["k1"] for r in rows] == df.k1.tolist()
    assert [r["lifts_off"] for r in rows] == df.lifts_off.tolist()
    assert [r["settling_time"] for r in rows] == [None if np.isnan(v) else v for v in df.settling_time]
    text = ok(["query", str(grid_file), "--format", "csv"])
    back = pd.read_csv(io.StringIO(text)).rename(columns=lambda c: c.split(" [")[0])  # headers carry units
    assert back.lifts_off.dtype == bool and back.lifts_off.tolist() == df.lifts_off.tolist()
    assert set(text.splitlines()[1].split(",")) & {"true", "false"}
    pd.testing.assert_frame_equal(back.drop(columns="lifts_off"), df.drop(columns="lifts_off"))
    assert json.loads(ok(["query", str(grid_file), "--where", "k1 < 0", "--format", "json"])) == []


def test_emit_prints_each_batch_before_reading_the_next(capsys: pytest.CaptureFixture[str]) -> None:
    def batches():
        for i in range(3):
            if i:  # everything before this batch is already out
                assert capsys.readouterr().out.count("\n") > 0
            yield pa.record_batch({"k1": [float(i)], "lifts_off": [i % 2 == 0]})

    for fmt in (tables.Format.csv, tables.Format.json):
        common.emit(batches(), ["k1", "lifts_off"], fmt)
    capsys.readouterr()


@pytest.mark.slow
def test_query_to_a_closed_pipe_stops_quietly(tmp_path: Path) -> None:
    import subprocess
    import sys

    path = tmp_path / "big.parquet"
    write_grid(GridSpec.from_strings({"k1": "16000:24000:40", "b1": "1000:1800:40"}, 3), path, SolverConfig(t_end=0.1))
    proc = subprocess.Popen(
        [sys.executable, "-m", "qcar_fast.cli", "query", str(path), "--format", "csv"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout.readline().startswith(b"ms [kg],mu [kg],k1 [N/m]")
    proc.stdout.close()  # like `| head -1`
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0 and err == "", err


@pytest.mark.slow
def test_query_out_writes_the_rows_to_a_file(grid_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "rows.csv"
    args = ["query", str(grid_file), "--where", "k1 > 20000", "--format", "csv", "-o", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    df = pd.read_parquet(grid_file)
    assert len(pd.read_csv(out)) == int((df.k1 > 20000).sum())
    again = runner.invoke(app, args)
    assert again.exit_code == 2 and "exists; pass --force" in again.output
    assert runner.invoke(app, [*args, "-f"]).exit_code == 0
    for bad, words in (
        (["--format", "table", "-o", str(tmp_path / "t.csv")], "--format table and -o t.csv disagree"),
        (["--format", "json", "-o", str(tmp_path / "t.csv")], "--format json and -o t.csv disagree"),
        (["-o", str(tmp_path / "t.txt")], "query rows are written as .csv, .json, .ndjson or .jsonl"),
    ):
        r = runner.invoke(app, ["query", str(grid_file), *bad])
        assert r.exit_code == 2 and words in r.output, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rows.csv"]
