"""The frequency-domain sweep of the LINEAR quarter car: modes, transmissibility peaks and, on an
ISO 8608 random road, the exact stationary RMS responses, with no time integration.

For each combination of a grid (the same ``GridSpec`` as a time-domain sweep; linear tire,
rebound ratio 1, no bump stop, anything else refused): the two modes from the poles of the
state matrix A (``model.state_matrix``), the peaks of |x1''/w| and |(Fs - F)/(Fs*w)| over
PEAK_BAND, and for ``--road iso8608`` the stationary variances.

Random road.  ISO 8608's displacement PSD Gd(n) = Gd(n0)*(n/n0)^-2 (n0 = 0.1 cycles/m) driven at
speed V is white road velocity u = w' of one-sided PSD 4*pi^2*n0^2*Gd(n0)*V, i.e. of two-sided
intensity q = 2*pi^2*n0^2*Gd(n0)*V [m^2/s] (E[u(t)u(t + tau)] = q*delta(tau)).  With y1 = x1 - w,
y2 = x2 - w and the state y = (y1, v1, y2, v2), y' = A y + B u with B = (-1, 0, -1, b2/mu); the
state covariance P solves A P + P A^T + q B B^T = 0, exactly, and

    body_acc_rms    = sqrt(c^T P c), c^T y = x1'' (row 2 of A)       over all frequencies
    susp_travel_rms = sqrt(var(y1 - y2))                              over all frequencies
    body_acc_wk_rms = the same for the quarter car augmented with the 8-state Wk filter
                      (ISO 2631-1, ``iso2631``), below

Wk augmentation.  The augmented system (y, xi), xi' = Aw xi + Bw x1'', a_w = Cw xi, is block
triangular, so its Lyapunov equation splits: P (above); then Aw P21 + P21 A^T = -Bw (P c)^T;
then Aw P22 + P22 Aw^T = -(Bw g^T + g Bw^T), g = P21 c.  In the eigenbasis of Aw (poles mu_j,
Wk(s) = sum r_j/(s - mu_j)) both are diagonal, and var(a_w) = Cw P22 Cw^T reduces to

    var(a_w) = -2 * sum_j r_j * Wk(-mu_j) * c^T (A + mu_j I)^-1 P c

(eight 4x4 complex solves, four by conjugate symmetry; ``kernels.frequency``).  Exact, and free
of Aw's eigenvectors.

Tire outputs and the band limit.  Above the wheel-hop frequency the tire deflection follows the
road itself (x2 - w -> -w), so its variance counts the road's roughness at every wavelength: with
ISO 8608's spectrum extended to n -> infinity that adds Gd(n0)*n0^2/n of road variance above n
(0.95 mm RMS above 2.83 cycles/m for class C), and with b2 > 0 the tire force has a term b2*w'
whose variance under white road velocity is infinite.  So ``tire_defl_rms`` and
``tire_load_ratio_rms`` are integrated over ISO 8608's band up to N_MAX = 2.83 cycles/m
(f <= 2.83*V), the band the time-domain ISO road (``road.Iso8608Road``) is made of, for every b2
alike (no jump between b2 = 0 and b2 > 0): (1/pi)*integral_0^omega_c |H(j omega)|^2 d omega*q
in closed form, by partial fractions over the poles (``kernels.frequency.band_variance``).  The
body outputs' spectra above the band hold < 0.05 % of their variance (measured on the paper's
grid), so they are taken over all frequencies, exactly.  ``lift_off_fraction`` is the Gaussian
P(Fs - F > Fs) = 0.5*erfc(1/(sqrt2*tire_load_ratio_rms)).

This module computes and writes frequency files (through ``store``); it simulates nothing (the
time-domain engine is ``engine.py``) and draws nothing (the ``plots`` package).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import scipy.special

from qcar_fast import iso2631, store
from qcar_fast._version import __version__
from qcar_fast.kernels import frequency as fk
from qcar_fast.metrics import FREQUENCY_METRICS, MODE_METRICS, Metric
from qcar_fast.model import G, ParameterError
from qcar_fast.road import ISO_N_MAX, N0

if TYPE_CHECKING:  # grid imports the engine and its kernels, which this module does not need
    from qcar_fast.grid import GridSpec

PEAK_BAND = (0.1, 100.0)  # [Hz] band over which the transmissibility peaks are sought
PEAK_GRID_POINTS = 120  # log-spaced points of the peak search (6 % apart), then golden-section refinement
CHUNK_ROWS = 1 << 16  # combinations per chunk and Parquet row group (as sweep.CHUNK_ROWS)
BAND_LIMIT = ISO_N_MAX  # [cycles/m] upper end of the band of the tire outputs (ISO 8608)

# The columns of a frequency file are defined with every other metric, in metrics.py.


def road_intensity(gd0: np.ndarray | float, speed: np.ndarray | float) -> np.ndarray:
    """Two-sided intensity q = 2*pi^2*n0^2*Gd(n0)*V [m^2/s] of the white road velocity of an ISO 8608
    road of roughness Gd(n0) = ``gd0`` [m^3] at speed V [m/s]."""
    return 2.0 * math.pi**2 * N0**2 * np.asarray(gd0, dtype=np.float64) * np.asarray(speed, dtype=np.float64)


def lift_off_fraction(load_ratio_rms: np.ndarray | float) -> np.ndarray:
    """P(Fs - F > Fs) for a zero-mean Gaussian (Fs - F)/Fs of this RMS: 0.5*erfc(1/(sqrt2*rms))."""
    rms = np.asarray(load_ratio_rms, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return 0.5 * scipy.special.erfc(1.0 / (math.sqrt(2.0) * rms))


@functools.lru_cache(maxsize=1)  # fixed numbers; 1.2 ms a call, which an optimiser's 100-row populations felt
def wk_constants() -> tuple[np.ndarray, np.ndarray]:
    """Wk's poles mu_j [1/s] and the weights -2*r_j*Wk(-mu_j) [1/s] of the a_w variance formula
    (read-only arrays)."""
    poles, residues = iso2631.wk_poles()
    weights = -2.0 * residues * iso2631.wk_laplace(-poles)
    poles.flags.writeable = weights.flags.writeable = False
    return poles, weights


MIN_DAMPING_RATIO = 1e-6  # below this the transmissibility peaks exceed 5e5: no physical suspension


def check(spec: GridSpec) -> None:
    """Refuse a grid the frequency domain cannot describe: nonlinear laws, with the reason."""
    physics = spec.physics
    if physics.tire != "linear":
        raise ParameterError(
            f"--tire {physics.tire}: the frequency domain needs the linear tire (a tire that leaves the ground is "
            "not a linear system); use qcar-fast grid"
        )
    if physics.asym:
        raise ParameterError(
            "rebound_ratio != 1: an asymmetric damper is not linear, so it has no transfer function; use qcar-fast grid"
        )
    if physics.stop:
        raise ParameterError(
            "a bump stop (stop_k > 0) is not linear, so it has no transfer function; use qcar-fast grid"
        )
    nonlinear = physics.nonlinear_law_words()
    if nonlinear is not None:
        raise ParameterError(f"{nonlinear} is not linear, so it has no transfer function; use qcar-fast grid")
    check_damping(spec)


def check_damping(spec: GridSpec) -> None:
    """Refuse a grid with a practically undamped corner: the least damping (b1 + b2 at their
    smallest) over the stiffest, heaviest corner, as a damping ratio, below ``MIN_DAMPING_RATIO``
    (exactly undamped: no stationary response at all; nearly: resonance peaks beyond any physical
    meaning, and at b ~ 1e-50 a complex division by zero in the kernel).  The ratio is a lower
    bound of both modes' damping ratios, so a refused grid is truly that lightly damped."""
    lo, hi = spec.bounds()
    b1, b2 = lo["b1"], lo["b2"]
    if b1 == 0.0 and b2 == 0.0:
        raise ParameterError(
            "b1 = 0 and b2 = 0 N*s/m: an undamped quarter car has no stationary response (infinite resonance "
            "peaks and RMS); give some damping"
        )
    scale = 2.0 * math.sqrt((hi["k1"] + hi["k2"]) * (hi["ms"] + hi["mu"]))  # [N*s/m] critical damping
    if (b1 + b2) / scale < MIN_DAMPING_RATIO:
        raise ParameterError(
            f"b1 = {b1:g} and b2 = {b2:g} N*s/m: practically undamped (damping ratio below {MIN_DAMPING_RATIO:g}: "
            "resonance peaks and RMS beyond any physical meaning); give b1 + b2 >= "
            f"{MIN_DAMPING_RATIO * scale:.2g} N*s/m"
        )


