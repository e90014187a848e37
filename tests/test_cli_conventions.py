"""The command line's conventions (issue 11), one CliRunner test each: -h everywhere, short flags
on every command that writes, one meaning for -o/--out, the --json deprecation line, metric and
column names listed in errors and offered by completion, units in CSV headers, true/false, and
simulate's files read by query and describe."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import typer
from typer.testing import CliRunner

from qcar_fast import analysis, bench, cli, metrics
from qcar_fast.cli import app
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import PARAMETERS
from qcar_fast.simulate import HISTORY_UNITS
from qcar_fast.sweep import write_grid

runner = CliRunner()
SWEPT = ("mu", "k1", "b1")


def strip_units(frame: pd.DataFrame) -> pd.DataFrame:
    """The README's one-liner: CSV column names without their ``[unit]``."""
    return frame.rename(columns=lambda c: c.split(" [")[0])


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("conv") / "g.parquet"
    write_grid(
        GridSpec.from_strings({"mu": "35:45:3", "k1": "16000:24000:4", "b1": "1000:1800:5", "step_height": "0.05"}, 3),
        path,
        SolverConfig(t_end=1.0),
    )
    return path


@pytest.fixture(scope="module")
def histories_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("hist") / "h.parquet"
    result = runner.invoke(app, ["simulate", "--k1", "16000,24000", "--t-end", "0.5", "-o", str(path)])
    assert result.exit_code == 0, result.output
    return path


def ok(args: list[str]) -> typer.testing.Result:
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    return result


def one_line_error(args: list[str]) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
    return lines[0]


def commands() -> list[tuple[list[str], object]]:
    """Every command and subcommand as (its words, its click command)."""
    root = typer.main.get_command(app)
    out = []

    def walk(group: object, path: list[str]) -> None:
        for name, command in group.commands.items():
            out.append(([*path, name], command))
            if hasattr(command, "commands"):
                walk(command, [*path, name])

    walk(root, [])
    return out


def options(command: object) -> dict[str, list[str]]:
    """Parameter name -> its option strings."""
    return {p.name: [*p.opts, *p.secondary_opts] for p in command.params}


# --- -h and short flags -----------------------------------------------------------------------


def test_dash_h_on_every_command_and_subcommand() -> None:
    found = commands()
    assert {"grid", "query", "sensitivity", "simulate", "bench", "describe"} <= {" ".join(w) for w, _ in found}
    assert any(w[0] == "plot" and len(w) == 2 for w, _ in found)
    for words, _ in [([], None), *found]:
        result = runner.invoke(app, [*words, "-h"])
        assert result.exit_code == 0 and "Usage:" in result.stdout, (words, result.output)
        assert "--help" in result.stdout and "-h" in result.stdout


def test_every_command_that_writes_has_dash_o_and_dash_f() -> None:
    writers = 0
    for words, command in commands():
        opts = options(command)
        if "out" in opts:
            writers += 1
            assert "-o" in opts["out"] and "--out" in opts["out"], words
            if "force" in opts:
                assert "-f" in opts["force"] and "--force" in opts["force"], words
    assert writers >= 10  # grid, frequency, query, sensitivity, simulate, paper, bench, plot surface/effects/...
    by_name = {" ".join(w): c for w, c in commands()}
    for name in ("grid", "frequency", "query", "sensitivity", "simulate", "paper", "bench", "plot surface"):
        assert "-o" in options(by_name[name])["out"] and "-f" in options(by_name[name])["force"], name
    assert "-n" in options(by_name["simulate"])["n"] and "-n" in options(by_name["grid"])["n"]


def test_format_offers_the_same_choices_everywhere() -> None:
    seen = {}
    for words, command in commands():
        for p in command.params:
            if "--format" in p.opts:
                seen[" ".join(words)] = [m.value for m in p.type_descriptor.annotation]  # its Enum
    assert {"query", "sensitivity"} <= set(seen)
    assert all(choices == ["table", "csv", "json"] for choices in seen.values()), seen


