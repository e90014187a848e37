"""The sweep kernels' working block: its rows, the lanes' set-up, the metrics' accumulation and
the stage functions every RK4 kernel shares (``slopes``, ``mode_code``).

Kernels only: flat arrays and scalars in, preallocated outputs overwritten in place; no I/O,
no validation (``model.py`` and ``engine.py`` do that before a kernel is called) and no
allocation inside the time loop.  The physics is ``laws.lane_slopes``, a plain function jitted
here; the metric rows are ``metrics.KERNEL_ROWS``.  The entry points are in ``cpu.py`` (RK4),
``located.py`` (its switch location) and ``matrix.py`` (the step matrices).

Blocks.  The sweep kernels integrate BLOCK combinations side by side: the innermost loop runs
over the lanes of a block, inside the time loop, so that LLVM turns it into SIMD instructions.
The block's working set lives in one 2-D array ``work[row, lane]``: a single allocation lets
LLVM prove the rows do not alias, which separate arrays did not (measured: 1e8
combination-steps/s with separate arrays, 6e8-9e8 with one).  The slopes of an RK4 step's
first stage are the accelerations at the sample it starts from, so the metrics of sample k are
taken from step k+1's first stage instead of being computed again (measured +20 %).

Alignment.  Every kernel gets its working array from ``block_work`` (and every new kernel
must: ``tests/test_alignment.py`` holds each to it).  numba aligns arrays to 32 bytes only, so a
plain ``np.zeros((rows, BLOCK))`` starts on a 64-byte boundary in some processes and not in
others, and with 512-bit vectors every row then straddles cache lines: the same call ran at
1.2e9 or 0.9e9 combination-steps/s depending on the process.  ``block_work`` over-allocates
each row by LANE_PAD columns and returns the first column ``lane0`` at a 64-byte boundary; rows
are ROW_LANES long, a multiple of 64 bytes in float64 and float32, so every row's lane0 is
aligned too.  It stays one local allocation with a compile-time row length: LLVM keeps its
no-alias proof and vectorises (a row length depending on the dtype at run time, an array
passed in from outside, or a slice + reshape of an aligned buffer each lost the vectorisation,
1-2e8).

The sweep kernels are generic in precision: float32 inputs give float32 arithmetic, so no
float literal appears in a time loop (it would promote float32 to float64); half and sixth
steps come in as arguments of the inputs' type, and 2*x is written x + x (exact either way).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from qcar_fast import laws, model
from qcar_fast.kernel_flags import KernelFlags
from qcar_fast.metrics import KERNEL_ROWS

# One place for numba options.  fastmath: no NaN/inf/signed-zero semantics (vector max),
# contraction to FMA, and reassociation (+10-20 % measured by benchmarks/bench_kernel_options.py,
# reference tests unchanged); not the approximate-function and reciprocal flags, which would
# trade accuracy in sqrt and division for nothing measurable.  Reassociation changes the last
# bits against the order written, but every lane of every block runs the same vector code (a
# block is a whole number of vectors), so results still do not depend on the chunk or the
# thread count.  No value in a kernel may be infinite (``NO_STOP_GAP`` is finite for this).
FASTMATH = {"nnan", "ninf", "nsz", "contract", "reassoc"}
NUMBA_OPTS = {"nogil": True, "cache": True, "fastmath": FASTMATH, "error_model": "numpy"}

BLOCK = 32  # combinations side by side; 32 and 64 measured best here, 16 10 % slower, 8 did not vectorise
ALIGN = 64  # [bytes] alignment of every working-array row: a cache line, one 512-bit vector
LANE_PAD = ALIGN // 4  # spare columns per row: enough to shift a float32 (4-byte) row to ALIGN
ROW_LANES = BLOCK + LANE_PAD  # columns per row: 384 bytes in float64, 192 in float32, both k*ALIGN
NO_STOP_GAP = 1e30  # [m] gap of a lane without a bump stop: never reached, and finite (fastmath ninf)

# Rows of the sweep kernels' working array, declared once by name; the row constants below are
# positions in this tuple (module-level integers, so numba compiles them as constants) and a new
# row is one more name here, without renumbering.
WORK_ROWS = (
    "y1", "v1", "y2", "v2",  # state in the shifted frame: body and wheel [m], velocities [m/s]
    "ka", "ca", "kb", "cb", "tb", "tc",  # k1/ms, b1/ms, k1/mu, b1/mu, k2/mu, b2/mu
    "rr", "gap", "ksa", "ksb", "fsm",  # rebound ratio, stop gap [m], k_stop/ms, k_stop/mu, Fs/mu
    "band",  # settling band half-width [m]
    "acc_max", "acc_sq", "travel_max", "defl_max", "defl_min", "defl_sq",  # the metrics' accumulators
    "load_max", "y1_max", "last_out", "air", "on_stop",
    *(f"wk{i}" for i in range(8)),  # ISO 2631-1 Wk: the states of its four second-order sections
    "aw_sq", "aw_4", "aw_max", "mt_e", "mt_max", "load_sq", "travel_sq",
    "ims", "imu", "dsc", "cmin", "cmax", "hv1", "hv2", "k3", "tgap", "tk",  # the optional laws (laws.lane_slopes' q)
    "dpow_sq", "on_top",  # sum of (D*s'/ms)^2, samples on the top-out stop
)  # fmt: skip
_ROW = {name: i for i, name in enumerate(WORK_ROWS)}
Y1, V1, Y2, V2 = _ROW["y1"], _ROW["v1"], _ROW["y2"], _ROW["v2"]
KA, CA, KB, CB, TB, TC = _ROW["ka"], _ROW["ca"], _ROW["kb"], _ROW["cb"], _ROW["tb"], _ROW["tc"]
RR, GAP, KSA, KSB, FSM = _ROW["rr"], _ROW["gap"], _ROW["ksa"], _ROW["ksb"], _ROW["fsm"]
BAND = _ROW["band"]
ACC_MAX, ACC_SQ, TRAVEL_MAX = _ROW["acc_max"], _ROW["acc_sq"], _ROW["travel_max"]
DEFL_MAX, DEFL_MIN, DEFL_SQ = _ROW["defl_max"], _ROW["defl_min"], _ROW["defl_sq"]
LOAD_MAX, Y1_MAX, LAST_OUT = _ROW["load_max"], _ROW["y1_max"], _ROW["last_out"]
AIR, ON_STOP = _ROW["air"], _ROW["on_stop"]
W0 = _ROW["wk0"]  # rows W0 .. W0 + 7 hold the Wk sections' states
AW_SQ, AW_4, AW_MAX, MT_E, MT_MAX = _ROW["aw_sq"], _ROW["aw_4"], _ROW["aw_max"], _ROW["mt_e"], _ROW["mt_max"]
LOAD_SQ, TRAVEL_SQ = _ROW["load_sq"], _ROW["travel_sq"]
IMS, IMU, DSC, CMIN, CMAX = _ROW["ims"], _ROW["imu"], _ROW["dsc"], _ROW["cmin"], _ROW["cmax"]
HV1, HV2, K3, TGAP, TK = _ROW["hv1"], _ROW["hv2"], _ROW["k3"], _ROW["tgap"], _ROW["tk"]
DPOW_SQ, ON_TOP = _ROW["dpow_sq"], _ROW["on_top"]
N_WORK = len(WORK_ROWS)
N_WK = 22  # the Wk tuple: 4 sections x (b0, b1, b2, a1, a2), then alpha = exp(-dt/tau), 1 - alpha
# The switch-located kernels (``located``) keep two copies of the state, rows Y1 .. V2 (A) and
# B = N_WORK .. N_WORK + 3 in the same order, and alternate: a step reads one and writes the other,
# so the state a step started from is still there if the step must be taken again, at no extra
# store (saving it cost 0.55x -> 0.8x).  Row SWITCHED: how many of the step's stages and its end
# were on another side of a switch than its start (0: none).
B = N_WORK  # offset of the second state copy
SWITCHED = N_WORK + 4
N_WORK_LOCATED = N_WORK + 5

# Output rows, as compile-time constants: positions of the names in metrics.KERNEL_ROWS.
_OUT = {name: i for i, name in enumerate(KERNEL_ROWS)}
O_ACC_PEAK, O_ACC_RMS, O_TRAVEL = _OUT["body_acc_peak"], _OUT["body_acc_rms"], _OUT["susp_travel_peak"]
O_DEFL_PEAK, O_DEFL_RMS, O_REBOUND = _OUT["tire_defl_peak"], _OUT["tire_defl_rms"], _OUT["tire_rebound_peak"]
O_LOAD, O_OVERSHOOT, O_LAST_OUT = _OUT["tire_load_ratio_peak"], _OUT["body_overshoot"], _OUT["last_outside_step"]
O_AIR, O_STOP, O_TOP = _OUT["airborne_samples"], _OUT["stop_samples"], _OUT["topout_samples"]
O_DPOW = _OUT["damper_power_rms"]
O_AW_SQ, O_AW_4, O_AW_MAX, O_MT_MAX = _OUT["aw_sq_sum"], _OUT["aw4_sum"], _OUT["aw_peak"], _OUT["mtvv_sq"]
O_LOAD_SQ, O_TRAVEL_SQ = _OUT["load_ratio_sq_sum"], _OUT["susp_travel_sq_sum"]
# Rows of the force laws' input array ``law`` (shape (N_LAW, n)): the law axes in the order of
# ``model.KERNEL_LAW_AXES`` (each a parameter of model.PARAMETERS), positions looked up by name.
LAW_COLUMNS = model.KERNEL_LAW_AXES
_LAW = {name: i for i, name in enumerate(LAW_COLUMNS)}
L_RR, L_STOP_GAP, L_STOP_K, L_SCALE = _LAW["rebound_ratio"], _LAW["stop_gap"], _LAW["stop_k"], _LAW["damper_scale"]
L_CSKY, L_CGROUND, L_CMIN, L_CMAX = _LAW["c_sky"], _LAW["c_ground"], _LAW["c_min"], _LAW["c_max"]
L_K3, L_TGAP, L_TK = _LAW["stop_k3"], _LAW["topout_gap"], _LAW["topout_k"]
N_LAW = len(LAW_COLUMNS)


def law_array(n: int, dtype: type = np.float64, **values: float) -> np.ndarray:
    """A kernel's ``law`` input for n combinations: every law off (the paper's laws: rebound
    ratio 1, no stops, ``model.LAW_OFF``) except the axes given in ``values``."""
    off = {name: model.PARAMETERS[name].default[0] for name in model.LAW_AXES} | model.LAW_OFF
    unknown = set(values) - set(off)
    if unknown:
        raise ValueError(f"not a law axis: {sorted(unknown)}")
    return np.array([np.full(n, values.get(name, off[name])) for name in LAW_COLUMNS], dtype=dtype)


O_ISO = (O_AW_SQ, O_AW_4, O_AW_MAX, O_MT_MAX, O_LOAD_SQ, O_TRAVEL_SQ)  # rows written only with the Wk filter

# lane_slopes and record are compiled as functions of their own and marked alwaysinline for LLVM
# (numba's forceinline), so LLVM inlines them into the lane loop before it vectorises (their
# compile-time flags are then constants there).  numba's own IR-level inlining (inline="always")
# gave the same code but typed an inlined copy of every law's branch in every RK4 stage: 21 s to
# compile the default entry point cold, against 4.3 s; leaving the inlining to LLVM's cost model
# instead kept the default fast but not the larger ISO 2631-1 variant (0.09x: record was called,
# not inlined).  Measured in alternating fresh processes: default 1.08-1.09e9, with the Wk filter
# 5-6e8 combination-steps/s.
_LANE = laws.compile_with(njit(forceinline=True, **NUMBA_OPTS), laws.LANE_FUNCTIONS)
lane_slopes = _LANE.lane_slopes
lane_mode = _LANE.lane_mode
lane_switches = _LANE.lane_switches
mode_slopes = _LANE.mode_slopes
curve_segment = _LANE.curve_segment
N_SWITCHES = laws.N_SWITCHES
NO_WK = (0.0,) * N_WK  # the Wk tuple of a kernel without the weighted metrics

# The stage functions' law flags: a plain tuple of booleans (``law_flags_of``; LLVM folds them
# once the stage functions are inlined into an entry point), read at these positions, so a new
# optional law (``laws.OPTIONAL_LAWS``) adds its flag here without renumbering.
LAW_FLAGS = ("contact", "asym", "stop", "road", "iso", "curve", "semi", *laws.OPTIONAL_LAWS)
_FLAG = {name: i for i, name in enumerate(LAW_FLAGS)}
F_CONTACT, F_ASYM, F_STOP, F_ROAD, F_ISO = _FLAG["contact"], _FLAG["asym"], _FLAG["stop"], _FLAG["road"], _FLAG["iso"]
F_CURVE, F_SEMI, F_CUBIC, F_TOPOUT = _FLAG["curve"], _FLAG["semi"], _FLAG["cubic"], _FLAG["topout"]


def law_flags_of(flags: KernelFlags) -> tuple:
    """The stage functions' law flags, in ``LAW_FLAGS`` order, as plain booleans."""
    return tuple(bool(getattr(flags, name)) for name in LAW_FLAGS)


