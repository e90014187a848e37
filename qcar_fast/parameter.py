"""What an axis of a sweep is (``Parameter``) and the error of a value that cannot give a
meaningful run (``ParameterError``): the lowest layer, so that the roads, which declare their own
axes (``road.py``), and the model, which collects every axis (``model.PARAMETERS``), share them.
"""

from __future__ import annotations

from dataclasses import dataclass


class ParameterError(ValueError):
    """A parameter, axis or solver setting that cannot give a meaningful run."""


@dataclass(frozen=True)
class Parameter:
    """One axis of a sweep: a column of every grid file."""

    unit: str  # SI unit
    description: str
    lo: float  # inclusive physical bounds [unit]: beyond them a value is a typo or a unit slip
    hi: float
    rule: str  # "positive" (> 0), "nonneg" (>= 0) or "nonzero"
    default: tuple[float, ...]  # one value, or the ends of the default range (the paper's grid)
    label: str = ""  # words for a figure's axis (plots.PRETTY); "" shows the parameter's name
