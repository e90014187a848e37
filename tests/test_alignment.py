"""The sweep kernels' working arrays are 64-byte aligned, row by row, and the kernels vectorise.

numba aligns its arrays to 32 bytes, so an unaligned block was a per-process lottery;
``kernels.block.block_work`` fixes it.  Three things are checked here: the helper's rows are
aligned in fresh processes (a jitted probe over many blocks and threads), every sweep kernel
takes its working array from that helper, and the compiled kernels still use packed vector
FMAs (what the helper must not cost).
"""

from __future__ import annotations

import inspect
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from conftest import RANDOM_SETS
from qcar_fast import engine
from qcar_fast.kernel_flags import KernelFlags
from qcar_fast.kernels import block, matrix
from qcar_fast.kernels import cpu as kernels
from qcar_fast.metrics import N_OUT
from qcar_fast.model import SETTLING_BAND, G

ROOT = Path(kernels.__file__).resolve().parents[2]  # the checkout whose kernels are tested
N_PROBE_BLOCKS = 512  # blocks allocated per dtype in each probe process
N_PROCESSES = 3  # fresh processes: the raw 32-byte alignment differs between them

# Allocates as the sweep kernels do (block_work inside a prange loop) and reports, for every
# block, the raw address mod 64 of the allocation and the address mod 64 of each row's first lane.
PROBE = f"""
import json
import numpy as np
import qcar_fast
from numba import njit, prange
from qcar_fast.kernels import block, matrix

@njit(parallel=True, cache=True)
def probe(n_blocks, dtype):
    raw = np.empty(n_blocks, np.int64)
    lane0s = np.empty(n_blocks, np.int64)
    rows = np.empty((n_blocks, matrix.N_WORK_LINEAR), np.int64)
    for b in prange(n_blocks):
        work, lane0 = block.block_work(matrix.N_WORK_LINEAR, dtype)
        raw[b] = work.ctypes.data % 64
        lane0s[b] = lane0
        for r in range(matrix.N_WORK_LINEAR):
            rows[b, r] = (work.ctypes.data + (r * work.shape[1] + lane0) * work.itemsize) % 64
        work[0, lane0] = 1.0  # the array is used, so it is really allocated
    return raw, lane0s, rows

out = {{}}
for name, dtype in (("float64", np.float64), ("float32", np.float32)):
    raw, lane0s, rows = probe({N_PROBE_BLOCKS}, dtype)
    out[name] = {{"raw": sorted(set(raw.tolist())), "lane0": sorted(set(lane0s.tolist())),
                  "rows": sorted(set(rows.ravel().tolist()))}}
print(json.dumps(out))
"""


