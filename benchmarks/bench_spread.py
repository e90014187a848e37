"""Is the engine's rate the same in every process?  Each engine method (and numba-naive, for the
ratio) in K fresh processes, best of three in each, the issue-12 measurement.

    python benchmarks/bench_spread.py [--processes 10] [--json benchmarks/results/spread.json]

Before the working arrays were aligned (``kernels.block_work``) the same call ran at one of two speeds
depending on the process; the min / median / max here show whether any of that is left.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's qcar_fast, with its package __init__ (numba settings)

from qcar_fast import bench  # noqa: E402

SIZES = {
    "engine-rk4": 65536,
    "engine-rk4-f32": 65536,
    "engine-rk4-matrix": 65536,
    "engine-exact": 65536,
    "numba-naive": 8192,
}
T_END = 5.0  # [s] at dt = 1 ms: 5000 steps, as in the benchmark issue


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--processes", type=int, default=10)
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "spread.json")
    args = parser.parse_args()
    rates = bench.spread(SIZES, T_END, args.processes, progress=lambda what: print(f"  {what}", flush=True))
    summary: dict[str, object] = {"processes": args.processes, "n": SIZES, "n_steps": round(T_END / 1e-3)}
    for name in SIZES:
        values = [r[name] for r in rates]
        summary[name] = {"min": min(values), "median": statistics.median(values), "max": max(values), "all": values}
        print(
            f"{name:<20} min {min(values):.3g}  median {statistics.median(values):.3g}  max {max(values):.3g}"
            "  combination-steps/s"
        )
    ratios = [r["engine-rk4"] / r["numba-naive"] for r in rates]
    summary["engine_rk4_over_naive"] = {"min": min(ratios), "median": statistics.median(ratios), "max": max(ratios)}
    print(f"engine-rk4 / numba-naive in the same process: {min(ratios):.1f}x .. {max(ratios):.1f}x")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
