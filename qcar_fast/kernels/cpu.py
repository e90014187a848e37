"""numba kernels for the CPU: RK4 for the quarter car, with the metrics accumulated on the fly.

Kernels only: flat arrays and scalars in, preallocated outputs overwritten in place; no I/O,
no validation (``model.py`` and ``engine.py`` do that before a kernel is called) and no
allocation inside the time loop.  The physics is ``laws.lane_slopes``, a plain function jitted
here; the metric rows are ``metrics.KERNEL_ROWS``.

Frame.  The kernels integrate z = x - c, a frame shifted by a constant c per combination: for
the step road c = h, so that for t > 0 the road is at 0 in that frame and the system is
homogeneous (z1 = x1 - h, z2 = x2 - h is then the tire deflection itself, as in the paper's
model since the beginning); for every other road c = 0 and the road's height and rate come in
as tables at the RK4 stage times, ``road.Road.stage_table``: rows 2k, 2k + 1 and 2k + 2 serve
step k, the same arrays for every lane of a call (the engine groups combinations by road).

Force laws are compile-time constants: ``sweep_kernel(KernelFlags(contact, asym, stop, road, ...))``
returns the jitted entry point for that combination (cached on disk like every kernel), so a law that is
off costs nothing; with every flag off the arithmetic is, operation for operation, the paper's
linear kernel, whose results it reproduces bit for bit.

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
``sweep_linear`` advances each combination by its own 4x4 step matrix: for the linear,
autonomous step response RK4 is exactly y <- R(A*dt) y with R RK4's polynomial, and the exact
solution is y <- exp(A*dt) y; 16 multiply-adds a step instead of four stages.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit, prange

from qcar_fast import laws, model
from qcar_fast.kernel_flags import PAPER_LAWS, KernelFlags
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
P0 = N_WORK  # sweep_linear: rows P0 .. P0 + 15 hold the lane's step matrix, row-major
N_WORK_LINEAR = N_WORK + 16
# sweep_linear_road: rows P0 .. P0 + 39 hold the lane's [R | G0 | G1 | G2], shape (4, 10) row-major
N_ROAD_COLS = 10  # 4 state columns, then (w, w') at t_k, t_k + dt/2, t_k + dt
N_WORK_LINEAR_ROAD = N_WORK + 4 * N_ROAD_COLS
# The switch-located kernels (``located``) keep two copies of the state, rows Y1 .. V2 (A) and
# B = N_WORK .. N_WORK + 3 in the same order, and alternate: a step reads one and writes the other,
# so the state a step started from is still there if the step must be taken again, at no extra
# store (saving it cost 0.55x -> 0.8x).  Row SWITCHED: how many of the step's stages and its end
# were on another side of a switch than its start (0: none).
B = N_WORK  # offset of the second state copy
SWITCHED = N_WORK + 4
N_WORK_LOCATED = N_WORK + 5
MAX_SPLITS = 8  # sub-steps one located step may take (each ends at a switch); the last runs to the step's end
ROOT_ITERATIONS = 60  # Illinois iterations bound for one switch instant (converges in ~10)
ROOT_TOL = 1e-14  # switch instant located to this fraction of the sub-step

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
state_matrix_into = njit(inline="always", **NUMBA_OPTS)(model.state_matrix_into)  # the step matrices' A
NO_WK = (0.0,) * N_WK  # the Wk tuple of a kernel without the weighted metrics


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
    contact, asym, stop, road, _, curve, semi, cubic, topout = flags
    ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm = p
    return lane_slopes(z1, v1, z2, v2, w, d, ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm, q, cv, zero, contact,
                       asym, stop, road, curve, semi, cubic, topout)  # fmt: skip


@njit(forceinline=True, **NUMBA_OPTS)
def mode_code(z1, v1, z2, v2, w, d, p, q, cv, one, zero, flags):
    """``laws.lane_mode`` for the lane values and flags of ``slopes``."""
    contact, asym, stop, road, _, curve, semi, _, topout = flags
    tb, tc, rr, gap, fsm = p[4], p[5], p[6], p[7], p[10]
    return lane_mode(z1, v1, z2, v2, w, d, tb, tc, rr, gap, fsm, q, cv, one, zero, contact, asym, stop, road, curve,
                     semi, topout)  # fmt: skip


@njit(inline="always", **NUMBA_OPTS)
def advance_rk4(
    work, jj, k, rt, dt, hdt, sdt, one, zero, flags, wq, cv, with_record, with_step, with_located=False, src=0, dst=0
):
    """Lane jj: record sample k (when with_record) from the first RK4 stage, then take the step
    (when with_step).  The state is read from rows src + (Y1, V1, Y2, V2) and written to rows
    dst + (...) (constants: 0 and 0 but in the located kernels).  With ``with_located``
    (compile-time, like the other two) the step marks in row SWITCHED whether any of its stages or
    its end lies on another side of a switch than its start: ``locate_step`` then takes it again.

    Parameters
    ----------
    work : ndarray, shape (N_WORK, stride)
        The block's working array (rows named at the top of this module), updated in place.
    k : float
        Sample number of the state the step starts from, t_k = k*dt.
    rt : tuple of float
        (w1, d1, w2, d2, w4, d4): road height [m] and rate [m/s] (shifted frame) at t_k,
        t_k + dt/2 and t_k + dt.
    flags : tuple of bool
        The laws' flags (contact, asym, stop, road, iso, curve, semi, cubic, topout) of
        ``KernelFlags``: compile-time constants, like with_record and with_step.
    wq : tuple of float
        The Wk filter's coefficients (``N_WK`` of them), used when iso.
    cv : ndarray
        The measured damper curve in hinge form (``laws.curve_lane``), used when curve.
    """
    stop, road, iso, topout = flags[2], flags[3], flags[4], flags[8]
    w1, d1, w2, d2, w4, d4 = rt
    z1 = work[Y1 + src, jj]
    v1 = work[V1 + src, jj]
    z2 = work[Y2 + src, jj]
    v2 = work[V2 + src, jj]
    p, q = lane_params(work, jj)
    # 1. slope at the start of the step: the accelerations at sample k
    a1_1, a2_1, unload, defl, comp, dmp, ext = slopes(z1, v1, z2, v2, w1, d1, p, q, cv, zero, flags)
    if with_record:
        record(work, jj, k, z1, z1 - z2, defl, a1_1, unload, comp, one, zero, not road, stop, iso, wq,
               dmp * (v1 - v2), ext, topout)  # fmt: skip
    if not with_step:
        return
    # 2. slope at the midpoint, from stage 1
    z1_2 = z1 + hdt * v1
    v1_2 = v1 + hdt * a1_1
    z2_2 = z2 + hdt * v2
    v2_2 = v2 + hdt * a2_1
    a1_2, a2_2, _, _, _, _, _ = slopes(z1_2, v1_2, z2_2, v2_2, w2, d2, p, q, cv, zero, flags)
    # 3. slope at the midpoint, from stage 2
    z1_3 = z1 + hdt * v1_2
    v1_3 = v1 + hdt * a1_2
    z2_3 = z2 + hdt * v2_2
    v2_3 = v2 + hdt * a2_2
    a1_3, a2_3, _, _, _, _, _ = slopes(z1_3, v1_3, z2_3, v2_3, w2, d2, p, q, cv, zero, flags)
    # 4. slope at the end, from stage 3
    z1_4 = z1 + dt * v1_3
    v1_4 = v1 + dt * a1_3
    z2_4 = z2 + dt * v2_3
    v2_4 = v2 + dt * a2_3
    a1_4, a2_4, _, _, _, _, _ = slopes(z1_4, v1_4, z2_4, v2_4, w4, d4, p, q, cv, zero, flags)
    # weighted sum of the slopes, weights (1, 2, 2, 1)/6
    m_z1 = v1_2 + v1_3
    m_v1 = a1_2 + a1_3
    m_z2 = v2_2 + v2_3
    m_v2 = a2_2 + a2_3
    n_z1 = z1 + sdt * (v1 + (m_z1 + m_z1) + v1_4)
    n_v1 = v1 + sdt * (a1_1 + (m_v1 + m_v1) + a1_4)
    n_z2 = z2 + sdt * (v2 + (m_z2 + m_z2) + v2_4)
    n_v2 = v2 + sdt * (a2_1 + (m_v2 + m_v2) + a2_4)
    work[Y1 + dst, jj] = n_z1
    work[V1 + dst, jj] = n_v1
    work[Y2 + dst, jj] = n_z2
    work[V2 + dst, jj] = n_v2
    if with_located:  # which side of each switch: stages 1-4 and the end (branch-free, vectorised)
        c1 = mode_code(z1, v1, z2, v2, w1, d1, p, q, cv, one, zero, flags)
        c2 = mode_code(z1_2, v1_2, z2_2, v2_2, w2, d2, p, q, cv, one, zero, flags)
        c3 = mode_code(z1_3, v1_3, z2_3, v2_3, w2, d2, p, q, cv, one, zero, flags)
        c4 = mode_code(z1_4, v1_4, z2_4, v2_4, w4, d4, p, q, cv, one, zero, flags)
        c5 = mode_code(n_z1, n_v1, n_z2, n_v2, w4, d4, p, q, cv, one, zero, flags)
        work[SWITCHED, jj] = abs(c2 - c1) + abs(c3 - c1) + abs(c4 - c1) + abs(c5 - c1)


@njit(forceinline=True, **NUMBA_OPTS)
def road_at(u, rl, dt, right):
    """Road height [m] and rate [m/s] at t_k + u*dt for the located kernels: ``road_inside`` on
    the step's stage table, or, where a road breakpoint falls inside the step (its fraction
    rl[6] < 1), on the piece before it (``right`` False) or after it, each the quintic Hermite
    interpolant of its own three points: (w1, d1), (wa, da) at its middle and its end's
    one-sided (wl, dl); (wr, dr), (wc, dc) and (w4, d4).  ``rl`` is (w1, d1, w2, d2, w4, d4,
    theta, wa, da, wl, dl, wr, dr, wc, dc) (``located_road``)."""
    th = rl[6]
    if th >= 1.0:
        return road_inside(u, (rl[0], rl[1], rl[2], rl[3], rl[4], rl[5]), dt)
    if not right:
        return road_inside(u / th, (rl[0], rl[1], rl[7], rl[8], rl[9], rl[10]), th * dt)
    return road_inside((u - th) / (1.0 - th), (rl[11], rl[12], rl[13], rl[14], rl[4], rl[5]), (1.0 - th) * dt)


@njit(forceinline=True, **NUMBA_OPTS)
def located_road(rw, rv, k, n_steps, ib, nb, zero, road):
    """The step's located road tuple (``road_at``) and the index of the next breakpoint row:
    the stage table at step k and, if breakpoint row ib of the tables' breakpoint section
    (``road.Road.located_tables``: after the 2*n_steps + 1 stage points, rows of six, step
    number, fraction theta, then the values at theta/2, theta (left), theta (right) and
    (1 + theta)/2) is this step's, its values; theta = 2 (none) otherwise."""
    w1, d1, w2, d2, w4, d4 = stage_table(rw, rv, k, zero, road)
    if road and ib < nb:
        j = 2 * n_steps + 1 + 6 * ib
        if rw[j] == k:
            rl = (w1, d1, w2, d2, w4, d4, rw[j + 1], rw[j + 2], rv[j + 2], rw[j + 3], rv[j + 3], rw[j + 4],
                  rv[j + 4], rw[j + 5], rv[j + 5])  # fmt: skip
            return rl, ib + 1
    two = zero + 2.0
    return (w1, d1, w2, d2, w4, d4, two, zero, zero, zero, zero, zero, zero, zero, zero), ib


