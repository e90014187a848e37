"""The same sweep three ways (one file with local threads, a dataset written locally, a dataset
on a Dask LocalCluster), Dask's cost per task, and the per-worker kernel warm-up; writes JSON.

    python benchmarks/bench_dask.py [--rows-exp 6] [--t-end 0.2] [--workers 2] [--out benchmarks/results]

Each wall time covers one sweep call: kernel compile or cache load, Parquet encoding,
publishing and manifest updates, and for Dask warming each worker (``dask_warm_up_s``, also
reported apart).  Starting the LocalCluster is not in ``dataset_dask_s``: it is
``cluster_start_s``.  Run it with ``nice -n 19`` on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's qcar_fast

from qcar_fast import dask_backend, dataset  # noqa: E402
from qcar_fast.engine import SolverConfig  # noqa: E402
from qcar_fast.grid import GridSpec  # noqa: E402
from qcar_fast.sweep import write_grid  # noqa: E402

SIZES = {5: (10, 100, 100), 6: (100, 100, 100), 7: (100, 100, 1000)}  # points on (mu, k1, b1)


def _noop(i: int) -> int:
    return i


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows-exp", type=int, default=6, choices=sorted(SIZES))
    ap.add_argument("--t-end", type=float, default=0.2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--partition-rows", type=int, default=1 << 17)
    ap.add_argument("--tasks", type=int, default=400, help="no-op tasks for the per-task overhead")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args()
    import distributed

    n_mu, n_k1, n_b1 = SIZES[args.rows_exp]
    spec = GridSpec.from_strings({"mu": f"35:45:{n_mu}", "k1": f"16000:24000:{n_k1}", "b1": f"1000:1800:{n_b1}"}, 3)
    solver = SolverConfig(t_end=args.t_end)
    out: dict[str, object] = {"rows": spec.size, "n_steps": solver.n_steps, "partition_rows": args.partition_rows}
    with tempfile.TemporaryDirectory(dir=ROOT) as tmp:
        t0 = time.perf_counter()
        write_grid(spec, Path(tmp) / "one.parquet", solver)
        out["file_local_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        dataset.write_dataset(spec, Path(tmp) / "here", solver, partition_rows=args.partition_rows)
        out["dataset_local_s"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        cluster = distributed.LocalCluster(
            n_workers=args.workers, threads_per_worker=1, dashboard_address=":0", silence_logs=logging.ERROR
        )
        client = distributed.Client(cluster)
        out["cluster_start_s"] = time.perf_counter() - t0
        try:
            threads = max(1, dask_backend.numba.config.NUMBA_NUM_THREADS // args.workers)
            backend = dask_backend.DaskPartitions(client=client, task_threads=threads)
            t0 = time.perf_counter()
            summary = dataset.write_dataset(
                spec, Path(tmp) / "dask", solver, partition_rows=args.partition_rows, runner=backend
            )
            out["dataset_dask_s"] = time.perf_counter() - t0
            out["dask_warm_up_s"] = backend.compile_s
            out["dask_partitions"] = summary.partitions
            client.gather(client.map(_noop, range(20), pure=False))  # connections up
            t0 = time.perf_counter()
            client.gather(client.map(_noop, range(args.tasks), pure=False))
            out["noop_task_s"] = (time.perf_counter() - t0) / args.tasks
            t0 = time.perf_counter()
            for i in range(50):
                client.submit(_noop, i, pure=False).result()
            out["noop_round_trip_s"] = (time.perf_counter() - t0) / 50
        finally:
            client.close()
            cluster.close()
    out["dask_overhead"] = out["dataset_dask_s"] / out["file_local_s"] - 1
    print(json.dumps(out, indent=1))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_dask.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