@njit(inline="always", **NUMBA_OPTS)
def block_work(n_rows, dtype):
    """A block's working array, zeroed, and the column where its BLOCK lanes start.

    Parameters
    ----------
    n_rows : int
        Rows; pass a module constant (the row length is one already: LLVM needs both to
        prove that the rows do not overlap, and vectorises only then).
    dtype : numpy dtype
        float64 or float32 (``ms.dtype`` of the kernel's inputs).

    Returns
    -------
    work : ndarray, shape (n_rows, ROW_LANES)
        One allocation; columns lane0 .. lane0 + BLOCK - 1 of each row are the lanes.
    lane0 : int
        First lane's column, 0 <= lane0 < LANE_PAD: ``work[r, lane0]`` is ALIGN-byte aligned
        for every row r, as ROW_LANES * itemsize is a multiple of ALIGN.
    """
    work = np.zeros((n_rows, ROW_LANES), dtype=dtype)
    lane0 = (-np.intp(work.ctypes.data) & (ALIGN - 1)) // work.itemsize
    return work, lane0


@njit(inline="always", **NUMBA_OPTS)
def init_block(work, o, base, ms, mu, k1, k2, b1, b2, h, settling_band, g):
    """Fill a block's working array for the combinations base .. base + BLOCK - 1 (lanes o ..):
    state, the vehicle's ratios and the metrics' accumulators; the laws' rows are ``init_laws``'."""
    for j in range(BLOCK):
        i = base + j
        jj = o + j
        # t = 0+: both masses at rest at the old road level (z = -c); b2 turns a step into an impulse
        work[Y1, jj] = -h[i]
        work[Y2, jj] = -h[i]
        work[V2, jj] = b2[i] * h[i] / mu[i]
        work[KA, jj] = k1[i] / ms[i]
        work[CA, jj] = b1[i] / ms[i]
        work[KB, jj] = k1[i] / mu[i]
        work[CB, jj] = b1[i] / mu[i]
        work[TB, jj] = k2[i] / mu[i]
        work[TC, jj] = b2[i] / mu[i]
        work[FSM, jj] = (ms[i] + mu[i]) * g / mu[i]
        work[BAND, jj] = settling_band * h[i]
        work[DEFL_MAX, jj] = -np.inf
        work[DEFL_MIN, jj] = np.inf
        work[LOAD_MAX, jj] = -np.inf
        work[Y1_MAX, jj] = -np.inf