def columns(params: Mapping[str, np.ndarray], random_road: bool) -> dict[str, np.ndarray]:
    """Metric columns for the combinations in ``params`` (arrays of equal length, SI units: the
    vehicle's axes, and ``gd0``, ``speed`` when ``random_road``).

    Returns
    -------
    dict of ndarray, shape (n,)
        ``MODE_METRICS``, and ``ROAD_METRICS`` when ``random_road``.
    """
    cols = {name: np.ascontiguousarray(params[name], dtype=np.float64) for name in ("ms", "mu", "k1", "k2", "b1", "b2")}
    n = len(cols["ms"])
    if random_road:
        q = road_intensity(params["gd0"], params["speed"])
        omega_c = 2.0 * math.pi * BAND_LIMIT * np.asarray(params["speed"], dtype=np.float64)
    else:
        q = np.ones(n)
        omega_c = np.ones(n)
    q = np.ascontiguousarray(np.broadcast_to(q, (n,)))
    omega_c = np.ascontiguousarray(np.broadcast_to(omega_c, (n,)))
    fs = (cols["ms"] + cols["mu"]) * G
    omega_grid = 2.0 * math.pi * np.geomspace(*PEAK_BAND, PEAK_GRID_POINTS)
    poles, weights = wk_constants()
    out = np.empty((fk.N_OUT, n))
    fk.frequency_sweep(*cols.values(), q, omega_c, fs, omega_grid, poles, weights, random_road, out)
    result = {
        "body_freq": out[fk.O_BODY_FREQ],
        "body_damping_ratio": out[fk.O_BODY_ZETA],
        "wheel_freq": out[fk.O_WHEEL_FREQ],
        "wheel_damping_ratio": out[fk.O_WHEEL_ZETA],
        "body_acc_trans_peak": out[fk.O_ACC_PEAK],
        "body_acc_trans_freq": out[fk.O_ACC_PEAK_F],
        "tire_load_trans_peak": out[fk.O_LOAD_PEAK],
        "tire_load_trans_freq": out[fk.O_LOAD_PEAK_F],
    }
    if random_road:
        load = np.sqrt(out[fk.O_LOAD_VAR])
        result |= {
            "body_acc_rms": np.sqrt(out[fk.O_ACC_VAR]),
            "body_acc_wk_rms": np.sqrt(out[fk.O_ACC_WK_VAR]),
            "susp_travel_rms": np.sqrt(out[fk.O_TRAVEL_VAR]),
            "tire_defl_rms": np.sqrt(out[fk.O_DEFL_VAR]),
            "tire_load_ratio_rms": load,
            "lift_off_fraction": lift_off_fraction(load),
        }
    return result


