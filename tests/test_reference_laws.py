"""The event-located reference (tests/reference.py) on the new damper and stop laws, checked by itself.

The laws are a measured damper curve (times damper_scale), the skyhook and groundhook dampers
clipped to [c_min, c_max], the progressive bump stop (k3*d^3) and the top-out stop; their
definitions are tests/force_laws.py's, and the reference writes its own mode-frozen form.  Here:
the two forms agree on random states and on the switching surfaces; the energy balance closes
(the mechanical energy's change is the road's work less the damper's and the tire damper's,
integrated by Gauss-Legendre on every solver step) for each law with every one of its switches
firing; the laws that collapse to the linear damper give the matrix exponential's samples;
and the reference agrees with itself at a tighter tolerance.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from force_laws import ForceLaws
from reference import ReferenceSolution, reference, reference_metrics
from scipy.linalg import expm

from qcar_fast.damper_curve import DamperCurve, curve_force
from qcar_fast.model import ParameterError
from qcar_fast.road import BumpRoad, Road, SineRoad, StepRoad

DT = 1e-3
N_STEPS = 800  # 0.8 s: the bump and the pothole are over by 0.14 s, the swing after them decays
MIDDLE = dict(ms=255.0, mu=40.0, k1=20000.0, k2=170000.0, b1=1400.0)  # the paper's middle case
# A digressive measured curve (compression negative), steepest (8000 N*s/m) just above 0, with
# five interior knots: -0.3, -0.1, 0, 0.1, 0.3 m/s.
CURVE = ((-1.0, -0.3, -0.1, 0.0, 0.1, 0.3, 1.0), (-2000.0, -900.0, -400.0, 0.0, 800.0, 1800.0, 3500.0))
KNOTS = {f"knot{i}" for i in range(1, 6)}
SEMI = {"clip_min", "clip_max", "damper"}  # the semi-active damper's three switches
BUMP = BumpRoad(0.05, 0.5, 10.0, 0.05)  # 5 cm high, 0.5 m long at 10 m/s, from 0.05 s to 0.1 s
SINE = SineRoad(0.02, 3.0)
POTHOLE = BumpRoad(-0.05, 0.5, 12.5, 0.1)  # 5 cm deep at 12.5 m/s: the wheel leaves the ground

# id -> (laws, b2 [N*s/m], road, the switches that must fire)
CASES = {
    "curve": (ForceLaws(damper_curve=CURVE, damper_scale=0.8), 300.0, BUMP, KNOTS),
    "skyhook": (ForceLaws(damper="skyhook", c_sky=3000.0, c_min=300.0, c_max=3000.0), 300.0, BUMP, SEMI),
    "skyhook-cmin0": (ForceLaws(damper="skyhook", c_sky=3000.0, c_min=0.0, c_max=3000.0), 300.0, SINE, SEMI),
    "groundhook": (ForceLaws(damper="groundhook", c_ground=2000.0, c_min=300.0, c_max=3000.0), 300.0, SINE, SEMI),
    "progressive-stop": (
        ForceLaws(rebound_ratio=2.0, stop_gap=0.01, stop_k=1e5, stop_k3=1e8),
        300.0,
        BUMP,
        {"damper", "stop"},
    ),
    "topout": (ForceLaws(topout_gap=0.01, topout_k=1e5), 300.0, BUMP, {"topout"}),
    "all": (
        ForceLaws(
            tire="contact", damper_curve=CURVE, stop_gap=0.01, stop_k=1e5, stop_k3=1e8, topout_gap=0.01, topout_k=1e5
        ),
        0.0,  # the contact tire's potential energy is defined for b2 = 0 only
        POTHOLE,
        KNOTS | {"tire", "stop", "topout"},
    ),
}


@functools.cache
def solve(case: str, rtol: float = 1e-10, atol: float = 1e-13) -> ReferenceSolution:
    laws, b2, road, _ = CASES[case]
    return reference(**MIDDLE, b2=b2, road=road, dt=DT, n_steps=N_STEPS, laws=laws, rtol=rtol, atol=atol)


def states(sol: ReferenceSolution) -> np.ndarray:
    return np.column_stack([sol.x1, sol.v1, sol.x2, sol.v2])


def random_states(n: int, seed: int = 7) -> np.ndarray:
    """(n, 4) states (x1, v1, x2, v2): travels to +-5 cm, velocities to +-1.5 m/s, both signs of everything."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.normal(0, 0.03, n), rng.normal(0, 0.5, n), rng.normal(0, 0.01, n), rng.normal(0, 1, n)])


