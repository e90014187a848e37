"""A new road and a new metric declared here, through the registries only (no edit of the
package), run through the grid, the engine and the RK4 kernel, and checked against an
independent integration of the same equations (scipy's DOP853 at tight tolerances)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from qcar_fast import engine, laws, metrics, model, road
from qcar_fast.grid import GridSpec
from qcar_fast.model import G, Parameter


@dataclass(frozen=True)
class RiseRoad(road.Road):
    """A smooth rise to H: w = H*u^2/(1 + u^2), u = t/T, for t >= 0 (w and w' start at 0)."""

    kind: ClassVar[str] = "rise"
    axes: ClassVar[dict[str, Parameter]] = {
        "rise_height": Parameter("m", "final height H of the rise", 1e-6, 1.0, "positive", (0.02,), "rise height H"),
        "rise_time": Parameter("s", "time T at which the rise is half done", 1e-3, 10.0, "positive", (0.1,)),
    }
    rise_height: float = 0.02
    rise_time: float = 0.1

    def __post_init__(self) -> None:
        self.check_axes()

    def height(self, t: np.ndarray | float) -> np.ndarray:
        u = np.maximum(np.asarray(t, dtype=np.float64), 0.0) / self.rise_time
        return self.rise_height * u * u / (1.0 + u * u)

    def rate(self, t: np.ndarray | float) -> np.ndarray:
        u = np.maximum(np.asarray(t, dtype=np.float64), 0.0) / self.rise_time
        return self.rise_height * 2.0 * u / (1.0 + u * u) ** 2 / self.rise_time


# A metric from rows the kernels already write: the body acceleration's crest factor.
CREST = metrics.Metric(
    "1",
    "body_acc_peak / body_acc_rms",
    label="body acceleration crest factor",
    derive=lambda rows, n_steps, dt: rows["body_acc_peak"] / rows["body_acc_rms"],
)


@pytest.fixture
def registered(monkeypatch: pytest.MonkeyPatch):
    """RiseRoad and the crest factor in the registries for one test, then the registries as before."""
    saved = [(d, dict(d)) for d in (road.ROADS, model.PARAMETERS, model.ROAD_AXES, model.ROAD_DEFAULTS)]
    model.add_road(RiseRoad)
    monkeypatch.setitem(metrics.METRICS, "body_acc_crest", CREST)
    yield
    for d, before in saved:
        d.clear()
        d.update(before)


def reference(ms: float, mu: float, k1: float, k2: float, b1: float, b2: float, r: RiseRoad, dt: float, n: int):
    """The metrics of one combination from DOP853's samples of (E1)-(E2) with linear laws."""

    def rhs(t: float, y: np.ndarray) -> list[float]:
        x1, v1, x2, v2 = y
        w, wd = float(r.height(t)), float(r.rate(t))
        q = k1 * (x1 - x2) + b1 * (v1 - v2)
        return [v1, -q / ms, v2, (q - k2 * (x2 - w) - b2 * (v2 - wd)) / mu]

    t = np.arange(1, n + 1) * dt
    sol = solve_ivp(rhs, (0.0, n * dt), [0.0, 0.0, 0.0, 0.0], "DOP853", t_eval=t, rtol=1e-12, atol=1e-15)
    x1, v1, x2, v2 = sol.y
    w, wd = r.height(t), r.rate(t)
    acc = (-k1 * (x1 - x2) - b1 * (v1 - v2)) / ms
    samples = {
        "body_acc": acc,
        "susp_travel": x1 - x2,
        "tire_defl": x2 - w,
        "load_ratio": (k2 * (x2 - w) + b2 * (v2 - wd)) / ((ms + mu) * G),
    }
    out = metrics.from_samples(samples, dt)
    out["body_acc_crest"] = float(np.max(np.abs(acc)) / np.sqrt(np.mean(acc**2)))
    return out


@pytest.mark.usefixtures("registered")
def test_a_road_and_a_metric_declared_outside_the_package_run_through_the_kernel() -> None:
    physics = engine.Physics(road="rise")
    assert model.axis_names("rise")[:2] == ("rise_height", "rise_time")
    spec = GridSpec.from_strings({"rise_time": "0.05,0.2", "mu": "35", "k1": "16000,24000", "b2": "0,200"}, 2, physics)
    solver = engine.SolverConfig(dt=1e-3, t_end=1.5, method="rk4", metrics=(*metrics.BASIC, "body_acc_crest"))
    lo, hi = spec.bounds()
    n_steps = engine.check(solver, spec.physics, lo, hi, spec.roads)
    cols = spec.columns(0, spec.size)
    got = engine.compute_metrics(cols, solver, spec.physics)
    assert spec.size == 16 and set(got) == {*metrics.BASIC, "body_acc_crest"}
    for i in (0, 5, 10, 15):
        vehicle = [cols[name][i] for name in model.VEHICLE_AXES]
        rise = RiseRoad(rise_height=cols["rise_height"][i], rise_time=cols["rise_time"][i])
        want = reference(*vehicle, rise, solver.dt, n_steps)
        for name in ("body_acc_peak", "body_acc_rms", "susp_travel_peak", "tire_defl_rms", "tire_rebound_peak",
                     "tire_load_ratio_peak", "body_acc_crest"):  # fmt: skip
            assert got[name][i] == pytest.approx(want[name], rel=1e-6), (name, i)
        assert np.isnan(got["tire_defl_peak"][i]) and np.isnan(got["settling_time"][i])  # step road only
    # the road's axes are parameters like any other: validated, described, labelled
    assert model.PARAMETERS["rise_height"].unit == "m"
    assert RiseRoad(0.03, 0.2).describe() == {"kind": "rise", "rise_height": 0.03, "rise_time": 0.2}
    with pytest.raises(model.ParameterError, match="rise_time = -1 s: must be > 0"):
        RiseRoad(0.03, -1.0)


def test_the_registries_are_restored(registered: None) -> None:
    assert "rise" in road.ROADS and "body_acc_crest" in metrics.METRICS


def test_after_the_fixture_no_trace() -> None:
    assert "rise" not in road.ROADS and "rise_height" not in model.PARAMETERS and "rise" not in model.ROAD_AXES


def test_every_kernel_row_is_read_by_a_metric_or_a_derivation() -> None:
    # finish() reads the kernel's rows by name: every basic and weighted metric must come out of
    # rows that exist, and every row the kernel writes is used by some metric
    rows = {name: np.full(3, 2.0) for name in metrics.KERNEL_ROWS}
    read: set[str] = set()

    class Spy(dict):
        def __getitem__(self, key: str) -> np.ndarray:
            read.add(key)
            return super().__getitem__(key)

    spy = Spy(rows)
    for name, spec in metrics.METRICS.items():
        spec.column(name, spy, 10, 1e-3)
    assert read == set(metrics.KERNEL_ROWS)


@pytest.mark.parametrize("name", list(laws.OPTIONAL_LAWS))
def test_an_optional_law_is_declared_once_and_every_layer_follows(name: str) -> None:
    # each place that knows the optional laws reads them from laws.OPTIONAL_LAWS: the model's
    # parameters and law axes, the kernels' flags and law rows, the physics' flag, metadata,
    # dt check and frequency refusal, the CLI's options and notes, and docs/columns.md
    from typer.testing import CliRunner

    from qcar_fast import columns, frequency
    from qcar_fast.cli import app
    from qcar_fast.kernel_flags import KernelFlags

    law = laws.OPTIONAL_LAWS[name]
    axes = tuple(law.axes)
    for axis, spec in law.axes.items():
        assert model.PARAMETERS[axis] is spec and model.LAW_OFF[axis] == law.off[axis]
        assert axis in model.KERNEL_LAW_AXES and f"| `{axis}` |" in columns.markdown()
    assert model.law_axes("passive", (name,)) == axes and model.law_axes("passive") == ()
    assert model.optional_laws_of([axes[0]]) == (name,)
    assert name in KernelFlags._fields and not getattr(KernelFlags(), name)
    physics = engine.Physics(stop=True).with_given_axes(axes)
    assert physics.optional_laws == (name,) and physics.law_axes == axes
    assert getattr(physics.kernel_flags(), name) and not physics.linear
    assert physics.law_words()[law.title].startswith(axes[0]) and physics.describe()[law.title] is True
    # the dt check counts the law's stiffness at its largest values
    hi = {"ms": 255.0, "mu": 35.0, "k1": 2e4, "k2": 1.7e5, "b1": 1e3, "b2": 0.0, "stop_k": 1.0}
    stiff = hi | {a: (1e9 if a.endswith(("_k", "_k3")) else 0.0) for a in axes}
    lo = dict(hi)
    assert engine.spectrum_bound(lo, stiff, physics)[0].k_max > 10 * engine.spectrum_bound(lo, hi, physics)[0].k_max
    spec = GridSpec.from_strings(dict.fromkeys(axes, "0") | {"stop_gap": "0", "stop_k": "0"}, 2, engine.Physics())
    assert spec.physics.optional_laws == (name,)
    with pytest.raises(model.ParameterError, match=f"a {law.words} is not linear"):
        frequency.check(spec)
    # its options exist, with its notes, and its pairing rule is the CLI's
    helptext = CliRunner().invoke(app, ["grid", "--help"], env={"COLUMNS": "200", "NO_COLOR": "1"}).output
    for axis in axes:
        assert "--" + axis.replace("_", "-") in helptext
    for note in law.notes.values():  # the help wraps lines, and at hyphens
        assert "".join(note.split()) in "".join(helptext.split())
    for axis, _ in law.needs:
        result = CliRunner().invoke(app, ["grid", "--" + axis.replace("_", "-"), "1", "--n", "2"])
        assert result.exit_code == 2 and law.needs_words in " ".join(result.output.split()), result.output
