"""The Dask backend on a LocalCluster of 2 worker processes: the same bytes as a local run,
also when a worker is killed mid-run; the --dask option's refusals.  Skipped without dask."""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qcar_fast import dataset, store
from qcar_fast.cli import app
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import ParameterError

distributed = pytest.importorskip("distributed")
from qcar_fast import dask_backend  # noqa: E402  (needs distributed)

SPEC = GridSpec.from_strings({"mu": "35:45:16", "k1": "16000:24000:16", "b1": "1000:1800:16"}, 3)  # 4096 rows
SOLVER = SolverConfig(t_end=2.0)
CHUNK, PART = 64, 256  # 16 partitions of 4 row groups


def _write(folder: Path, runner: dataset.PartitionRunner | None = None) -> dataset.DatasetSummary:
    return dataset.write_dataset(SPEC, folder, SOLVER, chunk_rows=CHUNK, partition_rows=PART, runner=runner)


def _bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def client():
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=logging.ERROR
        ) as cluster,
        distributed.Client(cluster) as c,
    ):
        yield c


@pytest.fixture(scope="module")
def local(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    folder = tmp_path_factory.mktemp("local") / "d"
    _write(folder)
    return _bytes(folder)


@pytest.mark.slow
def test_dask_writes_the_bytes_of_a_local_run(client, local: dict[str, bytes], tmp_path: Path) -> None:
    backend = dask_backend.DaskPartitions(client=client, task_threads=1)
    summary = _write(tmp_path / "d", backend)
    assert _bytes(tmp_path / "d") == local  # every partition file and the manifest
    assert (summary.partitions, summary.computed, summary.rows) == (16, 16, 4096)
    assert backend.workers == 2 and backend.threads == 2
    assert summary.backend == "dask"


@pytest.mark.slow
def test_dask_workers_write_to_an_fsspec_url(client, local: dict[str, bytes], tmp_path: Path) -> None:
    # each worker opens the URL's filesystem itself (remote.Folder pickles as its URL): through
    # fsspec's file:// filesystem the partitions are the bytes of a local run
    backend = dask_backend.DaskPartitions(client=client, task_threads=1)
    summary = _write(f"file://{tmp_path}/d/", backend)  # type: ignore[arg-type]
    assert _bytes(tmp_path / "d") == local
    assert (summary.computed, summary.backend) == (16, "dask")


def test_a_killed_worker_changes_nothing(client, local: dict[str, bytes], tmp_path: Path) -> None:
    folder = tmp_path / "d"
    pids = client.run(os.getpid)
    state: dict[str, int] = {}

    def kill_one() -> None:  # as soon as the first partition is published, SIGKILL one worker process
        deadline = time.monotonic() + 120
        while not (folder / "part-000000.parquet").exists() and time.monotonic() < deadline:
            time.sleep(0.005)
        state["done_at_kill"] = len(list(folder.glob("part-*.parquet")))
        os.kill(next(iter(pids.values())), signal.SIGKILL)

    killer = threading.Thread(target=kill_one)
    killer.start()
    summary = _write(folder, dask_backend.DaskPartitions(client=client, task_threads=1))
    killer.join()
    assert state["done_at_kill"] < 16  # killed mid-run
    assert summary.partitions == 16 and summary.computed >= 15  # a task killed after publishing: rerun, file kept
    assert _bytes(folder) == local
    assert not [p for p in folder.iterdir() if store.TEMP_TAG in p.name]


@pytest.mark.slow
def test_cli_dask_local_cluster(tmp_path: Path) -> None:
    runner = CliRunner()
    common = ["grid", "--n", "4", "--t-end", "0.1", "--partition-rows", "65536"]
    here = runner.invoke(app, [*common, "--out", f"{tmp_path}/here/"])
    there = runner.invoke(app, [*common, "--out", f"{tmp_path}/there/", "--dask", "local:2"])
    assert here.exit_code == 0 and there.exit_code == 0, there.output
    assert "1 computed now (dask local:2)" in there.stdout
    a, b = (
        pq.read_table(tmp_path / "here" / "part-000000.parquet"),
        pq.read_table(tmp_path / "there/part-000000.parquet"),
    )
    for name in a.column_names:  # bit-identical columns (the files differ only in the command they record)
        x, y = a[name].to_numpy(), b[name].to_numpy()
        assert np.array_equal(x.view(np.uint8), y.view(np.uint8)), name


@pytest.mark.parametrize(
    ("address", "words"),
    [
        ("local:0", "between 1 and"),
        ("local:x", "give local:N"),
        ("http://h:1", "give local:N"),
        ("tcp://nohost", "give local:N"),
    ],
)
def test_bad_addresses(address: str, words: str) -> None:
    with pytest.raises(ParameterError, match=words):
        dask_backend.DaskPartitions(address)


@pytest.mark.slow
def test_no_scheduler_answering_leaves_no_dataset_behind(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the folder and manifest made before connecting are removed again: the same command can be rerun as is
    monkeypatch.setattr(dask_backend.DaskPartitions, "connect_timeout", "1s")
    (tmp_path / "empty").mkdir()
    for out in (tmp_path / "new", tmp_path / "empty"):
        result = CliRunner().invoke(app, ["grid", "--n", "2", "-q", "--out", f"{out}/", "--dask", "tcp://127.0.0.1:9"])
        assert result.exit_code == 2 and "no Dask scheduler answered" in result.output, result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"] and not any((tmp_path / "empty").iterdir())


def _kernel_loads() -> tuple[int, int]:
    """On a worker: how often the sweep's kernel was loaded from numba's cache or compiled in
    this process, and how many signatures it holds."""
    from qcar_fast.kernels import cpu

    kernel = cpu.sweep_kernel(SPEC.physics.kernel_flags(SOLVER.weighted))
    return sum(kernel.stats.cache_hits.values()) + sum(kernel.stats.cache_misses.values()), len(kernel.signatures)


@pytest.mark.slow
def test_each_worker_loads_the_kernel_once_not_once_per_task(client, tmp_path: Path) -> None:
    backend = dask_backend.DaskPartitions(client=client, task_threads=1)
    _write(tmp_path / "a", backend)
    _write(tmp_path / "b", backend)  # 32 tasks in all on 2 workers
    loads = client.run(_kernel_loads)
    assert len(loads) == 2 and all(v == (1, 1) for v in loads.values()), loads


@pytest.mark.slow
def test_sigterm_of_a_dask_client_leaves_a_dataset_that_resume_completes(tmp_path: Path) -> None:
    import subprocess
    import sys

    out = tmp_path / "ds"
    args = ["grid", "--mu", "35:45:4", "--k1", "16000:24000:128", "--b1", "1000:1800:256", "--t-end", "1", "-q"]
    args += ["--out", f"{out}/", "--partition-rows", "65536"]  # 2 x 10^5 rows: 2 partitions
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    command = [sys.executable, "-m", "qcar_fast._entry", *args, "--dask", "local:2"]
    proc = subprocess.Popen(command, env=env, cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / store.MANIFEST_NAME).exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    time.sleep(1.0)  # the cluster starts, the workers warm up and take their tasks
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the sweep finished before the signal (machine too fast for this timing)")
    assert proc.returncode == 128 + signal.SIGTERM and "--resume" in err, err
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary file left
    result = CliRunner().invoke(app, [*args, "--resume"])
    assert result.exit_code == 0, result.output
    reference = tmp_path / "ref.parquet"
    assert CliRunner().invoke(app, [*args[:-4], "--out", str(reference)]).exit_code == 0
    got, want = store.read_table(out), pq.read_table(reference)
    for name in want.column_names:
        assert np.array_equal(got[name].to_numpy(), want[name].to_numpy(), equal_nan=True), name
