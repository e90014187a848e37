"""numba kernel of the frequency-domain sweep (``frequency.py``): per combination of the linear
quarter car, its modes, the peaks of two transmissibilities, and the stationary variances of
its responses to white road velocity, in closed form.

Kernel only: flat float64 arrays in, a preallocated output overwritten; no validation (the
caller checks that the laws are linear and the values physical).

Notation (``model.py``): x1, x2 body and wheel, w the road, u = w' the road velocity, Laplace
variable s.  With y1 = x1 - w, y2 = x2 - w and the state (y1, v1, y2, v2) the quarter car is
y' = A y + B u with A = ``model.state_matrix_into`` (jitted here) and B = (-1, 0, -1, b2/mu).  Its characteristic
polynomial (det(M s^2 + C s + K)) and the transfer functions used here::

    D(s)   = ms*mu*s^4 + (ms*(b1 + b2) + mu*b1)*s^3 + (ms*(k1 + k2) + mu*k1 + b1*b2)*s^2
             + (b1*k2 + k1*b2)*s + k1*k2
    x1''/w = s^2*(b1*s + k1)*(b2*s + k2) / D                         [1/s^2]
    (x1 - x2)/w = -ms*s^2*(b2*s + k2) / D                            [1]
    (x2 - w)/u  = -s*(ms*mu*s^2 + (ms + mu)*(b1*s + k1)) / D          [s]
    (Fs - F)/(Fs*u) = (k2 + b2*s)*(x2 - w)/(Fs*u)                     [s/m]

The poles are the roots of D (Aberth-Ehrlich iteration from the uncoupled body and wheel
modes).  Variances: the state covariance P solves A P + P A^T + q B B^T = 0 (10 unknowns, Gauss
elimination with partial pivoting); the Wk-weighted body acceleration uses the augmented system
(quarter car -> Wk), whose Lyapunov equation is block triangular: with Wk's poles mu_j and
residues r_j (fixed: ``iso2631.wk_poles``, ``frequency.wk_constants``) its solution gives exactly
var(a_w) = -2*sum_j r_j*Wk(-mu_j) * c^T (A + mu_j I)^-1 P c, with c^T y = x1'' (see
``frequency.py`` for the derivation).  Band-limited variances (over 0 <= omega <= omega_c) are
the integral of |H|^2 in closed form by partial fractions over the poles.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from qcar_fast import model

NUMBA_OPTS = {"nogil": True, "cache": True, "error_model": "numpy"}  # no fastmath: closed forms, 1e-6 tests
state_matrix_into = njit(inline="always", **NUMBA_OPTS)(model.state_matrix_into)  # A of the Lyapunov equation

# Output rows of ``frequency_sweep``.
(
    O_BODY_FREQ,  # [Hz] natural frequency of the slower mode
    O_BODY_ZETA,  # [1]
    O_WHEEL_FREQ,  # [Hz]
    O_WHEEL_ZETA,  # [1]
    O_ACC_PEAK,  # [1/s^2] max |x1''/w|
    O_ACC_PEAK_F,  # [Hz]
    O_LOAD_PEAK,  # [1/m] max |(Fs - F)/(Fs*w)|
    O_LOAD_PEAK_F,  # [Hz]
    O_ACC_VAR,  # [m^2/s^4] var(x1'') over all frequencies
    O_ACC_WK_VAR,  # [m^2/s^4] var(a_w)
    O_TRAVEL_VAR,  # [m^2] var(x1 - x2)
    O_DEFL_VAR,  # [m^2] var(x2 - w) over 0..omega_c
    O_LOAD_VAR,  # [1] var((Fs - F)/Fs) over 0..omega_c
) = range(13)
N_OUT = 13

ABERTH_ITERATIONS = 80  # most iterations of the root finder (converges in 5-10 from the modal guesses)
ABERTH_TOL = 1e-15  # relative step at which a root counts as converged
GOLDEN_ITERATIONS = 32  # golden-section steps refining a peak: its bracket (+-6 %) shrinks by 0.618^32 = 2e-7
# A second local maximum of |H|^2 on the grid is refined too when it is within this factor of the
# highest: on a grid 6 % apart a resonance of damping ratio zeta is undersampled in |H|^2 by at most
# 1 + (0.03/zeta)^2, so 4 keeps the choice of the highest peak exact for zeta >= 0.02.
SECOND_PEAK_FACTOR = 4.0
INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0  # 1/golden ratio


@njit(inline="always", **NUMBA_OPTS)
def _poly(c, s):
    """sum_k c[k]*s^k (ascending coefficients), complex s, Horner."""
    out = 0j
    for k in range(c.size - 1, -1, -1):
        out = out * s + c[k]
    return out


@njit(inline="always", **NUMBA_OPTS)
def _dpoly(c, s):
    out = 0j
    for k in range(c.size - 1, 0, -1):
        out = out * s + k * c[k]
    return out


@njit(inline="always", **NUMBA_OPTS)
def _cdiv(a, b):
    """a/b for complex a, b as a*conj(b)/|b|^2: no scaling against overflow (numba's division
    scales, and costs three times as much); the poles' magnitudes here are far from the limits."""
    inv = 1.0 / (b.real * b.real + b.imag * b.imag)
    return complex((a.real * b.real + a.imag * b.imag) * inv, (a.imag * b.real - a.real * b.imag) * inv)