@njit(inline="always", **NUMBA_OPTS)
def init_laws(work, o, base, ms, mu, law):
    """The force laws' rows of a block (lanes o ..) from ``law``, shape (N_LAW, n), rows in
    ``LAW_COLUMNS`` order (``model.KERNEL_LAW_AXES``): a stop or top-out stop of zero stiffness
    gets a gap that is never reached."""
    for j in range(BLOCK):
        i = base + j
        jj = o + j
        kstop = law[L_STOP_K, i]
        work[RR, jj] = law[L_RR, i]
        work[GAP, jj] = law[L_STOP_GAP, i] if kstop > 0 else NO_STOP_GAP
        work[KSA, jj] = kstop / ms[i]
        work[KSB, jj] = kstop / mu[i]
        work[IMS, jj] = 1.0 / ms[i]
        work[IMU, jj] = 1.0 / mu[i]
        work[DSC, jj] = law[L_SCALE, i]
        work[CMIN, jj] = law[L_CMIN, i]
        work[CMAX, jj] = law[L_CMAX, i]
        work[HV1, jj] = law[L_CSKY, i]
        work[HV2, jj] = -law[L_CGROUND, i]
        work[K3, jj] = law[L_K3, i]
        work[TK, jj] = law[L_TK, i]
        work[TGAP, jj] = law[L_TGAP, i] if law[L_TK, i] > 0 else NO_STOP_GAP


