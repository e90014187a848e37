"""What a command may do to the disk: real signals, killed runs, concurrent runs, --force, disk full.

Signals and races run real processes through the console script's entry point
(``qcar_fast._entry.run``), not the in-process runner, because that is where they happen.
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qcar_fast import paper, store
from qcar_fast.cli import app, main
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import ParameterError
from qcar_fast.sweep import write_grid

runner = CliRunner()
ENTRY = "from qcar_fast._entry import run; run()"  # what the installed qcar-fast script runs
SPEC = GridSpec.from_strings({"mu": "35:45:4", "k1": "16000:24000:5"}, 3)
SHORT = SolverConfig(dt=1e-3, t_end=0.1)


def _start(args: list[str], cwd: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", ENTRY, *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(predicate, timeout: float = 60.0) -> None:
    deadline = time.time() + timeout
    while not predicate():
        if time.time() > deadline:
            raise AssertionError("timed out")
        time.sleep(0.02)


def _writing(folder: Path) -> bool:
    return any(store.TEMP_TAG in p.name for p in folder.iterdir())


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


@pytest.mark.slow
@pytest.mark.parametrize(("sig", "code", "words"), [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGHUP, 129, "SIGHUP")])
def test_sigterm_and_sighup_end_a_run_like_ctrl_c(tmp_path: Path, sig: int, code: int, words: str) -> None:
    proc = _start(["grid", "--n", "60", "--out", "big.parquet"], tmp_path)
    _wait_for(lambda: _writing(tmp_path))
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert err.strip().splitlines() == [f"Error: terminated by {words}; no output file was written or changed"]
    assert list(tmp_path.iterdir()) == []


def _handlers_installed(pid: int) -> bool:
    caught = int(Path(f"/proc/{pid}/status").read_text().split("SigCgt:")[1].split()[0], 16)
    return bool(caught & (1 << (signal.SIGTERM - 1)))


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc to see the signal handlers")
def test_ctrl_c_while_importing_exits_quietly(tmp_path: Path) -> None:
    proc = _start(["grid", "--n", "3", "--out", "g.parquet"], tmp_path)
    _wait_for(lambda: proc.poll() is not None or _handlers_installed(proc.pid), timeout=30)
    proc.send_signal(signal.SIGINT)  # numba, pyarrow and typer are still loading (about 0.5 s)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith("Error: interrupted")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_after_sigkill_the_next_run_leaves_only_its_output(tmp_path: Path) -> None:
    proc = _start(["grid", "--n", "60", "--out", "big.parquet"], tmp_path)
    _wait_for(lambda: _writing(tmp_path))
    time.sleep(0.3)  # some row groups written
    proc.kill()
    proc.communicate(timeout=60)
    debris = [p.name for p in tmp_path.iterdir()]
    assert debris and all(store.TEMP_TAG in d for d in debris)  # what SIGKILL leaves: only a temp file
    result = runner.invoke(app, ["grid", "--n", "3", "--t-end", "0.1", "--out", str(tmp_path / "big.parquet")])
    assert result.exit_code == 0, result.output
    assert [p.name for p in tmp_path.iterdir()] == ["big.parquet"]
    assert pq.read_metadata(tmp_path / "big.parquet").num_rows == 27


def test_stale_temporaries_removed_only_when_their_process_is_gone(tmp_path: Path) -> None:
    dead, alive = _dead_pid(), os.getppid()
    stale = [
        f".g.parquet.partial-{dead}-0badf00d.parquet",
        f".g.parquet.partial-{dead}.parquet",
        f".h.parquet.partial-{dead}-0badf00d.parquet",  # another output's, of the exact form: debris too
        f".fig.png.partial-{dead}-0badf00d.png",
    ]
    kept = [
        f".g.parquet.partial-{alive}-12345678.parquet",  # a run still going
        f".h.parquet.partial-{alive}-0badf00d.parquet",  # another output's, still being written
        ".g.parquet.partial-notes.parquet",  # not our pattern
        "g.parquet.partial-1.parquet",
        f".h.parquet.partial-{dead}.parquet",  # another target's without the token: not surely ours
        f".notes.txt.partial-{dead}-ab.txt",  # a user's files (not our suffixes, not our token)
        f".thesis.tex.partial-{dead}.tex",
        f".notes.txt.partial-{dead}-0badf00d.txt",
    ]
    for name in stale + kept:
        (tmp_path / name).write_bytes(b"x")
    (tmp_path / f".g.parquet.partial-{dead}-aa").mkdir()  # suffix differs: not ours either
    kept.append(f".g.parquet.partial-{dead}-aa")
    write_grid(SPEC, tmp_path / "g.parquet", SHORT)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*kept, "g.parquet"])


@pytest.mark.slow
def test_two_concurrent_runs_to_one_new_path(tmp_path: Path) -> None:
    args = ["grid", "--n", "40", "--t-end", "1", "--out", "same.parquet"]
    procs = [_start(args, tmp_path) for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], outs
    assert sum(out.count("wrote ") for out, _ in outs) == 1, outs
    loser = next(err for p, (_, err) in zip(procs, outs, strict=True) if p.returncode == 2)
    errors = [line for line in loser.strip().splitlines() if not line.startswith("grid: ")]  # progress lines
    assert len(errors) == 1 and "same.parquet" in errors[0], loser
    assert [p.name for p in tmp_path.iterdir()] == ["same.parquet"]
    assert pq.read_metadata(tmp_path / "same.parquet").num_rows == 40**3


def test_publishing_never_replaces_a_file_that_appeared_meanwhile(tmp_path: Path) -> None:
    path = tmp_path / "a.json"
    with pytest.raises(ParameterError, match="appeared while this run was writing it"):
        with store.atomic_path(path) as tmp:
            tmp.write_text("mine")
            path.write_text("theirs")  # another run published first
    assert path.read_text() == "theirs" and [p.name for p in tmp_path.iterdir()] == ["a.json"]
    with store.atomic_path(path, force=True) as tmp:
        tmp.write_text("mine")
    assert path.read_text() == "mine" and [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_publishing_without_hard_links(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def no_links(*_args: object) -> None:
        raise OSError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(store.os, "link", no_links)
    path = tmp_path / "b.json"
    with store.atomic_path(path) as tmp:
        tmp.write_text("first")
    assert path.read_text() == "first"
    with pytest.raises(ParameterError, match="appeared while"):
        with store.atomic_path(path) as tmp:
            tmp.write_text("second")
    assert path.read_text() == "first" and [p.name for p in tmp_path.iterdir()] == ["b.json"]


def test_disk_full_names_the_file_and_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    def full(self: object, table: object, row_group_size: int | None = None) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pq.ParquetWriter, "write_table", full)
    out = tmp_path / "g.parquet"
    assert main(["grid", "--n", "3", "--t-end", "0.1", "--out", str(out)]) == 1
    err = [line for line in capsys.readouterr().err.strip().splitlines() if not line.startswith("grid: ")]
    assert err == [f"Error: writing {out} failed: No space left on device; no file was written"]
    assert list(tmp_path.iterdir()) == []


# --- paper --force replaces only a folder that paper wrote ---------------------------------------


@pytest.fixture
def fast_paper(monkeypatch: pytest.MonkeyPatch) -> list[Path]:
    """make_paper with its slow part (the study itself) replaced by one small file."""
    folders: list[Path] = []

    def write_all(d: Path) -> list[str]:
        folders.append(d)
        (d / "report.md").write_text("# report\n")
        return ["report.md"]

    monkeypatch.setattr(paper, "_write_all", write_all)
    return folders


def _invoke_paper(args: list[str]) -> tuple[int, str]:
    result = runner.invoke(app, ["paper", *args])
    return result.exit_code, result.output


def test_paper_force_refuses_folders_it_did_not_write(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fast_paper: list[Path]
) -> None:
    outer = tmp_path / "outer"
    (outer / "inner").mkdir(parents=True)
    (outer / "keep.txt").write_text("precious")
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    code, output = _invoke_paper(["--out", str(outer / "inner" / ".."), "--force"])
    assert code == 2 and "was not written by qcar-fast paper" in output and len(output.strip().splitlines()) == 1
    assert (outer / "keep.txt").read_text() == "precious" and (outer / "inner").is_dir()
    for target in (".", "x/..", "..", str(tmp_path)):
        (work / "x").mkdir(exist_ok=True)
        code, output = _invoke_paper(["--out", target, "--force"])
        assert code == 2 and "the current folder or one of its parents" in output, (target, output)
    assert sorted(p.name for p in work.iterdir()) == ["x"] and (outer / "keep.txt").exists()
    (work / "file").write_text("f")
    code, output = _invoke_paper(["--out", "file", "--force"])
    assert code == 2 and "is not a folder" in output and (work / "file").read_text() == "f"
    assert not fast_paper  # nothing was even started


def test_paper_force_replaces_its_own_output(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fast_paper) -> None:
    monkeypatch.chdir(tmp_path)
    assert _invoke_paper(["--out", "p"])[0] == 0
    assert (tmp_path / "p" / paper.MARKER).is_file()
    code, output = _invoke_paper(["--out", "p"])
    assert code == 2 and "exists; pass --force" in output
    (tmp_path / "p" / "old-extra.txt").write_text("from the old run")
    assert _invoke_paper(["--out", "p", "--force"])[0] == 0
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == [paper.MARKER, "report.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p"]  # no temp or old folder left
    assert len(set(fast_paper)) == 2  # each run built in a folder of its own


def test_paper_swap_is_exclusive(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "p"

    def write_all(d: Path) -> list[str]:
        (d / "report.md").write_text("mine")
        out.mkdir()  # another run published its folder meanwhile
        (out / "theirs.md").write_text("theirs")
        return ["report.md"]

    monkeypatch.setattr(paper, "_write_all", write_all)
    with pytest.raises(ParameterError, match="appeared while this run was writing it"):
        paper.make_paper(out)
    assert [p.name for p in out.iterdir()] == ["theirs.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p"]


# --- simulate checks everything before it computes -----------------------------------------------


def test_simulate_refuses_beyond_its_memory_budget(tmp_path: Path) -> None:
    result = runner.invoke(app, ["simulate", "--t-end", "5000", "--out", str(tmp_path / "h.csv")])
    assert result.exit_code == 2
    assert "1 runs x 5,000,001 samples = 5,000,001 samples" in result.output and "at most 2,000,000" in result.output
    assert list(tmp_path.iterdir()) == []


def test_simulate_refuses_a_bad_figure_name_before_writing_data(tmp_path: Path) -> None:
    args = ["simulate", "--t-end", "0.1", "--out", str(tmp_path / "h.csv"), "--plot", str(tmp_path / "h.jpg")]
    result = runner.invoke(app, args)
    assert result.exit_code == 2 and "figures are written as .png, .svg or .pdf" in result.output
    assert list(tmp_path.iterdir()) == []
    result = runner.invoke(app, ["simulate", "--t-end", "0.1", "--out", str(tmp_path / "h.txt")])
    assert result.exit_code == 2 and "histories are written as .parquet or .csv" in result.output