@njit(**NUMBA_OPTS)
def _quad_roots(p, q, z, k):
    """Roots of s^2 + p*s + q into z[k], z[k+1]."""
    disc = 0.25 * p * p - q
    if disc >= 0.0:
        r = math.sqrt(disc)
        z[k] = complex(-0.5 * p - r, 0.0)
        z[k + 1] = complex(-0.5 * p + r, 0.0)
    else:
        r = math.sqrt(-disc)
        z[k] = complex(-0.5 * p, r)
        z[k + 1] = complex(-0.5 * p, -r)


@njit(**NUMBA_OPTS)
def quartic_roots(d, guess_body, guess_wheel, z):
    """The four roots of D(s) (ascending coefficients ``d``, shape (5,)) into ``z``, by the
    Aberth-Ehrlich iteration started from the roots of the two uncoupled mode polynomials
    ``guess_*`` = (p, q) of s^2 + p*s + q, turned slightly off the real axis so that real
    guesses can become complex."""
    _quad_roots(guess_body[0], guess_body[1], z, 0)
    _quad_roots(guess_wheel[0], guess_wheel[1], z, 2)
    for k in range(4):
        z[k] = z[k] * complex(math.cos(0.05 * (k + 1)), math.sin(0.05 * (k + 1)))
    for _ in range(ABERTH_ITERATIONS):
        worst = 0.0
        for k in range(4):
            ratio = _cdiv(_poly(d, z[k]), _dpoly(d, z[k]))
            acc = 0j
            for j in range(4):
                if j != k:
                    acc += _cdiv(1.0 + 0j, z[k] - z[j])
            step = _cdiv(ratio, 1.0 - ratio * acc)
            z[k] -= step
            rel = abs(step) / max(abs(z[k]), 1e-300)
            if rel > worst:
                worst = rel
        if worst < ABERTH_TOL:
            break


@njit(**NUMBA_OPTS)
def modes(z, out4):
    """Split four poles into two modes s^2 + 2*zeta*omega*s + omega^2; write (omega_body,
    zeta_body, omega_wheel, zeta_wheel) into out4, the body mode the one of lower omega.

    A complex pair is one mode; real poles pair among themselves (with four real poles, the
    two slowest and the two fastest)."""
    tol = 1e-9
    n_cplx = 0
    s0 = p0 = s1 = p1 = 0.0
    r0 = r1 = r2 = r3 = 0.0
    n_real = 0
    for k in range(4):
        re = z[k].real
        im = z[k].imag
        if im > tol * abs(z[k]):
            if n_cplx == 0:
                s0 = 2.0 * re
                p0 = re * re + im * im
            else:
                s1 = 2.0 * re
                p1 = re * re + im * im
            n_cplx += 1
        elif im >= -tol * abs(z[k]):
            if n_real == 0:
                r0 = re
            elif n_real == 1:
                r1 = re
            elif n_real == 2:
                r2 = re
            else:
                r3 = re
            n_real += 1
    if n_cplx == 1 and n_real == 2:
        s1 = r0 + r1
        p1 = r0 * r1
    elif n_cplx == 0 and n_real == 4:
        # sort the four (negative) real poles by magnitude: the two slowest, the two fastest
        for _ in range(3):
            if r0 < r1:
                r0, r1 = r1, r0
            if r1 < r2:
                r1, r2 = r2, r1
            if r2 < r3:
                r2, r3 = r3, r2
        s0 = r0 + r1
        p0 = r0 * r1
        s1 = r2 + r3
        p1 = r2 * r3
    elif n_cplx != 2:  # not reached for a real polynomial's converged roots
        for k in range(4):
            out4[k] = np.nan
        return
    w0 = math.sqrt(p0)
    w1 = math.sqrt(p1)
    if w0 <= w1:
        out4[0] = w0
        out4[1] = -s0 / (2.0 * w0)
        out4[2] = w1
        out4[3] = -s1 / (2.0 * w1)
    else:
        out4[0] = w1
        out4[1] = -s1 / (2.0 * w1)
        out4[2] = w0
        out4[3] = -s0 / (2.0 * w0)