@njit(forceinline=True, **NUMBA_OPTS)
def road_inside(u, rt, dt):
    """Road height [m] and rate [m/s] at t_k + u*dt inside a step, 0 <= u <= 1: the quintic
    Hermite interpolant of the step's three stage-table points (heights and rates at u = 0,
    1/2, 1; ``rt`` = (w1, d1, w2, d2, w4, d4)), by confluent divided differences.  Exact for a
    polynomial road of degree <= 5, error O(dt^6) on a smooth one (a breakpoint inside the
    step is not resolved)."""
    w1, d1, w2, d2, w4, d4 = rt
    p1 = d1 * dt  # dw/du at the nodes
    p2 = d2 * dt
    p4 = d4 * dt
    f01 = (w2 - w1) * 2.0
    f12 = (w4 - w2) * 2.0
    f001 = (f01 - p1) * 2.0
    f011 = (p2 - f01) * 2.0
    f112 = (f12 - p2) * 2.0
    f122 = (p4 - f12) * 2.0
    f0011 = (f011 - f001) * 2.0
    f0112 = f112 - f011
    f1122 = (f122 - f112) * 2.0
    c4 = f0112 - f0011
    c5 = (f1122 - f0112) - c4
    e = u - 0.5
    q3 = c4 + (u - 1.0) * c5  # p(u) = w1 + u*(p1 + u*(f001 + e*(f0011 + e*q3)))
    q2 = f0011 + e * q3
    dq2 = q3 + e * c5
    q1 = f001 + e * q2
    dq1 = q2 + e * dq2
    q0 = p1 + u * q1
    dq0 = q1 + u * dq1
    return w1 + u * q0, (q0 + u * dq0) / dt