def test_the_out_rule_is_in_the_top_level_help() -> None:
    text = " ".join(ok(["-h"]).stdout.split())
    assert "-o/--out FILE is the one thing a command makes" in text
    assert "its extension picks the format" in text and "simulate --plot" in text and "--data" in text


# --- the --out rule, per command ------------------------------------------------------------------


def test_query_out_extension_picks_the_format(grid_file: Path, tmp_path: Path) -> None:
    df = pd.read_parquet(grid_file)
    want = df[df.k1 > 20000].reset_index(drop=True)
    result = ok(["query", str(grid_file), "--where", "k1 > 20000", "-o", str(tmp_path / "r.csv")])
    assert result.stdout == ""  # written instead of printed
    pd.testing.assert_frame_equal(strip_units(pd.read_csv(tmp_path / "r.csv")), want)
    ok(["query", str(grid_file), "--where", "k1 > 20000", "-o", str(tmp_path / "r.json")])
    rows = json.loads((tmp_path / "r.json").read_text())
    assert [r["body_acc_rms"] for r in rows] == want.body_acc_rms.tolist()
    line = one_line_error(["query", str(grid_file), "--format", "json", "-o", str(tmp_path / "x.csv")])
    assert "disagree" in line and not (tmp_path / "x.csv").exists()
    assert ".csv or .json" in one_line_error(["query", str(grid_file), "-o", str(tmp_path / "x.txt")])
    assert "exists" in one_line_error(["query", str(grid_file), "-o", str(tmp_path / "r.csv")])
    ok(["query", str(grid_file), "--limit", "1", "-o", str(tmp_path / "r.csv"), "-f"])
    assert len(pd.read_csv(tmp_path / "r.csv")) == 1


def test_sensitivity_out_writes_instead_of_printing(grid_file: Path, tmp_path: Path) -> None:
    printed = json.loads(ok(["sensitivity", str(grid_file), "--metrics", "body_acc_rms", "--format", "json"]).stdout)
    assert len(printed) == len(SWEPT)
    for suffix in (".csv", ".json", ".parquet"):
        out = tmp_path / f"s{suffix}"
        result = ok(["sensitivity", str(grid_file), "--metrics", "body_acc_rms", "-o", str(out)])
        assert result.stdout == "" and f"wrote {out}" in result.stderr
        if suffix == ".csv":
            got = pd.read_csv(out).to_dict("records")
        elif suffix == ".json":
            got = json.loads(out.read_text())
        else:
            got = pq.read_table(out).to_pylist()
        assert [r["parameter"] for r in got] == list(SWEPT)
        assert [r["first_order"] for r in got] == [r["first_order"] for r in printed]
    assert "disagree" in one_line_error(
        ["sensitivity", str(grid_file), "--format", "csv", "-o", str(tmp_path / "t.parquet")]
    )


def test_plot_and_simulate_take_dash_o(grid_file: Path, tmp_path: Path) -> None:
    ok(["plot", "effects", str(grid_file), "--metrics", "body_acc_rms", "-o", str(tmp_path / "e.svg")])
    assert (tmp_path / "e.svg").read_text().lstrip().startswith("<?xml")
    assert "exists" in one_line_error(["plot", "effects", str(grid_file), "-o", str(tmp_path / "e.svg")])
    out = tmp_path / "h.parquet"
    result = ok(["simulate", "--t-end", "0.1", "-o", str(out)])
    assert f"wrote {out}" in result.stdout and not (tmp_path / "simulate.png").exists()  # -o: no figure


@pytest.fixture
def tiny_bench(monkeypatch: pytest.MonkeyPatch) -> list[dict]:
    """bench's suite replaced by a fixed result: these tests are about where its records go."""
    records = [{"method": "engine-rk4", "combination_steps_per_s": 1.0e9}]
    monkeypatch.setattr(bench, "run_suite", lambda quick, progress: "result")
    monkeypatch.setattr(bench, "to_records", lambda result: records)
    monkeypatch.setattr(bench, "format_table", lambda result: "| engine-rk4 | 1e9 |")
    monkeypatch.setattr(bench, "ratio_failure", lambda result: None)
    return records


