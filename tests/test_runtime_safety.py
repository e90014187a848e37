"""Runs that must be answered, refused or announced:
Ctrl-C during one long kernel chunk, the estimate before a long run, resource bombs, overflowing
and nonsense inputs, and error wording.  Each refusal: exit code 2, one line, no traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from qcar_fast import engine, sweep
from qcar_fast import grid as grid_mod
from qcar_fast.cli import app

runner = CliRunner()


def refused(args: list[str], *words: str) -> str:
    """Run ``args``; assert exit 2 with one line on stderr holding ``words``; return the line."""
    result = runner.invoke(app, args)
    assert result.exit_code == 2, (args, result.output)
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), (args, result.output)
    assert "Traceback" not in result.output
    for word in words:
        assert word in lines[0], (args, lines[0])
    return lines[0]


# --- item 6: a signal answered within about a second while one long chunk runs -----------------


@pytest.mark.slow
@pytest.mark.parametrize(
    ("signum", "words"), [(signal.SIGINT, "interrupted"), (signal.SIGTERM, "terminated by SIGTERM")]
)
def test_sigint_is_answered_within_a_second_during_a_long_chunk(tmp_path: Path, signum: int, words: str) -> None:
    # one chunk of 68,921 combinations x 1e6 steps: many minutes inside one chunk
    out = tmp_path / "long.parquet"
    proc = subprocess.Popen(
        [sys.executable, "-m", "qcar_fast._entry", "grid", "--n", "41", "--t-end", "1000", "-o", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,  # not the repository's folder: the installed package or PYTHONPATH's is imported
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.time() + 60
        while not list(tmp_path.glob(".long.parquet.partial-*")) and time.time() < deadline:
            time.sleep(0.05)  # the run is writing: its first chunk is in the kernel
        time.sleep(1.0)
        sent = time.perf_counter()
        os.kill(proc.pid, signum)
        try:
            _, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            pytest.fail(f"still running 10 s after {signal.Signals(signum).name}")
        latency = time.perf_counter() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 128 + signum, err
    assert latency < 2.0, latency  # 0.3-0.5 s measured (2 cores, load 4.7); still running after 20 s before
    lines = err.strip().splitlines()
    assert lines[0].startswith("estimated time: about ") and "Ctrl-C stops it" in lines[0]
    assert lines[-1] == f"Error: {words}; no output file was written or changed"
    assert list(tmp_path.iterdir()) == []


def test_results_do_not_depend_on_the_sub_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    spec = grid_mod.GridSpec.paper(5)
    solver = engine.SolverConfig(t_end=1.0)
    schema = sweep.store.schema(spec.columns_order, {"axes": {}}, solver.metrics)
    whole = sweep.chunk_table(spec, solver, 0, spec.size, schema)
    monkeypatch.setattr(sweep, "SUB_CHUNK_STEPS", 1)  # one block a thread per kernel call
    from qcar_fast.kernels.cpu import BLOCK

    assert sweep.sub_chunk_rows(solver.n_steps, 2) == 2 * BLOCK
    cut = sweep.chunk_table(spec, solver, 0, spec.size, schema)
    for name in whole.column_names:
        assert np.array_equal(whole[name].to_numpy(), cut[name].to_numpy(), equal_nan=True), name


def test_a_long_run_is_announced_before_it_starts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    spec = grid_mod.GridSpec.paper(200)
    seconds = sweep.estimate_seconds(spec, engine.SolverConfig(t_end=100000.0))
    assert seconds > 30 * 86400  # 8e6 combinations x 1e8 steps: months on any machine
    assert "days" in sweep.duration_words(seconds) or "years" in sweep.duration_words(seconds)
    assert sweep.estimate_seconds(grid_mod.GridSpec.paper(3), engine.SolverConfig()) < sweep.LONG_RUN_S

    def stop_before_the_work(*args: object, **kwargs: object) -> None:  # the estimate comes first
        raise sweep.ParameterError("stopped by the test")

    monkeypatch.setattr(sweep, "_write_grid", stop_before_the_work)
    args = ["grid", "--n", "200", "--t-end", "100000", "-q", "-o", str(tmp_path / "months.parquet")]
    lines = runner.invoke(app, args).output.splitlines()
    assert lines[0].startswith("estimated time: about ") and lines[1] == "Error: stopped by the test"
    assert "8,000,000 combinations x 100,000,000 exact steps" in lines[0]  # --method auto's choice here


def test_short_runs_print_no_estimate(tmp_path: Path) -> None:
    result = runner.invoke(app, ["grid", "-o", str(tmp_path / "g.parquet")])
    assert result.exit_code == 0 and "estimated time" not in result.output


def test_duration_words() -> None:
    assert sweep.duration_words(45) == "45 s"
    assert sweep.duration_words(90) == "1.5 minutes"
    assert sweep.duration_words(3 * 3600) == "3 hours"
    assert sweep.duration_words(5 * 86400) == "5 days"
    assert sweep.duration_words(1000 * 365.25 * 86400) == "1,000 years"


# --- item 7: resource bombs refused before they start ----------------------------------------


def test_dask_local_workers_above_the_cores_are_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("distributed")
    from qcar_fast import resources

    cores = resources.available_cores()
    line = refused(["grid", "--n", "2", "-o", "d/", "--dask", f"local:{cores + 1}"], "between 1 and", str(cores))
    assert f"e.g. --dask local:{cores}" in line
    refused(["grid", "--n", "2", "-o", "d/", "--dask", "local:256"], "cores")
    monkeypatch.setattr(resources, "available_memory", lambda: 300 << 20)  # room for no worker at all
    refused(["grid", "--n", "2", "-o", "d/", "--dask", "local:1"], "MB of memory", "MB are available")
    assert not Path("d").exists()


def test_a_memory_dataset_larger_than_the_memory_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("fsspec")
    from qcar_fast import resources

    refused(["grid", "--n", "1500", "-o", "memory://qcar-big/"], "memory", "write to a folder")
    monkeypatch.setattr(resources, "available_memory", lambda: 600 << 20)
    refused(["grid", "--n", "300", "-o", "memory://qcar-big/"], "27,000,000 rows", "MB are available")


def test_an_interrupted_memory_dataset_gives_no_resume_hint(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("fsspec")
    from qcar_fast import dataset
    from qcar_fast.cli import main

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(dataset, "write_dataset", interrupted)
    assert main(["grid", "--n", "2", "-o", "memory://qcar-interrupted/"]) == 130
    err = capsys.readouterr().err
    assert "--resume" not in err and "nothing of it is kept" in err
    folder = dataset.remote.Folder("memory://qcar-interrupted/")
    assert "--resume" not in dataset.resume_hint(folder)
    assert "--resume" in dataset.resume_hint(Path("d"))


def test_a_dataset_refused_for_its_size_leaves_no_folder(tmp_path: Path) -> None:
    out = tmp_path / "huge"
    refused(["grid", "--n", "1500", "-o", f"{out}/"], "MB")  # 3.4e9 rows: ~330 GB
    assert not out.exists()


# --- item 9: plain inputs that overflowed: one line, exit 2 ----------------------------------


def test_t_end_that_overflows_the_step_count(tmp_path: Path) -> None:
    refused(["grid", "--t-end", "1e308", "-o", str(tmp_path / "g.parquet")], "more than 1e8 steps", "--t-end")
    refused(["simulate", "--t-end", "1e308", "-o", str(tmp_path / "h.csv")], "more than 1e8 steps")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("b1", "b2", "words"), [("1e-50", "0", "practically undamped"), ("0", "1e-50", "practically undamped")]
)
def test_frequency_of_a_practically_undamped_car(tmp_path: Path, b1: str, b2: str, words: str) -> None:
    line = refused(["frequency", "--b1", b1, "--b2", b2, "-o", str(tmp_path / "f.parquet")], words)
    assert "give b1 + b2 >=" in line
    assert list(tmp_path.iterdir()) == []


def _nested_toml(path: Path, depth: int = 5000) -> Path:
    path.write_text("[axes]\nk1 = " + "[" * depth + "]" * depth + "\n")
    return path


def test_toml_nested_thousands_deep(tmp_path: Path) -> None:
    config = _nested_toml(tmp_path / "deep.toml")
    refused(["grid", "--config", str(config), "-o", str(tmp_path / "g.parquet")], "nested")
    refused(["frequency", "--config", str(config), "-o", str(tmp_path / "f.parquet")], "nested")


def test_a_stored_study_nested_thousands_deep(tmp_path: Path) -> None:
    import json

    import pyarrow.parquet as pq

    from qcar_fast import store

    good = tmp_path / "good.parquet"
    assert runner.invoke(app, ["grid", "--n", "2", "--t-end", "0.1", "-q", "-o", str(good)]).exit_code == 0
    table = pq.read_table(good)
    run = json.loads(table.schema.metadata[store.METADATA_KEY])
    run["study"]["toml"] = _nested_toml(tmp_path / "deep.toml").read_text()
    meta = {**table.schema.metadata, store.METADATA_KEY: json.dumps(run).encode()}
    crafted = tmp_path / "crafted.parquet"
    pq.write_table(table.replace_schema_metadata(meta), crafted)
    refused(["grid", "--from-file", str(crafted), "-o", str(tmp_path / "new.parquet")], "nested")
    assert not (tmp_path / "new.parquet").exists()


def _profile(tmp_path: Path, text: bytes | str) -> Path:
    path = tmp_path / "road.csv"
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


PROFILE = ["grid", "--road", "profile", "--t-end", "1", "--speed", "10", "--n", "2"]


def test_a_road_file_that_is_not_utf8(tmp_path: Path) -> None:
    road = _profile(tmp_path, b"x,z\n0,0\n100,\xff\n")
    refused([*PROFILE, "--road-file", str(road), "-o", str(tmp_path / "g.parquet")], "not UTF-8")


# --- item 10: nonsense accepted before: refused with the reason ------------------------------


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("x,z\n0,0\n100,1e300\n", "stays within 10000 m"),
        ("x,z\n0,0\n100,-2e4\n", "stays within 10000 m"),
        ("x,z\n0,0,1\n100,0,1\n", "has 3 columns"),
        ("x,z\n0,0\n1_00,0\n", "1_000 groups"),
        ("x,z\n0,0\n\uff11\uff10\uff10,0\n", "ASCII digits"),
    ],
)
def test_road_profiles_that_are_refused(tmp_path: Path, text: str, words: str) -> None:
    road = _profile(tmp_path, text)
    refused([*PROFILE, "--road-file", str(road), "-o", str(tmp_path / "g.parquet")], words)
    assert not (tmp_path / "g.parquet").exists()


def test_a_subnormal_step(tmp_path: Path) -> None:
    refused(["grid", "--dt", "5e-324", "--t-end", "1e-320", "-o", str(tmp_path / "g.parquet")], "below 1e-09 s")


@pytest.mark.parametrize(
    "args",
    [
        ["grid", "--k1", "\uff11\uff16\uff10\uff10\uff10"],
        ["grid", "--k1", "16000:\uff12\uff14\uff10\uff10\uff10"],
        ["grid", "-n", "\uff13"],
        ["grid", "--t-end", "\uff15"],
        ["simulate", "--dt", "0.\uff10\uff10\uff11"],
    ],
)
def test_fullwidth_digits_are_not_read(tmp_path: Path, args: list[str]) -> None:
    refused([*args, "-o", str(tmp_path / "g.parquet")], "digits" if "-n" in args or "--k1" in args else "number")


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["grid", "--k1", "16000:24000", "--k1", "20000"], "--k1 given twice ('16000:24000', then '20000')"),
        (["grid", "-n", "3", "--n", "4"], "--n given twice"),
        (["grid", "-n3", "-n", "4"], "-n given twice ('3', then '4')"),
        (["grid", "--t-end=1", "--t-end", "2"], "--t-end given twice"),
        (["simulate", "--road", "bump", "--road", "sine"], "--road given twice"),
        (["query", "x.parquet", "--where", "k1 > 1", "--where", "k1 < 2"], "--where given twice"),
        (["plot", "pareto", "x.parquet", "--x", "a", "--x", "b"], "--x given twice"),
    ],
)
def test_a_repeated_option_is_refused(tmp_path: Path, args: list[str], words: str) -> None:
    refused(args, words, "give it once")


def test_a_repeated_flag_and_a_value_that_looks_like_the_option_are_fine(tmp_path: Path) -> None:
    out = tmp_path / "g.parquet"
    result = runner.invoke(app, ["grid", "-q", "-q", "--t-end", "0.1", "--n", "2", "-o", str(out)])
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["query", str(out), "--where", "k1 > 0", "--columns", "k1", "--format", "csv"])
    assert result.exit_code == 0, result.output


def test_pareto_of_one_metric_against_itself(tmp_path: Path) -> None:
    out = tmp_path / "g.parquet"
    assert runner.invoke(app, ["grid", "--t-end", "0.1", "-q", "-o", str(out)]).exit_code == 0
    for command in ("pareto", "carpet"):
        args = ["plot", command, str(out), "--x", "body_acc_rms", "--y", "body_acc_rms", "-o", str(tmp_path / "p.png")]
        refused(args, "two different metrics")
    assert not (tmp_path / "p.png").exists()


def test_transmissibility_refuses_what_frequency_refuses(tmp_path: Path) -> None:
    for b1 in ("0", "1e-50"):
        refused(["plot", "transmissibility", "--b1", b1, "--b2", "0", "-o", str(tmp_path / "t.png")], "damp")
    assert list(tmp_path.iterdir()) == []


# --- item 13: errors say what was typed wrong and what to type instead ------------------------


@pytest.mark.parametrize("url", ["dir://x/", "reference://x/", "zip://x/", "foo://bucket/x/", "http://localhost:1/x/"])
def test_a_url_scheme_that_is_no_store(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, url: str) -> None:
    pytest.importorskip("fsspec")
    monkeypatch.chdir(tmp_path)
    line = refused(["grid", "--n", "2", "-o", url], "is not a store qcar-fast writes datasets to", "s3://")
    assert "AttributeError" not in line and "NoneType" not in line
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def small_grid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("grid") / "g.parquet"
    assert runner.invoke(app, ["grid", "--t-end", "0.1", "-q", "-o", str(out)]).exit_code == 0
    return out


@pytest.mark.parametrize(
    ("where", "words", "not_words"),
    [
        ("k1 > " + "(" * 3000 + "1" + ")" * 3000, "nested too deeply", "SET max_expression_depth"),
        ("- " * 1500 + "k1 > 0", "nested too deeply", "SET"),
        ("{'a': 1}.a > 0", "a struct literal", "DISTINCT"),
        ("struct_pack(a := 1).a > 0", "a struct literal", "DISTINCT"),
        ("[1, 2] is not null", "a list literal", "list_value"),
        ("abs(distinct k1) > 0", "abs() with DISTINCT is not allowed", "FILTER"),
        ("k1 >", "cannot read it (syntax error", "Parser Error"),
        ("k1 > 0 and", 'write one condition, e.g. "k1 > 20000', "WHERE"),
    ],
)
def test_where_errors_say_what_to_write(small_grid: Path, where: str, words: str, not_words: str) -> None:
    line = refused(["query", str(small_grid), "--where", where], words)
    assert not_words not in line


def test_a_limit_beyond_any_file(small_grid: Path) -> None:
    line = refused(["query", str(small_grid), "--limit", "100000000000000000000"], "at most", "leave --limit out")
    assert "INT128" not in line and "Conversion Error" not in line
    refused(["query", str(small_grid), "--limit", "1e20"], "--limit '1e20' is not a whole number")


# --- working with other tools -----------------------------------------------------


def test_choices_in_any_case(tmp_path: Path) -> None:
    out = tmp_path / "b.parquet"
    args = ["grid", "--road", "Bump", "--tire", "CONTACT", "--method", "RK4", "-n", "2", "--t-end", "0.1", "-q"]
    result = runner.invoke(app, [*args, "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert runner.invoke(app, ["query", str(out), "--format", "CSV", "--limit", "1"]).exit_code == 0
    assert runner.invoke(app, ["describe", str(out), "--format", "Json"]).exit_code == 0
    assert runner.invoke(app, ["describe", str(out), "--format", "TABLE"]).exit_code == 0


def test_short_version_flag() -> None:
    from qcar_fast import __version__

    for flag in ("-V", "--version"):
        result = runner.invoke(app, [flag])
        assert result.exit_code == 0 and result.output.strip() == f"qcar-fast {__version__}"


def test_top_level_help_is_grouped_with_whole_sentences() -> None:
    import typer.main

    from qcar_fast import cli

    text = runner.invoke(app, ["--help"]).output
    sections = [line.rstrip(":") for line in text.splitlines() if line.endswith(":") and not line.startswith(" ")]
    assert [s for s in sections if s in cli.COMMAND_GROUPS] == list(cli.COMMAND_GROUPS)
    assert "..." not in text.split("Sweep:")[1]  # no summary cut at 45 characters
    listed = set(text.split())
    group = typer.main.get_command(app)
    for name, command in group.commands.items():  # every command (and figure) is listed
        for sub in getattr(command, "commands", None) or [name]:
            assert sub in listed, sub
    assert "plot pareto" in text and "Comfort vs road holding for every combination" in text


def test_query_ndjson_and_plain_csv_header(small_grid: Path, tmp_path: Path) -> None:
    import json

    result = runner.invoke(app, ["query", str(small_grid), "--columns", "k1,body_acc_rms", "--format", "ndjson"])
    assert result.exit_code == 0, result.output
    records = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(records) == 27 and set(records[0]) == {"k1", "body_acc_rms"}
    out = tmp_path / "rows.jsonl"
    assert runner.invoke(app, ["query", str(small_grid), "--limit", "3", "-o", str(out)]).exit_code == 0
    assert len([json.loads(line) for line in out.read_text().splitlines()]) == 3
    csv = runner.invoke(app, ["query", str(small_grid), "--format", "csv", "--plain-header", "--limit", "1"])
    assert csv.stdout.splitlines()[0].split(",")[:3] == ["ms", "mu", "k1"]
    assert "[" not in csv.stdout.splitlines()[0]
    with_units = runner.invoke(app, ["query", str(small_grid), "--format", "csv", "--limit", "1"])
    assert "body_acc_rms [m/s^2]" in with_units.stdout.splitlines()[0]
    table = runner.invoke(app, ["sensitivity", str(small_grid), "--format", "ndjson"])
    assert table.exit_code == 0 and json.loads(table.stdout.splitlines()[0])["metric"]


def test_describe_as_json(small_grid: Path) -> None:
    import json

    result = runner.invoke(app, ["describe", str(small_grid), "--format", "json"])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert doc["rows"] == 27 and doc["kind"] == "grid" and doc["solver"]["dt_s"] == 0.001
    assert doc["axes"]["k1"] == {"unit": "N/m", "swept": True, "levels": [16000.0, 20000.0, 24000.0]}
    units = {c["name"]: c["unit"] for c in doc["columns"]}
    assert units["body_acc_rms"] == "m/s^2" and doc["lift_off"]["column"] == "lifts_off"
    assert result.stdout.isascii()
    line = runner.invoke(app, ["describe", str(small_grid), "--format", "ndjson"]).stdout
    assert len(line.splitlines()) == 1 and json.loads(line) == doc
    csv = runner.invoke(app, ["describe", str(small_grid), "--format", "csv"]).stdout.splitlines()
    assert csv[0] == "name,unit,description" and any(r.startswith("body_acc_rms,m/s^2,") for r in csv)


@pytest.mark.slow
def test_every_command_takes_quiet(small_grid: Path, tmp_path: Path) -> None:
    import typer.main

    group = typer.main.get_command(app)
    for name, command in group.commands.items():
        for sub_name, sub in (getattr(command, "commands", None) or {name: command}).items():
            opts = {o for p in sub.params for o in p.opts}
            assert {"-q", "--quiet"} <= opts, sub_name
    loud = runner.invoke(app, ["query", str(small_grid), "--limit", "1", "-o", str(tmp_path / "a.csv")])
    quiet = runner.invoke(app, ["query", str(small_grid), "--limit", "1", "-q", "-o", str(tmp_path / "b.csv")])
    assert "wrote" in loud.output and quiet.exit_code == 0 and quiet.output == ""
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    figure = ["plot", "pareto", str(small_grid), "-o", str(tmp_path / "p.png")]
    assert runner.invoke(app, [*figure, "-q"]).output == "" and (tmp_path / "p.png").exists()
    table = runner.invoke(app, ["query", str(small_grid), "--limit", "2", "-q"])
    assert table.exit_code == 0 and len(table.stdout.splitlines()) == 3 and "rows)" not in table.output


def test_ordinary_runs_are_not_timed(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    solver = engine.SolverConfig()
    assert not sweep.may_take_longer(100**3, solver, sweep.LONG_RUN_S, 2)  # grid --n 100 pays nothing
    assert sweep.may_take_longer(41**3, engine.SolverConfig(t_end=1000.0), sweep.LONG_RUN_S, 2)

    def no_timing(*args: object, **kwargs: object) -> float:
        raise AssertionError("a short run was timed")

    monkeypatch.setattr(sweep, "estimate_seconds", no_timing)
    assert runner.invoke(app, ["grid", "-q", "-o", str(tmp_path / "g.parquet")]).exit_code == 0