@pytest.mark.slow
def test_block_rows_are_64_byte_aligned_in_fresh_processes(tmp_path: Path) -> None:
    # the probe is compiled once into a private cache, then loaded by the other processes
    (tmp_path / "align_probe.py").write_text(PROBE)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": f"{ROOT}{os.pathsep}{tmp_path}"}

    def start() -> subprocess.Popen:
        cmd = [sys.executable, "-c", "import align_probe"]
        return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    first = start()
    first.wait(timeout=300)
    procs = [first] + [start() for _ in range(N_PROCESSES - 1)]
    raw_seen = set()
    for p in procs:
        stdout, stderr = p.communicate(timeout=300)
        assert p.returncode == 0, stderr
        result = json.loads(stdout.strip().splitlines()[-1])
        for name, itemsize in (("float64", 8), ("float32", 4)):
            got = result[name]
            assert got["rows"] == [0], f"{name}: row starts at {got['rows']} mod 64"
            assert all(0 <= lane0 < block.LANE_PAD for lane0 in got["lane0"]), got["lane0"]
            # the lane offset is exactly what the raw address needed
            assert {(-a) % 64 // itemsize for a in got["raw"]} == set(got["lane0"])
            raw_seen.update(got["raw"])
    assert raw_seen <= {0, 8, 16, 24, 32, 40, 48, 56}, raw_seen  # numba gives at least 8-byte alignment


def test_row_length_is_a_multiple_of_64_bytes_and_leaves_room() -> None:
    for itemsize in (8, 4):
        assert block.ROW_LANES * itemsize % 64 == 0
        assert block.BLOCK * itemsize % 64 == 0  # a block is a whole number of 512-bit vectors
        # the largest shift an 8-byte-aligned allocation can need still leaves BLOCK lanes
        assert (64 - 8) // itemsize + block.BLOCK <= block.ROW_LANES


# Every sweep entry point with the arguments of a short run on two blocks: the RK4 entry point
# with the default laws (float64 and float32), with every law and a road on, and the step-matrix
# kernel.  Each RK4 combination of laws is the same source with other compile-time constants.
ALL_ON = (True, True, True, True, True)  # contact, asymmetric damper, stop, road, ISO 2631-1 weighting
DEFAULT = (False, False, False, False, False)
LOCATED = (*ALL_ON, True)  # the same, switch-located (rk4-located)
CASES = [("sweep_kernel", DEFAULT, np.float64), ("sweep_kernel", DEFAULT, np.float32),
         ("sweep_kernel", ALL_ON, np.float64), ("sweep_linear", None, np.float64),
         ("sweep_kernel", LOCATED, np.float64), ("sweep_linear_road", None, np.float64)]  # fmt: skip
IDS = ["rk4-f64", "rk4-f32", "rk4-all-laws-road-wk", "linear", "rk4-located-all-laws-road-wk", "linear-road"]


def _kernel(kernel: str, flags: tuple[bool, ...] | None):
    return kernels.sweep_kernel(KernelFlags(*flags)) if kernel == "sweep_kernel" else getattr(matrix, kernel)


def _args(kernel: str, flags: tuple[bool, ...] | None, dtype: type) -> tuple:
    n = 2 * block.BLOCK
    rows = np.resize(RANDOM_SETS, (n, 7))
    cols = [np.ascontiguousarray(rows[:, i], dtype=dtype) for i in range(7)]
    out = np.empty((N_OUT, n))
    dt = 1e-3
    if kernel == "sweep_kernel":
        t = dtype
        laws = block.law_array(n, dtype, rebound_ratio=2.0, stop_gap=0.03, stop_k=5e4)
        road = [np.linspace(0, 0.01, 25).astype(dtype), np.full(25, 0.1, dtype)]
        wk = engine._wk_coefficients(dt).astype(dtype)
        return (
            *cols,
            laws,
            *road,
            np.zeros(2, dtype),
            wk,
            t(dt),
            t(dt / 2),
            t(dt / 6),
            12,
            t(SETTLING_BAND),
            t(G),
            out,
        )
    if kernel == "sweep_linear_road":
        road = [np.linspace(0, 0.01, 25), np.full(25, 0.1)]
        return (*cols, *road, dt, 12, SETTLING_BAND, G, out)
    return (*cols, dt, False, 12, SETTLING_BAND, G, out)


def test_every_sweep_kernel_is_covered() -> None:
    # a new sweep entry point must be added to CASES, so it is held to the alignment rule as well
    sweeps = {name for module in (kernels, matrix) for name in vars(module) if name.startswith("sweep_")}
    assert sweeps == {name for name, _, _ in CASES}


@pytest.mark.parametrize(("kernel", "flags", "dtype"), CASES, ids=IDS)
def test_sweep_kernels_take_their_working_array_from_block_work(
    kernel: str, flags: tuple[bool, ...] | None, dtype: type, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The kernel's Python form looks block_work up in the module at call time: count the
    # calls, check each returned block, and compare the result with the jitted kernel.
    real = block.block_work
    calls: list[tuple[int, int]] = []

    def recording(n_rows: int, dt: np.dtype) -> tuple[np.ndarray, int]:
        work, lane0 = real(n_rows, dt)
        calls.append(((work.ctypes.data + lane0 * work.itemsize) % 64, work.shape[1] * work.itemsize % 64))
        return work, lane0

    fn = _kernel(kernel, flags)
    args = _args(kernel, flags, dtype)
    jit_out = args[-1].copy()
    fn(*args[:-1], jit_out)
    monkeypatch.setattr(kernels if kernel == "sweep_kernel" else matrix, "block_work", recording)
    fn.py_func(*args)
    assert calls == [(0, 0)] * 2  # one aligned allocation per block, rows a multiple of 64 bytes
    located = flags is not None and len(flags) > 5 and flags[5]
    if located:
        # the located kernel's switch instants are roots of an interpolant, and a grazing contact
        # (a switching function whose extremum is within rounding of zero) is an excursion of
        # duration ~sqrt(rounding / curvature): the jitted form's fused, reassociated arithmetic
        # sees one where the Python form may not, 1e-9 s here (2e-6 samples of a 1.8-sample stop
        # contact).  So the time rows are held to 1e-5 samples (1e-8 s, the issue asks 0.1 sample),
        # every other row to 1e-7 relative (the samples after a moved instant, measured 1e-8)
        timing = [block.O_AIR, block.O_STOP, block.O_TOP]
        np.testing.assert_allclose(args[-1][timing], jit_out[timing], rtol=0, atol=1e-5)
        rest = [i for i in range(args[-1].shape[0]) if i not in timing]
        np.testing.assert_allclose(args[-1][rest], jit_out[rest], rtol=1e-7)
    else:
        rtol = {np.float64: 1e-12, np.float32: 1e-5}[dtype]
        np.testing.assert_allclose(args[-1], jit_out, rtol=rtol)
    source = inspect.getsource(fn.py_func)
    assert "np.zeros" not in source  # no second working array beside block_work's


# Packed fused multiply-adds on 256- or 512-bit registers, e.g. "vfmadd231pd %zmm1, %zmm2, %zmm3".
PACKED_FMA = re.compile(r"^\s*vfn?m(add|sub)\w*p[sd]\s.*%[yz]mm", re.MULTILINE)
SCALAR_FMA = re.compile(r"^\s*vfn?m(add|sub)\w*s[sd]\s", re.MULTILINE)
MIN_PACKED_FMA = {
    "sweep_kernel": 40,
    "sweep_linear": 12,
    "sweep_linear_road": 12,
}  # measured: 110-146 and 16; 0 when not vectorised


def _cpu_features() -> set[str]:
    import llvmlite.binding as llvm

    return set((numba.config.CPU_FEATURES or llvm.get_host_cpu_features().flatten()).split(","))


@pytest.mark.slow
@pytest.mark.skipif(
    not {"+avx2", "+fma"} <= _cpu_features(),
    reason="needs a CPU with AVX2 and FMA: the check looks for packed FMAs on ymm/zmm registers",
)
@pytest.mark.parametrize(("kernel", "flags", "dtype"), CASES, ids=IDS)
def test_jitted_sweep_kernels_vectorise(kernel: str, flags: tuple[bool, ...] | None, dtype: type) -> None:
    # A fresh compile (the cached one cannot be inspected); the time loop's FMAs must be the
    # packed forms.  A non-vectorised lane loop has scalar FMAs only.
    opts = {k: v for k, v in block.NUMBA_OPTS.items() if k != "cache"}
    fresh = numba.njit(parallel=True, **opts)(_kernel(kernel, flags).py_func)
    fresh(*_args(kernel, flags, dtype))
    asm = fresh.inspect_asm(fresh.signatures[0])
    packed = len(PACKED_FMA.findall(asm))
    assert packed >= MIN_PACKED_FMA[kernel], (
        f"{kernel} {flags} {dtype.__name__}: {packed} packed FMAs on ymm/zmm, {len(SCALAR_FMA.findall(asm))} "
        "scalar: the lane loop no longer vectorises"
    )


# Calls the compiled lane loop may make: LLVM intrinsics (vector math, memset, masked loads) and
# numba's reference counting.  A call to a jitted function (lane_slopes, record, a force law, ...)
# means LLVM declined to inline it, and the lane loop around it runs one lane at a time: the
# issue-9 weighted kernel once dropped to 0.09x that way while still showing packed FMAs elsewhere.
ALLOWED_CALL = re.compile(r"llvm\.|NRT_")
# Per-block set-up calls made before the time loop starts (sweep_linear builds each lane's step
# matrix once): allowed, by their unmangled name.
SETUP_CALLS = {"sweep_linear": ("step_matrix",), "sweep_linear_road": ("road_step_matrices",)}


def _function_body(ir: str, prefix: str) -> str:
    """The text of the first function defined in ``ir`` whose mangled name starts with ``prefix``."""
    match = re.search(rf'^define [^@]*@"?{re.escape(prefix)}.*?^}}', ir, re.MULTILINE | re.DOTALL)
    assert match, f"no function {prefix}... in the module"
    return match.group(0)


def lane_loop_calls(ir: str) -> list[str]:
    """Callees of the parallel loop's body (numba's ``__numba_parfor_gufunc``) that are not
    intrinsics or reference counting."""
    body = _function_body(ir, "_ZN13_3cdynamic_3e36__numba_parfor_gufunc")
    callees = re.findall(r'call [^@\n]*@"?([\w.$]+)', body)
    return sorted({c for c in callees if not ALLOWED_CALL.match(c)})


def test_lane_loop_call_check_sees_a_call() -> None:
    # the check itself, on a hand-written body: a call to a jitted helper is reported, intrinsics are not
    ir = (
        "define i32 @_ZN13_3cdynamic_3e36__numba_parfor_gufunc_0x1(ptr %a) {\n"
        "  %v = call <4 x double> @llvm.fma.v4f64(<4 x double> %x, <4 x double> %y, <4 x double> %z)\n"
        "  call void @NRT_decref(ptr %m)\n"
        "  %r = call i32 @_ZN9qcar_fast7kernels3cpu6recordB2v1(ptr %o)\n"
        "  ret i32 0\n}\n"
    )
    assert lane_loop_calls(ir) == ["_ZN9qcar_fast7kernels3cpu6recordB2v1"]


@pytest.mark.slow
@pytest.mark.parametrize(("kernel", "flags", "dtype"), CASES, ids=IDS)
def test_lane_loops_call_no_function(kernel: str, flags: tuple[bool, ...] | None, dtype: type) -> None:
    # Every helper of the time loop is inlined (lane_slopes and record are forceinline): the
    # loop body calls nothing but intrinsics, so nothing stops LLVM from vectorising the lanes.
    opts = {k: v for k, v in block.NUMBA_OPTS.items() if k != "cache"}
    fresh = numba.njit(parallel=True, **opts)(_kernel(kernel, flags).py_func)
    fresh(*_args(kernel, flags, dtype))
    calls = lane_loop_calls(fresh.inspect_llvm(fresh.signatures[0]))
    setup = SETUP_CALLS.get(kernel, ())
    assert [c for c in calls if not any(f"{len(s)}{s}B" in c for s in setup)] == []