def test_bench_out_and_the_deprecated_json(tiny_bench: list[dict], tmp_path: Path) -> None:
    result = ok(["bench", "--quick", "-o", str(tmp_path / "b.json")])
    assert json.loads((tmp_path / "b.json").read_text()) == tiny_bench and "| engine-rk4 |" in result.stdout
    assert result.stderr == ""
    old = ok(["bench", "--quick", "--json", str(tmp_path / "old.json")])
    assert json.loads((tmp_path / "old.json").read_text()) == tiny_bench
    warnings = old.stderr.strip().splitlines()
    assert len(warnings) == 1 and "--json is deprecated" in warnings[0] and "-o" in warnings[0]
    assert "not --json as well" in one_line_error(
        ["bench", "-o", str(tmp_path / "a.json"), "--json", str(tmp_path / "b2.json")]
    )
    assert ".json" in one_line_error(["bench", "-o", str(tmp_path / "b.txt")])
    assert "exists" in one_line_error(["bench", "-o", str(tmp_path / "b.json")])
    ok(["bench", "-o", str(tmp_path / "b.json"), "-f"])


# --- names that list themselves -------------------------------------------------------------------


def test_wrong_names_are_refused_with_the_valid_ones(grid_file: Path, tmp_path: Path) -> None:
    g = str(grid_file)
    columns = pq.read_schema(grid_file).names
    continuous = list(analysis.SENSITIVITY_METRICS)
    cases = [
        (["query", g, "--sort", "nope"], columns),
        (["query", g, "--best", "nope"], columns),
        (["query", g, "--columns", "k1,nope"], columns),
        (["sensitivity", g, "--metrics", "nope"], continuous),
        (["plot", "effects", g, "--metrics", "nope", "-o", str(tmp_path / "e.png")], continuous),
        (["plot", "surface", g, "--z", "nope", "-o", str(tmp_path / "s.png")], continuous),
        (["plot", "surface", g, "--x", "nope", "-o", str(tmp_path / "s.png")], list(SWEPT)),
        (["plot", "pareto", g, "--x", "nope", "-o", str(tmp_path / "p.png")], continuous),
        (["plot", "pareto", g, "--y", "nope", "-o", str(tmp_path / "p.png")], continuous),
        (["grid", "--metrics", "nope", "-o", str(tmp_path / "x.parquet")], list(metrics.METRIC_NAMES)),
    ]
    for args, names in cases:
        line = one_line_error(args)
        assert "'nope'" in line, line
        listed = {w.strip(" .;:") for w in line.replace(",", " ").split()}
        assert set(names) <= listed, (args, set(names) - listed)


def complete(words: str, cword: int) -> list[str]:
    """Bash completion through click's protocol (the _QCAR_FAST_COMPLETE environment variable)."""
    env = {"_QCAR_FAST_COMPLETE": "complete_bash", "COMP_WORDS": words, "COMP_CWORD": str(cword)}
    result = runner.invoke(app, [], env=env, prog_name="qcar-fast")
    assert result.exit_code == 0, result.output
    return [line.split(",")[-1] for line in result.stdout.split()]


def test_completion_offers_the_file_names(grid_file: Path) -> None:
    g = str(grid_file)
    columns = pq.read_schema(grid_file).names
    assert complete(f"qcar-fast query {g} --sort ", 4) == columns
    assert complete(f"qcar-fast query {g} --best tire_", 4) == [c for c in columns if c.startswith("tire_")]
    assert complete(f"qcar-fast query {g} --columns k1,b", 4) == [c for c in columns if c.startswith("b")]
    assert complete(f"qcar-fast plot surface {g} --x ", 5) == list(SWEPT)
    file_metrics = list(analysis.file_metrics(grid_file))
    assert complete(f"qcar-fast plot surface {g} --z ", 5) == file_metrics
    assert complete(f"qcar-fast sensitivity {g} --metrics ", 4) == file_metrics
    # without a file: every metric qcar-fast knows (time domain and frequency columns)
    known = list(dict.fromkeys([*metrics.METRICS, *metrics.FREQUENCY_METRICS]))  # some are in both
    assert complete("qcar-fast plot pareto --y ", 4) == known
    assert complete("qcar-fast grid --metrics iso2631,body_", 3) == [
        m for m in metrics.ISO2631 if m.startswith("body_")
    ]