def transfer(p: Mapping[str, float], f: np.ndarray) -> dict[str, np.ndarray]:
    """Complex transfer functions per road displacement w of one combination at f [Hz]:
    ``body_acc`` x1''/w [1/s^2], ``susp_travel`` (x1 - x2)/w [1], ``tire_load`` (Fs - F)/(Fs*w)
    [1/m] (formulas in ``kernels.frequency``)."""
    ms, mu, k1, k2, b1, b2 = (float(p[name]) for name in ("ms", "mu", "k1", "k2", "b1", "b2"))
    s = 2j * math.pi * np.asarray(f, dtype=np.float64)
    den = (ms * s**2 + b1 * s + k1) * (mu * s**2 + (b1 + b2) * s + k1 + k2) - (b1 * s + k1) ** 2
    tire = b2 * s + k2
    return {
        "body_acc": s**2 * (b1 * s + k1) * tire / den,
        "susp_travel": -ms * s**2 * tire / den,
        "tire_load": -tire * s**2 * (ms * mu * s**2 + (ms + mu) * (b1 * s + k1)) / ((ms + mu) * G * den),
    }


def metrics_of(spec: GridSpec) -> dict[str, Metric]:
    """The metric columns a frequency file of ``spec`` has."""
    return FREQUENCY_METRICS if spec.physics.road == "iso8608" else MODE_METRICS


