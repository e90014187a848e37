"""What every figure shares: axis words (``PRETTY``, ``label``), numbers and units in titles,
the held levels of a slice, the lift-off colour, and ``save``."""

from __future__ import annotations

import textwrap
from collections.abc import Mapping
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from qcar_fast import store
from qcar_fast.analysis import OPERATING, middle_level, unit
from qcar_fast.metrics import FREQUENCY_METRICS, METRICS
from qcar_fast.model import PARAMETERS
from qcar_fast.road import iso8608_class

FIG_DPI = 150  # PNG resolution
LINESTYLES = ("-", "--", ":", "-.")  # so overlaid curves differ without colour too

# Axis words of every parameter and metric column, from their registries (``label``).
PRETTY = {
    name: spec.label
    for registry in (PARAMETERS, FREQUENCY_METRICS, METRICS)
    for name, spec in registry.items()
    if spec.label
}


def label(column: str) -> str:
    """Axis label with unit, e.g. 'suspension stiffness k1 [N/m]'; '[-]' for a dimensionless column
    (``store.unit_label``)."""
    return f"{PRETTY.get(column, column)} [{store.unit_label(unit(column))}]"


def number(value: float, digits: int = 6) -> str:
    """A number as engineers write it: never in exponent notation.

    Whole numbers print whole (16000, 170000); others with ``digits`` significant digits, trailing
    zeros dropped (40.0505, 0.1, 0.000015): the digits of ``:g`` without its ``e+04``.
    """
    value = float(value)
    if not np.isfinite(value):
        return "n/a"
    if value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return np.format_float_positional(value, precision=digits, unique=False, fractional=False, trim="-")


def _unit_suffix(column: str) -> str:
    """' kg' after a value of ``column``; nothing after a dimensionless one."""
    return f" {unit(column)}" if unit(column) != "1" else ""


def fixed_text(fixed: Mapping[str, float], digits: int = 6) -> str:
    """'mu = 40 kg, k2 = 170000 N/m, rebound_ratio = 1': names, values (``number`` with
    ``digits`` significant digits) and units, no unit after a dimensionless value."""
    return ", ".join(f"{k} = {number(v, digits)}" + (f" {unit(k)}" if unit(k) != "1" else "") for k, v in fixed.items())


HELD_DIGITS = 4  # significant digits of a held level in a title (39.95 kg, not 39.9495 kg)


def conditions_text(fixed: Mapping[str, float]) -> str:
    """What a figure's reader needs of the fixed parameters: the operating conditions (the road,
    'ISO 8608 class C road, speed = 20 m/s', 'step_height = 0.1 m') and the vehicle and law
    parameters that differ from the paper's (``model.PARAMETERS`` defaults: ms = 255 kg, k2 =
    170000 N/m, b2 = 0, symmetric damper, no bump stop are not listed)."""
    parts = []
    for p, v in fixed.items():
        if p == "gd0" and iso8608_class(v):
            parts.insert(0, f"ISO 8608 class {iso8608_class(v)} road")
        elif p in OPERATING:
            parts.append(fixed_text({p: v}, HELD_DIGITS))
    design = [p for p, v in fixed.items() if p not in OPERATING and PARAMETERS[p].default != (float(v),)]
    return ", ".join(parts + [fixed_text({p: fixed[p]}, HELD_DIGITS) for p in design])


def held_text(held: Mapping[str, float], levels: Mapping[str, np.ndarray] | None = None) -> str:
    """The held levels as every figure's title says them: 'mu = 39.95 kg (lower middle of 100
    levels)', four significant digits, the words when a value is the default level
    (``analysis.middle_level``) of its ``levels``."""
    levels = levels or {}
    return ", ".join(_held_words(p, v, levels.get(p)) for p, v in held.items())


def save(fig: Figure, path: str | Path, force: bool = False) -> Path:
    """Write ``fig`` (PNG by default; SVG or PDF by extension) and close it; an existing file
    is replaced only with ``force``."""
    path = Path(path)
    store.check_suffix(path, store.FIGURE_SUFFIXES, "figures")
    store.check_writable(path, force)
    try:
        with store.atomic_path(path, force) as tmp:
            fig.savefig(tmp, dpi=FIG_DPI, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path


LIFT_METRIC = "tire_load_ratio_peak"  # the lift-off boundary is its level 1 (dynamic unloading = static load)
LIFT_COLOUR = "tab:red"  # lift-off, and only lift-off, is drawn in red
SUBTITLE_WIDTH = 100  # characters per line of a surface's subtitle before it wraps


def _wrap(text: str, width: int) -> str:
    """``textwrap.fill`` that breaks lines only after the commas of 'name = value unit, ...'."""
    groups = [g.replace(" ", "\u00a0") for g in text.split(", ")]
    return textwrap.fill(", ".join(groups), width).replace("\u00a0", " ")


def centre_levels(levels: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Per parameter, its middle grid level (``analysis.middle_level``): of n sorted levels the
    ((n - 1) // 2)-th, i.e. the centre for odd n and the lower of the two middle levels for even n
    (100 levels over 35..45 kg: 39.9495 kg; there is no level at 40).  Always a real level."""
    return {p: middle_level(v) for p, v in levels.items()}


def _held_words(p: str, value: float, levels: np.ndarray | None, requested: float | None = None) -> str:
    """'mu = 40 kg (middle of 3 levels)' when ``value`` is the middle level of ``levels``; 'mu =
    39.74 kg (nearest level to 40 kg)' when it was snapped from ``requested``."""
    text = fixed_text({p: value}, HELD_DIGITS)
    if requested is not None and requested != value:
        text += f" (nearest level to {number(requested, HELD_DIGITS)}{_unit_suffix(p)})"
    elif levels is not None and len(levels) > 1 and value == centre_levels({p: levels})[p]:
        n = len(levels)
        text += f" (middle of {n} levels)" if n % 2 else f" (lower middle of {n} levels)"
    return text