def reference_forces(laws: ForceLaws, t: np.ndarray, y: np.ndarray, b2: float = 300.0) -> dict[str, np.ndarray]:
    """The reference's own evaluation of the laws at states y (a one-step solution gives the function)."""
    sol = reference(**MIDDLE, b2=b2, road=BUMP, dt=DT, n_steps=1, laws=laws)
    return sol.forces(t, y)


# -- the two forms of the laws agree ---------------------------------------------------------


@pytest.mark.parametrize("case", list(CASES))
def test_reference_forces_are_the_definitions(case: str) -> None:
    laws, b2, _, _ = CASES[case]
    y = random_states(4000)
    x1, v1, x2, v2 = y.T
    if laws.damper_curve is not None:  # on every knot exactly, and beyond both ends
        v1[:7], v2[:7] = np.array(CURVE[0]), 0.0
        v1[7:9], v2[7:9] = (-3.0, 2.5), 0.0
    elif laws.damper != "passive":  # on each switching surface: s' = 0, x1' (x2') = 0, h = c*s' for c_min, c_max
        sky = laws.damper == "skyhook"
        gain = laws.c_sky if sky else laws.c_ground
        on_surface = [(0.3, 0.3), (0.0, 0.2) if sky else (0.2, 0.0)]
        for c in (laws.c_min, laws.c_max):
            if c > 0:  # c_sky*x1' = c*(x1' - x2'), or -c_ground*x2' = c*(x1' - x2')
                on_surface.append((0.3, 0.3 * (1 - gain / c)) if sky else (0.3 * (1 - gain / c), 0.3))
        v1[: len(on_surface)], v2[: len(on_surface)] = np.array(on_surface).T
    t = np.full(len(y), 0.07)  # on the bump
    got = reference_forces(laws, t, y, b2)
    s = x1 - x2
    want = laws.damper_force(v1 - v2, v1, v2, MIDDLE["b1"])
    np.testing.assert_allclose(got["damper"], want, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(got["stop"], laws.stop_force(s), rtol=1e-12, atol=0)
    np.testing.assert_allclose(got["topout"], laws.topout_force(s), rtol=1e-12, atol=0)
    w, w_dot = BUMP.evaluate(t)
    np.testing.assert_allclose(got["tire"], laws.tire_force(x2, v2, w, w_dot, MIDDLE["k2"], b2, 295.0 * 9.80665))
    if laws.damper_curve is not None:  # a third coding: the package's hinge form
        curve = DamperCurve(*CURVE)
        hinge = curve_force(v1 - v2, laws.damper_scale, *curve.hinges())
        np.testing.assert_allclose(got["damper"], hinge, rtol=1e-12, atol=1e-9)


def test_stop_forces_by_hand() -> None:
    laws = ForceLaws(stop_gap=0.01, stop_k=1e5, stop_k3=1e8, topout_gap=0.02, topout_k=5e4)
    s = np.array([-0.03, -0.01, 0.0, 0.02, 0.05])
    np.testing.assert_allclose(laws.stop_force(s), [1e5 * 0.02 + 1e8 * 0.02**3, 0, 0, 0, 0], rtol=1e-15)
    np.testing.assert_allclose(laws.topout_force(s), [0, 0, 0, 0, 5e4 * 0.03], rtol=1e-15)
    np.testing.assert_allclose(laws.stop_energy(s), [0.5e5 * 4e-4 + 0.25e8 * 1.6e-7, 0, 0, 0, 2.5e4 * 9e-4], rtol=1e-15)


@pytest.mark.parametrize("damper", ["skyhook", "groundhook"])
def test_semi_active_force_is_continuous(damper: str) -> None:
    # The definition switches c at x1'*s' = 0 (x2'*s' = 0) and at the clip limits, but D = c*s' is
    # continuous: it is median(c_min*s', h, c_max*s'), h = c_sky*x1' or -c_ground*x2'.  Across each
    # surface where two of the three tie D moves by at most its Lipschitz constant times the step,
    # and its slope jumps; where x1' (x2') alone changes sign nothing happens (h = 0 < c_min*|s'|
    # there, D = c_min*s' on both sides): that is not a switch.
    g, c_lo, c_hi = (3000.0, 300.0, 2500.0) if damper == "skyhook" else (2000.0, 300.0, 2500.0)
    gain = {"c_sky": g} if damper == "skyhook" else {"c_ground": g}
    laws = ForceLaws(damper=damper, c_min=c_lo, c_max=c_hi, **gain)
    u = np.random.default_rng(3).normal(0, 0.5, 2000)
    if damper == "skyhook":  # (x1', x2') on each surface, and which velocity moves across it
        surfaces = {"s'": (u, u), "x1'": (0 * u, u), "min": (u, u * (1 - g / c_lo)), "max": (u, u * (1 - g / c_hi))}
        axis = 0
    else:
        surfaces = {"s'": (u, u), "x2'": (u, 0 * u), "min": (u * (1 - g / c_lo), u), "max": (u * (1 - g / c_hi), u)}
        axis = 1

    def force(v: tuple[np.ndarray, np.ndarray], step: float) -> np.ndarray:
        v1, v2 = (v[0] + step, v[1]) if axis == 0 else (v[0], v[1] + step)
        return laws.damper_force(v1 - v2, v1, v2)

    lipschitz = c_hi + g  # [N*s/m] bounds |dD/dx1'| (|dD/dx2'|)
    for name, v in surfaces.items():
        eps = 1e-9
        assert np.all(np.abs(force(v, eps) - force(v, -eps)) <= 2 * eps * lipschitz * (1 + 1e-6)), name
        eps = 1e-5  # one-sided slopes
        right = (force(v, eps) - force(v, 0.0)) / eps
        left = (force(v, 0.0) - force(v, -eps)) / eps
        kinked = np.abs(right - left) > 1.0  # [N*s/m]
        if name in ("x1'", "x2'"):
            assert not kinked[np.abs(u) > 1e-3].any(), name
        else:
            assert kinked.mean() > 0.4, name
    h = g * u if damper == "skyhook" else -g * u
    s_dot = np.random.default_rng(4).normal(0, 0.5, u.size)
    v1, v2 = (u, u - s_dot) if damper == "skyhook" else (u + s_dot, u)
    median = np.median(np.vstack([c_lo * s_dot, h, c_hi * s_dot]), axis=0)
    np.testing.assert_allclose(laws.damper_force(s_dot, v1, v2), median, rtol=1e-12, atol=1e-12)


# -- the reference against physics: energy -------------------------------------------------


def mechanical_energy(laws: ForceLaws, road: Road, fs: float, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Kinetic + spring + stops + tire potential energy [J] from static equilibrium, at times t and states (n, 4)."""
    ms, mu, k1, k2 = MIDDLE["ms"], MIDDLE["mu"], MIDDLE["k1"], MIDDLE["k2"]
    x1, v1, x2, v2 = y.T
    s = x1 - x2
    d = x2 - road.height(t)  # tire deflection, positive unloading
    if laws.contact:  # the tire force is Fs - k2*d down to 0 at d0 = Fs/k2, then the wheel's weight alone
        d0 = fs / k2
        tire = np.where(d <= d0, 0.5 * k2 * d**2, 0.5 * k2 * d0**2 + fs * (d - d0))
    else:
        tire = 0.5 * k2 * d**2
    return 0.5 * ms * v1**2 + 0.5 * mu * v2**2 + 0.5 * k1 * s**2 + laws.stop_energy(s) + tire


def power_in(laws: ForceLaws, road: Road, b2: float, fs: float, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """d/dt of the mechanical energy [W]: the road's work rate (F - Fs)*w' less D*s' and the tire
    damper's b2*(x2' - w')^2, with D and F from the laws' definitions (force_laws.py), not the reference's."""
    x1, v1, x2, v2 = y.T
    w, w_dot = road.evaluate(t)
    f = laws.tire_force(x2, v2, w, w_dot, MIDDLE["k2"], b2, fs)
    touching = (f > 0) if laws.contact else np.ones(f.shape, dtype=bool)
    damper = laws.damper_force(v1 - v2, v1, v2, MIDDLE["b1"])
    return (f - fs) * w_dot - damper * (v1 - v2) - b2 * (v2 - w_dot) ** 2 * touching


@pytest.mark.parametrize("case", list(CASES))
def test_energy_balance_with_damper_work(case: str) -> None:
    # E(t) - E(0) = the road's work - the dampers' work, at several times, to ~1e-9 of the peak energy
    laws, b2, road, switches = CASES[case]
    sol = solve(case)
    fired = {name for _, name in sol.events}
    assert switches <= fired, (case, fired)  # every switch of the law happens
    energy = mechanical_energy(laws, road, sol.fs, sol.t, states(sol))
    peak = energy.max()
    assert energy[0] == 0.0 and peak > 1.0  # from rest, a few J to hundreds
    for t_check in (0.06, 0.1, 0.2, 0.4, 0.8):
        t, weights, y = sol.quadrature(t_check)
        work = np.sum(weights * power_in(laws, road, b2, sol.fs, t, y))
        k = round(t_check / DT)
        assert abs(energy[k] - energy[0] - work) < 2e-9 * peak, (case, t_check)  # measured 5e-12 to 6e-10
    if isinstance(road, BumpRoad):
        assert energy[-1] < 0.2 * peak  # after the bump the dampers took most of it
    # damper_power_rms's integrand is the D*s' of the balance: D by the definition at the samples
    k = slice(1, None)
    s_dot = (sol.v1 - sol.v2)[k]
    dissipated = laws.damper_force(s_dot, sol.v1[k], sol.v2[k], MIDDLE["b1"]) * s_dot
    rms = reference_metrics(sol, road)["damper_power_rms"]
    assert rms == pytest.approx(math.sqrt(np.mean(dissipated**2)), rel=1e-12) and rms > 0


@pytest.mark.parametrize("case", list(CASES))
def test_reference_converges_with_its_tolerance(case: str) -> None:
    # rtol 1e-10 against 1e-12 (atol 1e-13 against 1e-15): the switches located to the same instants
    loose, tight = solve(case), solve(case, rtol=1e-12, atol=1e-15)
    err = np.abs(states(loose) - states(tight)).max(axis=0) / np.abs(states(tight)).max(axis=0)
    assert err.max() < 2e-8, err  # measured 1.7e-10 to 4.2e-9 (skyhook with c_min = 0 on the sine)
    assert [name for _, name in loose.events] == [name for _, name in tight.events]
    instants = np.array([t for t, _ in loose.events]), np.array([t for t, _ in tight.events])
    np.testing.assert_allclose(*instants, rtol=0, atol=1e-10)  # [s], measured 2e-12 to 1.4e-11


# -- exact solutions ---------------------------------------------------------------------------


def linear_step_samples(b: float, b2: float, h: float, n: int) -> np.ndarray:
    """x(t_k) - h, k = 0..n, of the linear quarter car with damper b after a step h, by expm of its matrix."""
    ms, mu, k1, k2 = MIDDLE["ms"], MIDDLE["mu"], MIDDLE["k1"], MIDDLE["k2"]
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-k1 / ms, -b / ms, k1 / ms, b / ms],
            [0.0, 0.0, 0.0, 1.0],
            [k1 / mu, b / mu, -(k1 + k2) / mu, -(b + b2) / mu],
        ]
    )
    step = expm(a * DT)
    out = np.empty((n + 1, 4))
    out[0] = (-h, 0.0, -h, b2 * h / mu)  # the tire damper's impulse at t = 0
    for k in range(n):
        out[k + 1] = step @ out[k]
    return out