def run_description(spec: GridSpec, command: str | None, study: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The metadata of a frequency file (no timestamp: the same command writes the same bytes).
    Has the ``axes`` and ``axis_order`` that ``store.read_run`` and ``analysis.load_grid`` read;
    ``study`` (``study.Study.record``) under the key ``study`` when given."""
    physics = spec.physics
    random_road = physics.road == "iso8608"
    run = {
        "format_version": store.FORMAT_VERSION,
        "package": "qcar-fast",
        "version": __version__,
        "kind": "frequency",
        "method": (
            "closed form, linear model: poles of the state matrix (Aberth iteration on det(M s^2 + C s + K)); "
            f"transmissibility peaks over {PEAK_BAND[0]:g}-{PEAK_BAND[1]:g} Hz ({PEAK_GRID_POINTS} log-spaced points, "
            "then golden-section search around the two highest); random road: Lyapunov equation"
        ),
        "road": {"kind": physics.road, **{k: v for k, v in physics.describe().items() if k.startswith("road_")}},
        "random_road": {
            "spectrum": "ISO 8608 Gd(n) = gd0*(n/n0)^-2, n0 = 0.1 cycles/m: white road velocity",
            "intensity": "q = 2*pi^2*n0^2*gd0*V [m^2/s], two-sided",
            "all_frequencies": ["body_acc_rms", "body_acc_wk_rms", "susp_travel_rms"],
            "band_limited": ["tire_defl_rms", "tire_load_ratio_rms", "lift_off_fraction"],
            "band_limit_cycles_per_m": BAND_LIMIT,
            "weighting": "ISO 2631-1:1997 Annex A, Wk",
        }
        if random_road
        else None,
        "laws": {"tire": physics.tire, "damper": "symmetric", "bump_stop": "none"},
        "model": "2-DOF quarter car, linear (tire always in contact)",
        "gravity_m_s2": G,
        "columns": store.column_units(spec.columns_order, list(metrics_of(spec)), metrics_of(spec)),
        "axes": spec.describe(),
        "axis_order": list(spec.names),
        "grid_order": "row-major over " + ", ".join(spec.names) + " (last fastest)",
        "command": command,
    }
    if study is not None:
        run["study"] = dict(study)
    return run


def schema(spec: GridSpec, command: str | None = None, study: Mapping[str, Any] | None = None) -> pa.Schema:
    """Schema of a frequency file: axis columns (file order, ``spec.columns_order``), then the
    metrics; units and descriptions in each field's metadata, the run in the file's (``store.schema``)."""
    definitions = metrics_of(spec)
    return store.schema(spec.columns_order, run_description(spec, command, study), list(definitions), definitions)


def chunk_table(spec: GridSpec, start: int, stop: int, table_schema: pa.Schema) -> pa.Table:
    """Rows ``start <= i < stop`` of the grid: axes and metrics, as a table of ``table_schema``."""
    params = spec.columns(start, stop)
    metrics = columns(params, spec.physics.road == "iso8608")
    return store.table({**params, **metrics}, table_schema)  # from Arrow buffers: no pandas import


def frequency_table(spec: GridSpec, command: str | None = None, chunk_rows: int = CHUNK_ROWS) -> pa.Table:
    """The whole frequency sweep as one in-memory table (``write_frequency`` streams)."""
    check(spec)
    if spec.size > 20_000_000:
        raise ParameterError(f"{spec.size:,} rows is too many to hold in memory; use write_frequency to stream them")
    table_schema = schema(spec, command)
    chunks = [
        chunk_table(spec, a, min(a + chunk_rows, spec.size), table_schema) for a in range(0, spec.size, chunk_rows)
    ]
    return pa.concat_tables(chunks)


@dataclass
class FrequencySummary:
    """What a finished ``write_frequency`` reports."""

    path: Path
    rows: int
    wall_s: float
    file_bytes: int
    random_road: bool

    @property
    def rows_per_s(self) -> float:
        return self.rows / self.wall_s if self.wall_s > 0 else math.inf


def write_frequency(
    spec: GridSpec,
    path: str | Path,
    *,
    force: bool = False,
    chunk_rows: int = CHUNK_ROWS,
    command: str | None = None,
    progress: Any = None,
    compression: str = "snappy",
    study: Mapping[str, Any] | None = None,
) -> FrequencySummary:
    """Sweep ``spec`` in the frequency domain and stream the rows to the Parquet file ``path``,
    one row group per chunk, published only when complete (``store.parquet_writer``: exclusive
    create without ``force``, no temporary file left on failure).

    Parameters
    ----------
    progress : callable, optional
        Called with the number of rows finished after each chunk.
    study : mapping, optional
        The study to store in the metadata (``run_description``).
    """
    from qcar_fast.sweep import OutputError

    check(spec)
    if chunk_rows < 1:
        raise ParameterError(f"chunk_rows = {chunk_rows}: must be >= 1")
    path = Path(path)
    definitions = metrics_of(spec)
    store.check_output(path, force, spec.size, store.bytes_per_row(spec.names, list(definitions), definitions))
    table_schema = schema(spec, command, study)
    t0 = time.perf_counter()
    try:
        tables = (
            chunk_table(spec, a, min(a + chunk_rows, spec.size), table_schema) for a in range(0, spec.size, chunk_rows)
        )
        store.stream_tables(path, table_schema, tables, compression, force, progress)
    except OSError as err:
        raise OutputError(f"writing {path} failed: {err.strerror or err}; no file was written") from None
    return FrequencySummary(
        path=path,
        rows=spec.size,
        wall_s=time.perf_counter() - t0,
        file_bytes=path.stat().st_size,
        random_road=spec.physics.road == "iso8608",
    )
