"""The reference of every output column, generated from the registries (``model.PARAMETERS``,
``metrics.METRICS``, ``metrics.FREQUENCY_METRICS``), so that the documentation cannot drift
from the code: ``docs/columns.md`` is this module's output (``python -m qcar_fast.columns >
docs/columns.md``; ``tests/test_docs.py`` checks that they agree).  It computes and reads nothing.
"""

from __future__ import annotations

from qcar_fast.laws import OPTIONAL_LAWS
from qcar_fast.metrics import FREQUENCY_METRICS, METRICS, Metric
from qcar_fast.model import (
    DAMPER_AXES,
    LAW_AXES,
    OPTIONAL_LAW_AXES,
    PARAMETERS,
    ROAD_AXES,
    VEHICLE_AXES,
    damper_options,
)

INTRO = """# Output columns

Generated from the metric and parameter registries by `python -m qcar_fast.columns`; do not
edit by hand.

One row per combination; float64 throughout except `lifts_off` (bool). Units and descriptions
are in each Parquet field's metadata (`unit`, `description`), and, because pandas and polars drop
field metadata and DuckDB cannot see it, also in the file metadata: the key `qcar_fast` holds
JSON with every column's unit and description (`columns`), the solver, dt, t_end, road, laws,
axes and their order, package version and the command line (no timestamp: the same command
writes the same bytes). Unit `1` is dimensionless (shown `[-]` in tables, bare in CSV headers).

Time-domain samples are t_k = k*dt, k = 1..N, N = round(t_end/dt); t = 0 is excluded. An RMS
is over those N samples: in a grid file `body_acc_rms` is a transient RMS over the run, in a
frequency file the stationary RMS on the random road (the descriptions say which).
"""


def _table(rows: list[tuple[str, str, str]]) -> list[str]:
    out = ["| column | unit | meaning |", "|---|---|---|"]
    out += [f"| `{name}` | {unit} | {text.replace('|', chr(92) + '|')} |" for name, unit, text in rows]
    return out


def _metric_rows(names: list[str], registry: dict[str, Metric]) -> list[tuple[str, str, str]]:
    rows = []
    for name in names:
        m = registry[name]
        extra = (
            ""
            if not m.step_only
            else " (NaN otherwise)"
            if "step road only" in m.description
            else "; step road only (NaN otherwise)"
        )
        rows.append((name, "bool" if m.flag else m.unit, m.description + extra))
    return rows


def markdown() -> str:
    """The whole of ``docs/columns.md``."""
    lines = [INTRO, "## Parameters (the axes)", ""]
    lines += _table([(n, PARAMETERS[n].unit, PARAMETERS[n].description) for n in (*VEHICLE_AXES, *LAW_AXES)])
    lines += ["", "Each optional law adds its own axes (only when it is used):", ""]
    owner = {a: damper_options(a) for axes in DAMPER_AXES.values() for a in axes}
    owner |= {a: law.words for law in OPTIONAL_LAWS.values() for a in law.axes}
    lines += _table([(a, PARAMETERS[a].unit, f"{PARAMETERS[a].description} ({owner[a]})") for a in OPTIONAL_LAW_AXES])
    lines += ["", "Each road adds its own axes:", ""]
    road_axes = dict.fromkeys(a for axes in ROAD_AXES.values() for a in axes)
    roads = {a: ", ".join(r for r, axes in ROAD_AXES.items() if a in axes) for a in road_axes}
    lines += _table([(a, PARAMETERS[a].unit, f"{PARAMETERS[a].description} (road: {roads[a]})") for a in road_axes])
    groups: dict[str, list[str]] = {}
    for name, m in METRICS.items():
        groups.setdefault(m.group, []).append(name)
    for group, names in groups.items():
        title = "the default set (`--metrics basic`)" if group == "basic" else f"`--metrics {group}`"
        lines += ["", f"## Grid files: {title}", ""]
        lines += _table(_metric_rows(names, METRICS))
    lines += ["", "## Frequency files (`qcar-fast frequency`)", ""]
    lines += _table(_metric_rows(list(FREQUENCY_METRICS), FREQUENCY_METRICS))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover
    print(markdown(), end="")