@njit(inline="always", **NUMBA_OPTS)
def gains2(omega, den, k1, b1, k2, b2, g0, g1, g2, fs):
    """(|x1''/w|^2 [1/s^4], |(Fs - F)/(Fs*w)|^2 [1/m^2]) at omega [rad/s], in real arithmetic:
    |D(j w)|^2 = (d0 - d2 w^2 + d4 w^4)^2 + w^2 (d1 - d3 w^2)^2, |b s + k|^2 = k^2 + b^2 w^2."""
    w2 = omega * omega
    dr = den[0] - den[2] * w2 + den[4] * w2 * w2
    di = den[1] - den[3] * w2
    inv = w2 * w2 / (dr * dr + w2 * di * di)
    tire = (k2 * k2 + b2 * b2 * w2) * inv
    gr = g0 - g2 * w2
    acc = tire * (k1 * k1 + b1 * b1 * w2)
    load = tire * (gr * gr + w2 * g1 * g1) / (fs * fs)
    return acc, load


@njit(inline="always", **NUMBA_OPTS)
def _gain2(which, omega, den, k1, b1, k2, b2, g0, g1, g2, fs):
    acc, load = gains2(omega, den, k1, b1, k2, b2, g0, g1, g2, fs)
    return acc if which == 0 else load


@njit(**NUMBA_OPTS)
def _refine(which, lo, hi, den, k1, b1, k2, b2, g0, g1, g2, fs):
    """Golden-section search for the maximum of the gain ``which`` on [lo, hi] [rad/s];
    returns (gain^2, omega)."""
    a = lo
    b = hi
    c = b - INV_PHI * (b - a)
    d = a + INV_PHI * (b - a)
    fc = _gain2(which, c, den, k1, b1, k2, b2, g0, g1, g2, fs)
    fd = _gain2(which, d, den, k1, b1, k2, b2, g0, g1, g2, fs)
    for _ in range(GOLDEN_ITERATIONS):
        if fc > fd:
            b = d
            d = c
            fd = fc
            c = b - INV_PHI * (b - a)
            fc = _gain2(which, c, den, k1, b1, k2, b2, g0, g1, g2, fs)
        else:
            a = c
            c = d
            fc = fd
            d = a + INV_PHI * (b - a)
            fd = _gain2(which, d, den, k1, b1, k2, b2, g0, g1, g2, fs)
    x = 0.5 * (a + b)
    fx = _gain2(which, x, den, k1, b1, k2, b2, g0, g1, g2, fs)
    for xe in (lo, hi):  # a maximum at the band's end
        fe = _gain2(which, xe, den, k1, b1, k2, b2, g0, g1, g2, fs)
        if fe > fx:
            fx = fe
            x = xe
    return fx, x


