"""Full-factorial parameter grids: the axes of a sweep and the combinations they span.

This module reads axis strings (``16000:24000``) into values and enumerates combinations in a
fixed order; it integrates nothing (``engine.py``), streams nothing (``sweep.py``) and knows no
CLI.  A grid's axes are those of its road kind, then the vehicle's, then the force laws'
(``model.axis_names``): the road's vary slowest, so that consecutive rows share one road.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from itertools import product

import numpy as np

from qcar_fast import road
from qcar_fast.engine import Physics
from qcar_fast.model import (
    PARAMETERS,
    ROAD_AXES,
    UNFITTED_B1_DAMPER,
    ParameterError,
    axis_names,
    check_law_values,
    default_values,
    law_refusal,
    optional_laws_of,
    validate_values,
)

MAX_ROWS = 10**10  # refuse grids beyond this many combinations outright
MAX_AXIS_POINTS = 10**6  # points one axis may have (checked before its values are made)
# A number as users type it: digits, optional point and exponent; no digit-group underscores
# (Python's float() accepts "1_6000", which is almost always a typo for 16000 or 1.6000).
# A plain decimal number: ASCII digits only (no fullwidth or other Unicode digits, no 1_000 groups)
NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf|infinity)", re.IGNORECASE | re.ASCII)


@dataclass(frozen=True)
class Axis:
    """The values one parameter takes in a grid, in SI units (see ``model.PARAMETERS``)."""

    name: str
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        validate_values(self.name, np.asarray(self.values, dtype=np.float64))
        if len(set(self.values)) != len(self.values):
            raise ParameterError(f"{self.name}: repeated values in {list(self.values)}")

    @property
    def swept(self) -> bool:
        return len(self.values) > 1

    @classmethod
    def parse(cls, name: str, text: str, n: int) -> Axis:
        """Parse ``255`` (one value), ``16000:24000`` (``n`` points, ends included),
        ``16000:24000:5`` (5 points), ``1e4:1e6:5:log`` (5 points evenly spaced in log, ends
        > 0) or ``16000,20000,24000`` (a list)."""
        text = text.strip()
        unit = PARAMETERS[name].unit if name in PARAMETERS else ""
        parts = [p.strip() for p in (text.split(":") if ":" in text else text.split(","))]
        log = len(parts) in (3, 4) and ":" in text and parts[-1].lower() == "log"
        if log:
            parts = parts[:-1]
        numbers = [float(p) for p in parts] if all(NUMBER.fullmatch(p) for p in parts) else []
        is_range = ":" in text
        bad_count = len(numbers) == 3 and not (math.isfinite(numbers[2]) and numbers[2] == int(numbers[2]))
        if not text.isascii():  # fullwidth or other Unicode digits: float() would read them, we do not
            raise ParameterError(f"{name}: cannot read {text!r} [{unit}]: write numbers with ASCII digits 0-9")
        if not numbers or (is_range and (len(numbers) not in (2, 3) or bad_count)):
            raise ParameterError(
                f"{name}: cannot read {text!r} [{unit}]; give a value (255), a range "
                "(16000:24000, 16000:24000:5 for 5 points, 1e4:1e6:5:log for 5 log-spaced points) "
                "or a list (16000,20000,24000)"
            )
        if not is_range:
            return cls(name, tuple(numbers))
        count = n if len(numbers) == 2 else int(numbers[2])
        if count < 2:
            raise ParameterError(f"{name}: a range needs at least 2 points, got {count}")
        if count > MAX_AXIS_POINTS:
            raise ParameterError(f"{name}: {count:,} points on one axis; at most {MAX_AXIS_POINTS:,}")
        if numbers[0] == numbers[1]:
            raise ParameterError(f"{name}: range {text!r} has equal ends")
        if log:
            if min(numbers[0], numbers[1]) <= 0 or not all(map(math.isfinite, numbers[:2])):
                raise ParameterError(f"{name}: a log range needs finite ends > 0, got {text!r}")
            values = np.geomspace(numbers[0], numbers[1], count)
            values[0], values[-1] = numbers[0], numbers[1]  # the ends exactly as given
        else:
            values = np.linspace(numbers[0], numbers[1], count)
        return cls(name, tuple(float(v) for v in values))


@dataclass(frozen=True)
class GridSpec:
    """A full-factorial grid over the axes ``model.axis_names(physics.road)``, in that order;
    row-major, so the last axis varies fastest."""

    axes: tuple[Axis, ...]
    physics: Physics = field(default_factory=Physics)

    def __post_init__(self) -> None:
        names = tuple(a.name for a in self.axes)
        optional = optional_laws_of(names, every=True)
        if optional != self.physics.optional_laws:
            object.__setattr__(self, "physics", replace(self.physics, optional_laws=optional))
        want = axis_names(self.physics.road, self.physics.law_axes)
        if names != want:
            raise ParameterError(f"a {self.physics.road} grid needs the axes {want} in order, got {names}")
        if self.size > MAX_ROWS:
            raise ParameterError(f"{self.size:.3g} combinations is more than the {MAX_ROWS:.0e} qcar-fast accepts")
        stop_k = self.axis("stop_k").values
        if max(self.axis("stop_gap").values) > 0 and max(stop_k) == 0:
            raise ParameterError("stop_gap is set but stop_k = 0 N/m: give the bump stop's stiffness with --stop-k")
        lo, hi = self.bounds()
        check_law_values(self.physics.damper_kind, lo, hi)
        asym = any(r != 1.0 for r in self.axis("rebound_ratio").values)
        stop = max(stop_k) > 0
        if (asym, stop) != (self.physics.asym, self.physics.stop):
            object.__setattr__(self, "physics", _with_flags(self.physics, asym, stop))

    @classmethod
    def from_strings(
        cls,
        texts: Mapping[str, str | None],
        n: int,
        physics: Physics | None = None,
    ) -> GridSpec:
        """Axes from CLI-style strings; an axis missing or None takes its default for the road
        (the paper's for the vehicle)."""
        physics = physics or Physics()
        given = {name for name, text in texts.items() if text is not None}
        physics = physics.with_given_axes(given)
        names = axis_names(physics.road, physics.law_axes)
        refused = [name for name in sorted(given) if law_refusal(name, physics.damper_kind)]
        if refused:
            raise ParameterError(law_refusal(refused[0], physics.damper_kind))
        unknown = [name for name in texts if name not in names and texts[name] is not None]
        if unknown:
            where = f"the {physics.road} road" if unknown[0] in PARAMETERS else "qcar-fast"
            raise ParameterError(f"{unknown[0]} is not an axis of {where}; its axes: {', '.join(names)}")
        counts = []
        axes = []
        for name in names:
            text = texts.get(name)
            if text is None and physics.damper_kind != "passive" and name in UNFITTED_B1_DAMPER:
                text = repr(UNFITTED_B1_DAMPER[name])  # the b1-and-r damper is not fitted
            if text is None:
                default = default_values(physics.road, name)
                text = f"{default[0]!r}:{default[1]!r}" if len(default) == 2 else repr(default[0])
            axis = Axis.parse(name, text, n)
            counts.append(len(axis.values))
            if math.prod(counts) > MAX_ROWS:
                raise ParameterError(f"more than the {MAX_ROWS:.0e} combinations qcar-fast accepts")
            axes.append(axis)
        return cls(tuple(axes), physics)

    @classmethod
    def paper(cls, n: int = 3) -> GridSpec:
        """The seed paper's grid, n points per swept axis (n = 3 gives its 27 cases)."""
        return cls.from_strings({}, n)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def columns_order(self) -> tuple[str, ...]:
        """The axes as a file's columns show them: vehicle, force laws, road (``names`` is the
        grid's order, road first)."""
        road_axes = ROAD_AXES[self.physics.road]
        return (*(n for n in self.names if n not in road_axes), *road_axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.axes)

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    @property
    def swept(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes if a.swept)

    def axis(self, name: str) -> Axis:
        return self.axes[self.names.index(name)]

    def columns(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """Parameter columns of the combinations ``start <= i < stop``, shape (stop - start,)."""
        index = np.unravel_index(np.arange(start, stop, dtype=np.int64), self.shape)
        return {a.name: np.asarray(a.values, dtype=np.float64)[ix] for a, ix in zip(self.axes, index, strict=True)}

    def bounds(self) -> tuple[dict[str, float], dict[str, float]]:
        """Smallest and largest value of every axis."""
        return {a.name: min(a.values) for a in self.axes}, {a.name: max(a.values) for a in self.axes}

    def roads(self) -> list[road.Road]:
        """The distinct roads of the grid (one per combination of the road's axis values)."""
        road_axes = [a for a in self.axes if a.name in ROAD_AXES[self.physics.road]]
        return [
            self.physics.make_road(dict(zip((a.name for a in road_axes), values, strict=True)))
            for values in product(*(a.values for a in road_axes))
        ]

    def describe(self) -> dict[str, list[float]]:
        return {a.name: list(a.values) for a in self.axes}


def _with_flags(physics: Physics, asym: bool, stop: bool) -> Physics:
    return replace(physics, asym=asym, stop=stop)
