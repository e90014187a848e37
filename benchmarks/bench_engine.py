"""Engine rate beside a numpy-vectorised RK4 baseline, in one process; compile time apart.

    python benchmarks/bench_engine.py [--n 65536] [--baseline-n 4096] [--json PATH]

Prints a table and writes JSON records (method, n, combination_steps_per_s, ...).  The
ratio engine/numpy is the figure to quote: both run in this process, minutes apart at most.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numba

from qcar_fast import bench, kernels
from qcar_fast.grid import SolverConfig


def cold_compile_s() -> float:
    """Compile the sweep kernel from scratch, bypassing numba's on-disk cache."""
    opts = {k: v for k, v in kernels.NUMBA_OPTS.items() if k != "cache"}
    fresh = numba.njit(parallel=True, **opts)(kernels.sweep_rk4.py_func)
    params = bench.paper_like_params(kernels.BLOCK)
    t0 = time.perf_counter()
    bench.compute_metrics_with(fresh, params)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=1 << 16, help="combinations for the engine")
    parser.add_argument("--baseline-n", type=int, default=4096, help="combinations for numpy")
    parser.add_argument("--t-end", type=float, default=5.0, help="simulated time [s]")
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "engine.json")
    args = parser.parse_args()
    solver = SolverConfig(dt=1e-3, t_end=args.t_end)
    records = [
        bench.measure("engine-rk4-f64", args.n, solver),
        bench.measure("numpy-rk4", args.baseline_n, solver, repeats=2),
    ]
    cold = cold_compile_s()
    engine, numpy_ = records
    print(f"{'method':<16} {'n':>8} {'comb-steps/s':>13} {'run s':>7} {'first call s':>12} {'max rel err':>11}")
    for r in records:
        print(
            f"{r.method:<16} {r.n:>8} {r.combination_steps_per_s:>13.3e} {r.run_s:>7.3f} "
            f"{r.compile_s:>12.3f} {r.max_rel_error:>11.1e}"
        )
    ratio = engine.combination_steps_per_s / numpy_.combination_steps_per_s
    print(f"engine / numpy-rk4 = {ratio:.0f}x  (same process)")
    print(f"engine cold compile (no cache) = {cold:.2f} s; first call with cache = {engine.compile_s:.2f} s")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    payload = {"records": [r.as_dict() for r in records], "engine_cold_compile_s": cold, "ratio": ratio}
    args.json.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