@njit(**NUMBA_OPTS)
def peaks(omega_grid, den, k1, b1, k2, b2, g0, g1, g2, fs, work, out4):
    """Peaks of both gains over the grid's band: (|x1''/w|max, omega, |load/w|max, omega) into out4.

    Both gains are sampled on the log-spaced ``omega_grid`` [rad/s] (into ``work``, shape (2, n));
    for each, the two highest local maxima (an end point counts) are refined by golden-section
    search between their neighbouring grid points (the second only if it is within
    SECOND_PEAK_FACTOR of the first), and the higher wins."""
    n = omega_grid.size
    for i in range(n):
        acc, load = gains2(omega_grid[i], den, k1, b1, k2, b2, g0, g1, g2, fs)
        work[0, i] = acc
        work[1, i] = load
    for which in range(2):
        best = -1.0
        i_best = 0
        second = -1.0
        i_second = -1
        for i in range(n):
            v = work[which, i]
            left = work[which, i - 1] if i > 0 else -1.0
            right = work[which, i + 1] if i + 1 < n else -1.0
            if v >= left and v >= right:
                if v > best:
                    second = best
                    i_second = i_best if best >= 0.0 else -1
                    best = v
                    i_best = i
                elif v > second:
                    second = v
                    i_second = i
        top, x = _refine(
            which,
            omega_grid[max(i_best - 1, 0)],
            omega_grid[min(i_best + 1, n - 1)],
            den,
            k1,
            b1,
            k2,
            b2,
            g0,
            g1,
            g2,
            fs,
        )
        if i_second >= 0 and second * SECOND_PEAK_FACTOR > best:
            top2, x2 = _refine(
                which,
                omega_grid[max(i_second - 1, 0)],
                omega_grid[min(i_second + 1, n - 1)],
                den, k1, b1, k2, b2, g0, g1, g2, fs,
            )  # fmt: skip
            if top2 > top:
                top = top2
                x = x2
        out4[2 * which] = math.sqrt(top)
        out4[2 * which + 1] = x


@njit(**NUMBA_OPTS)
def _solve_real(m, rhs):
    """Solve m x = rhs in place (Gauss elimination, partial pivoting); rhs becomes x."""
    n = rhs.size
    for col in range(n):
        piv = col
        big = abs(m[col, col])
        for r in range(col + 1, n):
            if abs(m[r, col]) > big:
                big = abs(m[r, col])
                piv = r
        if piv != col:
            for c in range(n):
                m[col, c], m[piv, c] = m[piv, c], m[col, c]
            rhs[col], rhs[piv] = rhs[piv], rhs[col]
        inv = 1.0 / m[col, col]
        for r in range(col + 1, n):
            f = m[r, col] * inv
            if f != 0.0:
                for c in range(col, n):
                    m[r, c] -= f * m[col, c]
                rhs[r] -= f * rhs[col]
    for r in range(n - 1, -1, -1):
        acc = rhs[r]
        for c in range(r + 1, n):
            acc -= m[r, c] * rhs[c]
        rhs[r] = acc / m[r, r]


@njit(**NUMBA_OPTS)
def solve_shifted(a, mu, r, y):
    """Solve (A + mu I) y = r for the quarter car's A (rows 0 and 2 are (0, 1, 0, 0) and
    (0, 0, 0, 1)) and complex mu: rows 0 and 2 give y1 = r0 - mu*y0 and y3 = r2 - mu*y2; rows
    1 and 3 then are a 2x2 system in (y0, y2), the dynamic stiffness at s = -mu, solved by
    Cramer's rule (non-singular: -mu is no pole of the quarter car)."""
    m00 = a[1, 0] - mu * (a[1, 1] + mu)
    m01 = a[1, 2] - mu * a[1, 3]
    m10 = a[3, 0] - mu * a[3, 1]
    m11 = a[3, 2] - mu * (a[3, 3] + mu)
    s0 = r[1] - (a[1, 1] + mu) * r[0] - a[1, 3] * r[2]
    s1 = r[3] - a[3, 1] * r[0] - (a[3, 3] + mu) * r[2]
    inv_det = 1.0 / (m00 * m11 - m01 * m10)
    y[0] = (s0 * m11 - m01 * s1) * inv_det
    y[2] = (m00 * s1 - m10 * s0) * inv_det
    y[1] = r[0] - mu * y[0]
    y[3] = r[2] - mu * y[2]


@njit(**NUMBA_OPTS)
def lyapunov4(a, b, p, idx, m, rhs):
    """P (4x4, symmetric) with A P + P A^T + b b^T = 0, into ``p``: the 10 unknowns P[i, j],
    i <= j, from the 10 equations of the upper triangle.  ``idx`` (4x4 int: the unknown of
    P[i, j]), ``m`` (10x10) and ``rhs`` (10) are scratch."""
    k = 0
    for i in range(4):
        for j in range(i, 4):
            idx[i, j] = k
            idx[j, i] = k
            k += 1
    m[:, :] = 0.0
    for i in range(4):
        for j in range(i, 4):
            row = idx[i, j]
            for q in range(4):
                m[row, idx[q, j]] += a[i, q]  # (A P)_ij = sum_q A_iq P_qj
                m[row, idx[i, q]] += a[j, q]  # (P A^T)_ij = sum_q P_iq A_jq
            rhs[row] = -b[i] * b[j]
    _solve_real(m, rhs)
    for i in range(4):
        for j in range(4):
            p[i, j] = rhs[idx[i, j]]


