"""Full time histories for a few combinations (the grid engine keeps only metrics).

Drives ``kernels.cpu.trajectory_kernel`` (the sweep's arithmetic, one combination at a time,
every road and force law) and turns its states into the quantities an engineer plots: body
acceleration, tire deflection and force, suspension travel, body and wheel displacement, the
road, and whether the wheel is off the ground.  Memory grows with combinations x steps, so both
are capped before any work.  The files it writes carry the metadata of grid files (units and
descriptions per field and in the file-level ``qcar_fast`` JSON, with ``kind = "histories"``),
so ``query`` and ``describe`` read them; CSV headers carry units, ``x1 [m]``.  It is not for
metrics over many combinations (``sweep``) and never draws (``plots``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from qcar_fast import engine, store, sweep, tables
from qcar_fast.engine import KERNEL_AXES, SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.kernels import cpu
from qcar_fast.model import LAW_OFF, PARAMETERS, ROAD_AXES, G, ParameterError

MAX_RUNS = 64  # combinations simulate keeps in memory at once
# Samples (combinations x (steps + 1)) simulate holds at once: about 250 bytes each with the
# output table (measured), so the budget keeps a run near 0.5 GB, e.g. 64 runs of 31 s at
# dt = 1 ms, or one run of 2000 s.
MAX_SAMPLES = 2_000_000
HISTORY_SUFFIXES = (".parquet", ".csv")  # formats of write_histories, chosen by extension
HISTORY_KIND = "histories"  # the run description's "kind" (grid files have none)
HISTORY_UNITS = {
    "t": "s",
    "x1": "m",
    "x2": "m",
    "w": "m",
    "v1": "m/s",
    "v2": "m/s",
    "body_acc": "m/s^2",
    "tire_defl": "m",
    "susp_travel": "m",
    "tire_force": "N",
    "damper_force": "N",
    "airborne": "1",
}
HISTORY_DESCRIPTIONS = {  # the other columns' descriptions; parameters have theirs in model.PARAMETERS
    "run": "index of the combination (grid order), 0-based",
    "t": "sample time t_k = k*dt, k = 0..n_steps (t = 0+ just after a step)",
    "x1": "body (sprung mass) displacement, upward",
    "x2": "wheel (unsprung mass) displacement, upward",
    "w": "road elevation under the tire",
    "v1": "body velocity x1'",
    "v2": "wheel velocity x2'",
    "body_acc": "body acceleration x1''",
    "tire_defl": "tire deflection x2 - w (negative: tire compressed)",
    "susp_travel": "suspension travel x1 - x2 (negative: compression)",
    "tire_force": "tire force F on the wheel from the road, with the model's tire law (static Fs = (ms + mu)*g)",
    "damper_force": "damper force D (positive in rebound, s' > 0), with the run's damper law",
    "airborne": "tire force F <= 0: the contact tire is off the ground (the linear tire would be pulling)",
}


def simulate(spec: GridSpec, solver: SolverConfig) -> tuple[np.ndarray, list[dict[str, np.ndarray]]]:
    """Time histories of every combination of a (small) grid.

    Returns
    -------
    t : ndarray, shape (n_steps + 1,)
        Sample times [s]; t[0] = 0+ (just after a step).
    runs : list of dict
        Per combination, in grid order: its parameters and arrays of shape (n_steps + 1,) with
        the units of ``HISTORY_UNITS``; ``airborne`` is True where the tire force F <= 0 (the
        contact tire is off the ground, the linear tire would be pulling).
    """
    if spec.size > MAX_RUNS:
        raise ParameterError(f"{spec.size} combinations: simulate keeps full histories, at most {MAX_RUNS}")
    n_steps = sweep.check(spec, solver)
    samples = spec.size * (n_steps + 1)
    if samples > MAX_SAMPLES:
        raise ParameterError(
            f"{spec.size} runs x {n_steps + 1:,} samples = {samples:,} samples: simulate holds full "
            f"histories in memory, at most {MAX_SAMPLES:,}; shorten --t-end, enlarge --dt or run fewer "
            "combinations (grid computes metrics of any number)"
        )
    physics = spec.physics
    # RK4, switch-located where the laws switch (as grid's auto): order 4 across every switch
    trajectory = cpu.trajectory_kernel(physics.kernel_flags(located=not physics.linear))
    cv = physics.curve_table()
    cols = spec.columns(0, spec.size)
    t = np.arange(n_steps + 1) * solver.dt
    runs = []
    for i in range(spec.size):
        p = {name: float(cols[name][i]) for name in spec.names}
        if physics.step:
            shift = p["step_height"]
            w = np.full_like(t, shift)
            rw = rv = np.zeros(1)
        else:
            shift = 0.0
            r = physics.make_road({name: p[name] for name in ROAD_AXES[physics.road]})
            rw, rv = r.located_tables(solver.dt, n_steps) if not physics.linear else r.stage_table(solver.dt, n_steps)
            w = rw[: 2 * n_steps + 1 : 2].copy()
        lane = np.array([shift if name == "step_height" else p.get(name, LAW_OFF.get(name)) for name in KERNEL_AXES])
        states = np.empty((n_steps + 1, len(cpu.TRAJECTORY_COLUMNS)))
        trajectory(lane, rw, rv, cv, solver.dt, n_steps, G, states)
        z1, v1, z2, v2, acc, unload, defl, _, dmp, _ = states.T
        fs = (p["ms"] + p["mu"]) * G
        force = fs - unload * p["mu"]  # F = Fs - (Fs - F)
        runs.append(
            {
                **p,
                "x1": z1 + shift,
                "x2": z2 + shift,
                "w": w,
                "v1": v1,
                "v2": v2,
                "body_acc": acc,
                "tire_defl": defl,
                "susp_travel": z1 - z2,
                "tire_force": force,
                "damper_force": dmp * p["ms"],
                "airborne": unload >= fs / p["mu"],
            }
        )
    return t, runs


def history_columns(names: Sequence[str]) -> dict[str, dict[str, str]]:
    """Unit and description of every column of a histories table with parameter columns
    ``names``, for the field metadata, the file-level JSON and the CSV header."""
    out = {"run": {"unit": "1", "description": HISTORY_DESCRIPTIONS["run"]}}
    out |= {n: {"unit": PARAMETERS[n].unit, "description": PARAMETERS[n].description} for n in names}
    out |= {n: {"unit": u, "description": HISTORY_DESCRIPTIONS[n]} for n, u in HISTORY_UNITS.items()}
    return out


def run_description(spec: GridSpec, solver: SolverConfig, command: str | None = None) -> dict[str, Any]:
    """What a histories file records about the run that made it: a grid file's description
    (``sweep.run_description``: spec, solver, road, laws, version, command line) with
    ``kind = "histories"``, the columns of a histories table and no metrics."""
    run = sweep.run_description(spec, solver, command)
    if not spec.physics.linear:  # ``simulate`` locates the switches of switching laws
        located = engine.METHODS["rk4-located"]
        run["solver"] |= {"method": located.name, "method_description": located.description}
    run["kind"] = HISTORY_KIND
    run["columns"] = history_columns(spec.columns_order)
    run["metrics"] = []
    run["solver"]["samples"] = "t_k = k*dt, k = 0..n_steps (t = 0 included)"
    run["grid_order"] = "one run per combination, row-major over " + ", ".join(spec.names) + " (last fastest)"
    return run


def histories_table(
    t: np.ndarray,
    runs: Sequence[Mapping[str, np.ndarray]],
    spec: GridSpec,
    solver: SolverConfig,
    command: str | None = None,
) -> pa.Table:
    """Long table: one row per (combination, sample), the parameters of ``spec`` repeated.

    Each field carries its ``unit`` and ``description``; the schema carries the run
    description (``run_description``) under the file-level key ``qcar_fast``, as grid files do.
    """
    names = spec.columns_order
    n = len(t)
    data: dict[str, np.ndarray] = {"run": np.repeat(np.arange(len(runs)), n)}
    for name in names:
        data[name] = np.repeat([r[name] for r in runs], n)
    data["t"] = np.tile(t, len(runs))
    for key in HISTORY_UNITS:
        if key != "t":
            data[key] = np.concatenate([r[key] for r in runs])
    columns = history_columns(names)
    kinds = {"run": pa.int64(), "airborne": pa.bool_()}
    fields = [pa.field(k, kinds.get(k, pa.float64()), nullable=False, metadata=columns[k]) for k in data]
    meta = {store.METADATA_KEY: json.dumps(run_description(spec, solver, command), sort_keys=True)}
    return pa.Table.from_pydict(data, schema=pa.schema(fields, metadata=meta))


def write_histories(table: pa.Table, path: Path, force: bool) -> None:
    """Write to .parquet (with the table's metadata) or .csv (units in the header,
    ``tire_force [N]``; booleans ``true``/``false``) by extension, refusing to overwrite without
    ``force``."""
    store.check_suffix(path, HISTORY_SUFFIXES, "histories")
    store.check_writable(path, force)
    tables.write_table(table, path, force)
