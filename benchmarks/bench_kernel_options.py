"""What the kernel's compiler settings buy: fastmath flags on and off, 512-bit vectors on and
off (the latter in a child process, as the setting is read when numba is imported).

    python benchmarks/bench_kernel_options.py [--json benchmarks/results/kernel_options.json]

Every variant is the engine's own sweep_rk4 source compiled afresh (no cache), timed on the
same 65536 combinations, best of five, round-robin.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's qcar_fast, with its package __init__ (numba settings)

import numba  # noqa: E402
import numpy as np  # noqa: E402

from qcar_fast import bench  # noqa: E402
from qcar_fast.engine import SolverConfig, compute_metrics  # noqa: E402
from qcar_fast.kernels import block  # noqa: E402
from qcar_fast.kernels import cpu as kernels  # noqa: E402

VARIANTS = {
    "fastmath off": False,
    "fastmath {nnan, ninf, nsz, contract}": {"nnan", "ninf", "nsz", "contract"},
    "fastmath {nnan, ninf, nsz, contract, reassoc} (shipped)": block.FASTMATH,
    "fastmath all flags": True,
}


def rates(n: int = 65536, n_steps: int = 2000, repeats: int = 5) -> dict[str, float]:
    params = bench.paper_like_params(n)
    solver = SolverConfig(dt=1e-3, t_end=n_steps * 1e-3)
    ref = compute_metrics(params, solver)
    compiled = {}
    for name, flags in VARIANTS.items():
        opts = {**{k: v for k, v in block.NUMBA_OPTS.items() if k != "cache"}, "fastmath": flags}
        compiled[name] = numba.njit(parallel=True, **opts)(kernels.sweep_kernel().py_func)
        compute_metrics({k: v[:32] for k, v in params.items()}, solver, kernel=compiled[name])
    best = dict.fromkeys(VARIANTS, float("inf"))
    for _ in range(repeats):
        for name, kernel in compiled.items():
            t0 = time.perf_counter()
            got = compute_metrics(params, solver, kernel=kernel)
            best[name] = min(best[name], time.perf_counter() - t0)
            worst = max(float(np.max(np.abs(got[m] / ref[m] - 1))) for m in bench.CONTINUOUS)
            assert worst < 1e-9, (name, worst)  # the reference tests' accuracy is untouched
    return {name: n * n_steps / t for name, t in best.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "kernel_options.json")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(rates()))
        return
    wide = rates()
    env = {**os.environ, "QCAR_FAST_NO_AVX512": "1"}
    env.pop("NUMBA_CPU_FEATURES", None)
    child = subprocess.run([sys.executable, __file__, "--child"], env=env, capture_output=True, text=True, check=True)
    narrow = json.loads(child.stdout.strip().splitlines()[-1])
    result = {"512-bit vectors": wide, "256-bit vectors (LLVM default)": narrow}
    for width, table in result.items():
        for name, rate in table.items():
            print(f"{width:<32} {name:<48} {rate:.3g} combination-steps/s")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
