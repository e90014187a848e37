"""Runs that must be answered, refused or announced (issue 16, items 6, 7, 9, 10, 13; issue 20 §4):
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
MAIN = "import sys; from qcar_fast.cli import main; sys.exit(main(sys.argv[1:]))"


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


def test_sigint_is_answered_within_a_second_during_a_long_chunk(tmp_path: Path) -> None:
    # one chunk of 68,921 combinations x 1e6 steps: many minutes inside one chunk
    out = tmp_path / "long.parquet"
    proc = subprocess.Popen(
        [sys.executable, "-c", MAIN, "grid", "--n", "41", "--t-end", "1000", "-o", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,  # python -c puts the working folder first on sys.path
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.time() + 60
        while not list(tmp_path.glob(".long.parquet.partial-*")) and time.time() < deadline:
            time.sleep(0.05)  # the run is writing: its first chunk is in the kernel
        time.sleep(1.0)
        sent = time.perf_counter()
        os.kill(proc.pid, signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            pytest.fail("still running 10 s after SIGINT")
        latency = time.perf_counter() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert latency < 1.5, latency
    lines = err.strip().splitlines()
    assert lines[0].startswith("estimated time: about ") and "Ctrl-C stops it" in lines[0]
    assert lines[-1] == "Error: interrupted; no output file was written or changed"
    assert list(tmp_path.iterdir()) == []


def test_results_do_not_depend_on_the_sub_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    spec = grid_mod.GridSpec.paper(5)
    solver = engine.SolverConfig(t_end=1.0)
    schema = sweep.store.schema(spec.columns_order, {"axes": {}}, solver.metrics)
    whole = sweep.chunk_table(spec, solver, 0, spec.size, schema)
    monkeypatch.setattr(sweep, "SUB_CHUNK_STEPS", 1)  # one block a thread per kernel call
    assert sweep.sub_chunk_rows(solver.n_steps, 2) == 2 * sweep.BLOCK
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
    assert "8,000,000 combinations x 100,000,000 rk4 steps" in lines[0]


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