@njit(forceinline=True, **NUMBA_OPTS)
def frozen_slopes(z1, v1, z2, v2, w, d, p, q, cv, mode, flags):
    """``laws.mode_slopes``: the accelerations with every switch frozen in ``mode``
    (air, reb, on, top, pa, pb, seg), for the lane values p, q and the law flags of ``slopes``."""
    road, curve, semi, cubic = flags[3], flags[5], flags[6], flags[7]
    ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm = p
    return mode_slopes(z1, v1, z2, v2, w, d, ka, ca, kb, cb, tb, tc, rr, gap, ksa, ksb, fsm, q, cv, mode, road,
                       curve, semi, cubic)  # fmt: skip


@njit(forceinline=True, **NUMBA_OPTS)
def frozen_rk4(z1, v1, z2, v2, ta, h, p, q, cv, rt, dt, mode, flags):
    """One RK4 step of length h [s] from t_k + ta with every switch frozen in ``mode``
    (``frozen_slopes``); returns the new state and the slopes (x1'', x2'') at the start."""
    road = flags[3]
    wa = da = wm = dm = we = de = 0.0
    if road:
        right = ta + 0.5 * h > rt[6] * dt  # the piece of a step split at a road breakpoint
        wa, da = road_at(ta / dt, rt, dt, right)
        wm, dm = road_at((ta + 0.5 * h) / dt, rt, dt, right)
        we, de = road_at((ta + h) / dt, rt, dt, right)
    hh = 0.5 * h
    # 1. slope at the start
    a1_1, a2_1 = frozen_slopes(z1, v1, z2, v2, wa, da, p, q, cv, mode, flags)
    # 2. midpoint, from stage 1
    z1_2, v1_2, z2_2, v2_2 = z1 + hh * v1, v1 + hh * a1_1, z2 + hh * v2, v2 + hh * a2_1
    a1_2, a2_2 = frozen_slopes(z1_2, v1_2, z2_2, v2_2, wm, dm, p, q, cv, mode, flags)
    # 3. midpoint, from stage 2
    z1_3, v1_3, z2_3, v2_3 = z1 + hh * v1_2, v1 + hh * a1_2, z2 + hh * v2_2, v2 + hh * a2_2
    a1_3, a2_3 = frozen_slopes(z1_3, v1_3, z2_3, v2_3, wm, dm, p, q, cv, mode, flags)
    # 4. end, from stage 3
    z1_4, v1_4, z2_4, v2_4 = z1 + h * v1_3, v1 + h * a1_3, z2 + h * v2_3, v2 + h * a2_3
    a1_4, a2_4 = frozen_slopes(z1_4, v1_4, z2_4, v2_4, we, de, p, q, cv, mode, flags)
    sh = h / 6.0
    return (
        z1 + sh * (v1 + 2.0 * (v1_2 + v1_3) + v1_4),
        v1 + sh * (a1_1 + 2.0 * (a1_2 + a1_3) + a1_4),
        z2 + sh * (v2 + 2.0 * (v2_2 + v2_3) + v2_4),
        v2 + sh * (a2_1 + 2.0 * (a2_2 + a2_3) + a2_4),
        a1_1,
        a2_1,
    )


@njit(forceinline=True, **NUMBA_OPTS)
def switches(z1, v1, z2, v2, w, d, p, q, cv, seg, road):
    """``laws.lane_switches`` for the lane values p, q: the N_SWITCHES switching functions."""
    return lane_switches(z1, v1, z2, v2, w, d, p[4], p[5], p[7], p[10], q, cv, seg, road)


@njit(forceinline=True, **NUMBA_OPTS)
def switch_on_hermite(th, which, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road):
    """sign * the switching function ``which`` (``laws.lane_switches``' order) at the fraction th
    of a sub-step [ta, ta + h], on the cubic Hermite interpolant of its end states y0, y1 and
    their slopes f0, f1 (each (z1, v1, z2, v2) and (v1, a1, v2, a2))."""
    t2 = th * th
    t3 = t2 * th
    h00 = 2.0 * t3 - 3.0 * t2 + 1.0
    h10 = (t3 - 2.0 * t2 + th) * h
    h01 = -2.0 * t3 + 3.0 * t2
    h11 = (t3 - t2) * h
    z1 = h00 * y0[0] + h10 * f0[0] + h01 * y1[0] + h11 * f1[0]
    v1 = h00 * y0[1] + h10 * f0[1] + h01 * y1[1] + h11 * f1[1]
    z2 = h00 * y0[2] + h10 * f0[2] + h01 * y1[2] + h11 * f1[2]
    v2 = h00 * y0[3] + h10 * f0[3] + h01 * y1[3] + h11 * f1[3]
    w = wd = 0.0
    if road:
        w, wd = road_at((ta + th * h) / dt, rt, dt, ta + 0.5 * h > rt[6] * dt)
    return sign * switches(z1, v1, z2, v2, w, wd, p, q, cv, seg, road)[which]


@njit(forceinline=True, **NUMBA_OPTS)
def locate_crossing(which, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road):
    """The first fraction th of the sub-step where sign * switching function ``which`` turns
    positive (it is <= 0 at th = 0 by the mode, > 0 at th = 1 or at the midpoint): regula falsi
    with the Illinois modification on the Hermite interpolant (``switch_on_hermite``)."""
    fa = switch_on_hermite(0.0, which, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road)
    if fa >= 0.0:
        return 0.0  # already across (a state on the switching surface): switch at once
    a = 0.0
    b = 1.0
    fb = switch_on_hermite(0.5, which, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road)
    if fb > 0.0:  # across at the midpoint: the first crossing is before it
        b = 0.5
    else:
        a = 0.5
        fa = fb
        fb = switch_on_hermite(1.0, which, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road)
    kept = 0
    for _ in range(ROOT_ITERATIONS):
        c = (a * fb - b * fa) / (fb - fa)
        c = min(max(c, a), b)
        fc = switch_on_hermite(c, which, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road)
        if fc > 0.0:
            b = c
            fb = fc
            if kept == -1:
                fa *= 0.5
            kept = -1
        else:
            a = c
            fa = fc
            if kept == 1:
                fb *= 0.5
            kept = 1
        if b - a <= ROOT_TOL:
            break
    return b