@njit(forceinline=True, **NUMBA_OPTS)
def record(work, jj, k, z1, s, defl, acc, unload, comp, one, zero, step, stop, iso, wq, dpow, ext, topout):
    """Update lane jj's metrics with sample k: body z1 [m] (shifted frame), suspension travel s
    and tire deflection defl [m], body acceleration acc [m/s^2], tire unloading per wheel mass
    unload [m/s^2], stop compression comp [m], damper power over ms dpow = D*s'/ms [W/kg],
    top-out extension ext [m].  ``step``, ``stop``, ``iso``, ``topout``: compile-time
    constants; with ``iso`` the body acceleration also runs through the ISO 2631-1 Wk filter
    (``wq``: its second-order sections, ``iso2631.wk_sos``, transposed direct form II, from
    rest at the first sample) and the weighted metrics accumulate."""
    work[DPOW_SQ, jj] += dpow * dpow
    if topout:
        work[ON_TOP, jj] += one if ext > zero else zero
    work[ACC_MAX, jj] = max(work[ACC_MAX, jj], abs(acc))
    work[ACC_SQ, jj] += acc * acc
    work[TRAVEL_MAX, jj] = max(work[TRAVEL_MAX, jj], abs(s))  # |x1 - x2|
    work[DEFL_MAX, jj] = max(work[DEFL_MAX, jj], defl)  # tire deflection x2 - w
    work[DEFL_MIN, jj] = min(work[DEFL_MIN, jj], defl)
    work[DEFL_SQ, jj] += defl * defl
    work[LOAD_MAX, jj] = max(work[LOAD_MAX, jj], unload)
    work[AIR, jj] += one if unload >= work[FSM, jj] else zero  # F <= 0
    if step:
        work[Y1_MAX, jj] = max(work[Y1_MAX, jj], z1)
        work[LAST_OUT, jj] = k if abs(z1) > work[BAND, jj] else work[LAST_OUT, jj]  # settling
    if stop:
        work[ON_STOP, jj] += one if comp > zero else zero
    if iso:
        x = acc
        for sec in range(4):  # four sections; sec and the coefficient indices are constants
            y = wq[5 * sec] * x + work[W0 + 2 * sec, jj]
            work[W0 + 2 * sec, jj] = wq[5 * sec + 1] * x - wq[5 * sec + 3] * y + work[W0 + 2 * sec + 1, jj]
            work[W0 + 2 * sec + 1, jj] = wq[5 * sec + 2] * x - wq[5 * sec + 4] * y
            x = y
        a2 = x * x  # a_w(t_k)^2
        work[AW_SQ, jj] += a2
        work[AW_4, jj] += a2 * a2
        work[AW_MAX, jj] = max(work[AW_MAX, jj], abs(x))
        e = wq[20] * work[MT_E, jj] + wq[21] * a2  # running mean square, tau = 1 s (ISO 2631-1 6.3.1)
        work[MT_E, jj] = e
        work[MT_MAX, jj] = max(work[MT_MAX, jj], e)
        work[LOAD_SQ, jj] += unload * unload
        work[TRAVEL_SQ, jj] += s * s


