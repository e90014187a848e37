"""Questions asked of a grid file: queries, sensitivity indices, Pareto fronts.

Reads result files through ``store``, computes, returns pyarrow tables and plain dicts; it
never integrates (``grid``) and never draws (``plots``).  Memory stays bounded whatever the
file's size.  Four modules, by concern, each name of theirs re-exported here
(``analysis.query``, ``analysis.sensitivity``, ...):

- ``layout``: where a grid file's rows sit (axes, levels, its metrics, units), its metrics as
  grid-shaped arrays (``load_grid``) and one x-y slice (``load_slice``);
- ``queries``: the safe DuckDB query engine (a checked ``--where``, ``query``, ``best``);
- ``anova``: the exact ANOVA of a full-factorial grid, streamed (``stream_sums``,
  ``sensitivity``, main effects);
- ``pareto``: the comfort vs road-holding conflict (Pareto fronts, carpets, point density).

Private names stay in their module (``analysis.queries._engine``).
"""

from __future__ import annotations

from qcar_fast.analysis.anova import (
    ACCUMULATOR_BYTES,
    EFFECT_METRICS,
    FREQUENCY_EFFECT_METRICS,
    LEVEL_RUN,
    GridSums,
    MainEffects,
    MetricSums,
    centre_elasticities,
    default_effect_metrics,
    load_effects,
    main_effect_curves,
    main_effects,
    pass_groups,
    sensitivity,
    sensitivity_table,
    stream_sums,
    variance_indices,
)
from qcar_fast.analysis.layout import (
    SENSITIVITY_METRICS,
    SLICE_EXTRA,
    STREAM_BATCH_ROWS,
    GridArrays,
    GridLayout,
    SlicedMetric,
    file_metrics,
    grid_layout,
    load_grid,
    load_slice,
    log_spaced,
    middle_level,
    nearest_levels,
    require_metric,
    swept_levels,
    unit,
)
from qcar_fast.analysis.pareto import (
    DENSITY_GRIDSIZE,
    FRONT_BYTES_PER_BATCH_ROW,
    MAX_OPERATING_FRONTS,
    OPERATING,
    PARETO_X,
    Carpet,
    ConflictFront,
    ConflictPoints,
    DensityBins,
    at_operating_level,
    carpet_held,
    carpet_slice,
    conflict_points,
    conflict_table,
    finite_ranges,
    front_and_slice_table,
    operating_fronts,
    operating_swept,
    pareto_front,
    pareto_mask,
    slice_points,
    stream_front,
)
from qcar_fast.analysis.queries import (
    MAX_LIMIT,
    QUERY_BATCH_ROWS,
    QUERY_MEMORY_LIMIT,
    QUERY_THREADS,
    QUERY_TIME_LIMIT_S,
    SPILL_PREFIX,
    WHERE_FUNCTIONS,
    WHERE_MAX_CHARS,
    QueryResult,
    constraint_sql,
    query,
    query_batches,
    where_sql,
)

__all__ = [
    # layout
    "SENSITIVITY_METRICS", "SLICE_EXTRA", "STREAM_BATCH_ROWS", "GridArrays", "GridLayout", "SlicedMetric",
    "file_metrics", "grid_layout", "load_grid", "load_slice", "log_spaced", "middle_level", "nearest_levels",
    "require_metric", "swept_levels", "unit",
    # queries
    "MAX_LIMIT", "QUERY_BATCH_ROWS", "QUERY_MEMORY_LIMIT", "QUERY_THREADS", "QUERY_TIME_LIMIT_S", "SPILL_PREFIX",
    "WHERE_FUNCTIONS", "WHERE_MAX_CHARS", "QueryResult", "constraint_sql", "query", "query_batches", "where_sql",
    # anova
    "ACCUMULATOR_BYTES", "EFFECT_METRICS", "FREQUENCY_EFFECT_METRICS", "LEVEL_RUN", "GridSums", "MainEffects",
    "MetricSums", "centre_elasticities", "default_effect_metrics", "load_effects", "main_effect_curves",
    "main_effects", "pass_groups", "sensitivity", "sensitivity_table", "stream_sums", "variance_indices",
    # pareto
    "DENSITY_GRIDSIZE", "FRONT_BYTES_PER_BATCH_ROW", "MAX_OPERATING_FRONTS", "OPERATING", "PARETO_X", "Carpet",
    "ConflictFront", "ConflictPoints", "DensityBins", "at_operating_level", "carpet_held", "carpet_slice",
    "conflict_points", "conflict_table", "finite_ranges", "front_and_slice_table", "operating_fronts",
    "operating_swept", "pareto_front", "pareto_mask", "slice_points", "stream_front",
]  # fmt: skip