@njit(**NUMBA_OPTS)
def band_logs(z, omega_c, e, f):
    """E_k = -j (log(jW - z_k) - log(-z_k)) and F_k = j (log(-jW - z_k) - log(-z_k)), W = omega_c,
    into e and f: the integrals over 0..W of 1/(j w - z_k) and 1/(-j w - z_k) (principal
    logarithms: their arguments stay in the right half-plane, Re(-z_k) > 0)."""
    jw = complex(0.0, omega_c)
    for k in range(4):
        lz = np.log(-z[k])
        e[k] = complex(0.0, -1.0) * (np.log(jw - z[k]) - lz)
        f[k] = complex(0.0, 1.0) * (np.log(-jw - z[k]) - lz)


@njit(**NUMBA_OPTS)
def band_variance(num, den, z, e, f, omega_c, r):
    """(1/pi) * integral_0^W |num(j w)/den(j w)|^2 dw, W = omega_c: the variance over 0..W of the
    response to white noise of unit two-sided intensity, by partial fractions over the poles z
    (simple roots of den; ``e``, ``f`` from ``band_logs``; ``r`` scratch): H = D + sum_k
    r_k/(s - z_k), r_k = num(z_k)/den'(z_k), and

        integral_0^W |H|^2 = D^2 W + D sum_k r_k (E_k + F_k) + sum_{k,l} r_k r_l/(-z_k - z_l) (E_k + F_l).
    """
    nd = den.size - 1
    dfeed = num[nd] / den[nd] if num.size == den.size else 0.0
    for k in range(4):
        r[k] = _poly(num, z[k]) / _dpoly(den, z[k])
    total = complex(dfeed * dfeed * omega_c, 0.0)
    for k in range(4):
        total += dfeed * r[k] * (e[k] + f[k])
        for m in range(4):
            total += r[k] * r[m] / (-z[k] - z[m]) * (e[k] + f[m])
    return total.real / math.pi


SWEEP_BLOCK = 256  # combinations per parallel task (scratch arrays are allocated once per task)


