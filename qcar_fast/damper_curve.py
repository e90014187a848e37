"""A measured damper curve: the file reader, its checks, and the law's hinge form.

A damper curve is a CSV of knots, velocity s' [m/s] and force D [N], compression negative as s'
(``laws.py`` (L4)'s sign): velocity strictly increasing through the knot (0, 0), force
nondecreasing; D is piecewise linear between the knots and linear beyond the ends (the end
segments continued).  A swept ``damper_scale`` [-] multiplies the force.  The file is untrusted
input: it must be a regular file of at most MAX_BYTES bytes, UTF-8, with at most MAX_KNOTS finite
rows, and every error is one line naming the file and the row.  Its sha256 identifies it in a
run's metadata.

For the kernels the curve is written in hinge form, a sum that needs no search and no branch
(each hinge is ``max(0, s' - v_i)``, a select in a SIMD lane)::

    D(s') = scale * (f_0 + m_0*(s' - v_0) + sum_{i=1}^{K-2} (m_i - m_{i-1}) * max(0, s' - v_i))

with m_i the slope of segment i.  Each interior knot v_i is a switch of the law (its slope jumps
there), for the switch-located kernel as s' = 0 is for the asymmetric damper.

This module does not integrate (the kernels: ``laws.curve_lane``, fed ``engine.curve_table``) nor
parse the command line (``--damper-file``, ``cli/options.py``).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qcar_fast import untrusted
from qcar_fast.model import ParameterError

MAX_BYTES = 1 << 20  # [bytes] a curve file larger than this is refused unread (a curve is a few dozen rows)
MAX_KNOTS = 256  # rows of knots at most: the kernel's hinge sum costs one select per knot and step
MIN_KNOTS = 2  # a straight line through (0, 0) at least
HEADER_WORDS = ("velocity", "force")  # an optional header row names the columns (units documented here)


@dataclass(frozen=True)
class DamperCurve:
    """The knots of a measured damper curve.

    Parameters
    ----------
    velocity : tuple of float
        Knot velocities s' [m/s], strictly increasing, one of them 0.
    force : tuple of float
        Knot forces D [N], nondecreasing, 0 at s' = 0 (compression negative).
    source : str
        The file it came from, for the metadata.
    sha256 : str
        Hex digest of the file's bytes.
    """

    velocity: tuple[float, ...]
    force: tuple[float, ...]
    source: str = ""
    sha256: str = ""

    def __post_init__(self) -> None:
        name = f"damper curve {self.source}" if self.source else "damper curve"
        v, f = self.velocity, self.force
        if len(v) != len(f):
            raise ParameterError(f"{name}: {len(v)} velocities but {len(f)} forces")
        if not MIN_KNOTS <= len(v) <= MAX_KNOTS:
            raise ParameterError(f"{name}: {len(v)} knots; needs {MIN_KNOTS} to {MAX_KNOTS}")
        for i, (vi, fi) in enumerate(zip(v, f, strict=True)):
            if not (math.isfinite(vi) and math.isfinite(fi)):
                raise ParameterError(f"{name}: knot {i + 1} ({vi}, {fi}) is not two finite numbers")
        for i in range(1, len(v)):
            if not v[i] > v[i - 1]:
                raise ParameterError(
                    f"{name}: velocity must increase strictly, but knot {i + 1} has {v[i]:g} m/s after {v[i - 1]:g} m/s"
                )
            if f[i] < f[i - 1]:
                raise ParameterError(
                    f"{name}: force must not decrease, but knot {i + 1} has {f[i]:g} N after {f[i - 1]:g} N"
                )
        if 0.0 not in v or f[v.index(0.0)] != 0.0:
            raise ParameterError(f"{name}: the curve must pass through the knot (0 m/s, 0 N)")
        if f[0] == f[-1]:
            raise ParameterError(f"{name}: the force is constant: a damper curve must rise")

    @classmethod
    def from_csv(cls, path: str | Path) -> DamperCurve:
        """Read a curve from a CSV file of rows ``velocity,force`` ([m/s], [N]); one header row
        (naming the columns, e.g. ``velocity [m/s],force [N]``), blank lines and ``#`` comments
        are allowed.  Refused, with one line: not a regular file, larger than MAX_BYTES, not
        UTF-8, a row that is not two numbers, and every check of the class."""
        path = Path(path)
        name = f"damper curve {path}"
        # the one reader of untrusted files: a regular file (a FIFO never blocks), bounded, UTF-8
        data = untrusted.read_bytes(path, "damper curve", MAX_BYTES)
        text = untrusted.decode(data, name)
        velocity: list[float] = []
        force: list[float] = []
        header_seen = False
        for number, line in enumerate(text.splitlines(), start=1):
            row = line.strip()
            if not row or row.startswith("#"):
                continue
            cells = [c.strip() for c in row.split(",")]
            if not velocity and not header_seen and not _is_number(cells[0]):
                if len(cells) != 2 or not all(w in c.lower() for w, c in zip(HEADER_WORDS, cells, strict=True)):
                    raise ParameterError(f"{name}: line {number}: the header must name velocity and force: {row!r:.80}")
                header_seen = True
                continue
            if len(cells) != 2 or not all(_is_number(c) for c in cells):
                raise ParameterError(f"{name}: line {number} is not two numbers velocity, force: {row!r:.80}")
            if len(velocity) >= MAX_KNOTS:
                raise ParameterError(f"{name}: more than {MAX_KNOTS} knots")
            velocity.append(float(cells[0]))
            force.append(float(cells[1]))
        return cls(tuple(velocity), tuple(force), str(path), hashlib.sha256(data).hexdigest())

    def hinges(self) -> tuple[np.ndarray, np.ndarray, float, float]:
        """The hinge form (module docstring): interior knots v_1 .. v_(K-2) [m/s], their slope
        changes m_i - m_(i-1) [N*s/m], and f_0 - m_0*v_0 [N] and m_0 [N*s/m] of the first segment."""
        v = np.array(self.velocity)
        f = np.array(self.force)
        slopes = np.diff(f) / np.diff(v)
        return v[1:-1].copy(), np.diff(slopes), float(f[0] - slopes[0] * v[0]), float(slopes[0])

    def max_slope(self) -> float:
        """The steepest segment's slope [N*s/m]: the damping the stability check must assume."""
        v = np.array(self.velocity)
        return float(np.max(np.diff(self.force) / np.diff(v)))

    def describe(self) -> dict[str, object]:
        """For a run's metadata."""
        return {"damper_file": self.source, "damper_file_sha256": self.sha256, "knots": len(self.velocity)}


def curve_force(s_dot, scale, knots, jumps, intercept, slope0):  # type: ignore[no-untyped-def]
    """Damper force D(s') [N] of a measured curve in hinge form (``DamperCurve.hinges``), times ``scale``.

    Plain arithmetic, no branch on array values (``x*(x > 0)`` is the hinge): numpy arrays work
    element-wise, and a kernel can jit it.

    Parameters
    ----------
    s_dot : float or ndarray
        Suspension velocity x1' - x2' [m/s].
    scale : float or ndarray
        damper_scale [-].
    knots, jumps : sequence of float
        Interior knots [m/s] and the slope changes there [N*s/m].
    intercept, slope0 : float
        The first segment continued to s' = 0: D = intercept + slope0*s' before the first hinge.
    """
    d = intercept + slope0 * s_dot
    for vi, mi in zip(knots, jumps, strict=True):
        x = s_dot - vi
        d = d + mi * (x * (x > 0))
    return scale * d


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