@njit(forceinline=True, **NUMBA_OPTS)
def first_switch(y0, f0, y1, f1, h, ta, p, q, cv, mode, rt, dt, flags):
    """The earliest switch inside a sub-step [ta, ta + h] advanced in ``mode`` from y0 (slopes
    f0) to y1 (slopes f1): (fraction of the sub-step, which switch), or (2, -1) if none.  A
    switch is checked at the sub-step's end and midpoint (a brief excursion across it inside the
    sub-step) and then located (``locate_crossing``)."""
    contact, asym, stop, road, _, curve, semi, _, topout = flags
    air, reb, on, top, pa, pb, seg = mode
    we = de = 0.0
    if road:
        we, de = road_at((ta + h) / dt, rt, dt, ta + 0.5 * h > rt[6] * dt)
    damper = (asym and p[6] != 1.0) or semi
    active = (contact, damper, stop, topout, semi, semi, curve, curve)
    sides = (air, reb, on, top, pa, pb, False, False)  # the knots' functions are <= 0 inside the segment
    ends = switches(y1[0], y1[1], y1[2], y1[3], we, de, p, q, cv, seg, road)
    best = 2.0
    which = -1
    for sw in range(N_SWITCHES):
        if not active[sw]:
            continue
        sign = -1.0 if sides[sw] else 1.0
        end = sign * ends[sw]
        mid = switch_on_hermite(0.5, sw, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road)
        crossed = end >= 0.0 if (sw == 0 and not sides[sw]) else end > 0.0  # airborne at F <= 0
        if crossed or mid > 0.0:
            th = locate_crossing(sw, sign, y0, f0, y1, f1, h, ta, p, q, cv, seg, rt, dt, road)
            if th < best:
                best = th
                which = sw
    return best, which


@njit(forceinline=True, **NUMBA_OPTS)
def flipped(mode, which):
    """The mode after switch ``which`` (``laws.lane_switches``' order) is crossed."""
    air, reb, on, top, pa, pb, seg = mode
    if which == 0:
        air = not air
    elif which == 1:
        reb = not reb
    elif which == 2:
        on = not on
    elif which == 3:
        top = not top
    elif which == 4:
        pa = not pa
    elif which == 5:
        pb = not pb
    elif which == 6:
        seg -= 1
    else:
        seg += 1
    return (air, reb, on, top, pa, pb, seg)


@njit(forceinline=True, **NUMBA_OPTS)
def start_mode(z1, v1, z2, v2, w, d, p, q, cv, flags):
    """The mode (air, reb, on, top, pa, pb, seg) of a state: the sides ``laws.lane_mode`` counts."""
    contact, asym, stop, road, _, curve, semi, _, topout = flags
    seg = curve_segment(v1 - v2, cv, 0.0) if curve else 0
    g = switches(z1, v1, z2, v2, w, d, p, q, cv, seg, road)
    return (
        contact and g[0] >= 0.0,
        ((asym and p[6] != 1.0) or semi) and g[1] > 0.0,
        stop and g[2] > 0.0,
        topout and g[3] > 0.0,
        semi and g[4] > 0.0,
        semi and g[5] > 0.0,
        seg,
    )


@njit(forceinline=True, **NUMBA_OPTS)
def locate_step(work, jj, rt, dt, flags, cv, src, dst):
    """Lane jj: take the step from the state in rows src + (Y1 ..) again, split at every switch,
    writing the state it ends in to rows dst + (Y1 ..).

    Between switches the right-hand side is smooth (``laws.mode_slopes``, each switch frozen in
    its mode), so RK4 keeps its order there.  A sub-step runs to the step's end in the current
    mode; if a switching function (``laws.lane_switches``) is then on the other side of its
    mode, or at the sub-step's midpoint, its crossing is located on the sub-step's cubic Hermite
    interpolant (``first_switch``), the sub-step is taken again up to the earliest crossing,
    that switch flips and the next sub-step starts there; at most MAX_SPLITS sub-steps.  The
    time spent airborne, on the stop and on the top-out stop inside the step replaces the end
    sample's count (rows AIR, ON_STOP, ON_TOP), so those metrics integrate the switch instants
    instead of counting samples.

    Parameters
    ----------
    rt : tuple of float
        The step's located road tuple (``located_road``): the stage table (w1, d1, w2, d2, w4,
        d4), zeros for the step road, then a road breakpoint's fraction of the step (2: none)
        and the values of the pieces before and after it; a sub-step ends at the breakpoint.
    flags : tuple of bool
        The law flags of ``advance_rk4``, compile-time constants.
    """
    contact, stop, road, topout = flags[0], flags[2], flags[3], flags[8]
    p, q = lane_params(work, jj)
    z1 = work[Y1 + src, jj]
    v1 = work[V1 + src, jj]
    z2 = work[Y2 + src, jj]
    v2 = work[V2 + src, jj]
    mode = start_mode(z1, v1, z2, v2, rt[0], rt[1], p, q, cv, flags)
    ta = 0.0
    t_air = 0.0
    t_stop = 0.0
    t_top = 0.0
    tb = rt[6] * dt if road and rt[6] < 1.0 else dt  # a road breakpoint inside the step: a sub-step ends there
    for split in range(MAX_SPLITS):
        end = tb if ta < tb and split < MAX_SPLITS - 1 else dt
        h = end - ta
        e1, e2, e3, e4, a1, a2 = frozen_rk4(z1, v1, z2, v2, ta, h, p, q, cv, rt, dt, mode, flags)
        best = 2.0
        which = -1
        if split < MAX_SPLITS - 1 and h > 0.0:
            we = de = 0.0
            if road:
                we, de = road_at(end / dt, rt, dt, ta + 0.5 * h > rt[6] * dt)
            b1e, b2e = frozen_slopes(e1, e2, e3, e4, we, de, p, q, cv, mode, flags)
            best, which = first_switch(
                (z1, v1, z2, v2), (v1, a1, v2, a2), (e1, e2, e3, e4), (e2, b1e, e4, b2e), h, ta, p, q, cv, mode, rt,
                dt, flags,
            )  # fmt: skip
        if which < 0:  # no switch in the rest of the step (or the last sub-step), or up to the breakpoint
            z1, v1, z2, v2 = e1, e2, e3, e4
            t_air += h if mode[0] else 0.0
            t_stop += h if mode[2] else 0.0
            t_top += h if mode[3] else 0.0
            if end < dt:
                ta = end
                continue
            break
        hs = best * h
        if hs > 0.0:  # up to the switch, in the old mode
            z1, v1, z2, v2, _, _ = frozen_rk4(z1, v1, z2, v2, ta, hs, p, q, cv, rt, dt, mode, flags)
            t_air += hs if mode[0] else 0.0
            t_stop += hs if mode[2] else 0.0
            t_top += hs if mode[3] else 0.0
        ta += hs
        mode = flipped(mode, which)
    work[Y1 + dst, jj] = z1
    work[V1 + dst, jj] = v1
    work[Y2 + dst, jj] = z2
    work[V2 + dst, jj] = v2
    # the end sample will be counted by record: replace its count by the located times
    # (the glued tire's F <= 0 is not a switch, its time stays a sample count)
    g = switches(z1, v1, z2, v2, rt[4], rt[5], p, q, cv, 0, road)
    if contact:
        work[AIR, jj] += t_air / dt - (1.0 if g[0] >= 0.0 else 0.0)
    if stop:
        work[ON_STOP, jj] += t_stop / dt - (1.0 if g[2] > 0.0 else 0.0)
    if topout:
        work[ON_TOP, jj] += t_top / dt - (1.0 if g[3] > 0.0 else 0.0)