@njit(parallel=True, **NUMBA_OPTS)
def frequency_sweep(ms, mu, k1, k2, b1, b2, q, omega_c, fs, omega_grid, wk_poles, wk_weights, random_road, out):
    """Every row of ``out`` (shape (N_OUT, n)) for combinations i = 0..n-1.

    Parameters
    ----------
    ms, mu, k1, k2, b1, b2 : ndarray, shape (n,)
        Vehicle parameters [kg, N/m, N*s/m].
    q : ndarray, shape (n,)
        Two-sided intensity of the white road velocity [m^2/s] (variances scale with it).
    omega_c : ndarray, shape (n,)
        Upper limit of the band-limited variances [rad/s].
    fs : ndarray, shape (n,)
        Static tire load [N].
    omega_grid : ndarray
        Log-spaced angular frequencies of the peak search [rad/s].
    wk_poles, wk_weights : ndarray, complex, shape (8,)
        Wk's poles mu_j [1/s] and -2*r_j*Wk(-mu_j) [1/s].
    random_road : bool
        Compute the variance rows (else they are NaN).
    """
    n = ms.size
    n_blocks = (n + SWEEP_BLOCK - 1) // SWEEP_BLOCK
    for blk in prange(n_blocks):
        den = np.empty(5)
        z = np.empty(4, dtype=np.complex128)
        gb = np.empty(2)
        gw = np.empty(2)
        res = np.empty(4)
        work = np.empty((2, omega_grid.size))
        a = np.empty((4, 4))
        bvec = np.empty(4)
        p = np.empty((4, 4))
        idx = np.empty((4, 4), dtype=np.int64)
        m10 = np.empty((10, 10))
        r10 = np.empty(10)
        pc = np.empty(4)
        rhs = np.empty(4, dtype=np.complex128)
        defl = np.zeros(4)
        load_u = np.zeros(5)
        e4 = np.empty(4, dtype=np.complex128)
        f4 = np.empty(4, dtype=np.complex128)
        r4 = np.empty(4, dtype=np.complex128)
        for i in range(blk * SWEEP_BLOCK, min(n, (blk + 1) * SWEEP_BLOCK)):
            m_s = ms[i]
            m_u = mu[i]
            c1 = k1[i]
            c2 = k2[i]
            d1 = b1[i]
            d2 = b2[i]
            den[0] = c1 * c2
            den[1] = d1 * c2 + c1 * d2
            den[2] = m_s * (c1 + c2) + m_u * c1 + d1 * d2
            den[3] = m_s * (d1 + d2) + m_u * d1
            den[4] = m_s * m_u
            gb[0] = d1 / m_s  # uncoupled body: s^2 + b1/ms s + k1 k2/((k1 + k2) ms)
            gb[1] = c1 * c2 / ((c1 + c2) * m_s)
            gw[0] = (d1 + d2) / m_u  # uncoupled wheel: s^2 + (b1 + b2)/mu s + (k1 + k2)/mu
            gw[1] = (c1 + c2) / m_u
            quartic_roots(den, gb, gw, z)
            modes(z, res)
            out[O_BODY_FREQ, i] = res[0] / (2.0 * math.pi)
            out[O_BODY_ZETA, i] = res[1]
            out[O_WHEEL_FREQ, i] = res[2] / (2.0 * math.pi)
            out[O_WHEEL_ZETA, i] = res[3]
            # g(s) = ms mu s^2 + (ms + mu)(b1 s + k1): (x2 - w)/u = -s g/D
            g0 = (m_s + m_u) * c1
            g1 = (m_s + m_u) * d1
            g2 = m_s * m_u
            peaks(omega_grid, den, c1, d1, c2, d2, g0, g1, g2, fs[i], work, res)
            out[O_ACC_PEAK, i] = res[0]
            out[O_ACC_PEAK_F, i] = res[1] / (2.0 * math.pi)
            out[O_LOAD_PEAK, i] = res[2]
            out[O_LOAD_PEAK_F, i] = res[3] / (2.0 * math.pi)
            if not random_road:
                for row in range(O_ACC_VAR, N_OUT):
                    out[row, i] = np.nan
                continue
            state_matrix_into(m_s, m_u, c1, c2, d1, d2, a)
            sq = math.sqrt(q[i])
            bvec[0] = -sq
            bvec[1] = 0.0
            bvec[2] = -sq
            bvec[3] = sq * d2 / m_u
            lyapunov4(a, bvec, p, idx, m10, r10)
            var_acc = 0.0
            for r_ in range(4):
                acc_ = 0.0
                for c_ in range(4):
                    acc_ += p[r_, c_] * a[1, c_]
                pc[r_] = acc_
                var_acc += a[1, r_] * acc_
            out[O_ACC_VAR, i] = var_acc
            out[O_TRAVEL_VAR, i] = p[0, 0] - 2.0 * p[0, 2] + p[2, 2]
            # a_w: -2 sum_j r_j Wk(-mu_j) c^T (A + mu_j I)^-1 P c, conjugate pairs in wk_poles
            var_wk = 0.0
            for j in range(wk_poles.size):
                if wk_poles[j].imag < 0.0:
                    continue  # its conjugate gives the conjugate term
                solve_shifted(a, wk_poles[j], pc, rhs)
                t = 0j
                for r_ in range(4):
                    t += a[1, r_] * rhs[r_]
                var_wk += 2.0 * (wk_weights[j] * t).real
            out[O_ACC_WK_VAR, i] = var_wk
            # band-limited: (x2 - w)/u = -s g(s)/D, (Fs - F)/(Fs u) = (k2 + b2 s)(x2 - w)/(Fs u)
            defl[0] = 0.0
            defl[1] = -g0
            defl[2] = -g1
            defl[3] = -g2
            band_logs(z, omega_c[i], e4, f4)
            out[O_DEFL_VAR, i] = q[i] * band_variance(defl, den, z, e4, f4, omega_c[i], r4)
            inv_fs = 1.0 / fs[i]
            load_u[:] = 0.0
            for k in range(4):
                load_u[k] += c2 * defl[k] * inv_fs
                load_u[k + 1] += d2 * defl[k] * inv_fs
            out[O_LOAD_VAR, i] = q[i] * band_variance(load_u, den, z, e4, f4, omega_c[i], r4)