B = MIDDLE["b1"]
LINEAR_IN_DISGUISE = {
    "skyhook c_min=c_max": ForceLaws(damper="skyhook", c_sky=3000.0, c_min=B, c_max=B),
    "groundhook c_min=c_max": ForceLaws(damper="groundhook", c_ground=3000.0, c_min=B, c_max=B),
    "straight curve": ForceLaws(damper_curve=((-1.0, 0.0, 0.5, 2.0), (-B, 0.0, 0.5 * B, 2.0 * B))),
    "straight curve b/2, scale 2": ForceLaws(
        damper_curve=((-1.0, 0.0, 0.5, 2.0), (-0.5 * B, 0.0, 0.25 * B, B)), damper_scale=2.0
    ),
    "top-out never reached": ForceLaws(topout_gap=0.5, topout_k=1e5),
}


@pytest.mark.parametrize("name", list(LINEAR_IN_DISGUISE))
def test_laws_that_are_the_linear_damper_give_the_exact_solution(name: str) -> None:
    # clip(., b, b) = b, a curve that is one line of slope b (or b/2 times 2), a top-out stop the
    # travel never reaches: the linear model, whose samples expm gives exactly
    h, b2, n = 0.05, 200.0, 1000
    laws = LINEAR_IN_DISGUISE[name]
    sol = reference(**MIDDLE, b2=b2, road=StepRoad(h), dt=DT, n_steps=n, laws=laws)
    exact = linear_step_samples(B, b2, h, n)
    got = states(sol) - np.array([h, 0.0, h, 0.0])
    err = np.abs(got - exact).max(axis=0) / np.abs(exact).max(axis=0)
    assert err.max() < 1e-9, err  # measured 1.9e-10 to 2.6e-10, the passive damper's 1.9e-10
    if laws.damper != "passive" or laws.damper_curve is not None:
        assert sol.events  # the switches still fire (knots at 0 and 0.5 m/s, semi-active branches)
    else:
        assert not sol.events and not sol.topout_contact.any()


