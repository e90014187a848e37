"""The event-located reference (tests/reference.py) against independent solutions and physics."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from force_laws import ForceLaws
from reference import STEP_ONLY, ReferenceSolution, reference, reference_metrics
from scipy.integrate import cumulative_simpson
from scipy.signal import lsim

from conftest import RANDOM_SETS
from qcar_fast import laws as plain_laws
from qcar_fast.exact import exact_states, metrics_from_states
from qcar_fast.metrics import BASIC as METRIC_NAMES  # the metrics every run writes
from qcar_fast.model import PAPER_AXES, PAPER_PARAMS, G, state_matrix
from qcar_fast.road import BumpRoad, ProfileRoad, Road, SineRoad, StepRoad

DT = 1e-3
PAPER_CASES = [
    np.array(row)
    for row in itertools.product(
        *[np.linspace(v[0], v[-1], 3) if len(v) > 1 else v for v in (PAPER_AXES[p] for p in PAPER_PARAMS)]  # --n 3
    )
]
CASE_IDS = [f"k1={r[2]:.0f},b1={r[4]:.0f},mu={r[1]:.0f}" for r in PAPER_CASES]
MIDDLE = dict(ms=255.0, mu=40.0, k1=20000.0, k2=170000.0, b1=1400.0)  # the paper's middle case


def as_deviation(sol: ReferenceSolution, h: float) -> np.ndarray:
    return np.column_stack([sol.x1 - h, sol.v1, sol.x2 - h, sol.v2])


@pytest.mark.parametrize("row", PAPER_CASES + list(RANDOM_SETS), ids=CASE_IDS + [f"random{i}" for i in range(12)])
def test_linear_step_equals_matrix_exponential(row: np.ndarray) -> None:
    # linear laws and an ideal step: the reference equals expm's exact samples (b2 > 0 in the
    # random sets: the impulse at t = 0+), in absolute coordinates against deviation ones
    ms, mu, k1, k2, b1, b2, h = row
    n = 5000
    sol = reference(ms, mu, k1, k2, b1, b2, StepRoad(h), DT, n)
    exact = exact_states(*row, DT, n)
    err = np.abs(as_deviation(sol, h) - exact).max(axis=0) / np.abs(exact).max(axis=0)
    assert err.max() < 2e-9, err  # measured 1.5e-10 to 5e-10
    assert not sol.events and sol.n_segments == 1
    ours, theirs = reference_metrics(sol, StepRoad(h)), metrics_from_states(exact, *row, DT)
    for name in METRIC_NAMES:
        if name == "lifts_off":  # new definition: any sample with F <= 0; old: peak ratio >= 1
            assert ours[name] == theirs[name]
        elif math.isnan(theirs[name]):
            assert math.isnan(ours[name])
        else:
            assert ours[name] == pytest.approx(theirs[name], rel=1e-8, abs=1e-14), name


@pytest.mark.parametrize("row", PAPER_CASES, ids=CASE_IDS)
def test_contact_tire_on_a_small_step_equals_linear(row: np.ndarray) -> None:
    # a 0.02 m step keeps every paper case on the ground: the contact law never clips, the
    # solver never switches and takes the very same steps
    ms, mu, k1, k2, b1, b2, _ = row
    road = StepRoad(0.02)
    linear = reference(ms, mu, k1, k2, b1, b2, road, DT, 2000)
    contact = reference(ms, mu, k1, k2, b1, b2, road, DT, 2000, ForceLaws(tire="contact"))
    assert not contact.events and not contact.airborne.any()
    assert linear.tire_force.min() > 0
    np.testing.assert_array_equal(as_deviation(contact, 0.0), as_deviation(linear, 0.0))
    np.testing.assert_array_equal(contact.tire_force, linear.tire_force)


def test_large_step_lifts_the_contact_wheel() -> None:
    road = StepRoad(0.1)
    sol = reference(**MIDDLE, b2=0.0, road=road, dt=DT, n_steps=2000, laws=ForceLaws(tire="contact"))
    kinds = [name for _, name in sol.events]
    assert kinds[:2] == ["tire", "tire"]  # leaves the ground and lands
    t_off, t_on = sol.events[0][0], sol.events[1][0]
    assert 0.0 < t_off < t_on < 0.2
    airborne = (sol.t > t_off) & (sol.t < t_on)
    np.testing.assert_array_equal(sol.airborne[1:], airborne[1:])
    assert (sol.tire_force[airborne] == 0).all() and (sol.tire_force_unclipped[airborne] < 0).all()
    m = reference_metrics(sol, road)
    assert m["airborne_time"] == pytest.approx(np.count_nonzero(airborne) * DT)
    assert m["lifts_off"] and m["tire_load_ratio_peak"] == 1.0  # (Fs - F)/Fs <= 1 with contact
    # airborne, the wheel flies under gravity and the suspension alone: x2'' = (k1*s + b1*s' - Fs)/mu
    i = np.flatnonzero(airborne)[len(np.flatnonzero(airborne)) // 2]
    s, s_dot = sol.x1 - sol.x2, sol.v1 - sol.v2
    a2 = np.gradient(sol.v2, DT)[i]
    expected = (MIDDLE["k1"] * s[i] + MIDDLE["b1"] * s_dot[i] - sol.fs) / MIDDLE["mu"]
    assert a2 == pytest.approx(expected, rel=1e-3)  # central differences: O(dt^2)


def brute_force_rk4(params: dict, road: Road, laws: ForceLaws, dt: float, n_steps: int, sub: int) -> np.ndarray:
    """Fixed-step RK4 with step dt/sub on the clipped, switching laws of qcar_fast.laws, no events."""
    h = dt / sub
    m = n_steps * sub
    t = np.arange(2 * m + 1) * (h / 2)
    w, w_dot = road.evaluate(t)
    w, w_dot = w.tolist(), (np.zeros_like(t) if isinstance(road, StepRoad) else w_dot).tolist()
    ms, mu, k1, k2, b1, b2 = (params[k] for k in ("ms", "mu", "k1", "k2", "b1", "b2"))
    fs = plain_laws.static_tire_load(ms, mu)
    gap, k_stop = laws.stop_terms()
    const = (ms, mu, k1, k2, b1, b2, laws.rebound_ratio, gap, k_stop, fs, laws.contact)
    acc = plain_laws.accelerations
    x1, v1, x2, v2 = road.initial_state(mu, b2)
    out = np.empty((n_steps + 1, 4))
    out[0] = (x1, v1, x2, v2)
    for j in range(m):
        i = 2 * j
        a1, a2 = acc(x1, v1, x2, v2, w[i], w_dot[i], *const)  # 1.
        p1, q1, p2, q2 = x1 + h / 2 * v1, v1 + h / 2 * a1, x2 + h / 2 * v2, v2 + h / 2 * a2
        b1_, b2_ = acc(p1, q1, p2, q2, w[i + 1], w_dot[i + 1], *const)  # 2.
        r1, s1, r2, s2 = x1 + h / 2 * q1, v1 + h / 2 * b1_, x2 + h / 2 * q2, v2 + h / 2 * b2_
        c1, c2 = acc(r1, s1, r2, s2, w[i + 1], w_dot[i + 1], *const)  # 3.
        u1, t1, u2, t2 = x1 + h * s1, v1 + h * c1, x2 + h * s2, v2 + h * c2
        d1, d2 = acc(u1, t1, u2, t2, w[i + 2], w_dot[i + 2], *const)  # 4.
        x1 += h / 6 * (v1 + 2 * q1 + 2 * s1 + t1)
        x2 += h / 6 * (v2 + 2 * q2 + 2 * s2 + t2)
        v1 += h / 6 * (a1 + 2 * b1_ + 2 * c1 + d1)
        v2 += h / 6 * (a2 + 2 * b2_ + 2 * c2 + d2)
        if (j + 1) % sub == 0:
            out[(j + 1) // sub] = (x1, v1, x2, v2)
    return out


SWITCHING_CASES = [
    (StepRoad(0.1), ForceLaws(tire="contact", rebound_ratio=3.0, stop_gap=0.03, stop_k=2e5), 100.0),
    (BumpRoad(-0.05, 0.5, 10.0, 0.2), ForceLaws(tire="contact", rebound_ratio=2.5), 0.0),
]


@pytest.mark.slow
@pytest.mark.parametrize(("road", "laws", "b2"), SWITCHING_CASES, ids=["step+stop+r3", "pothole+r2.5"])
def test_switches_are_located_exactly(road: Road, laws: ForceLaws, b2: float) -> None:
    # the reference is the limit of a brute-force fixed-step RK4 on the clipped laws of
    # qcar_fast.laws (no event handling): the gap shrinks as the brute force refines
    params = {**MIDDLE, "b2": b2}
    n = 1000
    sol = reference(**params, road=road, dt=DT, n_steps=n, laws=laws)
    assert {name for _, name in sol.events} >= {"tire", "damper"}
    ref = np.column_stack([sol.x1, sol.v1, sol.x2, sol.v2])
    errors = []
    for sub in (20, 40):
        brute = brute_force_rk4(params, road, laws, DT, n, sub)
        errors.append((np.abs(brute - ref).max(axis=0) / np.abs(ref).max(axis=0)).max())
    assert errors[1] < 2e-7 and errors[1] < errors[0] / 4, errors  # measured 2e-8 to 6e-8, order >= 3
    # the brute force's airborne samples agree within one sample
    x1, v1, x2, v2 = brute.T
    w, w_dot = road.evaluate(sol.t)
    w_dot = np.zeros_like(w) if isinstance(road, StepRoad) else w_dot
    force = plain_laws.tire_force(x2, v2, w, w_dot, params["k2"], b2, sol.fs, True)
    assert abs(np.count_nonzero(force[1:] <= 0) - np.count_nonzero(sol.airborne[1:])) <= 1


def mechanical_energy(sol: ReferenceSolution, params: dict, laws: ForceLaws) -> np.ndarray:
    """Kinetic + spring + stop + tire potential energy [J] from static equilibrium."""
    ms, mu, k1, k2 = params["ms"], params["mu"], params["k1"], params["k2"]
    s = sol.x1 - sol.x2
    d = sol.x2 - sol.w  # tire deflection, positive unloading
    if laws.contact:  # the tire force is Fs - k2*d down to 0 at d0 = Fs/k2, then the wheel's weight alone
        d0 = sol.fs / k2
        tire = np.where(d <= d0, 0.5 * k2 * d**2, 0.5 * k2 * d0**2 + sol.fs * (d - d0))
    else:
        tire = 0.5 * k2 * d**2
    gap, k_stop = laws.stop_terms()
    stop = 0.5 * k_stop * np.maximum(-s - gap, 0.0) ** 2
    return 0.5 * ms * sol.v1**2 + 0.5 * mu * sol.v2**2 + 0.5 * k1 * s**2 + stop + tire


@pytest.mark.parametrize(
    ("laws", "b2"),
    [
        (ForceLaws(tire="contact", rebound_ratio=3.0, stop_gap=0.03, stop_k=2e5), 0.0),
        (ForceLaws(rebound_ratio=2.5, stop_gap=0.02, stop_k=1e5), 300.0),
    ],
    ids=["contact", "linear-b2"],
)
def test_energy_balance(laws: ForceLaws, b2: float) -> None:
    # after the step the road is still: the energy lost is the damper's work (and the tire
    # damper's, while the tire touches), integrated by Simpson from fine samples
    params = {**MIDDLE, "b2": b2}
    dt = 2e-5
    sol = reference(**params, road=StepRoad(0.1), dt=dt, n_steps=50_000, laws=laws)
    assert {"damper", "stop"} <= {name for _, name in sol.events}
    assert sol.stop_contact.any() and (sol.airborne.any() or not laws.contact)
    energy = mechanical_energy(sol, params, laws)
    touching = (sol.tire_force > 0) if laws.contact else np.ones_like(sol.t, dtype=bool)
    power = sol.damper_force * (sol.v1 - sol.v2) + b2 * (sol.v2 - sol.w_dot) ** 2 * touching
    assert (power >= 0).all()
    work = cumulative_simpson(power, dx=dt, initial=0.0)
    assert energy[-1] < 1e-3 * energy[0]  # most of it is gone after 1 s
    assert np.abs(energy - energy[0] + work).max() < 1e-8 * energy[0]  # measured 1e-10


def linear_min_tire_force(params: dict, road: BumpRoad, t_end: float = 0.6, dt: float = 2e-5) -> float:
    """min over t of the linear model's tire force [N], by scipy.signal.lsim (independent of the reference)."""
    ms, mu, k1, k2, b1, b2 = (params[k] for k in ("ms", "mu", "k1", "k2", "b1", "b2"))
    t = np.arange(0.0, t_end, dt)
    a = state_matrix(ms, mu, k1, k2, b1, b2)
    b = np.array([[0, 0], [0, 0], [0, 0], [k2 / mu, b2 / mu]])
    c = np.array([[0, 0, -k2, -b2]])
    d = np.array([[k2, b2]])
    _, y, _ = lsim((a, b, c, d), np.column_stack(road.evaluate(t)), t)
    return (ms + mu) * G + float(np.min(y))


