"""Every metric of a grid file: its definition, unit and scope, the kernels' output rows, the
step that turns those rows into columns, and the same definitions computed from sampled time
histories (the reference that ``exact.py``, ``bench.py`` and the tests use).

This is the only copy of the metric definitions.  It knows nothing of how the samples were
produced (``kernels/``, ``exact.py``) and writes nothing (``store.py``).

Samples are t_k = k*dt, k = 1..N, N = round(t_end/dt); t = 0+ is not a sample.  Notation: x1,
x2 body and wheel displacement, w the road, s = x1 - x2, F the tire force of the model's own
tire law (compression positive), Fs = (ms + mu)*g the static tire load (``laws.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from qcar_fast.model import SETTLING_BAND


def _settling_time(rows: Mapping[str, np.ndarray], n_steps: int, dt: float) -> np.ndarray:
    last_out = rows["last_outside_step"]
    return np.where(last_out >= n_steps, np.nan, (last_out + 1.0) * dt)


def _airborne_time(rows: Mapping[str, np.ndarray], n_steps: int, dt: float) -> np.ndarray:
    return rows["airborne_samples"] * dt


def _aw_rms(rows: Mapping[str, np.ndarray], n_steps: int, dt: float) -> np.ndarray:
    return np.sqrt(rows["aw_sq_sum"] / n_steps)


@dataclass(frozen=True)
class Metric:
    """One metric column: what it means, and how it comes from a sweep kernel's output rows.

    ``derive(rows, n_steps, dt)`` gives the column from the rows (``KERNEL_ROWS`` names ->
    arrays), N samples and the step [s]; None: the kernel row of the metric's own name.  So a
    metric computed from the rows the kernels already write is this one declaration.
    """

    unit: str
    description: str
    step_only: bool = False  # defined for the step road only; NaN for every other road
    flag: bool = False  # a boolean column
    group: str = "basic"  # "basic" (always computed) or "iso2631" (on request: the Wk filter runs)
    label: str = ""  # words for a figure's axis (plots.PRETTY); "" shows the column's name
    derive: Callable[[Mapping[str, np.ndarray], int, float], np.ndarray] | None = None

    def column(self, name: str, rows: Mapping[str, np.ndarray], n_steps: int, dt: float) -> np.ndarray:
        """This metric's column (called ``name``) from the kernel's output rows."""
        return rows[name] if self.derive is None else self.derive(rows, n_steps, dt)


METRICS: dict[str, Metric] = {
    "body_acc_peak": Metric("m/s^2", "max |x1''| over the samples (comfort)", label="peak body acceleration"),
    "body_acc_rms": Metric(
        "m/s^2",
        "transient RMS of x1'' over the run's samples, start-up included (comfort); in a frequency file "
        "the same name is the stationary RMS",
        label="RMS body acceleration",
    ),
    "susp_travel_peak": Metric("m", "max |x1 - x2| (rattle space)", label="peak suspension travel"),
    "tire_defl_peak": Metric(
        "m",
        "max |x2 - w|; for an ideal step ~h just after t = 0 (see tire_rebound_peak); step road only",
        True,
        label="peak tire deflection",
    ),
    "tire_defl_rms": Metric("m", "RMS of x2 - w (road holding)", label="RMS tire deflection"),
    "tire_rebound_peak": Metric(
        "m",
        "max of x2 - w, the largest tire unloading (rebound) deflection (road holding)",
        label="peak tire rebound deflection",
    ),
    "tire_load_ratio_peak": Metric(
        "1",
        "max of (Fs - F)/Fs: peak dynamic unloading as a fraction of the static tire load Fs = (ms + mu)*g, "
        "with the model's own tire force F (at most 1 with the contact tire)",
        label="peak dynamic tire load / static load",
    ),
    "lifts_off": Metric(
        "1",
        "airborne_time > 0: the wheel leaves the ground (linear tire: it would)",
        flag=True,
        derive=lambda rows, n_steps, dt: _airborne_time(rows, n_steps, dt) > 0.0,
    ),
    "airborne_time": Metric(
        "s",
        "time with F <= 0: off the ground (contact tire; rk4-located: between the located switch instants, "
        "else samples times dt), or the glued tire pulling (linear tire: samples times dt)",
        label="time off the ground",
        derive=_airborne_time,
    ),
    "stop_contact_time": Metric(
        "s",
        "time with the suspension on its bump stop (-s > stop_gap); rk4-located: between the located "
        "switch instants, else samples times dt",
        derive=lambda rows, n_steps, dt: rows["stop_samples"] * dt,
    ),
    "topout_contact_time": Metric(
        "s",
        "time with the suspension on its top-out (rebound) stop (s > topout_gap); rk4-located: between "
        "the located switch instants, else samples times dt",
        derive=lambda rows, n_steps, dt: rows["topout_samples"] * dt,
    ),
    "damper_power_rms": Metric(
        "W",
        "RMS of D*s', the power the damper dissipates (D its force, s' = x1' - x2'), over the samples",
        label="RMS damper power",
    ),
    "body_overshoot": Metric("1", "max(x1)/h - 1; step road only", True, label="body overshoot"),
    "settling_time": Metric(
        "s",
        "first sample time from which |x1 - h| <= 0.02*h holds to the end; NaN if never; step road only",
        True,
        label="settling time (2 %)",
        derive=_settling_time,
    ),
    # ISO 2631-1 (vertical, seated: the Wk weighting of Annex A; iso2631.py), and two more RMS values
    "body_acc_wk_rms": Metric(
        "m/s^2",
        "a_w: RMS of the Wk-weighted body acceleration (ISO 2631-1 eq. 1)",
        group="iso2631",
        label="weighted body acceleration a_w",
        derive=_aw_rms,
    ),
    "body_vdv": Metric(
        "m/s^1.75",
        "vibration dose value (sum a_w^4 dt)^(1/4), the fourth power (ISO 2631-1 eq. 5)",
        group="iso2631",
        label="vibration dose value (ISO 2631-1)",
        derive=lambda rows, n_steps, dt: (rows["aw4_sum"] * dt) ** 0.25,
    ),
    "body_acc_wk_peak": Metric(
        "m/s^2",
        "max |a_w|, the weighted body acceleration's peak",
        group="iso2631",
        derive=lambda rows, n_steps, dt: rows["aw_peak"],
    ),
    "crest_factor": Metric(
        "1",
        "body_acc_wk_peak / body_acc_wk_rms (ISO 2631-1 6.2.1)",
        group="iso2631",
        derive=lambda rows, n_steps, dt: rows["aw_peak"] / _aw_rms(rows, n_steps, dt),
    ),
    "mtvv": Metric(
        "m/s^2",
        "maximum transient vibration value: max running RMS of a_w, tau = 1 s (ISO 2631-1 eq. 3, 4)",
        group="iso2631",
        derive=lambda rows, n_steps, dt: np.sqrt(rows["mtvv_sq"]),
    ),
    "tire_load_ratio_rms": Metric(
        "1",
        "RMS of (Fs - F)/Fs, the dynamic tire load over the static (road holding)",
        group="iso2631",
        label="RMS dynamic tire load / static load",
        derive=lambda rows, n_steps, dt: np.sqrt(rows["load_ratio_sq_sum"] / n_steps),
    ),
    "susp_travel_rms": Metric(
        "m",
        "RMS of x1 - x2 (working space)",
        group="iso2631",
        label="RMS suspension travel",
        derive=lambda rows, n_steps, dt: np.sqrt(rows["susp_travel_sq_sum"] / n_steps),
    ),
}
METRIC_NAMES: tuple[str, ...] = tuple(METRICS)  # every metric a grid file can hold: BASIC and ISO2631

# Columns of `qcar-fast frequency` files (frequency.py): modes and transmissibility of the linear
# model, and stationary RMS values on an ISO 8608 road, in closed form.
MODE_METRICS: dict[str, Metric] = {
    "body_freq": Metric(
        "Hz",
        "natural frequency |lambda|/(2*pi) of the slower mode (body bounce), linear model",
        label="body mode frequency",
    ),
    "body_damping_ratio": Metric(
        "1",
        "damping ratio -Re(lambda)/|lambda| of the body mode (> 1: overdamped, from its two real poles)",
        label="body mode damping ratio",
    ),
    "wheel_freq": Metric(
        "Hz",
        "natural frequency |lambda|/(2*pi) of the faster mode (wheel hop), linear model",
        label="wheel-hop mode frequency",
    ),
    "wheel_damping_ratio": Metric("1", "damping ratio of the wheel-hop mode", label="wheel-hop mode damping ratio"),
    "body_acc_trans_peak": Metric(
        "1/s^2", "max over 0.1-100 Hz of |x1''/w|, body acceleration per road displacement (steady sine)"
    ),
    "body_acc_trans_freq": Metric("Hz", "frequency of body_acc_trans_peak"),
    "tire_load_trans_peak": Metric(
        "1/m",
        "max over 0.1-100 Hz of |(Fs - F)/(Fs*w)|, dynamic tire load over static load per road displacement "
        "(with b2 > 0 it grows as b2*omega/Fs at high frequency: then often the band's top)",
    ),
    "tire_load_trans_freq": Metric("Hz", "frequency of tire_load_trans_peak"),
}
ROAD_METRICS: dict[str, Metric] = {
    "body_acc_rms": Metric(
        "m/s^2",
        "stationary RMS of x1'' on the ISO 8608 road (Lyapunov, all frequencies): no start-up, no time "
        "window, unlike a grid file's body_acc_rms, the transient RMS over the run's samples",
    ),
    "body_acc_wk_rms": Metric(
        "m/s^2", "stationary RMS of the ISO 2631-1 Wk-weighted x1'', a_w (Lyapunov of the Wk-augmented model)"
    ),
    "susp_travel_rms": Metric("m", "stationary RMS of x1 - x2 on the ISO 8608 road (Lyapunov, all frequencies)"),
    "tire_defl_rms": Metric("m", "stationary RMS of x2 - w over road wavenumbers n <= 2.83 cycles/m (f <= 2.83*V)"),
    "tire_load_ratio_rms": Metric(
        "1", "stationary RMS of (Fs - F)/Fs over n <= 2.83 cycles/m, Fs = (ms + mu)*g (finite for b2 > 0 too)"
    ),
    "lift_off_fraction": Metric(
        "1",
        "0.5*erfc(1/(sqrt2*tire_load_ratio_rms)): share of time a Gaussian dynamic load exceeds Fs",
        label="time share off the ground (Gaussian)",
    ),
}
FREQUENCY_METRICS: dict[str, Metric] = {**MODE_METRICS, **ROAD_METRICS}
STEP_ONLY = tuple(m for m, spec in METRICS.items() if spec.step_only)
BASIC = tuple(m for m, spec in METRICS.items() if spec.group == "basic")  # what a default run writes
ISO2631 = tuple(m for m, spec in METRICS.items() if spec.group == "iso2631")

# Rows of a sweep kernel's output array, in this order (``kernels.cpu`` writes them; its O_* row
# constants are their positions here, looked up by name).  A metric's ``derive`` reads them by name.
KERNEL_ROWS = (
    "body_acc_peak",  # [m/s^2]
    "body_acc_rms",  # [m/s^2]
    "susp_travel_peak",  # [m]
    "tire_defl_peak",  # [m] max |x2 - w|
    "tire_defl_rms",  # [m]
    "tire_rebound_peak",  # [m]
    "tire_load_ratio_peak",  # [1]
    "body_overshoot",  # [1] (step road; 0 otherwise)
    "last_outside_step",  # k of the last sample outside the settling band, 0 if none (step road)
    "airborne_samples",  # samples with F <= 0
    "stop_samples",  # samples on the bump stop
    "topout_samples",  # samples on the top-out stop
    "damper_power_rms",  # [W]
    "aw_sq_sum",  # sum of a_w^2 [m^2/s^4] (iso2631)
    "aw4_sum",  # sum of a_w^4 [m^4/s^8]
    "aw_peak",  # max |a_w| [m/s^2]
    "mtvv_sq",  # max of the running mean square [m^2/s^4]
    "load_ratio_sq_sum",  # sum of ((Fs - F)/Fs)^2
    "susp_travel_sq_sum",  # sum of (x1 - x2)^2 [m^2]
)
N_OUT = len(KERNEL_ROWS)


def select(text: str | None) -> tuple[str, ...]:
    """The metric columns a run writes: ``basic`` (default), ``iso2631`` (basic plus the
    weighted ones) or a comma list of names, which may include ``basic`` and ``iso2631``
    (their union, in ``METRICS`` order; the basic set is always written)."""
    from qcar_fast.model import ParameterError

    if text is None:
        return BASIC
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise ParameterError("--metrics: empty; give basic, iso2631 or a comma list of metric names")
    sets = {"basic": BASIC, "iso2631": ISO2631}
    unknown = [n for n in names if n not in METRICS and n not in sets]
    if unknown:
        raise ParameterError(
            f"--metrics: unknown metric {unknown[0]!r}; give basic, iso2631 or names from: {', '.join(METRIC_NAMES)}"
        )
    wanted = {m for n in names for m in sets.get(n, (n,))}
    return (*BASIC, *(n for n in ISO2631 if n in wanted))


def finish(
    out: np.ndarray, n_steps: int, dt: float, step: bool, names: tuple[str, ...] = BASIC
) -> dict[str, np.ndarray]:
    """Metric columns from a sweep kernel's output rows (``KERNEL_ROWS``).

    Parameters
    ----------
    out : ndarray, shape (N_OUT, n)
        The kernel's output.
    n_steps, dt : int, float
        Samples N and step [s].
    step : bool
        The road is a step (else the step-only metrics are NaN).
    names : tuple of str
        The metrics wanted (``select``); the iso2631 ones need a kernel run with the Wk filter.

    Returns
    -------
    dict of ndarray, shape (n,)
        The columns ``names``.
    """
    rows = dict(zip(KERNEL_ROWS, out, strict=True))
    columns = {}
    for name in names:
        spec = METRICS[name]
        if spec.step_only and not step:
            columns[name] = np.full(out.shape[1], np.nan)
        else:
            columns[name] = spec.column(name, rows, n_steps, dt)
    return columns


def from_samples(
    samples: Mapping[str, np.ndarray], dt: float, step_height: float | None = None
) -> dict[str, float | bool]:
    """Every metric of one combination from its sampled time history, by the definitions above.

    Parameters
    ----------
    samples : mapping of ndarray, shape (N,)
        At t_k = k*dt, k = 1..N: ``body_acc`` x1'' [m/s^2], ``susp_travel`` s = x1 - x2 [m],
        ``tire_defl`` x2 - w [m], ``load_ratio`` (Fs - F)/Fs [1], optional ``stop_compression``
        -s - stop_gap [m] (> 0 on the stop; omit without a stop), optional ``topout_extension``
        s - topout_gap [m] (likewise), optional ``damper_power`` D*s' [W] (omitted: its RMS is
        NaN), and, for a step, ``x1`` [m].
    dt : float
        Step [s].
    step_height : float or None
        h [m] of a step road; None for every other road (the step-only metrics are NaN).
    """
    acc = np.asarray(samples["body_acc"])
    travel = np.asarray(samples["susp_travel"])
    defl = np.asarray(samples["tire_defl"])
    ratio = np.asarray(samples["load_ratio"])
    n = len(acc)
    airborne = int(np.count_nonzero(ratio >= 1.0)) * dt
    comp = samples.get("stop_compression")
    on_stop = 0.0 if comp is None else int(np.count_nonzero(np.asarray(comp) > 0.0)) * dt
    ext = samples.get("topout_extension")
    on_top = 0.0 if ext is None else int(np.count_nonzero(np.asarray(ext) > 0.0)) * dt
    power = samples.get("damper_power")
    out: dict[str, float | bool] = {
        "body_acc_peak": float(np.max(np.abs(acc))),
        "body_acc_rms": float(np.sqrt(np.mean(acc**2))),
        "susp_travel_peak": float(np.max(np.abs(travel))),
        "tire_defl_peak": float(np.max(np.abs(defl))),
        "tire_defl_rms": float(np.sqrt(np.mean(defl**2))),
        "tire_rebound_peak": float(np.max(defl)),
        "tire_load_ratio_peak": float(np.max(ratio)),
        "lifts_off": airborne > 0.0,
        "airborne_time": float(airborne),
        "stop_contact_time": float(on_stop),
        "topout_contact_time": float(on_top),
        "damper_power_rms": np.nan if power is None else float(np.sqrt(np.mean(np.asarray(power) ** 2))),
        "body_overshoot": np.nan,
        "settling_time": np.nan,
    }
    if step_height is None:
        out["tire_defl_peak"] = np.nan
        return out
    h = step_height
    x1 = np.asarray(samples["x1"])
    outside = np.flatnonzero(np.abs(x1 - h) > SETTLING_BAND * h)
    if outside.size == 0:
        settling = dt
    elif outside[-1] == n - 1:
        settling = np.nan
    else:
        settling = (outside[-1] + 2) * dt  # first sample after the last one outside
    out["body_overshoot"] = float(np.max(x1) / h - 1.0)
    out["settling_time"] = float(settling)
    return out