def test_top_out_never_reached_and_k3_zero_change_nothing() -> None:
    # the laws off by their parameters are the laws off: the same steps, the same numbers
    base = ForceLaws(rebound_ratio=2.0, stop_gap=0.01, stop_k=1e5)
    sol = reference(**MIDDLE, b2=300.0, road=BUMP, dt=DT, n_steps=400, laws=base)
    assert {"stop", "damper"} <= {name for _, name in sol.events}
    same = [
        ForceLaws(rebound_ratio=2.0, stop_gap=0.01, stop_k=1e5, stop_k3=0.0),
        ForceLaws(rebound_ratio=2.0, stop_gap=0.01, stop_k=1e5, topout_gap=0.5, topout_k=1e5),
    ]
    for laws in same:
        other = reference(**MIDDLE, b2=300.0, road=BUMP, dt=DT, n_steps=400, laws=laws)
        np.testing.assert_array_equal(states(other), states(sol))
        assert other.events == sol.events
        assert reference_metrics(other, BUMP)["topout_contact_time"] == 0.0


# -- metrics -----------------------------------------------------------------------------------


def test_topout_contact_time_samples_and_located() -> None:
    laws, _, road, _ = CASES["topout"]
    sol = solve("topout")
    sampled, located = reference_metrics(sol, road), reference_metrics(sol, road, timing="located")
    s = sol.x1 - sol.x2
    assert sampled["topout_contact_time"] == pytest.approx(DT * np.sum(s[1:] > laws.topout_gap))
    assert sampled["topout_contact_time"] > 0
    np.testing.assert_array_equal(sol.topout_force > 0, sol.topout_contact)
    instants = [t for t, name in sol.events if name == "topout"]
    assert len(instants) % 2 == 0 and instants  # on and off again
    assert located["topout_contact_time"] == pytest.approx(sum(np.diff(instants)[::2]), rel=1e-12)
    assert abs(located["topout_contact_time"] - sampled["topout_contact_time"]) <= len(instants) * DT
    assert sampled["stop_contact_time"] == located["stop_contact_time"] == 0.0  # no bump stop
    assert sampled["airborne_time"] == located["airborne_time"]  # the glued tire: no switch, samples only