def test_completion_callbacks_read_ctx_params_file(grid_file: Path) -> None:
    command = typer.main.get_command(app).commands["query"]
    ctx = typer.Context(command)
    ctx.params["file"] = grid_file
    assert cli.complete_column(ctx, "k") == ["k1", "k2"]
    assert cli.complete_columns(ctx, "k1,k") == ["k1,k2"]  # an item already given is not offered again
    assert cli.complete_metric(ctx, "settl") == ["settling_time"]
    assert cli.complete_parameter(ctx, "") == list(SWEPT)
    ctx.params["file"] = grid_file.parent / "missing.parquet"  # unreadable: every known name, never an error
    assert cli.complete_parameter(ctx, "stop_") == [p for p in PARAMETERS if p.startswith("stop_")]


# --- CSV: units in the header, true/false ----------------------------------------------------------


def test_csv_headers_carry_units(grid_file: Path, histories_file: Path, tmp_path: Path) -> None:
    schema = pq.read_schema(grid_file)
    text = ok(["query", str(grid_file), "--format", "csv"]).stdout
    header = text.splitlines()[0].split(",")
    units = {f.name: f.metadata[b"unit"].decode() for f in schema}
    assert header == [n if units[n] == "1" else f"{n} [{units[n]}]" for n in schema.names]
    assert {"k1 [N/m]", "b1 [N*s/m]", "body_acc_rms [m/s^2]", "airborne_time [s]"} <= set(header)
    assert {"tire_load_ratio_peak", "lifts_off", "body_overshoot"} <= set(header)  # dimensionless: bare
    pd.testing.assert_frame_equal(strip_units(pd.read_csv(io.StringIO(text))), pd.read_parquet(grid_file))
    # simulate --out .csv: the same rule, and the same numbers as its Parquet file
    out = tmp_path / "h.csv"
    ok(["simulate", "--k1", "16000,24000", "--t-end", "0.5", "-o", str(out)])
    header = out.read_text().splitlines()[0].split(",")
    want_units = {**{p: s.unit for p, s in PARAMETERS.items()}, **HISTORY_UNITS, "run": "1"}
    assert header == [
        n if want_units[n] == "1" else f"{n} [{want_units[n]}]" for n in pq.read_schema(histories_file).names
    ]
    assert {"t [s]", "body_acc [m/s^2]", "tire_force [N]", "airborne", "run"} <= set(header)
    back = strip_units(pd.read_csv(out))
    # (whole floats come back as integers: 255.0 is written 255)
    pd.testing.assert_frame_equal(back, pd.read_parquet(histories_file), check_exact=True, check_dtype=False)
    # sensitivity: no column of its table has one unit (main effects are in each row's metric's unit)
    text = ok(["sensitivity", str(grid_file), "--metrics", "body_acc_rms", "--format", "csv"]).stdout
    assert text.splitlines()[0] == "metric,parameter,first_order,total,main_effect_low,main_effect_high,elasticity"