@njit(inline="always", **NUMBA_OPTS)
def finish_block(work, o, base, ms, mu, h, n_steps, g, out, step, contact, iso):
    """Write a block's metrics to ``out`` (rows as in metrics.KERNEL_ROWS); ``step``, ``contact``:
    compile-time constants (with the contact tire the load ratio is at most 1, also after rounding)."""
    for j in range(BLOCK):
        i = base + j
        jj = o + j
        out[O_ACC_PEAK, i] = work[ACC_MAX, jj]
        out[O_ACC_RMS, i] = np.sqrt(work[ACC_SQ, jj] / n_steps)
        out[O_TRAVEL, i] = work[TRAVEL_MAX, jj]
        out[O_DEFL_PEAK, i] = max(work[DEFL_MAX, jj], -work[DEFL_MIN, jj])
        out[O_DEFL_RMS, i] = np.sqrt(work[DEFL_SQ, jj] / n_steps)
        out[O_REBOUND, i] = work[DEFL_MAX, jj]
        ratio = work[LOAD_MAX, jj] * mu[i] / ((ms[i] + mu[i]) * g)
        out[O_LOAD, i] = min(ratio, 1.0) if contact else ratio
        out[O_OVERSHOOT, i] = work[Y1_MAX, jj] / h[i] if step else 0.0  # max(x1)/h - 1 = max(z1)/h
        out[O_LAST_OUT, i] = work[LAST_OUT, jj]
        out[O_AIR, i] = work[AIR, jj]
        out[O_STOP, i] = work[ON_STOP, jj]
        out[O_TOP, i] = work[ON_TOP, jj]
        out[O_DPOW, i] = np.sqrt(work[DPOW_SQ, jj] / n_steps) * ms[i]
        if iso:
            scale = mu[i] / ((ms[i] + mu[i]) * g)  # (Fs - F)/mu -> (Fs - F)/Fs
            out[O_AW_SQ, i] = work[AW_SQ, jj]
            out[O_AW_4, i] = work[AW_4, jj]
            out[O_AW_MAX, i] = work[AW_MAX, jj]
            out[O_MT_MAX, i] = work[MT_MAX, jj]
            out[O_LOAD_SQ, i] = work[LOAD_SQ, jj] * scale * scale
            out[O_TRAVEL_SQ, i] = work[TRAVEL_SQ, jj]
        else:  # not computed: zeros, so that the whole output is always defined
            for r in O_ISO:
                out[r, i] = 0.0


