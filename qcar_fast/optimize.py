"""Constrained single- and multi-objective design optimisation on the engine, by pymoo.

``EngineProblem`` is a pymoo ``Problem`` whose ``_evaluate`` receives a whole population and
evaluates it with one vectorised engine call per load case (``cases.Problem.evaluate``),
objectives as ``out["F"]`` and constraint violations as ``out["G"]`` (feasible when <= 0,
``cases.Constraints``).  The variables are searched in the unit cube and mapped onto their
ranges (``design.Range.scale``: log-uniform ranges in log space).  ``ALGORITHMS`` maps a name
to its pymoo algorithm: DE or GA for one objective (then a local polish by scipy's SLSQP whose
finite-difference gradients are one engine call per iterate), NSGA-II for several.  No
optimiser is written here.

This module searches and returns tables; the CLI (``cli_design``) parses and prints.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa

from qcar_fast import cases
from qcar_fast.design import require
from qcar_fast.model import ParameterError

DEFAULT_EVALUATIONS = 20_000  # designs the search may evaluate (the polish's are counted on top, up to POLISH_SHARE)
POP_SIZE = 100  # population of the evolutionary algorithms
POLISH_SHARE = 0.05  # most evaluations the single-objective polish may add, as a share of the budget
POLISH_STEP = 1e-6  # finite-difference step of the polish, in unit-cube coordinates
HV_MARGIN = 0.1  # hypervolume reference point: the first feasible population's worst, plus this share of its span
PROGRESS_EVERY_S = 1.0  # progress lines at most this often (and at the end)

ProgressFn = Callable[[str], None]


def _de(pop: int, seed: int | None) -> Any:
    from pymoo.algorithms.soo.nonconvex.de import DE

    return DE(pop_size=pop, variant="DE/best/1/bin", CR=0.9, F=0.6)


def _ga(pop: int, seed: int | None) -> Any:
    from pymoo.algorithms.soo.nonconvex.ga import GA

    return GA(pop_size=pop, eliminate_duplicates=True)


def _nsga2(pop: int, seed: int | None) -> Any:
    from pymoo.algorithms.moo.nsga2 import NSGA2

    return NSGA2(pop_size=pop)


@dataclass(frozen=True)
class Algorithm:
    """A pymoo algorithm: its name, how it is made, and how many objectives it takes."""

    name: str
    make: Callable[[int, int | None], Any]
    multi: bool
    description: str


# Search algorithms: name -> Algorithm ("auto": de for one objective, nsga2 for several).
ALGORITHMS: dict[str, Algorithm] = {
    a.name: a
    for a in (
        Algorithm("de", _de, False, "pymoo DE/best/1/bin, then an SLSQP polish"),
        Algorithm("ga", _ga, False, "pymoo GA (SBX, polynomial mutation), then an SLSQP polish"),
        Algorithm("nsga2", _nsga2, True, "pymoo NSGA-II (rank and crowding)"),
    )
}


def choose(name: str, n_objectives: int) -> Algorithm:
    if name == "auto":
        return ALGORITHMS["nsga2" if n_objectives > 1 else "de"]
    if name not in ALGORITHMS:
        raise ParameterError(f"unknown algorithm {name!r}; algorithms: auto, {', '.join(ALGORITHMS)}")
    algo = ALGORITHMS[name]
    if algo.multi != (n_objectives > 1):
        want = "several objectives" if algo.multi else "one objective"
        raise ParameterError(f"--algorithm {name} is for {want}; {n_objectives} given")
    return algo


class Evaluator:
    """A problem's designs evaluated: unit-cube X -> every column, F and G; counts evaluations."""

    def __init__(self, problem: cases.Problem, constraints: cases.Constraints) -> None:
        self.problem = problem
        self.constraints = constraints
        self.evaluations = 0

    def design(self, x: np.ndarray) -> dict[str, np.ndarray]:
        x = np.clip(np.atleast_2d(x), 0.0, 1.0)
        return {v.name: v.scale(x[:, i]) for i, v in enumerate(self.problem.variables)}

    def __call__(self, x: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
        cols = self.problem.evaluate(self.design(x))
        self.evaluations += len(np.atleast_2d(x))
        g, feasible = self.constraints.evaluate(cols)
        return cols, self.problem.objective_matrix(cols), g, feasible


def engine_problem(evaluator: Evaluator) -> Any:
    """The pymoo Problem over the unit cube: one engine call per population and case."""
    from pymoo.core.problem import Problem

    problem = evaluator.problem

    class EngineProblem(Problem):
        def _evaluate(self, x: np.ndarray, out: dict, *args: Any, **kwargs: Any) -> None:
            _, f, g, _ = evaluator(x)
            out["F"] = f
            if g.shape[1]:
                out["G"] = g

    return EngineProblem(
        n_var=len(problem.variables),
        n_obj=len(problem.parsed),
        n_ieq_constr=len(evaluator.constraints),
        xl=0.0,
        xu=1.0,
    )


class Progress:
    """pymoo callback: a line per PROGRESS_EVERY_S with generation, evaluations, best objective
    (one) or hypervolume (several), and the ETA."""

    def __init__(self, evaluator: Evaluator, budget: int, emit: ProgressFn | None, multi: bool) -> None:
        self.evaluator = evaluator
        self.budget = budget
        self.emit = emit
        self.multi = multi
        self.t0 = time.perf_counter()
        self.last = -math.inf
        self.ref: np.ndarray | None = None
        self.history: list[dict[str, float]] = []

    def __call__(self, algorithm: Any) -> None:
        now = time.perf_counter()
        evals = self.evaluator.evaluations
        opt = algorithm.opt
        feasible = opt[np.asarray(opt.get("FEAS"), dtype=bool).ravel()] if opt is not None and len(opt) else []
        if self.multi:
            value, label = self._hv(feasible), "hypervolume"
        else:
            value = float(feasible[0].F[0] * self.evaluator.problem.parsed[0].sign) if len(feasible) else math.nan
            label = "best " + self.evaluator.problem.parsed[0].column
        self.history.append({"generation": algorithm.n_gen, "evaluations": evals, label: value})
        done = evals >= self.budget
        if self.emit is None or (now - self.last < PROGRESS_EVERY_S and not done):
            return
        self.last = now
        elapsed = now - self.t0
        eta = elapsed / evals * max(self.budget - evals, 0) if evals else math.nan
        shown = "none feasible yet" if math.isnan(value) else f"{value:.6g}"
        self.emit(f"generation {algorithm.n_gen}: {evals:,}/{self.budget:,} evaluations, {label} {shown}, "
                  f"{elapsed:.1f} s, ETA {eta:.1f} s")  # fmt: skip

    def _hv(self, feasible: Any) -> float:
        from pymoo.indicators.hv import HV

        if not len(feasible):
            return math.nan
        f = np.asarray(feasible.get("F"), dtype=np.float64)
        f = f[np.all(np.isfinite(f), axis=1)]
        if not len(f):
            return math.nan
        if self.ref is None:
            lo, hi = f.min(axis=0), f.max(axis=0)
            self.ref = hi + HV_MARGIN * np.where(hi > lo, hi - lo, np.abs(hi) + 1e-12)
        return float(HV(ref_point=self.ref)(f))


@dataclass
class Result:
    """What ``run`` found: the designs' table, and the numbers the metadata records."""

    table: pa.Table
    evaluations: int
    wall_s: float
    algorithm: str
    history: list[dict[str, float]]
    polish: dict[str, Any] | None


def _polish(evaluator: Evaluator, x0: np.ndarray, budget: int) -> tuple[np.ndarray, dict[str, Any]]:
    """SLSQP from ``x0`` in the unit cube; value and gradient of the objective and the
    constraints from one engine call of the iterate and its D forward steps."""
    from scipy.optimize import minimize

    d = len(x0)
    cache: dict[bytes, tuple[float, np.ndarray, np.ndarray, np.ndarray]] = {}
    start = evaluator.evaluations

    def at(x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        key = np.asarray(x, dtype=np.float64).tobytes()
        if key not in cache:
            if evaluator.evaluations - start + d + 1 > budget:
                raise StopIteration
            h = np.where(x + POLISH_STEP <= 1.0, POLISH_STEP, -POLISH_STEP)
            xs = np.vstack([x, x + np.diag(h)])
            _, f, g, _ = evaluator(xs)
            f0 = f[:, 0]
            grad = (f0[1:] - f0[0]) / h
            jac = ((g[1:] - g[0]) / h[:, None]).T if g.shape[1] else np.zeros((0, d))
            cache[key] = (float(f0[0]), grad, -g[0], -jac)
        return cache[key]

    cons = []
    if len(evaluator.constraints):
        cons = [{"type": "ineq", "fun": lambda x: at(x)[2], "jac": lambda x: at(x)[3]}]
    info: dict[str, Any] = {"method": "scipy.optimize.minimize SLSQP, forward differences", "step": POLISH_STEP}
    try:
        res = minimize(lambda x: at(x)[0], x0, jac=lambda x: at(x)[1], bounds=[(0.0, 1.0)] * d, constraints=cons,
                       method="SLSQP", options={"maxiter": 100, "ftol": 1e-12})  # fmt: skip
        x, info["message"] = np.clip(res.x, 0.0, 1.0), str(res.message)
    except (StopIteration, ValueError, FloatingPointError) as err:
        x, info["message"] = x0, f"stopped: {type(err).__name__}"
    info["evaluations"] = evaluator.evaluations - start
    return x, info


def run(
    problem: cases.Problem,
    *,
    evaluations: int = DEFAULT_EVALUATIONS,
    seed: int | None = 0,
    algorithm: str = "auto",
    pop_size: int = POP_SIZE,
    polish: bool = True,
    progress: ProgressFn | None = None,
    command: str | None = None,
) -> Result:
    """Minimise the problem's objectives subject to its constraints.

    Parameters
    ----------
    evaluations : int
        Designs the evolutionary search evaluates (its termination); one objective adds a polish
        of at most ``POLISH_SHARE`` of this.
    seed : int or None
        pymoo's seed (the same seed, the same designs).
    progress : callable, optional
        Receives the progress lines.

    Returns
    -------
    Result
        The best design (one objective) or the non-dominated designs of the final population
        (several): variables, every case's metrics, ``feasible``; metadata recording the problem,
        the algorithm and its settings, the seed and the evaluation count.
    """
    minimize = require("pymoo.optimize").minimize
    if not problem.parsed:
        raise ParameterError("give at least one --objective (a metric to minimise, max:METRIC to maximise)")
    if evaluations < 2 * pop_size:
        raise ParameterError(f"--evaluations {evaluations}: at least two populations of {pop_size}")
    algo = choose(algorithm, len(problem.parsed))
    t0 = time.perf_counter()
    problem.check()  # the whole box, before the first generation
    with cases.Constraints(problem.constraints, problem.columns) as constraints:
        evaluator = Evaluator(problem, constraints)
        evaluator(np.full((1, len(problem.variables)), 0.5))  # checks every case (and compiles) before the search
        callback = Progress(evaluator, evaluations, progress, algo.multi)
        res = minimize(engine_problem(evaluator), algo.make(pop_size, seed), ("n_eval", evaluations), seed=seed,
                       callback=callback, verbose=False)  # fmt: skip
        search_evaluations = evaluator.evaluations - 1
        opt = res.opt if res.opt is not None else res.pop
        x = np.atleast_2d(opt.get("X"))
        polish_info = None
        if not algo.multi and polish:
            x_best = x[0]
            xp, polish_info = _polish(evaluator, x_best, max(int(POLISH_SHARE * evaluations), 3 * (len(x_best) + 1)))
            _, f_both, _, feas_both = evaluator(np.vstack([x_best, xp]))
            better = feas_both[1] and (not feas_both[0] or f_both[1, 0] <= f_both[0, 0])
            polish_info["improved"] = bool(better and f_both[1, 0] < f_both[0, 0])
            x = np.atleast_2d(xp if better else x_best)
        cols, f, _, feasible = evaluator(x)
        order = np.lexsort(f.T[::-1])  # by the first objective, ties by the next
        cols = {k: np.asarray(v)[order] for k, v in cols.items()}
        feasible = feasible[order]
        run_info = cases.run_description(problem, cols, "optimize", command)
        run_info["optimize"] = {
            "algorithm": algo.name,
            "algorithm_description": algo.description,
            "pop_size": pop_size,
            "evaluations_budget": evaluations,
            "evaluations_search": search_evaluations,
            "evaluations_total": evaluator.evaluations,  # the check, the search, the polish, the final rows
            "seed": seed,
            "generations": int(res.algorithm.n_gen),
            "polish": polish_info,
            "designs": "the best design" if not algo.multi else "the non-dominated designs of the final population",
            "any_feasible": bool(feasible.any()),
        }
        table = cases.table(problem, cols, feasible, run_info)
    return Result(table, evaluator.evaluations, time.perf_counter() - t0, algo.name, callback.history, polish_info)
