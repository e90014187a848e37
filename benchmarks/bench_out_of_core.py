"""Reading commands on a dataset larger than memory should be: wall time and peak RSS of each.

    python benchmarks/bench_out_of_core.py [--levels 100] [--root /work/tmp_ooc] [--json PATH] [--keep]

Writes a partitioned dataset of levels^4 rows (mu, k1, b1 and the step height swept, contact tire,
a short t_end so that 10^8 rows take minutes; about 58 bytes a row on disk: 5.8 GB at --levels
100), then runs ``query --best``, ``sensitivity``, ``sensitivity --curves``, ``plot surface``,
``plot effects``, ``plot pareto --data``, ``plot carpet --data``, ``report`` and ``describe``
on it, each as its own ``qcar-fast`` process, and records its wall time and peak resident memory
(``os.wait4``: the child's own ``ru_maxrss``).
The dataset is deleted at the end unless ``--keep``.  Run it under ``nice -n 19`` on a shared
machine; the load average before and after is recorded beside the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
T_END = 0.2  # [s] simulated time per combination: 200 RK4 steps, enough for the peak metrics of a step
GIB = 1 << 30
RSS_TARGET = 2 * GIB  # [bytes] the bound for query --best and sensitivity


def qcar_fast() -> list[str]:
    """The command line that starts this checkout's CLI."""
    exe = Path(sys.executable).with_name("qcar-fast")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "qcar_fast.cli"]


def measure(args: list[str], log: Path) -> dict[str, float]:
    """Run one command; its wall time [s], peak RSS [bytes] and exit code."""
    t0 = time.perf_counter()
    with open(log, "ab") as out:
        out.write(("\n$ " + " ".join(args) + "\n").encode())
        out.flush()
        proc = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    return {"wall_s": round(wall, 2), "peak_rss_bytes": usage.ru_maxrss * 1024, "exit_code": proc.returncode}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", type=int, default=100, help="levels per swept axis (4 axes) [100: 10^8 rows]")
    parser.add_argument("--root", type=Path, default=Path("/work/tmp_ooc"), help="scratch folder (must have room)")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    parser.add_argument("--keep", action="store_true", help="keep the dataset")
    args = parser.parse_args()
    n = args.levels
    root = args.root
    root.mkdir(parents=True, exist_ok=True)
    data = root / f"ooc_{n}"
    out = root / f"ooc_{n}_out"
    log = root / f"ooc_{n}.log"
    for p in (data, out):
        shutil.rmtree(p, ignore_errors=True)
    out.mkdir()
    log.unlink(missing_ok=True)
    cli = qcar_fast()
    sweep = [
        "grid", "--mu", f"35:45:{n}", "--k1", f"16000:24000:{n}", "--b1", f"1000:1800:{n}",
        "--step-height", f"0.02:0.12:{n}", "--tire", "contact", "--t-end", str(T_END), "-q", "--out", f"{data}/",
    ]  # fmt: skip
    load_before = os.getloadavg()
    results: dict[str, dict[str, float]] = {}
    try:
        results["grid (write the dataset)"] = measure([*cli, *sweep], log)
        size = sum(f.stat().st_size for f in data.iterdir())
        parts = len(list(data.glob("part-*.parquet")))
        pareto = ["plot", "pareto", str(data)]  # streamed: the front, the density bins, the carpet's slice
        carpet = ["plot", "carpet", str(data), "--x", "body_acc_rms", "--y", "tire_defl_rms"]  # the slice only
        commands = {
            "query --best body_acc_rms": ["query", str(data), "--best", "body_acc_rms"],
            "sensitivity": ["sensitivity", str(data), "--format", "csv"],
            "sensitivity --curves": ["sensitivity", str(data), "--curves", "--format", "csv"],
            "plot surface": ["plot", "surface", str(data), "--out", str(out / "surface.png")],
            "plot effects": ["plot", "effects", str(data), "--out", str(out / "effects.png")],
            "plot pareto --data": [*pareto, "--out", str(out / "pareto.png"), "--data", str(out / "pareto.parquet")],
            "plot carpet --data": [*carpet, "--out", str(out / "carpet.png"), "--data", str(out / "carpet.csv")],
            "report": ["report", str(data), "-o", str(out / "report")],
            "describe": ["describe", str(data)],
        }
        for name, command in commands.items():
            results[name] = measure([*cli, *command], log)
            r = results[name]
            print(f"{name:28s} {r['wall_s']:8.1f} s  {r['peak_rss_bytes'] / 2**20:8.0f} MiB  exit {r['exit_code']}")
    finally:
        if not args.keep:
            shutil.rmtree(data, ignore_errors=True)
    record = {
        "rows": n**4,
        "levels_per_axis": n,
        "axes": ["mu", "k1", "b1", "step_height"],
        "t_end_s": T_END,
        "dataset_bytes": size,
        "partitions": parts,
        "cpus": os.cpu_count(),
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
        "rss_target_bytes": RSS_TARGET,
        "commands": results,
        "log": str(log),
    }
    print(f"{n**4:,} rows, {size / 1e9:.2f} GB in {parts} partitions")
    print("| command | wall [s] | peak RSS [MiB] |")
    print("|---|---:|---:|")
    for name, r in results.items():
        print(f"| `{name}` | {r['wall_s']:.1f} | {r['peak_rss_bytes'] / 2**20:.0f} |")
    if args.json:
        args.json.write_text(json.dumps(record, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0 if all(r["exit_code"] == 0 for r in results.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
