"""The command line's conventions, one CliRunner test each: -h everywhere, short flags
on every command that writes, one meaning for -o/--out, metric and
column names listed in errors and offered by completion, units in CSV headers, true/false, and
simulate's files read by query and describe."""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import typer
from typer.testing import CliRunner

from qcar_fast import analysis, bench, cli, metrics
from qcar_fast.cli import app, common
from qcar_fast.cli import options as cli_options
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


@pytest.mark.slow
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
    assert {"query", "sensitivity", "describe"} <= set(seen)
    assert all(choices == ["table", "csv", "json", "ndjson"] for choices in seen.values()), seen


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
    assert ".csv, .json, .ndjson or .jsonl" in one_line_error(["query", str(grid_file), "-o", str(tmp_path / "x.txt")])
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


def test_bench_out(tiny_bench: list[dict], tmp_path: Path) -> None:
    result = ok(["bench", "--quick", "-o", str(tmp_path / "b.json")])
    assert json.loads((tmp_path / "b.json").read_text()) == tiny_bench and "| engine-rk4 |" in result.stdout
    assert result.stderr == ""
    assert "No such option: --json" in runner.invoke(app, ["bench", "--json", str(tmp_path / "old.json")]).output
    assert ".json" in one_line_error(["bench", "-o", str(tmp_path / "b.txt")])
    assert "exists" in one_line_error(["bench", "-o", str(tmp_path / "b.json")])
    ok(["bench", "-o", str(tmp_path / "b.json"), "-f"])


# --- names that list themselves -------------------------------------------------------------------


@pytest.mark.slow
def test_wrong_names_are_refused_with_the_valid_ones(grid_file: Path, tmp_path: Path) -> None:
    g = str(grid_file)
    columns = pq.read_schema(grid_file).names
    continuous = [c for c in columns if c in analysis.SENSITIVITY_METRICS]  # the FILE's metrics, no others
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
        if args[0] != "grid":  # a command on a file: a known metric the file does not hold is not listed
            assert "body_acc_wk_rms" not in listed, line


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
    assert common.complete_column(ctx, "k") == ["k1", "k2"]
    assert common.complete_columns(ctx, "k1,k") == ["k1,k2"]  # an item already given is not offered again
    assert common.complete_metric(ctx, "settl") == ["settling_time"]
    assert common.complete_parameter(ctx, "") == list(SWEPT)
    ctx.params["file"] = grid_file.parent / "missing.parquet"  # unreadable: every known name, never an error
    assert common.complete_parameter(ctx, "stop_") == [p for p in PARAMETERS if p.startswith("stop_")]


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
    assert set(table.split()[2:]) == {"true", "false"}  # after the header "lifts_off [-]"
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


# --- axis options: the RANGE type, checked at parse time -------------------------------------------

AXIS_COMMANDS = (["grid"], ["simulate"], ["frequency"], ["plot", "transmissibility"])


def by_words() -> dict[str, object]:
    return {" ".join(w): c for w, c in commands()}


@pytest.mark.parametrize("words", AXIS_COMMANDS, ids=" ".join)
def test_every_axis_option_shows_range_in_its_help(words: list[str]) -> None:
    command = by_words()[" ".join(words)]
    axes = [p for p in command.params if p.name in PARAMETERS]
    assert {"ms", "mu", "k1", "k2", "b1", "b2"} <= {p.name for p in axes}, words
    text = ok([*words, "-h"]).stdout
    for p in axes:
        option = "--" + p.name.replace("_", "-")
        assert re.search(rf"^\s*{re.escape(option)}\s+RANGE\b", text, re.MULTILINE), (words, option)
    assert "-n" in options(command)["n"], words
    assert "a:b:n:log" in " ".join(text.split()) or "1e4:1e6:5:log" in text, words  # the log form is listed