@njit(forceinline=True, **NUMBA_OPTS)
def locate_block(work, o, rt, dt, flags, cv, src, dst, every):
    """Take again, switch-located, the steps of the lanes o .. o + BLOCK - 1 that switched
    (row SWITCHED), or of every lane when ``every`` (a road breakpoint inside the step), from
    rows src + (Y1 ..) to dst + (Y1 ..); a vectorised sum first, so a block without a switch
    pays one pass.  One call site of ``locate_step`` (inlined): each copy costs compile time."""
    total = 1.0 if every else 0.0
    for j in range(BLOCK):
        total += work[SWITCHED, o + j]
    if total > 0.0:
        for j in range(BLOCK):
            if every or work[SWITCHED, o + j] > 0.0:
                locate_step(work, o + j, rt, dt, flags, cv, src, dst)


def sweep_kernel(flags: KernelFlags = PAPER_LAWS):
    """The RK4 sweep entry point for one combination of force laws, compiled on first use.

    Parameters
    ----------
    flags : KernelFlags
        contact, asym, stop, road: tire that can leave the ground (L3), damper with rebound
        ratio != 1 (L4), bump stop (L5), a road given by stage tables instead of the step; iso:
        also the ISO 2631-1 weighted metrics (the Wk filter on the body acceleration); located:
        switch-located RK4 (``locate_block``), every step in which some lane crosses a switch of
        its laws taken again for that lane, split at the crossing, float64 only (False is the
        plain RK4 kernel, its arithmetic unchanged); damper, cubic, topout: a measured curve or
        a semi-active damper, the bump stop's cubic term, the top-out stop.

    Returns
    -------
    sweep : numba dispatcher
        ``sweep(ms, mu, k1, k2, b1, b2, h, law, rw, rv, cv, wk, dt, hdt, sdt, n_steps,
        settling_band, g, out)``:

        ms, mu, k1, k2, b1, b2 : ndarray, shape (n,)
            Per combination: masses [kg], stiffnesses [N/m], dampings [N*s/m]; float64 or
            float32 (the arithmetic follows).  n must be a multiple of BLOCK.
        h : ndarray, shape (n,)
            Step height [m] (the frame's shift c); zeros for a road given by tables.
        law : ndarray, shape (N_LAW, n)
            The law axes in ``LAW_COLUMNS`` order, of the same dtype.
        rw, rv : ndarray, shape (2*n_steps + 1,)
            Road height [m] and rate [m/s] at t_j = j*dt/2 (``Road.stage_table``); any length-1
            arrays for the step road.
        cv : ndarray
            With a measured damper curve, its hinge form (``laws.curve_lane``); any length-2
            array otherwise.
        wk : ndarray, shape (N_WK,)
            With iso: the Wk sections' (b0, b1, b2, a1, a2) x 4 for this dt, then
            exp(-dt/tau) and 1 - exp(-dt/tau); any length-N_WK array otherwise.
        dt, hdt, sdt : float
            Step [s], dt/2 and dt/6, of the inputs' type.
        n_steps : int
            Number of steps N >= 1; the metrics use the samples after each step, t_k = k*dt.
        settling_band : float
            Settling band as a fraction of h.
        g : float
            Gravity [m/s^2], for the static tire load.
        out : ndarray, shape (N_OUT, n), float64
            Overwritten in place, rows as in metrics.KERNEL_ROWS.
    """
    return _sweep_kernel(KernelFlags(*flags).canonical())


def law_flags_of(flags: KernelFlags) -> tuple:
    """The stage functions' law flags (contact, asym, stop, road, iso, curve, semi, cubic, topout)."""
    return (flags.contact, flags.asym, flags.stop, flags.road, flags.iso, flags.curve, flags.semi, flags.cubic,
            flags.topout)  # fmt: skip


@njit(forceinline=True, **NUMBA_OPTS)
def stage_table(rw, rv, k, zero, road):
    """Road height and rate (w1, d1, w2, d2, w4, d4) at t_k, t_k + dt/2, t_k + dt from the stage
    tables (zeros for the step road)."""
    if road:
        return rw[2 * k], rv[2 * k], rw[2 * k + 1], rv[2 * k + 1], rw[2 * k + 2], rv[2 * k + 2]
    return zero, zero, zero, zero, zero, zero