def test_semi_active_damper_dissipates_less_than_its_ceiling() -> None:
    # c is at most c_max, so D*s' <= c_max*s'^2 sample by sample, and >= c_min*s'^2
    laws, _, road, _ = CASES["skyhook"]
    sol = solve("skyhook")
    s_dot = sol.v1 - sol.v2
    power = sol.damper_force * s_dot
    assert np.all(power <= laws.c_max * s_dot**2 * (1 + 1e-12))
    assert np.all(power >= laws.c_min * s_dot**2 * (1 - 1e-12))
    assert (power > laws.c_min * s_dot**2 * 1.01).any()  # and it does more than c_min


# -- parameters ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"damper": "magnetic"}, "damper law 'magnetic' is unknown"),
        ({"c_sky": 1000.0}, "c_sky given without the damper law"),
        ({"damper": "skyhook", "c_sky": 1e3, "c_ground": 1e3}, "c_ground given without"),
        ({"damper": "groundhook", "c_min": 2e3, "c_max": 1e3}, "c_min = 2000 N*s/m exceeds c_max"),
        ({"damper": "skyhook", "c_min": -1.0}, "c_min = -1.0 N*s/m"),
        ({"damper": "skyhook", "rebound_ratio": 2.0}, "rebound_ratio = 2 with a damper that does not use b1"),
        ({"damper_curve": ((-1.0, 1.0), (-1.0, 1.0))}, "through the knot (0 m/s, 0 N)"),
        ({"damper_curve": ((0.0, -1.0), (0.0, 1.0))}, "velocity must increase strictly"),
        ({"damper_curve": CURVE, "damper_scale": 0.0}, "damper_scale = 0.0"),
        ({"damper_scale": 2.0}, "damper_scale = 2 given without a damper curve"),
        ({"damper_curve": CURVE, "damper": "skyhook"}, "a damper curve with the skyhook law"),
        ({"stop_k3": 1e8}, "stop_k3 = 1e+08 N/m^3 given without a stop_gap"),
        ({"topout_k": 1e5}, "topout_k = 100000 N/m given without a topout_gap"),
        ({"topout_gap": 0.01}, "topout_k = 0.0 N/m"),
        ({"topout_gap": -0.01, "topout_k": 1e5}, "topout_gap = -0.01 m"),
    ],
)
def test_force_laws_validation(kwargs: dict, words: str) -> None:
    with pytest.raises(ParameterError) as info:
        ForceLaws(**kwargs)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_curve_from_a_file(tmp_path) -> None:
    # the package's reader gives the knots; the force is then this module's own
    path = tmp_path / "curve.csv"
    path.write_text("velocity [m/s],force [N]\n" + "\n".join(f"{v},{f}" for v, f in zip(*CURVE, strict=True)) + "\n")
    laws = ForceLaws(damper_curve=DamperCurve.from_csv(path))
    assert laws == ForceLaws(damper_curve=CURVE) and not laws.is_linear
    assert laws.describe()["damper_curve"] == [list(CURVE[0]), list(CURVE[1])]
    np.testing.assert_allclose(
        laws.damper_force([-2.0, -0.2, 0.05, 2.0], 0.0, 0.0), [-2000 - 1100 / 0.7, -650, 400, 3500 + 1700 / 0.7]
    )