POTHOLE = {"bump_height": -0.05, "bump_length": 0.5, "road_delay": 0.05}  # a 5 cm deep, 0.5 m long pothole


@pytest.mark.slow
def test_pothole_lifts_the_wheel_only_when_fast() -> None:
    params = {**MIDDLE, "b2": 0.0}

    def lifts(speed: float) -> bool:
        sol = reference(**params, road=BumpRoad(**POTHOLE, speed=speed), dt=DT, n_steps=1000, laws=ForceLaws("contact"))
        return any(name == "tire" for _, name in sol.events)

    assert not lifts(1.0) and lifts(20.0)
    lo, hi = 1.0, 20.0
    while hi / lo > 1.0 + 1e-5:  # bisection on the speed
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if lifts(mid) else (mid, hi)
    threshold = math.sqrt(lo * hi)
    assert threshold == pytest.approx(3.3747, rel=1e-4)  # the value found (m/s), reported in the notes
    # until it first leaves the ground the contact wheel is the linear one, so at the threshold
    # the linear model's least tire force, from an independent solver, is zero: within 1e-3 of
    # the threshold speed either side it changes sign
    fs = (params["ms"] + params["mu"]) * G
    above = linear_min_tire_force(params, BumpRoad(**POTHOLE, speed=threshold * 1.001))
    below = linear_min_tire_force(params, BumpRoad(**POTHOLE, speed=threshold / 1.001))
    assert above < 0 < below and max(abs(above), abs(below)) < 1e-2 * fs