def example_lines(text: str) -> list[str]:
    """The lines after the first line starting 'Example' that start with 'qcar-fast '."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip().startswith("Example"))
    return [line.strip() for line in lines[start + 1 :] if line.strip().startswith("qcar-fast ")]


@pytest.mark.slow
def test_every_command_help_has_two_or_three_examples() -> None:
    leaves = [(w, c) for w, c in commands() if not hasattr(c, "commands")]
    assert len(leaves) >= 14
    for words, _ in leaves:
        text = ok([*words, "-h"]).stdout
        assert "Example" in text, words
        found = example_lines(text)
        assert 2 <= len(found) <= 3, (words, found)
        assert all(line.startswith("qcar-fast " + " ".join(words)) or "&&" in line for line in found), found


BAD_RANGES = ["16000:", "1:2:3:lin", "16000:24000:2.5", "a,b", "1_6000", "16000:24000:5:log:x", ""]


@pytest.mark.parametrize("words", AXIS_COMMANDS, ids=" ".join)
@pytest.mark.parametrize("text", BAD_RANGES)
def test_range_type_refuses_bad_syntax_at_parse_time(
    words: list[str], text: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_work(*args: object, **kwargs: object) -> None:
        raise AssertionError("the command ran: the range was not refused at parse time")

    monkeypatch.setattr(GridSpec, "from_strings", no_work)
    monkeypatch.setattr(cli.sweep, "_study", no_work)
    monkeypatch.chdir(tmp_path)
    line = one_line_error([*words, "--k1", text])
    assert f"k1: cannot read {text!r}" in line, line
    for form in ("16000:24000", "16000:24000:5", "1e4:1e6:5:log", "16000,20000,24000"):  # the forms it names
        assert form in line, (form, line)
    assert list(tmp_path.iterdir()) == []


def test_range_type_through_main_is_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert cli.main(["grid", "--b1", "1000:2000:x", "-o", str(tmp_path / "g.parquet")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("Error: b1: cannot read '1000:2000:x'"), err


def test_range_type_keeps_the_text_and_checks_bounds() -> None:
    k1 = cli_options.RangeType("k1")
    assert cli_options.RangeType.name == "RANGE"
    for text in ("255", "16000:24000", "16000:24000:5", "1e4:1e6:5:log", "1E4:1e6:5:LOG", "16000, 20000,24000"):
        assert k1(text) == text and isinstance(k1(text), str)  # the value stays a str
    with pytest.raises(typer.Exit) as refused:
        k1("-5")  # the parameter's own bounds are checked as well
    assert refused.value.exit_code == 2


# --- --road-class: a choice of A..H -------------------------------------------------------------------


@pytest.mark.slow
def test_road_class_is_a_case_insensitive_choice(tmp_path: Path) -> None:
    found = 0
    for words, command in commands():
        for p in command.params:
            if p.name == "road_class":
                found += 1
                assert "[A|B|C|D|E|F|G|H]" in ok([*words, "-h"]).stdout, words
    assert found >= 3  # grid, simulate, frequency
    for spelled in ("c", " C "):
        assert cli_options.road_class_choice(spelled) == "C"
    out = tmp_path / "f.parquet"
    ok(["frequency", "-n", "2", "--road-class", "d", "--speed", "20", "-q", "-o", str(out)])
    run = json.loads(pq.read_schema(out).metadata[b"qcar_fast"])
    assert run["road"]["road_class"] == "D"
    assert run["axes"]["gd0"] == [pytest.approx(1024e-6)]  # ISO 8608 class D: 1024e-6 m^3 (geometric mean)
    for bad in ("Z", "CD", "1"):
        line = one_line_error(["grid", "--road", "iso8608", "--road-class", bad, "-o", str(tmp_path / "x.parquet")])
        assert repr(bad) in line and "A, B, C, D, E, F, G, H" in line, line


def test_frequency_quiet_prints_no_progress(tmp_path: Path) -> None:
    result = ok(["frequency", "-n", "2", "--progress", "-q", "-o", str(tmp_path / "f.parquet")])
    assert result.stderr == "" and "combinations" in result.stdout
    assert "-q" in options(by_words()["frequency"])["quiet"]


# --- wrong metric names on a file list the FILE's metrics ----------------------------------------------


@pytest.mark.slow
def test_wrong_metric_lists_the_files_metrics(grid_file: Path, tmp_path: Path) -> None:
    g = str(grid_file)
    own = [c for c in pq.read_schema(grid_file).names if c in analysis.SENSITIVITY_METRICS]
    assert own and len(own) < len(analysis.SENSITIVITY_METRICS)
    cases = [
        ["plot", "surface", g, "--z", "{m}", "-o", str(tmp_path / "s.png")],
        ["plot", "pareto", g, "--x", "{m}", "-o", str(tmp_path / "p.png")],
        ["plot", "pareto", g, "--y", "{m}", "-o", str(tmp_path / "p.png")],
        ["plot", "carpet", g, "--x", "{m}", "--y", "body_acc_rms", "-o", str(tmp_path / "c.png")],
        ["plot", "carpet", g, "--x", "body_acc_rms", "--y", "{m}", "-o", str(tmp_path / "c.png")],
        ["plot", "effects", g, "--metrics", "{m}", "-o", str(tmp_path / "e.png")],
        ["sensitivity", g, "--metrics", "{m}"],
    ]
    for args in cases:
        for wrong in ("nope", "body_acc_wk_rms"):  # unknown, and known but not in this file
            line = one_line_error([a.replace("{m}", wrong) for a in args])
            assert f"{wrong!r}" in line, line
            listed = line.split("its metrics: ")[1].split(", ")
            assert listed == own, (args, listed)
            if wrong == "body_acc_wk_rms":
                assert "not a metric of this file" in line and "--metrics iso2631" in line, line
    assert not list(tmp_path.iterdir())


# --- one default level: surface, carpet, pareto titles and the explorer's sliders -------------------


@pytest.fixture(scope="module", params=[3, 4], ids=["odd", "even"])
def level_file(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    n_mu = request.param
    path = tmp_path_factory.mktemp(f"levels{n_mu}") / "g.parquet"
    axes = {"mu": f"35:45:{n_mu}", "k1": "16000:24000:3", "b1": "1000:1800:3", "step_height": "0.05"}
    write_grid(GridSpec.from_strings(axes, 3), path, SolverConfig(t_end=0.5))
    return path, n_mu


def figure_texts(monkeypatch: pytest.MonkeyPatch, args: list[str]) -> str:
    """Every text of the figure the command draws (plots.save captured, nothing written)."""
    from matplotlib.text import Text

    from qcar_fast import plots

    figures: list = []
    monkeypatch.setattr(plots, "save", lambda fig, out, force=False: figures.append(fig))
    ok(args)
    assert len(figures) == 1
    return "\n".join(t.get_text() for t in figures[0].findobj(Text))


@pytest.mark.slow
def test_one_default_level_everywhere(
    level_file: tuple[Path, int], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from qcar_fast import explore

    monkeypatch.chdir(tmp_path)
    path, n_mu = level_file
    levels = np.linspace(35.0, 45.0, n_mu)
    level = levels[(n_mu - 1) // 2]  # the lower middle of an even count, the middle of an odd one
    assert analysis.middle_level(levels[::-1]) == level
    words = "middle of 3 levels" if n_mu == 3 else "lower middle of 4 levels"
    want = f"mu = {level:.4g} kg ({words})"  # four significant digits: 38.33 kg for 4 levels
    g = str(path)
    surface = figure_texts(monkeypatch, ["plot", "surface", g, "-o", "s.png"])
    carpet = figure_texts(monkeypatch, ["plot", "carpet", g, "--x", "body_acc_rms", "--y", "tire_defl_rms"])
    pareto = figure_texts(monkeypatch, ["plot", "pareto", g, "-o", "p.png"])
    for name, text in (("surface", surface), ("carpet", carpet), ("pareto", pareto)):
        assert want in text, (name, want, text)
    data = explore.page_data(explore.sample(path))
    mu = next(a for a in data["swept"] if a["name"] == "mu")
    assert mu["levels"][data["initial"]["at"]["mu"]] == level
    start = data["initial"]["at"]
    assert all(a["levels"][start[a["name"]]] == analysis.middle_level(a["levels"]) for a in data["swept"])


def test_explorer_keeps_the_middle_level_when_it_subsamples() -> None:
    from qcar_fast import explore

    for n in range(3, 80):
        for m in range(3, 12):
            kept = explore.kept_levels(n, m)
            assert len(kept) == min(n, m) and kept[0] == 0 and kept[-1] == n - 1, (n, m, kept)
            assert np.all(np.diff(kept) > 0) and (n - 1) // 2 in kept, (n, m, kept)
            levels = np.linspace(1.0, 2.0, n)
            assert levels[kept][explore.initial_index(levels, kept)] == levels[(n - 1) // 2]


# --- carpet labels: inside the frame, none over another, each family named ---------------------------


@pytest.fixture(scope="module")
def fine_carpet_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("carpet") / "g.parquet"
    write_grid(GridSpec.from_strings({"k1": "16000:24000:7", "b1": "1000:1800:7"}, 3), path, SolverConfig(t_end=1.0))
    return path


@pytest.mark.slow
@pytest.mark.parametrize("command", ["carpet", "pareto"])
def test_carpet_labels_stay_inside_the_frame_and_apart(
    command: str, fine_carpet_file: Path, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from qcar_fast import plots

    figures: list = []
    monkeypatch.setattr(plots, "save", lambda fig, out, force=False: figures.append(fig))
    metrics_ = ["--x", "body_acc_rms", "--y", "tire_defl_rms"]
    ok(["plot", command, str(fine_carpet_file), *metrics_, "-o", str(tmp_path / "c.png")])
    fig = figures[0]
    ax = fig.axes[0]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    labels = [t for t in ax.texts if str(t.get_gid()).startswith("carpet-label") and t.get_visible()]
    texts = {t.get_text() for t in labels}
    assert {"k1 = 16000", "b1 = 1000"} <= texts, texts  # the first label of each family names it
    boxes = [t.get_window_extent(renderer) for t in labels]
    for t, box in zip(labels, boxes, strict=True):
        assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1, t.get_text()
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not a.overlaps(b), (a, b)


@pytest.mark.slow
def test_terminal_progress_bar_shows_at_once_then_percent_rate_and_eta(monkeypatch: pytest.MonkeyPatch) -> None:
    # the bar grid draws on a terminal (rich): on screen within a second, then %, count and rate
    # after the first chunk, and an ETA at the end
    import io
    import re
    import sys
    import time

    class Terminal(io.StringIO):
        first: float | None = None

        def isatty(self) -> bool:
            return True

        def write(self, text: str) -> int:
            if text and self.first is None:
                self.first = time.perf_counter()
            return super().write(text)

    monkeypatch.setenv("COLUMNS", "160")
    screen = Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    t0 = time.perf_counter()
    with common.progress_bar(1_000_000, True) as advance:
        time.sleep(0.3)
        after_start = len(screen.getvalue())
        advance(65_536)
        time.sleep(0.3)
        advance(1_000_000)
    shown = re.sub(r"\x1b\[[0-9;?]*[a-zA-Z]", "", screen.getvalue())
    assert screen.first is not None and screen.first - t0 < 1.0 and after_start > 0
    frames = shown.split("\r")
    assert any("7%" in f and "65536/1000000" in f and "/s" in f for f in frames), shown
    assert "100%" in frames[-2] + frames[-1] and "ETA" in shown