@functools.cache
def _sweep_kernel(flags: KernelFlags):
    """``sweep_kernel``'s entry point, one per combination of flags however they were passed
    (one dispatcher, so a process loads each kernel from numba's cache once).

    The named flags are unpacked here into plain booleans, the closure's compile-time constants;
    the stage functions get the laws' as the tuple ``law_flags`` (``law_flags_of``)."""
    if flags.located:
        return _located_sweep(flags)
    contact, road, iso = flags.contact, flags.road, flags.iso
    law_flags = law_flags_of(flags)

    @njit(parallel=True, **NUMBA_OPTS)
    def sweep(ms, mu, k1, k2, b1, b2, h, law, rw, rv, cv, wk, dt, hdt, sdt, n_steps, settling_band, g, out):
        zero = hdt - hdt
        one = dt / dt
        wq = (wk[0], wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7], wk[8], wk[9], wk[10],
              wk[11], wk[12], wk[13], wk[14], wk[15], wk[16], wk[17], wk[18], wk[19], wk[20], wk[21])  # fmt: skip
        for blk in prange(ms.size // BLOCK):
            base = blk * BLOCK
            work, o = block_work(N_WORK, ms.dtype)
            init_block(work, o, base, ms, mu, k1, k2, b1, b2, h, settling_band, g)
            init_laws(work, o, base, ms, mu, law)
            rt = stage_table(rw, rv, 0, zero, road)
            for j in range(BLOCK):  # step 1 starts at t = 0+, which is not a sample
                advance_rk4(work, o + j, 0.0, rt, dt, hdt, sdt, one, zero, law_flags, wq, cv, False, True)
            for k in range(1, n_steps):
                fk = float(k)
                rt = stage_table(rw, rv, k, zero, road)
                for j in range(BLOCK):  # innermost: LLVM vectorises across the lanes
                    advance_rk4(work, o + j, fk, rt, dt, hdt, sdt, one, zero, law_flags, wq, cv, True, True)
            w1 = d1 = zero
            if road:
                w1, d1 = rw[2 * n_steps], rv[2 * n_steps]
            rt = (w1, d1, w1, d1, w1, d1)
            for j in range(BLOCK):  # the last sample: record only
                advance_rk4(work, o + j, float(n_steps), rt, dt, hdt, sdt, one, zero, law_flags, wq, cv, True, False)
            finish_block(work, o, base, ms, mu, h, n_steps, g, out, not road, contact, iso)

    return sweep


@njit(inline="always", **NUMBA_OPTS)
def located_block_step(
    work, o, k, rw, rv, cv, dt, hdt, sdt, one, zero, law_flags, wq, with_record, src, dst, n_steps, ib, nb
):
    """Step k of a block in the located kernel: every lane's RK4 step from rows src to rows dst
    (vectorised), recording sample k when with_record, then the lanes that switched again, or
    every lane where a road breakpoint falls inside the step (breakpoint row ib of nb, see
    ``located_road``); returns the next breakpoint row.  ``law_flags`` as for ``advance_rk4``."""
    rt = stage_table(rw, rv, k, zero, law_flags[3])
    fk = float(k)
    for j in range(BLOCK):  # innermost: LLVM vectorises across the lanes
        advance_rk4(work, o + j, fk, rt, dt, hdt, sdt, one, zero, law_flags, wq, cv, with_record, True, True, src, dst)
    rl, nxt = located_road(rw, rv, k, n_steps, ib, nb, zero, law_flags[3])
    # the few lanes that switched, or every lane where the road's w' or w'' jumps inside the step
    locate_block(work, o, rl, dt, law_flags, cv, src, dst, nxt != ib)
    return nxt


def _located_sweep(flags: KernelFlags):
    """``sweep_kernel(..., located=True)``: the same entry point, switch-located (float64).

    The two state copies alternate (A: rows Y1 .. V2, B: rows B ..): step 0 and every even step
    read A and write B, odd steps read B and write A, so the loop runs two steps at a time, each
    with its rows as constants (LLVM then proves they do not overlap and vectorises, as in the
    plain kernel)."""
    contact, road, iso = flags.contact, flags.road, flags.iso
    law_flags = law_flags_of(flags)

    @njit(parallel=True, **NUMBA_OPTS)
    def sweep(ms, mu, k1, k2, b1, b2, h, law, rw, rv, cv, wk, dt, hdt, sdt, n_steps, settling_band, g, out):
        zero = hdt - hdt
        one = dt / dt
        wq = (wk[0], wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7], wk[8], wk[9], wk[10],
              wk[11], wk[12], wk[13], wk[14], wk[15], wk[16], wk[17], wk[18], wk[19], wk[20], wk[21])  # fmt: skip
        nb = (rw.size - (2 * n_steps + 1)) // 6 if road else 0  # rows of the breakpoint section
        for blk in prange(ms.size // BLOCK):
            base = blk * BLOCK
            work, o = block_work(N_WORK_LOCATED, ms.dtype)
            init_block(work, o, base, ms, mu, k1, k2, b1, b2, h, settling_band, g)
            init_laws(work, o, base, ms, mu, law)
            # step 0 (from t = 0+, not a sample) A -> B; then odd steps B -> A, even steps A -> B
            ib = located_block_step(work, o, 0, rw, rv, cv, dt, hdt, sdt, one, zero, law_flags, wq, False, 0, B,
                                    n_steps, 0, nb)  # fmt: skip
            k = 1
            while k + 1 < n_steps:
                ib = located_block_step(work, o, k, rw, rv, cv, dt, hdt, sdt, one, zero, law_flags, wq, True, B, 0,
                                        n_steps, ib, nb)  # fmt: skip
                ib = located_block_step(work, o, k + 1, rw, rv, cv, dt, hdt, sdt, one, zero, law_flags, wq, True, 0,
                                        B, n_steps, ib, nb)  # fmt: skip
                k += 2
            if k < n_steps:
                ib = located_block_step(work, o, k, rw, rv, cv, dt, hdt, sdt, one, zero, law_flags, wq, True, B, 0,
                                        n_steps, ib, nb)  # fmt: skip
            w1 = d1 = zero
            if road:
                w1, d1 = rw[2 * n_steps], rv[2 * n_steps]
            rt = (w1, d1, w1, d1, w1, d1)
            fn = float(n_steps)
            if n_steps % 2 == 0:  # the last sample, in A (n even) or B: record only
                for j in range(BLOCK):
                    advance_rk4(work, o + j, fn, rt, dt, hdt, sdt, one, zero, law_flags, wq, cv, True, False, False,
                                0, 0)  # fmt: skip
            else:
                for j in range(BLOCK):
                    advance_rk4(work, o + j, fn, rt, dt, hdt, sdt, one, zero, law_flags, wq, cv, True, False, False,
                                B, B)  # fmt: skip
            finish_block(work, o, base, ms, mu, h, n_steps, g, out, not road, contact, iso)

    return sweep


TAYLOR_TERMS = 18  # exp series terms after scaling: 0.5^19/19! ~ 2e-23, below float64 rounding
SCALED_NORM = 0.5  # scale A*dt by 2^-s until its 1-norm is at most this, then square s times


@njit(inline="always", **NUMBA_OPTS)
def matmul4(a, b, out):
    """out = a @ b for 4x4 arrays (out must not be a or b)."""
    for r in range(4):
        for c in range(4):
            acc = 0.0
            for m in range(4):
                acc += a[r, m] * b[m, c]
            out[r, c] = acc


@njit(**NUMBA_OPTS)
def step_matrix(ms, mu, k1, k2, b1, b2, dt, exact, scratch):
    """One combination's step matrix, written to scratch[0] (shape (4, 4)).

    exact False: RK4's amplification matrix R(Z) = I + Z(I + Z/2(I + Z/3(I + Z/4))), Z = A*dt,
    which advances y exactly as the four RK4 stages do.  exact True: exp(Z) by scaling and
    squaring a Taylor series of TAYLOR_TERMS terms (no truncation error in float64).

    scratch : ndarray, shape (3, 4, 4)
        Work space; scratch[0] is the result.
    """
    z = scratch[1]
    state_matrix_into(ms, mu, k1, k2, b1, b2, z)
    z[:, :] *= dt
    squarings = 0
    terms = 4
    if exact:
        norm = 0.0
        for c in range(4):
            col = abs(z[0, c]) + abs(z[1, c]) + abs(z[2, c]) + abs(z[3, c])
            norm = max(norm, col)
        while norm > SCALED_NORM:
            norm *= 0.5
            squarings += 1
        z[:, :] *= 0.5**squarings
        terms = TAYLOR_TERMS
    e = scratch[0]
    tmp = scratch[2]
    # Horner: e = I + Z/terms, then e = I + (Z/m) e for m = terms-1 .. 1
    for r in range(4):
        for c in range(4):
            e[r, c] = z[r, c] / terms + (1.0 if r == c else 0.0)
    for m in range(terms - 1, 0, -1):
        matmul4(z, e, tmp)
        for r in range(4):
            for c in range(4):
                e[r, c] = tmp[r, c] / m + (1.0 if r == c else 0.0)
    for _ in range(squarings):
        matmul4(e, e, tmp)
        e[:, :] = tmp


@njit(inline="always", **NUMBA_OPTS)
def advance_linear(work, jj, k):
    """Lane jj: state <- P @ state with the lane's step matrix (rows P0..), then record sample k."""
    y1 = work[Y1, jj]
    v1 = work[V1, jj]
    y2 = work[Y2, jj]
    v2 = work[V2, jj]
    n1 = work[P0, jj] * y1 + work[P0 + 1, jj] * v1 + work[P0 + 2, jj] * y2 + work[P0 + 3, jj] * v2
    n2 = work[P0 + 4, jj] * y1 + work[P0 + 5, jj] * v1 + work[P0 + 6, jj] * y2 + work[P0 + 7, jj] * v2
    n3 = work[P0 + 8, jj] * y1 + work[P0 + 9, jj] * v1 + work[P0 + 10, jj] * y2 + work[P0 + 11, jj] * v2
    n4 = work[P0 + 12, jj] * y1 + work[P0 + 13, jj] * v1 + work[P0 + 14, jj] * y2 + work[P0 + 15, jj] * v2
    work[Y1, jj] = n1
    work[V1, jj] = n2
    work[Y2, jj] = n3
    work[V2, jj] = n4
    acc = -work[KA, jj] * (n1 - n3) - work[CA, jj] * (n2 - n4)  # body acceleration x1''
    unload = work[TB, jj] * n3 + work[TC, jj] * n4
    dpow = work[CA, jj] * (n2 - n4) * (n2 - n4)  # D*s'/ms, D = b1*s'
    record(work, jj, k, n1, n1 - n3, n3, acc, unload, 0.0, 1.0, 0.0, True, False, False, NO_WK, dpow, 0.0, False)


@njit(parallel=True, **NUMBA_OPTS)
def sweep_linear(ms, mu, k1, k2, b1, b2, h, dt, exact, n_steps, settling_band, g, out):
    """Advance each combination by its own step matrix, y_k = P y_(k-1); metrics only.

    Step road and linear laws only (the engine checks).

    Parameters
    ----------
    exact : bool
        P = exp(A*dt) (no truncation error) if True, else RK4's R(A*dt) (``step_matrix``).
    ms, mu, k1, k2, b1, b2, h, dt, n_steps, settling_band, g, out
        As for ``sweep_kernel``'s entry point; float64 only.
    """
    for blk in prange(ms.size // BLOCK):
        base = blk * BLOCK
        work, o = block_work(N_WORK_LINEAR, ms.dtype)
        scratch = np.empty((3, 4, 4))
        init_block(work, o, base, ms, mu, k1, k2, b1, b2, h, settling_band, g)
        for j in range(BLOCK):  # the step matrix joins the working array: one allocation, no aliasing
            i = base + j
            jj = o + j
            work[RR, jj] = 1.0
            work[GAP, jj] = NO_STOP_GAP
            work[KSA, jj] = 0.0
            work[KSB, jj] = 0.0
            step_matrix(ms[i], mu[i], k1[i], k2[i], b1[i], b2[i], dt, exact, scratch)
            for e in range(16):
                work[P0 + e, jj] = scratch[0, e // 4, e % 4]
        for k in range(1, n_steps + 1):
            fk = float(k)
            for j in range(BLOCK):
                advance_linear(work, o + j, fk)
        finish_block(work, o, base, ms, mu, h, n_steps, g, out, True, False, False)


@njit(**NUMBA_OPTS)
def road_step_matrices(ms, mu, k1, k2, b1, b2, dt, scratch):
    """One combination's RK4 step in matrix form with a road input, written to scratch[:, :10]:
    y_(k+1) = R y_k + G0 u(t_k) + G1 u(t_k + dt/2) + G2 u(t_k + dt), u = (w, w'), columns
    [R | G0 | G1 | G2].  RK4 on x' = A x + B u is linear in (y, u0, u1, u2), so each column is one
    RK4 step of a unit vector (model.state_matrix's A; B puts k2/mu*w + b2/mu*w' on x2'').

    scratch : ndarray, shape (4, 10)
        Overwritten.
    """
    a = np.empty((4, 4))
    state_matrix_into(ms, mu, k1, k2, b1, b2, a)
    bw = k2 / mu  # x2'' gains k2/mu*w + b2/mu*w'
    bd = b2 / mu
    hdt = 0.5 * dt
    y = np.empty(4)
    st = np.empty(4)
    k = np.empty((4, 4))
    for col in range(N_ROAD_COLS):
        y[:] = 0.0
        u = np.zeros(6)  # (w, w') at the three stage times
        if col < 4:
            y[col] = 1.0
        else:
            u[col - 4] = 1.0
        for stage in range(4):  # 1. start, 2. and 3. midpoint, 4. end
            c = 0.0 if stage == 0 else (hdt if stage < 3 else dt)
            for r in range(4):
                st[r] = y[r] + (c * k[stage - 1, r] if stage > 0 else 0.0)
            iu = 0 if stage == 0 else (2 if stage < 3 else 4)
            for r in range(4):
                acc = 0.0
                for m in range(4):
                    acc += a[r, m] * st[m]
                k[stage, r] = acc
            k[stage, 3] += bw * u[iu] + bd * u[iu + 1]
        for r in range(4):
            scratch[r, col] = y[r] + dt / 6.0 * (k[0, r] + 2.0 * k[1, r] + 2.0 * k[2, r] + k[3, r])


@njit(inline="always", **NUMBA_OPTS)
def road_row(work, jj, q, y1, v1, y2, v2, w0, d0, w1, d1, w2, d2):
    """One row of [R | G0 | G1 | G2] (starting at row q of the working array) times (y, u0, u1, u2)."""
    return (
        work[q, jj] * y1 + work[q + 1, jj] * v1 + work[q + 2, jj] * y2 + work[q + 3, jj] * v2
        + work[q + 4, jj] * w0 + work[q + 5, jj] * d0 + work[q + 6, jj] * w1 + work[q + 7, jj] * d1
        + work[q + 8, jj] * w2 + work[q + 9, jj] * d2
    )  # fmt: skip


@njit(inline="always", **NUMBA_OPTS)
def advance_linear_road(work, jj, k, w0, d0, w1, d1, w2, d2):
    """Lane jj: state <- R state + G0 u0 + G1 u1 + G2 u2 (rows P0 ..), then record sample k with
    the road (w2, d2) at t_k."""
    y1 = work[Y1, jj]
    v1 = work[V1, jj]
    y2 = work[Y2, jj]
    v2 = work[V2, jj]
    n1 = road_row(work, jj, P0, y1, v1, y2, v2, w0, d0, w1, d1, w2, d2)
    n2 = road_row(work, jj, P0 + N_ROAD_COLS, y1, v1, y2, v2, w0, d0, w1, d1, w2, d2)
    n3 = road_row(work, jj, P0 + 2 * N_ROAD_COLS, y1, v1, y2, v2, w0, d0, w1, d1, w2, d2)
    n4 = road_row(work, jj, P0 + 3 * N_ROAD_COLS, y1, v1, y2, v2, w0, d0, w1, d1, w2, d2)
    work[Y1, jj] = n1
    work[V1, jj] = n2
    work[Y2, jj] = n3
    work[V2, jj] = n4
    acc = -work[KA, jj] * (n1 - n3) - work[CA, jj] * (n2 - n4)  # body acceleration x1''
    defl = n3 - w2  # tire deflection x2 - w
    unload = work[TB, jj] * defl + work[TC, jj] * (n4 - d2)  # (Fs - F)/mu, (L2)
    dpow = work[CA, jj] * (n2 - n4) * (n2 - n4)  # D*s'/ms, D = b1*s'
    record(work, jj, k, n1, n1 - n3, defl, acc, unload, 0.0, 1.0, 0.0, False, False, False, NO_WK, dpow, 0.0, False)


@njit(parallel=True, **NUMBA_OPTS)
def sweep_linear_road(ms, mu, k1, k2, b1, b2, h, rw, rv, dt, n_steps, settling_band, g, out):
    """Linear laws on a road given by stage tables: RK4 in matrix form, each combination's own
    [R | G0 | G1 | G2] (``road_step_matrices``); RK4's numbers up to rounding.  Metrics only.

    Parameters
    ----------
    rw, rv : ndarray, shape (2*n_steps + 1,)
        Road height [m] and rate [m/s] at t_j = j*dt/2 (``Road.stage_table``), float64.
    ms, mu, k1, k2, b1, b2, h, dt, n_steps, settling_band, g, out
        As for ``sweep_kernel``'s entry point (h: zeros, the frame's shift of a road); float64 only.
    """
    for blk in prange(ms.size // BLOCK):
        base = blk * BLOCK
        work, o = block_work(N_WORK_LINEAR_ROAD, ms.dtype)
        scratch = np.empty((4, N_ROAD_COLS))
        init_block(work, o, base, ms, mu, k1, k2, b1, b2, h, settling_band, g)
        for j in range(BLOCK):
            i = base + j
            jj = o + j
            work[RR, jj] = 1.0
            work[GAP, jj] = NO_STOP_GAP
            work[KSA, jj] = 0.0
            work[KSB, jj] = 0.0
            road_step_matrices(ms[i], mu[i], k1[i], k2[i], b1[i], b2[i], dt, scratch)
            for e in range(4 * N_ROAD_COLS):
                work[P0 + e, jj] = scratch[e // N_ROAD_COLS, e % N_ROAD_COLS]
        for k in range(n_steps):
            w0, d0 = rw[2 * k], rv[2 * k]
            w1, d1 = rw[2 * k + 1], rv[2 * k + 1]
            w2, d2 = rw[2 * k + 2], rv[2 * k + 2]
            fk = float(k + 1)
            for j in range(BLOCK):
                advance_linear_road(work, o + j, fk, w0, d0, w1, d1, w2, d2)
        finish_block(work, o, base, ms, mu, h, n_steps, g, out, False, False, False)


TRAJECTORY_COLUMNS = ("z1", "v1", "z2", "v2", "body_acc", "unload", "tire_defl", "stop_compression", "damper_per_ms",
                      "topout_extension")  # fmt: skip


@functools.cache
def trajectory_kernel(flags: KernelFlags = PAPER_LAWS):
    """RK4 for one combination (float64), keeping the whole time history; laws (and ``located``)
    as for ``sweep_kernel``, the same arithmetic (``flags.iso`` is ignored: no metrics here).

    Returns
    -------
    trajectory : numba dispatcher
        ``trajectory(params, rw, rv, cv, dt, n_steps, g, out)`` with ``params`` the combination's
        (ms, mu, k1, k2, b1, b2, h, then the law axes in LAW_COLUMNS order), shape (7 + N_LAW,),
        road tables and damper curve as for ``sweep_kernel``, and ``out`` of shape
        (n_steps + 1, len(TRAJECTORY_COLUMNS)), overwritten: row k at t = k*dt (row 0 at t = 0+),
        columns as in TRAJECTORY_COLUMNS (shifted frame; damper_per_ms is D/ms [m/s^2]).
    """
    flags = KernelFlags(*flags).canonical()
    road, located = flags.road, flags.located
    law_flags = law_flags_of(flags._replace(iso=False))
    n_rows = N_WORK_LOCATED if located else N_WORK

    @njit(**NUMBA_OPTS)
    def trajectory(params, rw, rv, cv, dt, n_steps, g, out):
        lanes = np.empty((params.size, BLOCK))  # the combination in every lane of one block
        for q in range(params.size):
            lanes[q, :] = params[q]
        work, o = block_work(n_rows, lanes.dtype)
        init_block(work, o, 0, lanes[0], lanes[1], lanes[2], lanes[3], lanes[4], lanes[5], lanes[6], 0.0, g)
        init_laws(work, o, 0, lanes[0], lanes[1], lanes[7:])
        hdt = 0.5 * dt
        sdt = dt / 6.0
        nb = (rw.size - (2 * n_steps + 1)) // 6 if road else 0  # rows of the breakpoint section
        ib = 0
        for k in range(n_steps + 1):
            w1 = d1 = w2 = d2 = w4 = d4 = 0.0
            if road:
                w1, d1 = rw[2 * k], rv[2 * k]
                if k < n_steps:
                    w2, d2, w4, d4 = rw[2 * k + 1], rv[2 * k + 1], rw[2 * k + 2], rv[2 * k + 2]
            rt = (w1, d1, w2, d2, w4, d4)
            z1 = work[Y1, o]
            v1 = work[V1, o]
            z2 = work[Y2, o]
            v2 = work[V2, o]
            p, q = lane_params(work, o)
            a1, _, unload, defl, comp, dmp, ext = slopes(z1, v1, z2, v2, w1, d1, p, q, cv, 0.0, law_flags)
            out[k, 0] = z1
            out[k, 1] = v1
            out[k, 2] = z2
            out[k, 3] = v2
            out[k, 4] = a1
            out[k, 5] = unload
            out[k, 6] = defl
            out[k, 7] = comp
            out[k, 8] = dmp
            out[k, 9] = ext
            if k < n_steps:
                advance_rk4(work, o, float(k), rt, dt, hdt, sdt, 1.0, 0.0, law_flags, NO_WK, cv, False, True, located)
                if located:
                    rl, nxt = located_road(rw, rv, k, n_steps, ib, nb, 0.0, road)
                    if work[SWITCHED, o] > 0.0 or nxt != ib:
                        for c in range(4):  # the step's start state, for locate_step (one lane: no alternation)
                            work[B + c, o] = out[k, c]
                        locate_step(work, o, rl, dt, law_flags, cv, B, 0)
                    ib = nxt

    return trajectory