def test_metrics_by_definition() -> None:
    road = SineRoad(0.02, 8.0)
    laws = ForceLaws(tire="contact", rebound_ratio=2.0, stop_gap=0.01, stop_k=1e5)
    sol = reference(**MIDDLE, b2=50.0, road=road, dt=DT, n_steps=1500, laws=laws)
    m = reference_metrics(sol, road)
    for name in STEP_ONLY:
        assert math.isnan(m[name])
    k = slice(1, None)  # the samples t_k, k = 1..N
    assert m["airborne_time"] == pytest.approx(DT * np.sum(sol.tire_force[k] <= 0)) and m["airborne_time"] > 0
    s = sol.x1 - sol.x2
    assert m["stop_contact_time"] == pytest.approx(DT * np.sum(-s[k] > 0.01)) and m["stop_contact_time"] > 0
    assert m["susp_travel_range"] == pytest.approx(s[k].max() - s[k].min())
    assert m["tire_load_ratio_peak"] == pytest.approx(1.0)  # the contact tire's F >= 0
    acc = np.gradient(sol.v1, DT)[k]  # x1'' from the samples, against the laws' value
    assert m["body_acc_peak"] == pytest.approx(np.abs(acc).max(), rel=2e-2)
    np.testing.assert_allclose(
        sol.body_acc[2:-2], np.gradient(sol.v1, DT)[2:-2], rtol=0, atol=0.02 * m["body_acc_peak"]
    )