def brute_force_rk4(laws: ForceLaws, road: Road, b2: float, n_steps: int, sub: int) -> np.ndarray:
    """Fixed-step RK4, step DT/sub, on the laws' definitions (force_laws.py), no switch located: (n + 1, 4) samples."""
    h = DT / sub
    t = np.arange(2 * n_steps * sub + 1) * (h / 2)
    w, w_dot = (a.tolist() for a in road.evaluate(t))
    const = (MIDDLE["ms"], MIDDLE["mu"], MIDDLE["k1"], MIDDLE["k2"], MIDDLE["b1"], b2, 295.0 * 9.80665)

    def slopes(y: np.ndarray, i: int) -> np.ndarray:
        a1, a2 = laws.accelerations(*y, w[i], w_dot[i], *const)
        return np.array([y[1], float(a1), y[3], float(a2)])

    y = np.array(road.initial_state(MIDDLE["mu"], b2), dtype=np.float64)
    out = np.empty((n_steps + 1, 4))
    out[0] = y
    for j in range(n_steps * sub):
        i = 2 * j
        k1 = slopes(y, i)  # 1.
        k2 = slopes(y + h / 2 * k1, i + 1)  # 2.
        k3 = slopes(y + h / 2 * k2, i + 1)  # 3.
        k4 = slopes(y + h * k3, i + 2)  # 4.
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (j + 1) % sub == 0:
            out[(j + 1) // sub] = y
    return out


@pytest.mark.slow
@pytest.mark.parametrize("case", ["skyhook", "all"])
def test_reference_is_the_limit_of_brute_force_rk4(case: str) -> None:
    # the definitions integrated blindly across their kinks converge to the reference
    laws, b2, road, _ = CASES[case]
    n = 200  # 0.2 s: the bump or pothole and the first swing, where the switches are
    ref = states(solve(case))[: n + 1]
    errors = []
    for sub in (20, 80):  # steps of 50 and 12.5 us
        brute = brute_force_rk4(laws, road, b2, n, sub)
        errors.append((np.abs(brute - ref).max(axis=0) / np.abs(ref).max(axis=0)).max())
    # measured 2.1e-6 -> 5.3e-8 (skyhook), 1.1e-6 -> 4.0e-8 (all): order 2.4 to 2.7 across the kinks
    assert errors[1] < 2e-7 and errors[1] < errors[0] / 8, errors
