"""ISO 2631-1 whole-body vibration: the Wk frequency weighting (vertical, seated) and the
metrics of a weighted acceleration signal (a_w, VDV, MTVV, crest factor).

The weighting is the analogue transfer function of ISO 2631-1:1997, Annex A (the same
parameters as ISO 8041-1, Table 3.1 of the Larson Davis HVM200 manual): a product of four
second-order sections, with s = j*2*pi*f and w_i = 2*pi*f_i::

    band-limiting high-pass  Hh(s) = s^2 / (s^2 + w1*s/Q1 + w1^2)            f1 = 0.4 Hz, Q1 = 1/sqrt2
    band-limiting low-pass   Hl(s) = w2^2 / (s^2 + w2*s/Q2 + w2^2)          f2 = 100 Hz, Q2 = 1/sqrt2
    a-v transition           Ht(s) = (1 + s/w3) / (1 + s/(Q4*w4) + (s/w4)^2)  f3 = f4 = 12.5 Hz, Q4 = 0.63
    upward step              Hs(s) = (1 + s/(Q5*w5) + (s/w5)^2) / (1 + s/(Q6*w6) + (s/w6)^2) * (w5/w6)^2
                                                                       f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91
    Wk(s) = Hh*Hl*Ht*Hs

Three forms of it: ``wk_response``/``wk_magnitude`` (the formula above, exact);
``wk_state_space`` (A, B, C, D), an 8-state realisation of the same function for Lyapunov
augmentation (``frequency.py``); ``wk_sos`` (biquad sections for a sampled signal, what a
time-domain kernel runs per lane, 4 sections = 8 states, 20 multiply-adds a sample).

The discretisation (``wk_sos``) is the bilinear (Tustin) transform of each section with the
frequency prewarped to that section's own pole frequency, so that each section's corner and
resonance land at the right frequency.  Tustin keeps every section stable and second order
(a biquad is 5 multiply-adds), and beside the exact exp(A*dt) (first-order-hold) discretisation
of each section it was measured (``discretisation_error``) the more accurate at dt = 1 ms:
see ``DISCRETISATION_NOTE``.

Metrics of a sampled weighted signal a_w(t_k), t_k = k*dt (ISO 2631-1:1997 clause 6):
``aw_rms`` (6.1, eq. 1), ``vdv`` = (sum a_w^4*dt)^(1/4) (6.3.2, eq. 5: the fourth-power
integral, not a root-mean-quad), ``running_rms``/``mtvv`` (6.3.1, eqs. 2-4, the exponential
form with tau = 1 s), ``crest_factor`` (6.2.1: peak over RMS).

This module is numpy/scipy only.  It simulates nothing and runs in no kernel itself (the
time-domain engine's per-lane filter is the integrator's, ``kernels/``); it does not read or
write files.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
import scipy.signal

# ISO 2631-1:1997 Annex A (Table A.2), weighting Wk: frequencies [Hz] and quality factors [1].
F1, Q1 = 0.4, 1.0 / math.sqrt(2.0)  # band-limiting high-pass (2nd-order Butterworth)
F2, Q2 = 100.0, 1.0 / math.sqrt(2.0)  # band-limiting low-pass (2nd-order Butterworth)
F3, F4, Q4 = 12.5, 12.5, 0.63  # acceleration-velocity transition
F5, Q5, F6, Q6 = 2.37, 0.91, 3.35, 0.91  # upward step
MTVV_TAU = 1.0  # integration time tau of the running RMS for the MTVV [s] (ISO 2631-1 6.3.1)

# ISO 2631-1:1997 Table 3, column Wk: the weighting factor (x 1000 in the standard) at the
# one-third-octave bands x = -10 .. 26, 0.1 .. 400 Hz.  The formula reproduces the table at the
# nominal centre frequencies (within 0.3 %, measured), not at the exact ones 10^(x/10) (up to
# 2.5 % off where Wk is steep), so the nominal ones are the table's.
WK_TABLE = (
    np.array(
        [31.2, 48.6, 79.0, 121.0, 182.0, 263.0, 352.0, 418.0, 459.0, 477.0, 482.0, 484.0, 494.0]
        + [531.0, 631.0, 804.0, 967.0, 1039.0, 1054.0, 1036.0, 988.0, 902.0, 768.0, 636.0, 513.0]
        + [405.0, 314.0, 246.0, 186.0, 132.0, 88.7, 54.0, 28.5, 15.2, 7.90, 3.98, 1.95]
    )
    / 1000.0
)
WK_TABLE_FREQS = np.array(  # nominal one-third-octave centre frequencies [Hz] (IEC 61260)
    [0.1, 0.125, 0.16, 0.2, 0.25, 0.315, 0.4, 0.5, 0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3]
    + [8.0, 10.0, 12.5, 16.0, 20.0, 25.0, 31.5, 40.0, 50.0, 63.0, 80.0, 100.0, 125.0, 160.0, 200.0, 250.0]
    + [315.0, 400.0]
)
NOMINAL_BAND = (0.5, 80.0)  # [Hz] the standard's frequency range for health and comfort (6.4.1)
MAX_ERROR = 0.02  # [1] largest |Wk_d|/|Wk| - 1 over NOMINAL_BAND a weighted run accepts (dt = 1 ms: 1.4 %)

DISCRETISATION_NOTE = (
    "Tustin per section, prewarped at the section's pole frequency; at dt = 1 ms its magnitude differs "
    "from the analogue Wk by at most 0.065 % over 0.5-20 Hz, 1.4 % up to 80 Hz and 3.3 % at 100 Hz (the "
    "exact exp(A*dt) first-order-hold sections: 0.26 %, 4.2 % and 6.5 %); the error falls as dt^2"
)


def _sections() -> list[tuple[np.ndarray, float, float]]:
    """The four analogue sections as (numerator [n2, n1, n0], pole frequency w [rad/s], Q):
    H(s) = (n2*s^2 + n1*s + n0) / (s^2 + (w/Q)*s + w^2)."""
    w1, w2, w3, w4, w5, w6 = (2.0 * math.pi * f for f in (F1, F2, F3, F4, F5, F6))
    return [
        (np.array([1.0, 0.0, 0.0]), w1, Q1),  # high-pass
        (np.array([0.0, 0.0, w2 * w2]), w2, Q2),  # low-pass
        (np.array([0.0, w4 * w4 / w3, w4 * w4]), w4, Q4),  # a-v transition, (1 + s/w3)*w4^2 / den
        (np.array([1.0, w5 / Q5, w5 * w5]), w6, Q6),  # upward step, (w5/w6)^2*(1 + s/(Q5*w5) + (s/w5)^2)*w6^2 / den
    ]


def wk_response(f: np.ndarray | float) -> np.ndarray:
    """Wk(j*2*pi*f), complex [1], the analogue weighting of Annex A at frequencies f [Hz]."""
    return wk_laplace(2j * math.pi * np.asarray(f, dtype=np.float64))


def wk_laplace(s: np.ndarray | complex) -> np.ndarray:
    """Wk(s) [1] at complex s [1/s] (the product of the four sections)."""
    s = np.asarray(s, dtype=np.complex128)
    out = np.ones_like(s)
    for num, w, q in _sections():
        out = out * (num[0] * s * s + num[1] * s + num[2]) / (s * s + (w / q) * s + w * w)
    return out


def wk_magnitude(f: np.ndarray | float) -> np.ndarray:
    """|Wk(f)| [1] at frequencies f [Hz] (ISO 2631-1 Annex A)."""
    return np.abs(wk_response(f))


def wk_state_space() -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """An 8-state realisation (A, B, C, D) of Wk: x' = A x + B u, y = C x + D u.

    Each section is realised in scaled coordinates (x_a = w^2/den * u, x_b = w*s/den * u, so
    every entry of A is of the order of that section's w), the sections in series high-pass,
    step, transition, low-pass.  Wk is strictly proper (relative degree 3), so D = 0.

    Returns
    -------
    a : ndarray, shape (8, 8)   [1/s]
    b : ndarray, shape (8,)     [1/s]
    c : ndarray, shape (8,)     [1]
    d : float                   [1]
    """
    blocks = []
    for num, w, q in _sections():
        a = np.array([[0.0, w], [-w, -w / q]])
        b = np.array([0.0, w])
        n2, n1, n0 = num
        c = np.array([(n0 - n2 * w * w) / (w * w), (n1 - n2 * w / q) / w])
        blocks.append((a, b, c, float(n2)))
    order = [blocks[0], blocks[3], blocks[2], blocks[1]]  # high-pass, step, transition, low-pass
    a_all = np.zeros((0, 0))
    b_all = np.zeros(0)
    c_all = np.zeros(0)
    d_all = 1.0
    for a, b, c, d in order:  # u -> [previous cascade] -> y_prev -> this section
        n = a_all.shape[0]
        new_a = np.zeros((n + 2, n + 2))
        new_a[:n, :n] = a_all
        new_a[n:, :n] = np.outer(b, c_all)
        new_a[n:, n:] = a
        b_all = np.concatenate([b_all, b * d_all])
        c_all = np.concatenate([d * c_all, c])
        d_all = d * d_all
        a_all = new_a
    return a_all, b_all, c_all, d_all


def _prewarped(w: float, dt: float) -> float:
    return 2.0 / dt * math.tan(w * dt / 2.0)


def wk_poles() -> tuple[np.ndarray, np.ndarray]:
    """Poles p_j [1/s] of Wk (four complex-conjugate pairs, one per section) and its residues
    r_j = lim (s - p_j)*Wk(s) [1/s] there, so that Wk(s) = sum_j r_j/(s - p_j)."""
    poles, residues = [], []
    sections = _sections()
    for i, (num, w, q) in enumerate(sections):
        for p in np.roots([1.0, w / q, w * w]).astype(complex):
            r = (num[0] * p * p + num[1] * p + num[2]) / (2.0 * p + w / q)
            for k, (num_k, w_k, q_k) in enumerate(sections):
                if k != i:
                    r *= (num_k[0] * p * p + num_k[1] * p + num_k[2]) / (p * p + (w_k / q_k) * p + w_k * w_k)
            poles.append(p)
            residues.append(r)
    return np.array(poles), np.array(residues)


def wk_sos(dt: float) -> np.ndarray:
    """Wk for a signal sampled every dt [s], as second-order sections (``scipy.signal.sosfilt``
    layout: rows [b0, b1, b2, 1, a1, a2], in the order high-pass, low-pass, transition, step).

    Each analogue section's s is replaced by (2/dt)*(z - 1)/(z + 1)*(w/w_p), with w_p the
    prewarped 2/dt*tan(w*dt/2) of its pole frequency w (Tustin with prewarping).
    """
    if not (math.isfinite(dt) and 0.0 < dt):
        raise ValueError(f"dt = {dt} s: must be a finite number > 0")
    if math.pi * F2 * dt >= math.pi / 2.0 * 0.9:
        raise ValueError(f"dt = {dt} s is too coarse for the 100 Hz band limit of Wk (needs dt < {0.45 / F2:.4g} s)")
    rows = []
    for num, w, q in _sections():
        k = _prewarped(w, dt) / w  # maps analogue w onto the prewarped frequency: s -> s/k
        b, a = scipy.signal.bilinear(
            num * np.array([1.0 / k**2, 1.0 / k, 1.0]), [1.0 / k**2, w / q / k, w * w], 1.0 / dt
        )
        b = np.pad(b, (3 - len(b), 0))
        rows.append(np.concatenate([b / a[0], a / a[0]]))
    return np.array(rows)


def wk_foh(dt: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The alternative discretisation: each section by exp(A*dt) for a piecewise-linear input
    (first-order hold, scipy's ``cont2discrete(method="foh")``), as (b, a) per section; for the
    accuracy comparison in ``discretisation_error``."""
    out = []
    for num, w, q in _sections():
        with warnings.catch_warnings():  # scipy warns about the leading zeros of the low-pass numerator
            warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
            bd, ad, _ = scipy.signal.cont2discrete((num, [1.0, w / q, w * w]), dt, method="foh")
        out.append((np.ravel(bd), ad))
    return out


def discrete_response(f: np.ndarray | float, dt: float, method: str = "tustin") -> np.ndarray:
    """Frequency response [1] of the discretised Wk at f [Hz] (``method`` "tustin" = ``wk_sos``,
    or "foh")."""
    f = np.asarray(f, dtype=np.float64)
    if method == "tustin":
        _, h = scipy.signal.sosfreqz(wk_sos(dt), worN=f, fs=1.0 / dt)
        return h
    h = np.ones(f.shape, dtype=complex)
    for b, a in wk_foh(dt):
        h = h * scipy.signal.freqz(b, a, worN=f, fs=1.0 / dt)[1]
    return h


def discretisation_error(dt: float, f_lo: float, f_hi: float, method: str = "tustin", n: int = 2001) -> float:
    """Largest relative magnitude error max | |Wk_d(f)|/|Wk(f)| - 1 | over [f_lo, f_hi] Hz."""
    f = np.geomspace(f_lo, f_hi, n)
    return float(np.max(np.abs(np.abs(discrete_response(f, dt, method)) / wk_magnitude(f) - 1.0)))


def worst_error(
    dt: float, f_lo: float = NOMINAL_BAND[0], f_hi: float = NOMINAL_BAND[1], n: int = 2001
) -> tuple[float, float]:
    """The largest relative magnitude error of ``wk_sos(dt)`` against the analogue Wk over
    [f_lo, f_hi] Hz and the frequency [Hz] where it is (``discretisation_error`` and where)."""
    f = np.geomspace(f_lo, f_hi, n)
    err = np.abs(np.abs(discrete_response(f, dt)) / wk_magnitude(f) - 1.0)
    i = int(np.argmax(err))
    return float(err[i]), float(f[i])


@functools.lru_cache(maxsize=8)
def max_dt(tolerance: float = MAX_ERROR, f_lo: float = NOMINAL_BAND[0], f_hi: float = NOMINAL_BAND[1]) -> float:
    """The largest step dt [s] whose ``wk_sos(dt)`` stays within ``tolerance`` [1] of the analogue
    Wk over [f_lo, f_hi] Hz (the error grows monotonically with dt, as dt^2 for small dt: bisection
    on a log scale between 1 us and the coarsest step ``wk_sos`` accepts, to 0.1 %)."""
    lo, hi = 1e-6, 0.45 / F2 * (1.0 - 1e-9)
    if discretisation_error(hi, f_lo, f_hi) <= tolerance:
        return hi
    while hi / lo > 1.001:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if discretisation_error(mid, f_lo, f_hi) <= tolerance else (lo, mid)
    return lo


def check_dt(dt: float, tolerance: float = MAX_ERROR) -> None:
    """Refuse (``ValueError``, one line) a step dt [s] at which ``wk_sos`` is more than ``tolerance``
    off the analogue Wk somewhere in the standard's band 0.5-80 Hz (``NOMINAL_BAND``)."""
    limit = max_dt(tolerance)
    if dt <= limit:
        return
    digits = 2 - math.floor(math.log10(limit * 1e3))  # three significant figures, rounded down
    shown = math.floor(limit * 1e3 * 10**digits) / 10**digits
    need = f"the ISO 2631-1 metrics need dt <= {shown:g} ms (Wk within {tolerance:.0%} over 0.5-80 Hz)"
    try:
        err, f = worst_error(dt)
    except ValueError:  # beyond what wk_sos discretises at all
        raise ValueError(f"dt = {dt * 1e3:.3g} ms is too coarse for the Wk weighting; {need}") from None
    raise ValueError(f"dt = {dt * 1e3:.3g} ms: the discretised Wk is {err:.1%} off at {f:.3g} Hz; {need}")


def weight(acc: np.ndarray, dt: float) -> np.ndarray:
    """a_w: the acceleration samples ``acc`` [m/s^2], taken every dt [s], through ``wk_sos``
    from rest (zero initial state); shape as ``acc`` (time on the last axis)."""
    return scipy.signal.sosfilt(wk_sos(dt), np.asarray(acc, dtype=np.float64), axis=-1)


def aw_rms(aw: np.ndarray) -> float:
    """Weighted RMS acceleration a_w = sqrt(mean(a_w(t_k)^2)) [m/s^2] (ISO 2631-1 eq. 1)."""
    aw = np.asarray(aw, dtype=np.float64)
    return float(np.sqrt(np.mean(aw * aw)))


def vdv(aw: np.ndarray, dt: float) -> float:
    """Vibration dose value (sum a_w(t_k)^4 * dt)^(1/4) [m/s^1.75] (ISO 2631-1 eq. 5): the fourth
    root of the integral of the fourth power over the whole signal, which grows with its
    duration T as T^(1/4); not a root-mean-quad (mean instead of integral)."""
    aw = np.asarray(aw, dtype=np.float64)
    return float(np.sum(aw**4) * dt) ** 0.25


def running_rms(aw: np.ndarray, dt: float, tau: float = MTVV_TAU) -> np.ndarray:
    """Exponential running RMS [m/s^2] (ISO 2631-1 eq. 3):
    a_w(t0) = sqrt(1/tau * integral_{-inf}^{t0} a_w(t)^2 * exp((t - t0)/tau) dt),
    with a_w = 0 before the first sample and a_w^2 held at a_w(t_k)^2 over (t_{k-1}, t_k], so the
    recursion e_k = alpha*e_{k-1} + (1 - alpha)*a_w(t_k)^2, alpha = exp(-dt/tau), is exact."""
    aw = np.asarray(aw, dtype=np.float64)
    alpha = math.exp(-dt / tau)
    e = scipy.signal.lfilter([1.0 - alpha], [1.0, -alpha], aw * aw)
    return np.sqrt(e)


def mtvv(aw: np.ndarray, dt: float, tau: float = MTVV_TAU) -> float:
    """Maximum transient vibration value, max over t0 of ``running_rms`` [m/s^2] (ISO 2631-1 eq. 4)."""
    return float(np.max(running_rms(aw, dt, tau)))


def crest_factor(aw: np.ndarray) -> float:
    """Crest factor max|a_w| / a_w_rms [1] (ISO 2631-1 6.2.1)."""
    aw = np.asarray(aw, dtype=np.float64)
    return float(np.max(np.abs(aw)) / aw_rms(aw))