def exosystem_solution(params: dict, pieces: list[tuple[int, np.ndarray, float | None]], n: int) -> np.ndarray:
    """Exact samples of the linear model driven by a road that is itself a linear system.

    State z = (x1, v1, x2, v2, w, w', 1); on each piece z' = M z, with the road rows given per
    piece, so z(t_k) follows from expm(M*dt) (independent of the reference and of road.py).
    pieces : (first sample k, road rows (2, 7) for w' and w'', w' reset at the piece's start or None).
    """
    from scipy.linalg import expm

    ms, mu, k1, k2, b1, b2 = (params[k] for k in ("ms", "mu", "k1", "k2", "b1", "b2"))
    m = np.zeros((7, 7))
    m[0, 1] = m[2, 3] = 1.0
    m[1, :4] = [-k1 / ms, -b1 / ms, k1 / ms, b1 / ms]
    m[3, :6] = [k1 / mu, b1 / mu, -(k1 + k2) / mu, -(b1 + b2) / mu, k2 / mu, b2 / mu]
    z = np.zeros(7)
    z[6] = 1.0
    out = np.empty((n + 1, 7))
    out[0] = z
    bounds = [p[0] for p in pieces] + [n]
    for (k0, rows, reset), k1_ in zip(pieces, bounds[1:], strict=True):
        m[4:6] = rows
        if reset is not None:
            z[5] = reset
        step = expm(m * DT)
        for k in range(k0, k1_):
            z = step @ z
            out[k + 1] = z
    return out[:, :4]


