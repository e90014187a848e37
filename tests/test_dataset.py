"""Partitioned datasets: the same rows as one file, the plan and manifest, refusals, resume
after damage and after SIGKILL at random points (byte-identical partitions), and every reading
command on a dataset folder against the same grid in one file."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qcar_fast import analysis, dataset, store, sweep
from qcar_fast.cli import app
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import ParameterError

SPEC = GridSpec.from_strings({"mu": "35:45:3", "k1": "16000:24000:10", "b1": "1000:1800:10"}, 3)  # 300 rows
SHORT = SolverConfig(t_end=0.3)
CHUNK, PART = 32, 128  # rows per row group and per partition: 300 rows -> partitions of 128, 128, 44
runner = CliRunner()


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def _write(folder: Path, **kwargs: object) -> dataset.DatasetSummary:
    return dataset.write_dataset(SPEC, folder, SHORT, chunk_rows=CHUNK, partition_rows=PART, **kwargs)


def _bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def single(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("one") / "g.parquet"
    sweep.write_grid(SPEC, path, SHORT, chunk_rows=CHUNK)
    return path


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("ds") / "g"
    _write(path)
    return path


def test_dataset_holds_the_rows_of_one_file(folder: Path, single: Path) -> None:
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["part-000000.parquet", "part-000001.parquet", "part-000002.parquet", store.MANIFEST_NAME]
    )
    rows = [pq.ParquetFile(folder / f"part-{i:06d}.parquet").metadata for i in range(3)]
    assert [m.num_rows for m in rows] == [128, 128, 44]  # contiguous blocks, the last one shorter
    assert [m.num_row_groups for m in rows] == [4, 4, 2]  # row groups of CHUNK rows
    want = pq.read_table(single)
    got = store.read_table(folder)
    assert got.column_names == want.column_names
    for name in want.column_names:
        assert _same(got[name].to_numpy(), want[name].to_numpy()), name
    for i in range(3):  # units and the run description in every file, as in one file
        schema = pq.read_schema(folder / f"part-{i:06d}.parquet")
        assert schema.equals(want.schema, check_metadata=True)


def test_manifest_records_spec_plan_and_done(folder: Path) -> None:
    manifest = json.loads((folder / store.MANIFEST_NAME).read_text())
    assert manifest["run"] == sweep.run_description(SPEC, SHORT, None)
    plan = manifest["plan"]
    assert (plan["rows"], plan["partition_rows"], plan["chunk_rows"], plan["partitions"]) == (300, 128, 32, 3)
    lifts = [int(store.read_column(folder / f"part-{i:06d}.parquet", "lifts_off").sum()) for i in range(3)]
    assert manifest["done"] == {str(i): {"rows": n, "lifts_off": lifts[i]} for i, n in enumerate([128, 128, 44])}


def test_summary_counts(tmp_path: Path, single: Path) -> None:
    s = _write(tmp_path / "d")
    assert (s.rows, s.partitions, s.computed) == (300, 3, 3)
    assert s.lifts_off == int(store.read_column(single, "lifts_off").sum())
    assert s.file_bytes == sum(p.stat().st_size for p in (tmp_path / "d").glob("part-*.parquet"))


def test_refusals_leave_the_folder_alone(tmp_path: Path, folder: Path) -> None:
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(ParameterError, match="not a qcar-fast dataset"):
        _write(other)
    assert _bytes(other) == {"notes.txt": b"mine"}
    before = _bytes(folder)
    with pytest.raises(ParameterError, match="qcar-fast dataset already .3 of 3 partitions done.; pass --resume"):
        _write(folder)
    with pytest.raises(ParameterError, match="solver.dt_s is 0.001 in the dataset, 0.0005 in this command"):
        dataset.write_dataset(
            SPEC, folder, SolverConfig(t_end=0.3, dt=5e-4), chunk_rows=CHUNK, partition_rows=PART, resume=True
        )
    bigger = GridSpec.from_strings({"mu": "35:45:3", "k1": "16000:25000:10", "b1": "1000:1800:10"}, 3)
    with pytest.raises(ParameterError, match=r"axes\.k1 is \[16000.0, "):
        dataset.write_dataset(bigger, folder, SHORT, chunk_rows=CHUNK, partition_rows=PART, resume=True)
    with pytest.raises(ParameterError, match="plan.partition_rows is 128 in the dataset, 64"):
        dataset.write_dataset(SPEC, folder, SHORT, chunk_rows=CHUNK, partition_rows=64, resume=True)
    assert _bytes(folder) == before
    with pytest.raises(ParameterError, match="multiple of chunk_rows"):
        dataset.write_dataset(SPEC, tmp_path / "x", SHORT, chunk_rows=CHUNK, partition_rows=100)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ParameterError, match="is a file"):
        _write(tmp_path / "file")
    with pytest.raises(ParameterError, match="does not exist"):
        _write(tmp_path / "missing" / "d")


def test_resume_verifies_and_recomputes(tmp_path: Path, folder: Path) -> None:
    d = tmp_path / "d"
    _write(d)
    want = _bytes(d)
    (d / "part-000001.parquet").unlink()  # missing
    damaged = d / "part-000002.parquet"
    damaged.write_bytes(damaged.read_bytes()[:-100])  # footer gone
    manifest = json.loads((d / store.MANIFEST_NAME).read_text())
    del manifest["done"]["0"]  # published but the manifest never said so (killed in between)
    (d / store.MANIFEST_NAME).write_text(json.dumps(manifest))
    s = _write(d, resume=True)
    assert (s.partitions, s.computed) == (3, 2)  # 0 adopted after verifying, 1 and 2 computed
    assert _bytes(d) == want
    assert _write(d, resume=True).computed == 0  # finished: nothing to do
    assert _bytes(d) == want
    fresh = tmp_path / "fresh"
    _write(fresh, resume=True)  # --resume of nothing starts afresh
    assert _bytes(fresh) == want


def test_incomplete_dataset_is_refused_by_readers(tmp_path: Path, folder: Path) -> None:
    d = tmp_path / "d"
    _write(d)
    manifest = json.loads((d / store.MANIFEST_NAME).read_text())
    del manifest["done"]["1"]
    (d / store.MANIFEST_NAME).write_text(json.dumps(manifest))
    for read in (store.read_run, lambda p: analysis.query(p), analysis.sensitivity, analysis.load_grid):
        with pytest.raises(ParameterError, match="incomplete dataset, 2 of 3 partitions done.*--resume"):
            read(d)
    (d / store.MANIFEST_NAME).write_text("{not json")
    with pytest.raises(ParameterError, match="damaged qcar-fast dataset"):
        store.read_run(d)
    with pytest.raises(ParameterError, match=f"no {store.MANIFEST_NAME}"):
        store.read_run(tmp_path)


_CHILD = """
import sys
from qcar_fast import dataset
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
spec = GridSpec.from_strings({"mu": "35:45:16", "k1": "16000:24000:16", "b1": "1000:1800:16"}, 3)
dataset.write_dataset(spec, sys.argv[1], SolverConfig(t_end=5.0), chunk_rows=64, partition_rows=256)
"""


@pytest.mark.slow
def test_resume_after_sigkill_is_byte_identical(tmp_path: Path) -> None:
    """SIGKILL the writing process at random points; --resume completes to the same bytes."""
    script = tmp_path / "child.py"
    script.write_text(textwrap.dedent(_CHILD))
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    reference = tmp_path / "ref"
    subprocess.run([sys.executable, str(script), str(reference)], env=env, check=True, timeout=300)
    want = _bytes(reference)
    assert len(want) == 17  # 16 partitions + manifest
    rng = random.Random(20261214)
    killed_midway = 0
    for trial in range(3):
        d = tmp_path / f"t{trial}"
        child = subprocess.Popen([sys.executable, str(script), str(d)], env=env)
        deadline = time.monotonic() + 120
        while not (d / store.MANIFEST_NAME).exists() and time.monotonic() < deadline and child.poll() is None:
            time.sleep(0.01)
        time.sleep(rng.uniform(0.0, 1.2))
        child.send_signal(signal.SIGKILL)
        child.wait()
        done = len(json.loads((d / store.MANIFEST_NAME).read_text())["done"])
        killed_midway += child.returncode == -signal.SIGKILL and done < 16
        spec = GridSpec.from_strings({"mu": "35:45:16", "k1": "16000:24000:16", "b1": "1000:1800:16"}, 3)
        dataset.write_dataset(spec, d, SolverConfig(t_end=5.0), chunk_rows=64, partition_rows=256, resume=True)
        assert _bytes(d) == want, f"trial {trial}"  # every partition and the manifest; no temporary files left
    assert killed_midway >= 1


def _invoke(args: list[str]) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    return result.stdout


def test_cli_grid_dataset_and_resume(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    args = ["grid", "--n", "3", "--t-end", "0.1", "--out", f"{out}/", "--partition-rows", "65536"]
    text = _invoke(args)
    assert "1 partition: 1 computed now (local), 0 done before" in text
    assert sorted(p.name for p in out.iterdir()) == sorted(["part-000000.parquet", store.MANIFEST_NAME])
    again = runner.invoke(app, args)
    assert again.exit_code == 2 and "pass --resume" in again.output
    resumed = _invoke([*args, "--resume"])
    assert "0 computed now (local), 1 done before" in resumed
    assert "27 combinations: every partition was done already" in resumed and "combinations/s" not in resumed
    for bad, words in [
        (["--out", str(tmp_path / "g.parquet"), "--resume"], "--resume needs a dataset"),
        (["--out", f"{tmp_path}/d2/", "--partition-rows", "1000"], "multiple of 65536"),
        (["--out", f"{tmp_path}/d3/", "--force"], "--force does not replace a dataset"),
    ]:
        result = runner.invoke(app, ["grid", "--n", "2", "--t-end", "0.1", *bad])
        assert result.exit_code == 2 and words in result.output, result.output
        assert len(result.output.strip().splitlines()) == 1


def test_cli_dask_without_dask_says_how_to_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    result = runner.invoke(app, ["grid", "--n", "2", "--t-end", "0.1", "--out", f"{tmp_path}/d/", "--dask", "local:2"])
    assert result.exit_code == 2
    assert result.output.strip() == (
        "Error: --dask needs dask and distributed, which are not installed: "
        "pip install '.[dask]' in the qcar-fast clone"
    )


@pytest.mark.slow
def test_reading_commands_take_a_dataset(folder: Path, single: Path, tmp_path: Path) -> None:
    where = "k1 > 18000 and body_acc_rms < 3"
    for best in (None, "body_acc_rms"):
        got = analysis.query(folder, where=where, sort="tire_defl_rms" if best is None else None, best=best)
        want = analysis.query(single, where=where, sort="tire_defl_rms" if best is None else None, best=best)
        assert got.equals(want)
    pd.testing.assert_frame_equal(analysis.sensitivity(folder).to_pandas(), analysis.sensitivity(single).to_pandas())
    pd.testing.assert_frame_equal(
        analysis.main_effect_curves(folder).to_pandas(), analysis.main_effect_curves(single).to_pandas()
    )
    pd.testing.assert_frame_equal(analysis.pareto_front(folder).to_pandas(), analysis.pareto_front(single).to_pandas())
    a, b = analysis.load_grid(folder, ["body_acc_rms"]), analysis.load_grid(single, ["body_acc_rms"])
    assert a.swept == b.swept and _same(a.metrics["body_acc_rms"], b.metrics["body_acc_rms"])
    assert _invoke(["query", str(folder), "--best", "body_acc_rms", "--format", "csv"]) == _invoke(
        ["query", str(single), "--best", "body_acc_rms", "--format", "csv"]
    )
    assert _invoke(["sensitivity", str(folder), "--format", "json"]) == _invoke(
        ["sensitivity", str(single), "--format", "json"]
    )
    for kind in ("surface", "effects", "pareto"):
        fig = tmp_path / f"{kind}.png"
        _invoke(["plot", kind, str(folder), "--out", str(fig)])
        assert fig.stat().st_size > 1000


@pytest.mark.slow
def test_cli_sigterm_keeps_finished_partitions_and_resume_completes(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    args = [sys.executable, "-m", "qcar_fast._entry", "grid", "--n", "48", "--t-end", "0.3"]
    args += ["--out", f"{out}/", "--partition-rows", "65536"]  # 110,592 rows: 2 partitions
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    child = subprocess.Popen(args, env=env, cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / "part-000000.parquet").exists() and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    child.send_signal(signal.SIGTERM)
    _, err = child.communicate(timeout=60)
    if child.returncode == 0:
        pytest.skip("the run finished before SIGTERM arrived")
    assert child.returncode == 143
    assert err.strip().splitlines()[-1] == (
        f"Error: terminated by SIGTERM; the finished partitions of {out} are kept: finish with --resume"
    )
    assert sorted(p.name for p in out.iterdir()) == sorted(["part-000000.parquet", store.MANIFEST_NAME])
    # the manifest follows a publish: a signal in between leaves it one behind (--resume adopts the file)
    assert list(json.loads((out / store.MANIFEST_NAME).read_text())["done"]) in ([], ["0"])
    done = subprocess.run([*args, "--resume"], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "2 partitions: 1 computed now (local), 1 done before" in done.stdout
    assert store.count_rows(out) == 48**3


def test_pandas_pyarrow_polars_and_duckdb_read_the_folder(folder: Path, single: Path) -> None:
    # the manifest's leading underscore makes pandas and pyarrow skip it: the folder is a dataset to them
    import duckdb
    import pandas as pd
    import pyarrow.dataset as pads

    want = pq.read_table(single).to_pandas()
    got = pd.read_parquet(folder)
    assert list(got.columns) == list(want.columns) and len(got) == len(want) == 300
    assert np.array_equal(got["body_acc_rms"].to_numpy(), want["body_acc_rms"].to_numpy())
    assert pads.dataset(folder).count_rows() == 300
    assert duckdb.sql(f"select count(*) from read_parquet('{folder}/*.parquet')").fetchall()[0][0] == 300
    polars = pytest.importorskip("polars")  # polars reads a folder of .parquet files only: a glob
    assert polars.read_parquet(f"{folder}/*.parquet").height == 300
