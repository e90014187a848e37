"""The benchmark harness: the peers compute the same metrics, records carry what they claim."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from qcar_fast import baselines, bench
from qcar_fast.cli import app
from qcar_fast.engine import SolverConfig
from qcar_fast.kernel_flags import KernelFlags

SHORT = SolverConfig(dt=1e-3, t_end=0.3)
PEERS = ["scipy-solve_ivp-rk45", "scipy-lsim", "numpy-rk4", "numba-naive"]


@pytest.mark.parametrize("name", PEERS)
def test_peers_compute_the_engines_metrics(name: str) -> None:
    params = bench.paper_like_params(5, seed=3)
    want = bench.METHODS["engine-exact"][0](params, SHORT)
    got = bench.METHODS[name][0](params, SHORT)
    tol = {"scipy-solve_ivp-rk45": 1e-5, "scipy-lsim": 1e-9, "numpy-rk4": 1e-5, "numba-naive": 1e-5}[name]
    for metric in bench.CONTINUOUS:
        np.testing.assert_allclose(got[metric], want[metric], rtol=tol, err_msg=f"{name} {metric}")
    np.testing.assert_array_equal(got["lifts_off"], want["lifts_off"])


@pytest.mark.slow
def test_measure_all_records(monkeypatch: pytest.MonkeyPatch) -> None:
    # Two stand-in methods with known costs: each sleeps a known time, one is off the exact
    # metrics by a known factor, the other holds a known amount of memory.  The records must
    # report those numbers, and the calls must come in the order the docstring promises.
    calls: list[tuple[str, int, int]] = []
    exact = bench.METHODS["engine-exact"][0]

    def stand_in(name: str, sleep_s: float, rel_error: float, ballast_mib: int) -> baselines.Method:
        def run(params: dict[str, np.ndarray], solver: SolverConfig) -> dict[str, np.ndarray]:
            calls.append((name, len(params["ms"]), solver.n_steps))
            first = solver.n_steps != SHORT.n_steps
            time.sleep(FIRST_CALL_S if first else sleep_s)
            ballast = np.ones(ballast_mib * 2**20 // 8)  # written, so resident
            got = exact(params, solver)
            del ballast
            return {k: v * (1 + rel_error) if k in bench.CONTINUOUS else v for k, v in got.items()}

        return run

    methods = {"a": (stand_in("a", 0.05, 1e-3, 0), "A", 0, 0), "b": (stand_in("b", 0.1, 0.0, 300), "B", 0, 0)}
    monkeypatch.setattr(bench, "METHODS", methods)
    records = bench.measure_all({"a": 64, "b": 40}, SHORT, repeats=2)
    block = bench.block.BLOCK
    assert calls == [("a", block, 10), ("b", block, 10)] + [("a", 64, 300), ("b", 40, 300)] * 2  # round-robin
    a, b = records
    assert (a.method, a.n, a.n_steps, a.note, b.method, b.n, b.note) == ("a", 64, 300, "A", "b", 40, "B")
    for r, sleep_s in ((a, 0.05), (b, 0.1)):
        # the best of two sleeps, plus the exact kernel's time: at least the sleep (an upper bound
        # would be a timing assert that a loaded machine can fail; timings belong to the benchmark)
        assert sleep_s <= r.run_s
        assert r.combination_steps_per_s == pytest.approx(r.n * 300 / r.run_s, rel=1e-12)
        assert r.compile_s >= FIRST_CALL_S
    assert a.max_rel_error == pytest.approx(1e-3, rel=1e-6)  # against the independent exact reference
    assert b.max_rel_error < 1e-10
    if bench.reset_peak_rss():  # the high-water mark is reset before each call: b's ballast is b's alone
        assert 280 < b.peak_rss_mib - a.peak_rss_mib < 400


FIRST_CALL_S = 0.2  # the stand-ins' first call (compilation) takes this long [s]


class Counted:
    """A number that counts the additions, subtractions and multiplications done with it
    (negation, abs, comparisons and max/min are not flops in bench's count)."""

    ops = 0

    def __init__(self, value: float) -> None:
        self.v = float(value)

    @staticmethod
    def _v(other: object) -> float:
        return other.v if isinstance(other, Counted) else float(other)  # type: ignore[arg-type]

    def _op(self, value: float) -> Counted:
        Counted.ops += 1
        return Counted(value)

    def __add__(self, o: object) -> Counted:
        return self._op(self.v + self._v(o))

    __radd__ = __add__

    def __sub__(self, o: object) -> Counted:
        return self._op(self.v - self._v(o))

    def __rsub__(self, o: object) -> Counted:
        return self._op(self._v(o) - self.v)

    def __mul__(self, o: object) -> Counted:
        return self._op(self.v * self._v(o))

    __rmul__ = __mul__

    def __neg__(self) -> Counted:
        return Counted(-self.v)

    def __abs__(self) -> Counted:
        return Counted(abs(self.v))

    def __gt__(self, o: object) -> bool:
        return self.v > self._v(o)

    def __ge__(self, o: object) -> bool:
        return self.v >= self._v(o)

    def __lt__(self, o: object) -> bool:
        return self.v < self._v(o)


def test_flop_counts_are_the_kernels_operations(monkeypatch: pytest.MonkeyPatch) -> None:
    # One combination-step of each sweep kernel run in Python on counting numbers: the FLOP
    # bounds rest on these counts, so they must be what the kernel source does.
    from qcar_fast import laws
    from qcar_fast.kernels import block, matrix
    from qcar_fast.kernels import cpu as kernels

    for module in (kernels, block, matrix, laws):  # every jitted helper in its Python form, so it counts too
        for name, value in vars(module).items():
            if hasattr(value, "py_func") and name not in ("advance_rk4", "advance_linear"):
                monkeypatch.setattr(module, name, value.py_func)
    rng = np.random.default_rng(1)
    work = np.array([[Counted(rng.random())] for _ in range(matrix.N_WORK_LINEAR)], dtype=object)
    Counted.ops = 0
    road = (Counted(0.0),) * 6  # the step road's: not read by the default entry point
    dt = (Counted(1e-3), Counted(5e-4), Counted(1e-3 / 6))
    flags = KernelFlags()  # the default laws, the step road, no Wk filter
    laws_of = block.law_flags_of(flags)
    cv = np.zeros(2)  # no damper curve
    kernels.advance_rk4.py_func(
        work, 0, 5.0, road, *dt, Counted(1.0), Counted(0.0), laws_of, block.NO_WK, cv, True, True
    )
    assert Counted.ops == bench.FLOPS_RK4_STEP
    Counted.ops = 0
    matrix.advance_linear.py_func(work, 0, 5.0)
    assert Counted.ops == bench.FLOPS_MATRIX_STEP


def test_fma_probe_does_the_multiply_adds_it_counts() -> None:
    # u <- u*a + b, n times, has the closed form a^n u + b (1 - a^n) / (1 - a): every element
    # must have had exactly n_rep * FMA_CHAIN multiply-adds, as machine_limit's count assumes
    x = np.random.default_rng(2).random((4, 3, bench.block.BLOCK))
    a, b, n_rep = 0.999, 1e-3, 37
    got = x.copy()
    bench._fma_peak_kernel(got, a, b, n_rep)
    n = n_rep * bench.FMA_CHAIN
    np.testing.assert_allclose(got, a**n * x + b * (1 - a**n) / (1 - a), rtol=1e-12)


def test_machine_limit_is_plausible() -> None:
    import llvmlite.binding as llvm

    m = bench.machine_limit()
    # vector width from /proc/cpuinfo against LLVM's own detection of the host
    features = set(llvm.get_host_cpu_features().flatten().split(","))
    assert m.vector_doubles == (8 if "+avx512f" in features else 4 if "+avx2" in features else 2)
    assert 1 <= m.cores <= (os.cpu_count() or 1)
    # no CPU core does more than 2 FMA units x 8 doubles x 2 flops at 6 GHz
    assert 0.5 < m.measured_gflops < m.cores * 6.0 * 8 * 2 * 2


def test_spread_summary_and_ratio_check() -> None:
    rates = [{"engine-rk4": 3e8, "numba-naive": 2e7}, {"engine-rk4": 1e8, "numba-naive": 2e7}]
    s = bench.summarise_spread(
        rates + [{"engine-rk4": 2e8, "numba-naive": 1e7}], {"engine-rk4": 9e7, "numba-naive": 1e7}
    )
    assert (s["processes"], s["min"], s["median"], s["max"]) == (3, 1e8, 2e8, 3e8)
    # ratios 15, 5, 20 (children) and 9 (this process): median 12
    assert (s["ratio_to_naive_min"], s["ratio_to_naive_median"], s["ratio_to_naive_max"]) == (5.0, 12.0, 20.0)
    assert bench.ratio_failure({"spread": s}, floor=12.0) is None  # one slow process does not fail the run
    failure = bench.ratio_failure({"spread": s}, floor=12.5)
    assert failure is not None and "12.0x" in failure and "12.5x" in failure and "\n" not in failure


@pytest.mark.slow
def test_bench_cli_writes_json(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # a miniature suite through the real command, so its output path and format are covered
    small = {name: (fn, note, 4, 4) for name, (fn, note, _, _) in bench.METHODS.items()}
    monkeypatch.setattr(bench, "METHODS", small)
    monkeypatch.setattr(bench, "SPREAD_PROCESSES", {True: 2, False: 2})
    monkeypatch.setattr(bench, "RATIO_FLOOR", 1e9)  # no engine is that fast: --check must fail
    out = tmp_path / "b.json"
    result = CliRunner().invoke(app, ["bench", "--quick", "--check", "-o", str(out)])
    assert result.exit_code == 1, result.output
    problems = [line for line in result.stderr.splitlines() if not line.startswith("  ")]  # progress is indented
    assert len(problems) == 1 and problems[0].startswith("FAIL: engine-rk4 is only"), problems
    data = json.loads(out.read_text())  # written all the same, for the log
    assert isinstance(data, list)
    extra = {"bound-rk4-flops-nominal", "bound-rk4-flops-measured", "engine-rk4-spread", "frequency-closed-form"}
    assert {r["method"] for r in data} == set(small) | extra
    for r in data:
        assert {"method", "n", "combination_steps_per_s", "max_rel_error", "compile_s", "peak_rss_mib"} <= set(r)
    freq = next(r for r in data if r["method"] == "frequency-closed-form")
    assert freq["n"] == 65536 and freq["combinations_per_s"] > 0 and "frequency-closed-form" in result.stdout
    engine = next(r for r in data if r["method"] == "engine-rk4")
    assert engine["ratio_to_engine"] == 1.0 and engine["cold_compile_s"] > 0
    spread = next(r for r in data if r["method"] == "engine-rk4-spread")
    assert spread["processes"] == 2 and len(spread["rates"]) == 2  # one rate from each child process
    assert spread["min"] == min(spread["rates"]) <= spread["median"] <= spread["max"] == max(spread["rates"])
    assert spread["ratio_to_naive_min"] < 1e9
    assert spread["ratio_floor"] == 1e9 * bench.vector_lanes() / bench.FLOOR_LANES
    assert (
        "| engine-rk4 |" in result.stdout and "| engine-rk4, 2 fresh processes: min / median / max |" in result.stdout
    )
    again = CliRunner().invoke(app, ["bench", "--quick", "-o", str(out)])
    assert again.exit_code == 2 and "exists" in again.output


def test_the_ratio_floor_scales_with_the_vector_width(monkeypatch: pytest.MonkeyPatch) -> None:
    """The engine's advantage over numba-naive is its SIMD lanes: the CI floor is set for 8 doubles
    a vector (AVX-512) and scales down on an AVX2 machine, where the sound kernel measures 3.5-3.7x."""
    monkeypatch.delenv("QCAR_FAST_NO_AVX512", raising=False)
    assert bench.vector_lanes("fpu sse2 avx2 fma avx512f") == 8
    assert bench.vector_lanes("fpu sse2 avx2 fma") == 4 and bench.vector_lanes("fpu sse2") == 2
    monkeypatch.setenv("QCAR_FAST_NO_AVX512", "1")
    assert bench.vector_lanes("avx2 avx512f") == 4
    monkeypatch.setattr(bench, "vector_lanes", lambda flags=None: 4)
    assert bench.ratio_floor() == bench.RATIO_FLOOR / 2 == 2.5
