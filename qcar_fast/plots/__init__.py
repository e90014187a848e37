"""Figures from tables: sensitivity surfaces, main-effect curves, the comfort/road-holding
conflict diagram, time histories and frequency responses.

Plots only: every function takes numbers already computed (``analysis``, ``simulate``) and
returns a matplotlib Figure, drawn with the Agg backend; nothing here integrates.  Axes carry
units; colour maps are perceptually uniform and monotonic in lightness (viridis, cividis) so
they survive greyscale printing.  One module per figure family (``common`` holds what they
share); every public name is re-exported here, so callers write ``plots.surface``.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # before any module here imports pyplot

from qcar_fast.plots.common import (  # noqa: E402
    FIG_DPI,
    HELD_DIGITS,
    LIFT_COLOUR,
    LIFT_METRIC,
    LINESTYLES,
    PRETTY,
    SUBTITLE_WIDTH,
    centre_levels,
    conditions_text,
    fixed_text,
    held_text,
    label,
    number,
    save,
)
from qcar_fast.plots.conflict import (  # noqa: E402
    CARPET_COLOURS,
    CARPET_MAX_LINES,
    CARPET_STYLES,
    DENSITY_CMAP,
    FRONT_COLOUR,
    FRONT_COLOURS,
    FRONT_MARKERS,
    HEXBIN_GRIDSIZE,
    LABEL_BOX,
    LABEL_MAX_POINTS,
    LABEL_NUDGE,
    LIFT_OFF_COLOUR,
    LIFT_OFF_WORDS,
    LINE_SAMPLE_PX,
    SCATTER_MAX_POINTS,
    carpet,
    pareto,
    point_labels,
)
from qcar_fast.plots.frequency import (  # noqa: E402
    TRANSMISSIBILITY_PANELS,
    transmissibility,
)
from qcar_fast.plots.sensitivity import (  # noqa: E402
    CONTOUR_LABEL_MIN_LENGTH,
    CONTOUR_LABEL_SIZE,
    EFFECT_MARKER_LEVELS,
    SURFACE_CMAP,
    SURFACE_FINE,
    effects,
    subcells,
    surface,
)
from qcar_fast.plots.time_histories import (  # noqa: E402
    AIRBORNE_LABEL,
    HISTORY_CMAP,
    HISTORY_CMAP_TOP,
    HISTORY_COLOURBAR_RUNS,
    HISTORY_CYCLE,
    HISTORY_LABEL_SIZE,
    HISTORY_LINE_WIDTH,
    HISTORY_PANELS,
    HISTORY_ZOOM,
    HISTORY_ZOOM_MAX,
    HISTORY_ZOOM_ROUND,
    LIFT_ALPHA,
    LIFT_LABELS,
    ROAD_PANELS,
    histories,
)

__all__ = [
    "AIRBORNE_LABEL",
    "CARPET_COLOURS",
    "CARPET_MAX_LINES",
    "CARPET_STYLES",
    "CONTOUR_LABEL_MIN_LENGTH",
    "CONTOUR_LABEL_SIZE",
    "DENSITY_CMAP",
    "EFFECT_MARKER_LEVELS",
    "FIG_DPI",
    "FRONT_COLOUR",
    "FRONT_COLOURS",
    "FRONT_MARKERS",
    "HELD_DIGITS",
    "HEXBIN_GRIDSIZE",
    "HISTORY_CMAP",
    "HISTORY_CMAP_TOP",
    "HISTORY_COLOURBAR_RUNS",
    "HISTORY_CYCLE",
    "HISTORY_LABEL_SIZE",
    "HISTORY_LINE_WIDTH",
    "HISTORY_PANELS",
    "HISTORY_ZOOM",
    "HISTORY_ZOOM_MAX",
    "HISTORY_ZOOM_ROUND",
    "LABEL_BOX",
    "LABEL_MAX_POINTS",
    "LABEL_NUDGE",
    "LIFT_ALPHA",
    "LIFT_COLOUR",
    "LIFT_LABELS",
    "LIFT_METRIC",
    "LIFT_OFF_COLOUR",
    "LIFT_OFF_WORDS",
    "LINESTYLES",
    "LINE_SAMPLE_PX",
    "PRETTY",
    "ROAD_PANELS",
    "SCATTER_MAX_POINTS",
    "SUBTITLE_WIDTH",
    "SURFACE_CMAP",
    "SURFACE_FINE",
    "TRANSMISSIBILITY_PANELS",
    "carpet",
    "centre_levels",
    "conditions_text",
    "effects",
    "fixed_text",
    "held_text",
    "histories",
    "label",
    "number",
    "pareto",
    "point_labels",
    "save",
    "subcells",
    "surface",
    "transmissibility",
]
