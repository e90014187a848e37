"""Dask backend of partitioned datasets: each partition of ``dataset.Plan`` is one Dask task that
runs the same engine on its worker and writes its file straight into the dataset folder.

The client holds only futures and the manifest, never rows: a task returns a
``dataset.PartResult`` (index, rows, lift-off count, bytes).  Scheduling, retries and transport
are Dask's; a worker that dies mid-task has its task rerun elsewhere, and because
``dataset.compute_partition`` publishes atomically and idempotently (same bytes whoever computes
it), the dataset ends the same.  Each worker compiles or loads the cached kernel once, in a warm-up
task pinned to it before the partitions are submitted.  The folder must be one path that every
worker sees (a shared filesystem), or an fsspec URL every worker can write (``remote.py``).
dask and distributed are an optional extra: this module imports them only when a backend is made.
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Callable, Iterator
from typing import Any

import numba

from qcar_fast import dataset, resources, sweep
from qcar_fast.model import ParameterError

INSTALL_HINT = "pip install '.[dask]' in the qcar-fast clone"  # what the refusal without dask says to run
_LOCAL = re.compile(r"local:(\d+)")  # --dask local:N
_REMOTE = re.compile(r"(tcp|tls)://[^\s/:]+:\d+")  # --dask tcp://HOST:PORT
# [bytes] memory of one local worker process once it has imported qcar-fast and run a task
# (measured: 3.8 GB for 16 workers on a 27-row grid, ~237 MB each)
WORKER_BYTES = 240e6


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ParameterError(f"--dask needs dask and distributed, which are not installed: {INSTALL_HINT}") from None
    return distributed


def worker_threads() -> int:
    """Numba threads for one task on this Dask worker: its cores shared by the worker's task
    threads (a worker started with ``--nthreads 1`` gives each task every core)."""
    cores = numba.config.NUMBA_NUM_THREADS
    try:
        from distributed import get_worker

        slots = get_worker().state.nthreads
    except (ImportError, ValueError):  # not on a worker
        slots = 1
    return max(1, cores // max(slots, 1))


def _warm(job: dataset.Job, threads: int | None) -> tuple[float, int, int]:
    """Compile or load the kernel on this worker; (seconds, numba threads, pid)."""
    threads = min(threads or worker_threads(), numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(threads)
    return sweep.warm_up(job.spec, job.solver), threads, os.getpid()


def _task(job: dataset.Job, index: int, threads: int | None) -> dataset.PartResult:
    numba.set_num_threads(min(threads or worker_threads(), numba.config.NUMBA_NUM_THREADS))
    return dataset.compute_partition(job, index)


class DaskPartitions:
    """``dataset.PartitionRunner`` on Dask: ``local:N`` starts a ``LocalCluster`` of N worker
    processes (one task at a time each, ``cores // N`` numba threads), ``tcp://HOST:8786``
    connects to a running scheduler (each task: the worker's cores / its ``--nthreads``); or
    pass a ``distributed.Client`` (and ``task_threads``).

    After ``run``: ``compile_s`` is the slowest worker's warm-up [s], ``threads`` the numba
    threads of all workers together, ``workers`` their number.
    """

    name = "dask"
    connect_timeout = "20s"  # how long to wait for a tcp:// scheduler to answer

    def __init__(self, address: str | None = None, client: Any = None, task_threads: int | None = None) -> None:
        self._distributed = _distributed()
        self.address = address
        self.client = client
        self.n_local: int | None = None
        self.task_threads: int | None = None  # numba threads per task; None: the worker's cores / its slots
        if client is None:
            text = (address or "").strip()
            local = _LOCAL.fullmatch(text)
            if local:
                self.n_local = int(local.group(1))
                cores = resources.available_cores()
                if not 1 <= self.n_local <= cores:
                    raise ParameterError(
                        f"--dask {text}: N must be between 1 and {cores} worker processes (the cores of this "
                        f"machine; more processes only share them), e.g. --dask local:{cores}"
                    )
                resources.check_memory(
                    self.n_local * WORKER_BYTES,
                    f"--dask {text}: {self.n_local} worker processes (~{WORKER_BYTES / 1e6:.0f} MB each)",
                    "give fewer workers, or drop --dask (this process uses every core already)",
                )
                self.task_threads = max(1, numba.config.NUMBA_NUM_THREADS // self.n_local)
            elif not _REMOTE.fullmatch(text):
                raise ParameterError(f"--dask {text!r}: give local:N (N worker processes) or tcp://HOST:PORT")
            self.name = f"dask {text}"
        else:
            self.task_threads = task_threads
        self.compile_s = 0.0
        self.threads = 0
        self.workers = 0

    def _connect(self) -> tuple[Any, Callable[[], None]]:
        d = self._distributed
        if self.client is not None:
            return self.client, lambda: None
        if self.n_local is not None:
            cluster = d.LocalCluster(
                n_workers=self.n_local,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # a free port: another cluster may hold 8787
                silence_logs=logging.ERROR,
            )
            client = d.Client(cluster)

            def close() -> None:
                client.close()
                cluster.close()

            return client, close
        try:
            client = d.Client(self.address, timeout=self.connect_timeout)
        except OSError as err:
            raise ParameterError(f"--dask {self.address}: no Dask scheduler answered ({err})") from None
        return client, client.close

    def run(
        self, job: dataset.Job, indices: list[int], progress: Callable[[int], None] | None
    ) -> Iterator[dataset.PartResult]:
        if not indices:
            return
        client, close = self._connect()
        futures: list[Any] = []
        try:
            workers = list(client.scheduler_info()["workers"])
            if not workers:
                raise ParameterError(f"--dask {self.address}: the scheduler has no workers")
            warm = [
                client.submit(_warm, job, self.task_threads, workers=[w], allow_other_workers=False, pure=False)
                for w in workers
            ]
            done = client.gather(warm)
            self.compile_s = max(s for s, _, _ in done)
            self.threads = sum(t for _, t, _ in done)
            self.workers = len(done)
            futures = [client.submit(_task, job, i, self.task_threads, pure=False) for i in indices]
            for future in self._distributed.as_completed(futures):
                result = future.result()
                if progress is not None:
                    progress(result.rows)
                yield result
        finally:
            if futures:
                client.cancel(futures)
            close()