def exo_rows(omega2: float = 0.0, forcing: float = 0.0, moving: bool = True) -> np.ndarray:
    rows = np.zeros((2, 7))
    if moving:
        rows[0, 5] = 1.0  # w' = w'
        rows[1, 4] = -omega2  # w'' = -omega^2*w + forcing
        rows[1, 6] = forcing
    return rows


def exo_case(kind: str) -> tuple[Road, list]:
    if kind == "sine":  # w'' = -(2*pi*f)^2 w, w(0) = 0, w'(0+) = 2*pi*f*A
        om = 2 * math.pi * 3.0
        return SineRoad(0.02, 3.0), [(0, exo_rows(om**2), 0.02 * om)]
    if kind == "bump":  # on the bump w - H/2 is harmonic; knots at samples 100 and 150
        om = 2 * math.pi * 10.0 / 0.5
        road = BumpRoad(-0.04, 0.5, 10.0, 0.1)
        return road, [
            (0, exo_rows(moving=False), 0.0),
            (100, exo_rows(om**2, om**2 * -0.02), 0.0),
            (150, exo_rows(moving=False), 0.0),
        ]
    # a measured profile, knots every 0.5 m at 10 m/s: every 50 samples, w' reset to the new slope
    x = np.arange(0.0, 12.5, 0.5)
    z = 0.01 * np.sin(1.3 * x) + 0.004 * np.cos(3.1 * x)
    road = ProfileRoad(x=x, z=z, speed=10.0)
    slopes = np.diff(z) / np.diff(x) * 10.0
    return road, [(50 * i, exo_rows(), float(slopes[i])) for i in range(20)]


@pytest.mark.parametrize("kind", ["sine", "bump", "profile"])
def test_linear_roads_equal_the_exosystem_solution(kind: str) -> None:
    # every road breakpoint handled: w' jumps (sine at 0, profile knots), w'' jumps (bump ends)
    params = {**MIDDLE, "b2": 250.0}
    road, pieces = exo_case(kind)
    n = 1000
    sol = reference(**params, road=road, dt=DT, n_steps=n)
    exact = exosystem_solution(params, pieces, n)
    got = np.column_stack([sol.x1, sol.v1, sol.x2, sol.v2])
    err = np.abs(got - exact).max(axis=0) / np.abs(exact).max(axis=0)
    assert err.max() < 5e-9, err  # measured 2e-10 (bump) to 1.9e-9 (sine, profile; the wheel velocity)
    assert sol.n_segments == 1 + road.breakpoints(n * DT).size
