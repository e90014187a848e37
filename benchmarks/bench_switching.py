"""Switch-located RK4 (rk4-located) against plain rk4: accuracy across switches and speed.

Accuracy: the state error at the samples against the event-located reference (tests/reference.py,
DOP853 restarted at every switch) at dt = 4, 2, 1, 0.5 ms, and the fitted order, for the contact
tire over the paper's 27 cases and a pothole; every basic metric at dt = 1 ms on the switching
cases of tests/test_switching.py.  Speed: the sweep kernel on a paper grid with the contact tire
(and the linear tire, where nothing switches), both methods in one process, alternating, best of
--repeats, compile apart.  Writes benchmarks/results/switching.json (or -o) and prints a table.

With --laws also the damper curve, skyhook and the progressive and top-out stops on the contact
tire (each swept over its own gain or scale instead of b1).

    python benchmarks/bench_switching.py [--n 40] [--repeats 3] [--no-accuracy] [--laws] [-o FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from force_laws import ForceLaws  # noqa: E402
from reference import reference, reference_metrics  # noqa: E402
from test_switching import (  # noqa: E402
    DTS,
    MIDDLE,
    PAPER_CASES,
    POTHOLE,
    SWITCHING,
    fitted_order,
    run_metrics,
    sample_errors,
)

from qcar_fast import engine  # noqa: E402
from qcar_fast.engine import Physics, SolverConfig  # noqa: E402
from qcar_fast.grid import GridSpec  # noqa: E402
from qcar_fast.metrics import BASIC, STEP_ONLY  # noqa: E402
from qcar_fast.road import StepRoad  # noqa: E402


def accuracy() -> dict:
    laws = ForceLaws(tire="contact")
    cases = [({k: v for k, v in c.items() if k != "step_height"}, StepRoad(0.1)) for c in PAPER_CASES]
    cases.append((MIDDLE, POTHOLE))
    out: dict = {"dts_s": list(DTS), "cases": []}
    for params, road in cases:
        row = {"params": params, "road": road.describe()}
        for located in (False, True):
            err = sample_errors(params, road, laws, located)
            key = "rk4-located" if located else "rk4"
            row[key] = {"errors": err.tolist(), "order": fitted_order(err)}
        out["cases"].append(row)
    metric_errors = {}
    for name, road, laws_, b2 in SWITCHING:
        params = {**MIDDLE, "b2": b2}
        sol = reference(**params, road=road, dt=1e-3, n_steps=2000, laws=laws_)
        per_method = {}
        for method, timing in (("rk4", "samples"), ("rk4-located", "located")):
            ref = reference_metrics(sol, road, timing=timing)
            got = run_metrics(params, road, laws_, 1e-3, 2.0, method)
            worst, worst_name, timing_err = 0.0, "", 0.0
            for metric in BASIC:
                r, g = ref[metric], got[metric]
                if metric in STEP_ONLY and not isinstance(road, StepRoad) or isinstance(r, bool):
                    continue
                if metric in ("airborne_time", "stop_contact_time"):
                    timing_err = max(timing_err, abs(g - r) / 1e-3)  # in samples
                    continue
                if metric == "settling_time" or math.isnan(r) or r == 0:
                    continue
                rel = abs(g - r) / abs(r)
                if rel > worst:
                    worst, worst_name = rel, metric
            per_method[method] = {
                "max_rel_error": worst,
                "worst_metric": worst_name,
                "timing_error_samples": timing_err,
            }
        metric_errors[name] = per_method
    out["metrics_at_1ms"] = metric_errors
    return out


CURVE_CSV = "velocity [m/s],force [N]\n-1.0,-1800\n-0.3,-900\n0,0\n0.3,600\n1.0,1400\n"


def speed_cases(laws: bool) -> dict[str, tuple[Physics, dict[str, str]]]:
    """name -> (physics, axis strings) of the speed runs: the contact and linear tires, and with
    ``laws`` the new laws on the contact tire (each swept over its own gain instead of b1)."""
    cases = {"contact": (Physics(tire="contact"), {}), "linear": (Physics(), {})}
    if laws:
        curve = Path(tempfile.mkdtemp()) / "curve.csv"
        curve.write_text(CURVE_CSV)
        stops = {"stop_gap": "0.03", "stop_k": "5e4", "stop_k3": "1e7", "topout_gap": "0.02", "topout_k": "3e4"}
        cases |= {
            "skyhook+contact": (Physics(tire="contact", damper="skyhook"), {"c_sky": "1000:3000"}),
            "curve+contact": (Physics(tire="contact", damper_file=str(curve)), {"damper_scale": "0.8:1.2"}),
            "cubic+topout+contact": (Physics(tire="contact"), stops),
        }
    return cases


def speed(n: int, repeats: int, laws: bool = False) -> dict:
    out = {}
    for name, (physics, texts) in speed_cases(laws).items():
        spec = GridSpec.from_strings(texts, n, physics)
        cols = spec.columns(0, spec.size)
        methods = ("rk4", "rk4-located") + (("exact",) if name == "linear" else ())
        compile_s = {}
        for m in methods:  # compile (or load from cache) apart
            t0 = time.perf_counter()
            engine.compute_metrics(spec.columns(0, 32), SolverConfig(dt=1e-3, t_end=1e-3, method=m), spec.physics)
            compile_s[m] = time.perf_counter() - t0
        best = {m: math.inf for m in methods}
        for _ in range(repeats):
            for m in methods:
                t0 = time.perf_counter()
                engine.compute_metrics(cols, SolverConfig(method=m), spec.physics)
                best[m] = min(best[m], time.perf_counter() - t0)
        steps = spec.size * SolverConfig().n_steps
        out[name] = {
            "rows": spec.size,
            "best_s": best,
            "combination_steps_per_s": {m: steps / t for m, t in best.items()},
            "located_over_rk4_speed": best["rk4"] / best["rk4-located"],
            "compile_or_load_s": compile_s,
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="points per swept axis of the paper grid (n^3 rows)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-accuracy", action="store_true")
    ap.add_argument("--laws", action="store_true", help="also time the damper curve, skyhook and the stops")
    ap.add_argument("-o", "--out", default=str(ROOT / "benchmarks" / "results" / "switching.json"))
    args = ap.parse_args()
    record: dict = {"load_average_start": os.getloadavg()}
    if not args.no_accuracy:
        record["accuracy"] = accuracy()
        orders = {m: [c[m]["order"] for c in record["accuracy"]["cases"]] for m in ("rk4", "rk4-located")}
        at_1ms = {m: [c[m]["errors"][2] for c in record["accuracy"]["cases"]] for m in ("rk4", "rk4-located")}
        for m in orders:
            print(
                f"{m:12s} fitted order over 28 cases: min {min(orders[m]):.2f} median {np.median(orders[m]):.2f} "
                f"max {max(orders[m]):.2f}; state error at 1 ms: max {max(at_1ms[m]):.2e}"
            )
        for name, per in record["accuracy"]["metrics_at_1ms"].items():
            print(
                f"  {name:18s} "
                + "  ".join(
                    f"{m}: {v['max_rel_error']:.1e} ({v['worst_metric']}), "
                    f"timing {v['timing_error_samples']:.1e} samples"
                    for m, v in per.items()
                )
            )
    record["speed"] = speed(args.n, args.repeats, args.laws)
    for tire, r in record["speed"].items():
        rates = ", ".join(f"{m} {v:.3g}/s" for m, v in r["combination_steps_per_s"].items())
        print(f"{tire:8s} {r['rows']} rows: {rates}; rk4-located / rk4 speed {r['located_over_rk4_speed']:.2f}")
    record["load_average_end"] = os.getloadavg()
    print(f"load average {record['load_average_start']} -> {record['load_average_end']}")
    Path(args.out).write_text(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