@njit(forceinline=True, **NUMBA_OPTS)
def lane_params(work, jj):
    """Lane jj's law values as ``laws.lane_slopes`` takes them: (ka, ca, kb, cb, tb, tc, rr, gap,
    ksa, ksb, fsm) and the optional laws' q = (1/ms, 1/mu, damper_scale, c_min, c_max, hv1, hv2,
    stop_k3, top-out gap, top-out k)."""
    p = (work[KA, jj], work[CA, jj], work[KB, jj], work[CB, jj], work[TB, jj], work[TC, jj], work[RR, jj],
         work[GAP, jj], work[KSA, jj], work[KSB, jj], work[FSM, jj])  # fmt: skip
    q = (work[IMS, jj], work[IMU, jj], work[DSC, jj], work[CMIN, jj], work[CMAX, jj], work[HV1, jj],
         work[HV2, jj], work[K3, jj], work[TGAP, jj], work[TK, jj])  # fmt: skip
    return p, q


@njit(forceinline=True, **NUMBA_OPTS)
def slopes(z1, v1, z2, v2, w, d, p, q, cv, zero, flags):
    """``laws.lane_slopes`` for the lane values p, q (``lane_params``) and the kernel's law
    flags (contact, asym, stop, road, iso, curve, semi, cubic, topout)."""
    contact, asym, stop, road = flags[F_CONTACT], flags[F_ASYM], flags[F_STOP], flags[F_ROAD]
    curve, semi, cubic, topout = flags[F_CURVE], flags[F_SEMI], flags[F_CUBIC], flags[F_TOPOUT]
    ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm = p
    return lane_slopes(z1, v1, z2, v2, w, d, ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm, q, cv, zero, contact,
                       asym, stop, road, curve, semi, cubic, topout)  # fmt: skip


@njit(forceinline=True, **NUMBA_OPTS)
def mode_code(z1, v1, z2, v2, w, d, p, q, cv, one, zero, flags):
    """``laws.lane_mode`` for the lane values and flags of ``slopes``."""
    contact, asym, stop, road = flags[F_CONTACT], flags[F_ASYM], flags[F_STOP], flags[F_ROAD]
    curve, semi, topout = flags[F_CURVE], flags[F_SEMI], flags[F_TOPOUT]
    tb, tc, rr, gap, fsm = p[4], p[5], p[6], p[7], p[10]
    return lane_mode(z1, v1, z2, v2, w, d, tb, tc, rr, gap, fsm, q, cv, one, zero, contact, asym, stop, road, curve,
                     semi, topout)  # fmt: skip


@njit(forceinline=True, **NUMBA_OPTS)
def stage_table(rw, rv, k, zero, road):
    """Road height and rate (w1, d1, w2, d2, w4, d4) at t_k, t_k + dt/2, t_k + dt from the stage
    tables (zeros for the step road)."""
    if road:
        return rw[2 * k], rv[2 * k], rw[2 * k + 1], rv[2 * k + 1], rw[2 * k + 2], rv[2 * k + 2]
    return zero, zero, zero, zero, zero, zero