def test_booleans_are_true_false_in_every_output(grid_file: Path, tmp_path: Path) -> None:
    df = pd.read_parquet(grid_file)
    assert df.lifts_off.any() and not df.lifts_off.all()  # both values occur
    cells = strip_units(pd.read_csv(io.StringIO(ok(["query", str(grid_file), "--format", "csv"]).stdout), dtype=str))
    assert set(cells.lifts_off) == {"true", "false"}
    rows = json.loads(ok(["query", str(grid_file), "--format", "json"]).stdout)
    assert {r["lifts_off"] for r in rows} == {True, False}  # JSON true/false
    table = ok(["query", str(grid_file), "--columns", "lifts_off", "--limit", "40"]).stdout
    assert set(table.split()[2:]) == {"true", "false"}  # after the header "lifts_off [1]"
    out = tmp_path / "h.csv"
    ok(["simulate", "--t-end", "1", "-o", str(out)])
    airborne = strip_units(pd.read_csv(out, dtype=str)).airborne
    assert set(airborne) == {"true", "false"}  # the paper's middle case lifts off briefly after the step


# --- simulate's files read by query and describe ---------------------------------------------------


def test_simulate_parquet_carries_grid_metadata(histories_file: Path) -> None:
    schema = pq.read_schema(histories_file)
    run = json.loads(schema.metadata[b"qcar_fast"])
    assert run["kind"] == "histories" and run["package"] == "qcar-fast" and run["version"]
    assert run["axes"]["k1"] == [16000.0, 24000.0] and run["axes"]["b1"] == [1400.0]
    assert run["solver"]["dt_s"] == 1e-3 and run["solver"]["t_end_s"] == 0.5 and run["road"]["kind"] == "step"
    assert run["laws"]["tire"] == "linear" and run["command"].startswith("qcar-fast")
    for name, unit in HISTORY_UNITS.items():
        assert run["columns"][name]["unit"] == unit and run["columns"][name]["description"]
        field = schema.field(name)
        assert field.metadata[b"unit"].decode() == unit and field.metadata[b"description"]
    assert schema.field("k1").metadata[b"unit"] == b"N/m" and run["columns"]["k1"]["unit"] == "N/m"
    assert set(run["columns"]) == set(schema.names)


def test_query_and_describe_read_a_simulate_file(histories_file: Path) -> None:
    df = pd.read_parquet(histories_file)
    rows = json.loads(ok(["query", str(histories_file), "--where", "t < 0.01", "--format", "json"]).stdout)
    want = df[df.t < 0.01]
    assert len(rows) == len(want) == 2 * 10  # t = 0, 1, ..., 9 ms for each of the 2 runs
    assert [r["x1"] for r in rows] == want.x1.tolist() and {r["k1"] for r in rows} == {16000.0, 24000.0}
    best = json.loads(ok(["query", str(histories_file), "--best", "body_acc", "--maximize", "--format", "json"]).stdout)
    assert best[0]["body_acc"] == df.body_acc.max()
    table = ok(["query", str(histories_file), "--columns", "t,x1,airborne", "--limit", "1"]).stdout
    assert "t [s]" in table and "x1 [m]" in table  # units from the file's own metadata
    text = ok(["describe", str(histories_file)]).stdout
    assert f"{len(df):,} rows (histories)" in text
    assert "swept  k1 [N/m]: 2 levels, 16000 .. 24000" in text
    airborne = int(np.count_nonzero(df.airborne))
    assert f"lift-off: {airborne:,} of {len(df):,} rows" in text
    assert any(line.split()[:2] == ["x1", "[m]"] for line in text.splitlines())
    assert any(line.split()[:2] == ["tire_force", "[N]"] for line in text.splitlines())


@pytest.mark.parametrize("command", [["sensitivity"], ["plot", "surface"], ["plot", "effects"], ["explore"]])
def test_grid_commands_refuse_a_simulate_file_saying_what_it_is(
    command: list[str], histories_file: Path, tmp_path: Path
) -> None:
    out = ["-o", str(tmp_path / "x.png")] if command[0] == "plot" else []
    out = ["-o", str(tmp_path / "x.html")] if command == ["explore"] else out
    result = runner.invoke(app, [*command, str(histories_file), *out])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "time histories (simulate --out)" in lines[0], result.output
    assert not list(tmp_path.iterdir())  # nothing written
