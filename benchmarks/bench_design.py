"""The design-space checks and speed targets, measured: evaluate vs grid, Saltelli vs exact ANOVA (time
domain, the paper's three axes, N = 4096), the single-objective optimum vs a scipy multi-start
on the closed form, the NSGA-II front's hypervolume vs a 300 x 300 grid's, and the two speed
targets (2-variable 2-objective frequency optimisation, 20000 evaluations, <= 10 s; 6-variable
2-case frequency + pothole (contact tire) optimisation, 20000 evaluations, <= 60 s).

    python benchmarks/bench_design.py [--quick] [--json benchmarks/results/design.json]

Each timed optimisation runs ``--repeats`` times: the first includes loading the cached kernels
(reported apart), the best of the rest is the figure.  The machine's load average is recorded
beside the times (the targets are for a 2-core machine).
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's qcar_fast

import numpy as np  # noqa: E402

from qcar_fast import analysis, cases, design, frequency, optimize, points, sweep  # noqa: E402
from qcar_fast.grid import GridSpec  # noqa: E402

CLASS_C = 256e-6  # [m^3] ISO 8608 class C
BOX = (design.Range("k1", 10000.0, 40000.0), design.Range("b1", 500.0, 4000.0))


def load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def timed(fn, repeats: int) -> tuple[float, float, object]:
    """(first call [s], best of the others [s], the last result)."""
    times, result = [], None
    for _ in range(max(repeats, 1)):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return times[0], min(times[1:] or times), result


def comfort_setting(fixed: dict | None = None) -> points.Setting:
    return points.make_setting("frequency", "iso8608", road_class="C", fixed={"speed": 25.0, **(fixed or {})})


def closed_form(x: np.ndarray) -> dict[str, np.ndarray]:
    x = np.atleast_2d(x)
    n = len(x)
    params = {"ms": np.full(n, 255.0), "mu": np.full(n, 40.0), "k1": x[:, 0], "k2": np.full(n, 170000.0)}
    params |= {"b1": x[:, 1], "b2": np.zeros(n), "gd0": np.full(n, CLASS_C), "speed": np.full(n, 25.0)}
    return frequency.columns(params, random_road=True)


def check_evaluate(folder: Path) -> dict:
    spec = GridSpec.from_strings({"k1": "16000:24000:20", "b1": "1000:1800:20", "mu": "35:45:10"}, 3)
    t0 = time.perf_counter()
    ref = sweep.grid_table(spec)
    grid_s = time.perf_counter() - t0
    rows = np.random.default_rng(0).permutation(spec.size)
    pts = {n: ref.column(n).to_numpy()[rows] for n in ("k1", "b1", "mu")}
    t0 = time.perf_counter()
    got = points.evaluate(pts)
    eval_s = time.perf_counter() - t0
    equal = all(
        np.array_equal(got.column(c).to_numpy(), ref.column(c).to_numpy()[rows], equal_nan=got.column(c).type != "bool")
        for c in got.column_names
    )
    return {
        "rows": spec.size,
        "shuffled": True,
        "bit_for_bit_equal": bool(equal),
        "grid_s": grid_s,
        "evaluate_s": eval_s,
    }


def check_saltelli(folder: Path, n_base: int, levels: int) -> dict:
    axes = {"k1": "16000:24000", "b1": "1000:1800", "mu": "35:45"}
    spec = GridSpec.from_strings(axes, levels)
    grid_file = folder / "dense.parquet"
    t0 = time.perf_counter()
    sweep.write_grid(spec, grid_file)
    grid_s = time.perf_counter() - t0
    metrics = ["body_acc_rms", "susp_travel_peak", "tire_defl_rms", "tire_load_ratio_peak", "settling_time"]
    exact = analysis.sensitivity(grid_file, metrics)
    s = design.sample("saltelli", n_base, [design.Range.parse(n, t) for n, t in axes.items()], seed=0)
    evaluated = folder / "saltelli.parquet"
    t0 = time.perf_counter()
    points.write_points(points.make_setting("time", "step"), s.columns, evaluated, extra={"design": s.record})
    eval_s = time.perf_counter() - t0
    sobol = design.sobol_indices(evaluated, metrics)
    want = {
        (m, p): t
        for m, p, t in zip(*(exact.column(c).to_pylist() for c in ("metric", "parameter", "total")), strict=True)
    }
    rows = []
    for m, p, st, conf in zip(
        *(sobol.column(c).to_pylist() for c in ("metric", "parameter", "total", "total_conf")), strict=True
    ):
        rows.append({"metric": m, "parameter": p, "sobol_total": st, "conf": conf, "anova_total": want[(m, p)],
                     "abs_diff": abs(st - want[(m, p)]), "within_conf": abs(st - want[(m, p)]) <= conf})  # fmt: skip
    finite = [r for r in rows if math.isfinite(r["abs_diff"])]
    return {
        "design": f"saltelli N = {n_base}, {s.record['rows']} runs (time domain, step road, 5 s, 1 ms)",
        "dense_grid": f"{levels}^3 = {spec.size} runs",
        "grid_s": grid_s,
        "evaluate_s": eval_s,
        "max_abs_diff": max(r["abs_diff"] for r in finite),
        "within_conf": sum(r["within_conf"] for r in finite),
        "compared": len(finite),
        "rows": rows,
    }


def check_single_objective() -> dict:
    from scipy.optimize import minimize

    problem = cases.Problem(BOX, (cases.Case(None, comfort_setting()),), ("body_acc_wk_rms",),
                            ("susp_travel_rms <= 0.015",))  # fmt: skip
    result = optimize.run(problem, evaluations=20000, seed=0)
    row = result.table.to_pylist()[0]
    lo, scale = np.array([10000.0, 500.0]), np.array([30000.0, 3500.0])
    best, best_x = math.inf, None
    for x0 in np.random.default_rng(0).random((40, 2)):
        res = minimize(
            lambda u: closed_form(lo + u * scale)["body_acc_wk_rms"][0], x0, method="SLSQP", bounds=[(0, 1)] * 2,
            constraints=[{"type": "ineq", "fun": lambda u: 0.015 - closed_form(lo + u * scale)["susp_travel_rms"][0]}],
        )  # fmt: skip
        v = closed_form(lo + res.x * scale)
        if v["susp_travel_rms"][0] <= 0.015 * (1 + 1e-6) and v["body_acc_wk_rms"][0] < best:
            best, best_x = float(v["body_acc_wk_rms"][0]), (lo + res.x * scale).tolist()
    return {
        "optimize": {k: row[k] for k in ("k1", "b1", "body_acc_wk_rms", "susp_travel_rms", "feasible")},
        "reference": {
            "method": "scipy SLSQP, 40 starts, on frequency.columns",
            "k1_b1": best_x,
            "body_acc_wk_rms": best,
        },
        "relative_diff": (row["body_acc_wk_rms"] - best) / best,
        "evaluations": result.evaluations,
    }


def check_hypervolume(budget: int) -> dict:
    from pymoo.indicators.hv import HV

    k1, b1 = np.meshgrid(np.linspace(10000, 40000, 300), np.linspace(500, 4000, 300), indexing="ij")
    dense = closed_form(np.column_stack([k1.ravel(), b1.ravel()]))
    f = np.column_stack([dense["body_acc_wk_rms"], dense["tire_load_ratio_rms"]])
    front = f[analysis.pareto_mask(f[:, 0], f[:, 1])]
    ref = front.max(axis=0) + 0.1 * (front.max(axis=0) - front.min(axis=0))
    hv_grid = float(HV(ref_point=ref)(front))
    problem = cases.Problem(BOX, (cases.Case(None, comfort_setting()),), ("body_acc_wk_rms", "tire_load_ratio_rms"))
    result = optimize.run(problem, evaluations=budget, seed=0)
    fo = np.column_stack([result.table.column(c).to_numpy() for c in ("body_acc_wk_rms", "tire_load_ratio_rms")])
    hv = float(HV(ref_point=ref)(fo))
    return {"grid_evaluations": 90000, "grid_front_points": len(front), "hv_grid": hv_grid,
            "optimize_evaluations": result.evaluations, "front_points": len(fo), "hv_optimize": hv,
            "relative_diff": (hv - hv_grid) / hv_grid}  # fmt: skip


def speed_two_variable(repeats: int) -> dict:
    problem = cases.Problem(BOX, (cases.Case(None, comfort_setting()),), ("body_acc_wk_rms", "tire_load_ratio_rms"))
    first, best, result = timed(lambda: optimize.run(problem, evaluations=20000, seed=0), repeats)
    what = "k1, b1; body_acc_wk_rms, tire_load_ratio_rms; frequency, class C, 25 m/s; NSGA-II pop 100"
    return {"problem": what, "evaluations": result.evaluations, "first_s": first, "best_s": best, "target_s": 10.0,
            "load": load()}  # fmt: skip


SIX = """
[axes]
ms = "250:450"
mu = "30:50"
k1 = "10000:40000"
k2 = "150000:250000"
b1 = "500:4000"
b2 = "0:200"
[[case]]
name = "comfort"
domain = "frequency"
road_class = "C"
speed = 25
[[case]]
name = "pothole"
road = "bump"
bump_height = -0.05
bump_length = 0.5
speed = 15
tire = "contact"
t_end = 2.0
[objectives]
minimize = ["comfort.body_acc_wk_rms", "pothole.body_acc_peak"]
[constraints]
all = ["comfort.susp_travel_rms <= 0.015"]
"""


def speed_six_variable(folder: Path, repeats: int) -> dict:
    study = folder / "six.toml"
    study.write_text(SIX)
    problem = cases.load(study)
    first, best, result = timed(lambda: optimize.run(problem, evaluations=20000, seed=0), repeats)
    return {"problem": "ms, mu, k1, k2, b1, b2; comfort (frequency, class C, 25 m/s) + pothole (bump -5 cm x 0.5 m, "
            "15 m/s, contact tire, RK4 1 ms over 2 s); 2 objectives, 1 constraint; NSGA-II pop 100",
            "study": SIX, "evaluations": result.evaluations, "first_s": first, "best_s": best, "target_s": 60.0,
            "load": load(), "front": result.table.num_rows}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (smoke test)")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    out: dict = {"cpus": os.cpu_count(), "load_start": load()}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        out["evaluate_vs_grid"] = check_evaluate(folder)
        print("evaluate == grid:", out["evaluate_vs_grid"])
        out["speed_2var_frequency"] = speed_two_variable(args.repeats)
        print("2-variable frequency:", out["speed_2var_frequency"])
        out["speed_6var_2case"] = speed_six_variable(folder, 1 if args.quick else args.repeats)
        print("6-variable 2-case:", {k: v for k, v in out["speed_6var_2case"].items() if k != "study"})
        out["single_objective"] = check_single_objective()
        print("single objective:", out["single_objective"])
        out["hypervolume"] = check_hypervolume(8800)  # + the check and the final re-evaluation: <= 9000
        print("hypervolume:", out["hypervolume"])
        out["saltelli_vs_anova"] = check_saltelli(folder, 512 if args.quick else 4096, 10 if args.quick else 40)
        print("saltelli vs anova:", {k: v for k, v in out["saltelli_vs_anova"].items() if k != "rows"})
    out["load_end"] = load()
    if args.json:
        args.json.write_text(json.dumps(out, indent=1, default=float) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
