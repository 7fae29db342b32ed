"""Physics tests of the strap-mode reference (flywheel_mj.reference.strap, strap_closed_form).

How the tolerances follow from the numerics:
- the modal closed form is evaluated to ~1e-15 relative, the matrix exponential (b > 0)
  to ~1e-13 (measured: 3e-13 between the two at b = 1e-14);
- the solver runs DOP853 at rtol 1e-11: over the ~10^4 steps of these runs its global
  error is measured at 1e-11 to 5e-11 of max|y| on smooth runs (against the closed
  form) and ~1e-10 after a dozen snaps of the tension strap (against rtol 1e-13), so
  solver-vs-exact checks use 1e-9 of max|y|: a margin of 20 or more;
- the energy balance is exact mathematics; what remains is the solver's error in
  W, Q, D_a and in the state (measured 3e-13 of ∫|F v| dt): 1e-9 leaves 1000;
- zero crossings of the tension are read from 10 µs samples by linear interpolation;
  at a zero of a (damped) sinusoid the curvature of the wave vanishes (or is ζ-small),
  so the error per crossing is ~h(ωh)² ≈ 1e-11 s on a half period of 10 ms: 1e-7 on
  the frequency leaves a margin of ~100;
- the stiff strap differs from the rigid limit at first order in the compliance 1/k
  (derivation in that test), so the bound there is a physical estimate, and the check
  of the order (error ×10 when k ÷10) is to 2%.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flywheel_mj.params import Device, ParameterError
from flywheel_mj.profiles import ConstantPulse, PulseTrain, SinePulse, zero_profile
from flywheel_mj.reference import solve
from flywheel_mj.reference.closed_form import coastdown
from flywheel_mj.reference.strap import solve_strap
from flywheel_mj.reference.strap_closed_form import (critical_damping, damped_frequency,
                                                     damping_ratio, linear_strap_response,
                                                     natural_frequency, rigid_limit,
                                                     rigid_torque_profile)

# The seed-like strap scenario, every value explicit (the Device defaults may move); the
# textbook yo-yo (turnaround = "kink", the strap's lever arm jumping from +r to −r) on a
# plain drum, whose numbers these tests were set by (the anchor's half turn, the build-up
# and the cone: tests/test_pulley_reference.py).
DEV = Device(inertia=0.18, damping=0.03, friction=0.02, pulley_radius=0.12, handle_mass=0.2,
             strap_stiffness=2e4, strap_damping=50.0, strap_length=1.5, mode="strap",
             strap_model="tension", turnaround="kink", strap_thickness=0.0)
#: A pose far from the housing's stop (x ≥ 0): θ0 with p = r·θ0 = 0.3 m, for the tests of the
#: free strap's closed forms (which know no stop; the closed form is the same at any θ0).
AWAY = dict(theta0=2.5, x0=0.3)
PULLS = PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0))       # 15 N = 1.8 N m / 0.12 m
T8 = np.arange(8001) * 1e-3
LOSSLESS = DEV.replace(damping=0.0, friction=0.0, strap_model="linear")


def rel_err(y, y_true):
    """max |y − y_true| / max |y_true|."""
    return float(np.max(np.abs(np.asarray(y) - y_true)) / np.max(np.abs(y_true)))


@pytest.fixture(scope="module")
def seed_runs():
    return {model: solve_strap(DEV.replace(strap_model=model), PULLS, T8)
            for model in ("tension", "linear")}


# ---------------------------------------------------------------- closed forms

def test_frequency_and_damping_ratio_are_the_eigenvalues_of_the_linear_system():
    dev = DEV.replace(damping=0.0)
    a = 1 / 0.2 + 0.12 ** 2 / 0.18                                 # 5.08 1/kg
    assert natural_frequency(dev) == pytest.approx(math.sqrt(2e4 * a), rel=1e-15)   # 318.75
    assert damping_ratio(dev) == pytest.approx(50 * a / (2 * math.sqrt(2e4 * a)), rel=1e-15)
    m, I, r, k, c = 0.2, 0.18, 0.12, 2e4, 50.0
    A = np.array([[0, 1, 0, 0], [-k / m, -c / m, k * r / m, c * r / m],
                  [0, 0, 0, 1], [k * r / I, c * r / I, -k * r * r / I, -c * r * r / I]])
    lam = np.linalg.eigvals(A)
    osc = lam[np.abs(lam) > 1.0]                                  # the other two are 0, 0
    wn, zeta = natural_frequency(dev), damping_ratio(dev)
    assert np.allclose(np.sort(osc.imag), [-damped_frequency(dev), damped_frequency(dev)], rtol=1e-12)
    assert np.allclose(osc.real, -zeta * wn, rtol=1e-12)
    assert damping_ratio(dev.replace(strap_damping=critical_damping(dev))) == pytest.approx(1.0, rel=1e-15)
    assert damping_ratio(dev.replace(strap_stiffness=0.0)) == math.inf


@pytest.mark.parametrize("c_factor", [0.0, 0.3, 1.0, 1.0 - 1e-9, 3.0])
def test_modal_closed_form_equals_the_matrix_exponential(c_factor):
    # b = 1e-14 takes the expm path, b = 0 the modal one (under-, critically, over-damped)
    dev = LOSSLESS.replace(strap_damping=c_factor * critical_damping(LOSSLESS))
    t = np.linspace(0.0, 1.0, 301)
    kw = dict(force=15.0, x0=1e-3, v0=0.3, theta0=0.2, omega0=1.0)
    modal = linear_strap_response(dev, t, **kw)
    matrix = linear_strap_response(dev.replace(damping=1e-14), t, **kw)
    for a, b in zip(modal, matrix):
        assert rel_err(a, b) < 1e-11


def test_rigid_limit_device_and_torque():
    rig = rigid_limit(DEV)
    assert rig.mode == "rigid" and rig.inertia == pytest.approx(0.18 + 0.2 * 0.12 ** 2, rel=1e-15)
    assert (rig.damping, rig.friction) == (DEV.damping, DEV.friction)
    tau = rigid_torque_profile(PULLS, DEV)
    assert type(tau) is PulseTrain and tau.starts == PULLS.starts
    assert np.allclose(tau(T8), 0.12 * PULLS(T8), rtol=1e-15, atol=0)
    wrapped = rigid_torque_profile(lambda t: PULLS(t), DEV)
    assert np.allclose(wrapped(T8), tau(T8), rtol=1e-15, atol=0)


# ---------------------------------------------------------------- solver vs closed form

@pytest.mark.parametrize("b", [0.0, 0.03])
@pytest.mark.parametrize("model", ["linear", "tension"])
def test_constant_pull_matches_the_linear_closed_form(b, model):
    # from rest the pulled strap overshoots its static stretch but never goes slack
    # (T rises from 0 with rate c F/m), so the tension strap is the linear one here
    dev = DEV.replace(damping=b, friction=0.0, strap_model=model)
    t = np.linspace(0.0, 1.0, 2001)
    sol = solve_strap(dev, PulseTrain(ConstantPulse(15.0, 100.0), (0.0,)), t, strap_length=math.inf)
    exact = linear_strap_response(dev, t[::4], force=15.0)        # (b > 0: expm, 2 ms apart)
    for name in ("x", "v", "theta", "omega", "stretch", "tension"):
        assert rel_err(getattr(sol, name)[::4], getattr(exact, name)) < 1e-9, name
    assert sol.n_events == 0 and not sol.stuck.any() and sol.slack.sum() <= 1   # T(0) = 0
    # rung down by 1 s: the quasi-static tension (M F + m b ω/r)/(m + M), M = I/r²
    m, r, M = dev.handle_mass, dev.pulley_radius, dev.inertia / dev.pulley_radius ** 2
    quasi = (M * 15.0 + m * b * sol.omega[-1] / r) / (m + M)
    # the ringing is gone (e^-127); what is left is the quasi-static form's neglect of the
    # slow acceleration's own rate (measured 3.6e-9 with b = 0.03, 2.5e-14 without)
    assert sol.tension[-1] == pytest.approx(quasi, rel=1e-7)


@pytest.mark.parametrize("b", [0.0, 0.03])
def test_release_from_a_stretch_matches_the_linear_closed_form(b):
    dev = DEV.replace(damping=b, friction=0.0, strap_model="linear")
    t = np.linspace(0.0, 0.5, 5001)
    sol = solve_strap(dev, zero_profile(), t, x0=AWAY["x0"] + 0.01, theta0=AWAY["theta0"],
                      strap_length=math.inf)
    exact = linear_strap_response(dev, t[::5], x0=AWAY["x0"] + 0.01, theta0=AWAY["theta0"])
    assert sol.x.min() > 0.1 and not sol.stop_force.any()
    for name in ("x", "v", "theta", "omega", "tension"):
        assert rel_err(getattr(sol, name)[::5], getattr(exact, name)) < 1e-9, name
    # D_s = ∫ c ṡ² dt: Simpson on the 1e-4 s output, error ~(2 ω_n h)⁴/180 = 1e-7
    simpson = np.sum(sol.stretch_rate[:-1:2] ** 2 + 4 * sol.stretch_rate[1::2] ** 2
                     + sol.stretch_rate[2::2] ** 2) * 1e-4 / 3 * dev.strap_damping
    assert sol.dissipated_strap[-1] == pytest.approx(simpson, rel=1e-6)
    # all of ½ k s0² is gone into the strap and the axle (b > 0) or into motion (b = 0)
    assert sol.dissipated_strap[-1] + sol.dissipated_axle[-1] + sol.kinetic_wheel[-1] + \
        sol.kinetic_handle[-1] + sol.potential[-1] == pytest.approx(0.5 * 2e4 * 0.01 ** 2, rel=1e-10)


def zero_crossings(t, y):
    """Times where y changes sign, by linear interpolation between samples."""
    j = np.flatnonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)
    return t[j] - y[j] * (t[j + 1] - t[j]) / (y[j + 1] - y[j])


@pytest.mark.parametrize("c", [0.0, 50.0])
def test_tension_rings_at_the_closed_form_frequency(c):
    """Pluck the linear strap (x0 = 1 cm, b = τ_c = 0): T is a (damped) sinusoid whose
    zeros are spaced by exactly π/ω_d; a straight-line fit of the crossing times gives
    ω_d to ~1e-9 (1e-7 asserted), and T(t + 2π/ω_d)/T(t) = exp(−2π ζ/√(1 − ζ²))."""
    dev = LOSSLESS.replace(strap_damping=c)
    wd, zeta = damped_frequency(dev), damping_ratio(dev)
    t_end = 0.2 if c == 0 else 0.08                     # ζ = 0.4: amplitude e^-10 at 0.08 s
    t = np.arange(int(round(t_end / 1e-5)) + 1) * 1e-5
    sol = solve_strap(dev, zero_profile(), t, x0=AWAY["x0"] + 0.01, theta0=AWAY["theta0"],
                      strap_length=math.inf)
    zc = zero_crossings(t, sol.tension)
    assert zc.size >= 8
    half_period = np.polyfit(np.arange(zc.size), zc, 1)[0]
    assert math.pi / half_period == pytest.approx(wd, rel=1e-8)   # measured 2.6e-9 (c = 50)
    if c == 0:
        assert wd == natural_frequency(dev)
    else:
        period = 2 * math.pi / wd
        pair = solve_strap(dev, zero_profile(), [0.011, 0.011 + period], x0=AWAY["x0"] + 0.01,
                           theta0=AWAY["theta0"], strap_length=math.inf)
        assert pair.tension[1] / pair.tension[0] == pytest.approx(
            math.exp(-2 * math.pi * zeta / math.sqrt(1 - zeta ** 2)), rel=1e-9)   # measured 3.5e-11


# ---------------------------------------------------------------- the seed scenario

@pytest.mark.parametrize("model", ["tension", "linear"])
def test_energy_balance_closes(seed_runs, model):
    sol = seed_runs[model]
    scale = np.trapezoid(np.abs(sol.force * sol.v), T8)                       # ~36 J
    assert np.max(np.abs(sol.energy_residual)) < 1e-9 * scale
    assert sol.work[-1] == pytest.approx(
        sol.kinetic_handle[-1] + sol.kinetic_wheel[-1] + sol.potential[-1]
        + sol.dissipated_strap[-1] + sol.dissipated_axle[-1] + sol.work_stop[-1], rel=1e-9)
    for d in (sol.dissipated_strap, sol.dissipated_axle):      # D_s ≥ 0 in every phase
        assert d[0] == 0.0 and np.all(np.diff(d) >= -1e-12 * scale)
    assert sol.turnarounds.size == 2 and sol.stuck.any()
    kinds = {kind for _, kind in sol.events}
    assert {"turnaround", "breakaway", "reverse"} <= kinds
    if model == "tension":
        assert sol.slack.any() and {"slack", "taut"} <= kinds
        assert np.all(sol.tension >= 0.0) and np.all(sol.tension[sol.slack] == 0.0)
        assert np.all(sol.potential == 0.5 * DEV.strap_stiffness * np.maximum(sol.stretch, 0) ** 2)
    else:
        assert not sol.slack.any() and sol.tension.min() < 0.0     # the linear strap pushes


def test_seed_events_against_a_tighter_solve(seed_runs):
    """The event sequence (a 0.42 ms slack interval at 2.004 s lies inside one DOP853
    step: found from the step's polynomial) and the trajectory agree with rtol = 1e-13."""
    sol = seed_runs["tension"]
    tight = solve_strap(DEV, PULLS, T8, rtol=1e-13, atol=1e-14)
    assert [k for _, k in sol.events] == [k for _, k in tight.events]
    assert np.allclose([t for t, _ in sol.events], [t for t, _ in tight.events], rtol=0, atol=1e-9)
    slack = [(a, b) for (a, ka), (b, kb) in zip(sol.events, sol.events[1:]) if ka == "slack" and kb == "taut"]
    assert min(b - a for a, b in slack) < 1e-3
    for name in ("x", "v", "theta", "omega"):
        assert rel_err(getattr(sol, name), getattr(tight, name)) < 1e-9, name


def test_yoyo_turnaround(seed_runs):
    """At p = L the wheel, still spinning, rewinds the strap: the handle reverses
    (v from + to −) while ω keeps its sign; ṡ and T jump by 2 r|ω| and 2 c r|ω|."""
    sol = seed_runs["tension"]
    L, r, c = DEV.strap_length, DEV.pulley_radius, DEV.strap_damping
    assert np.all(sol.paid_out <= L + 1e-12) and np.max(sol.paid_out) > L - 0.01
    for t1 in sol.turnarounds:
        near = np.abs(T8 - t1) < 5e-3
        w_sign = np.sign(sol.omega[near])
        assert np.all(w_sign == w_sign[0]) and w_sign[0] != 0
        pair = solve_strap(DEV, PULLS, [t1 - 1e-10, t1 + 1e-10])
        jump = 2 * r * abs(pair.omega[0])
        # the jump plus the continuous change over the 2e-10 s between the pair (measured
        # 2.5e-8 and 1.5e-8 of it)
        assert pair.stretch_rate[1] - pair.stretch_rate[0] == pytest.approx(jump, rel=1e-7)
        if not pair.slack.any():
            assert pair.tension[1] - pair.tension[0] == pytest.approx(c * jump, rel=1e-7)
    t1 = sol.turnarounds[0]                                        # ω > 0: handle outbound
    assert 2.0 < t1 < 2.2 and sol.omega[np.searchsorted(T8, t1)] > 0
    before, after = (T8 > t1 - 0.05) & (T8 < t1), (T8 > t1) & (T8 < t1 + 0.05)
    assert np.all(sol.v[before] > 0) and np.min(sol.v[after]) < -0.5 * np.max(sol.v[before])
    assert abs(np.max(sol.x) - L) < 0.01                          # reversed at full length


def test_slack_strap_transmits_no_force():
    """Handle thrown toward the pulley (v0 < 0) from 1.19 m with p = 1.2 m, F = 0, for
    2.5 s (it stays clear of the housing): slack throughout, the handle coasts at exactly
    v0, the wheel coasts as the bare wheel (closed form)."""
    t = np.linspace(0.0, 2.5, 2501)
    th0 = 10.0                                                   # p = r·θ0 = 1.2 m
    for w0 in (0.0, 3.0):
        sol = solve_strap(DEV, zero_profile(), t, x0=1.19, v0=-0.4, omega0=w0, theta0=th0)
        assert sol.slack.all() and np.all(sol.tension == 0.0)
        assert {k for _, k in sol.events} <= {"turnaround"} and sol.n_events <= 1
        # x advances by v·h each step (the matrix exponential's steps, n of them): round-off
        # of n additions, n·ε·max|x|
        atol = t.size * np.finfo(float).eps * 1.19
        assert np.all(sol.v == -0.4) and np.allclose(sol.x, 1.19 - 0.4 * t, rtol=0, atol=atol)
        th, w = coastdown(t, inertia=DEV.inertia, damping=DEV.damping, friction=DEV.friction, omega0=w0)
        assert np.max(np.abs(sol.omega - w)) <= 1e-10 * max(w0, 1.0)
        assert np.max(np.abs(sol.theta - th0 - th)) <= 1e-10 * max(th.max(), 1.0)
        assert np.all(sol.dissipated_strap == 0.0) and np.all(sol.work == 0.0)
        if w0 == 0:
            assert sol.stuck.all() and np.all(sol.theta == th0)


def test_stiff_strap_converges_to_the_rigid_limit():
    """Critically damped straps (ζ = 1) of k = 1e6 and 1e7 N/m against the rigid model
    (I + m r², torque r F), up to 2 s (the turnaround is at 2.13 s).

    With u = rθ, M = I/r², the strap model is (m + M) ü + m s̈ = F − b u̇/r² − τ_c/r, the
    rigid one the same without m s̈; so e = u̇ − u̇_rigid obeys (m + M) ė = −b e/r² − m s̈,
    |e| ≤ m/(m + M)·TV(ṡ). Quasi-statically s = T/k with T ≈ M F/(m + M): ṡ goes 0 →
    +M Ḟmax/((m + M)k) → −M Ḟmax/((m + M)k) over the pulse (TV = 3 M Ḟmax/((m + M) k)),
    so |Δω| ≤ 3 m M Ḟmax/((m + M)² r k) = 9.1/k rad/s (measured 5.26/k: b's decay
    helps); and first order: the error drops 10x from 1e6 to 1e7 N/m."""
    t = np.arange(2001) * 1e-3
    rigid = solve(rigid_limit(DEV), rigid_torque_profile(PULLS, DEV), t)
    m, r = DEV.handle_mass, DEV.pulley_radius
    M = DEV.inertia / r ** 2
    fdot = 15.0 * math.pi / 2.0
    errs = []
    for k in (1e6, 1e7):
        dev = DEV.replace(strap_stiffness=k)
        dev = dev.replace(strap_damping=critical_damping(dev))
        sol = solve_strap(dev, PULLS, t)
        assert sol.turnarounds.size == 0 and not sol.slack[1:].any()
        assert np.array_equal(sol.stuck, rigid.stuck)
        err = float(np.max(np.abs(sol.omega - rigid.omega)))
        assert err <= 3 * m * M * fdot / ((m + M) ** 2 * r * k)
        errs.append(err)
    # the error is 1/k to first order; the next term, relative 1/k, is what is left
    # (measured 1.4e-6)
    assert errs[0] / errs[1] == pytest.approx(10.0, rel=1e-4)


# ---------------------------------------------------------------- held input

def test_held_input_is_exact_step_by_step():
    """Zero-order hold on the linear strap (b > 0, τ_c = 0, L = inf): each step is the
    closed-form response to the constant F_k from the previous step's state."""
    dev = DEV.replace(friction=0.0, strap_model="linear")
    dt, n = 2e-3, 250
    t = np.arange(n + 1) * dt
    sol = solve_strap(dev, PULLS, t, input="held", dt=dt, strap_length=math.inf)
    force = PULLS(t)
    state = np.zeros((n + 1, 4))
    for j in range(n):
        step = linear_strap_response(dev, np.array([dt]), force=float(force[j]),
                                     **dict(zip(("x0", "v0", "theta0", "omega0"), state[j])))
        state[j + 1] = [step.x[0], step.v[0], step.theta[0], step.omega[0]]
    for col, name in enumerate(("x", "v", "theta", "omega")):
        assert rel_err(getattr(sol, name), state[:, col]) < 1e-9, name
    assert np.array_equal(sol.force, force)
    assert sol.work[-1] == pytest.approx(np.sum(force[:-1] * np.diff(sol.x)), rel=1e-9)


class Staircase:
    """F_k held over [t_k, t_k+1): the held input as a continuous profile."""

    def __init__(self, values, dt):
        self.values, self.grid = np.asarray(values), np.arange(len(values)) * dt

    def __call__(self, t):
        k = np.clip(np.searchsorted(self.grid, t, side="right") - 1, 0, len(self.values) - 1)
        return self.values[k]

    def breakpoints(self):
        return tuple(self.grid[1:])


def test_held_tension_strap_equals_the_continuous_staircase():
    # coarse steps through the first turnaround and its slack phases
    dt = 0.01
    t = np.arange(301) * dt
    held = solve_strap(DEV, PULLS, t, input="held", dt=dt)
    stair = solve_strap(DEV, Staircase(PULLS(t), dt), t)
    assert held.turnarounds.size == 1 and held.slack.any()
    assert [k for _, k in held.events] == [k for _, k in stair.events]
    for name in ("x", "v", "theta", "omega", "work", "dissipated_strap", "dissipated_axle"):
        assert rel_err(getattr(held, name), getattr(stair, name)) < 1e-9, name
    scale = np.trapezoid(np.abs(held.force * held.v), t)
    assert np.max(np.abs(held.energy_residual)) < 1e-9 * scale


# ---------------------------------------------------------------- edges and bad input

def test_edges():
    one = solve_strap(DEV, PULLS, [0.0])
    assert one.x.tolist() == [0.0] and one.stuck.tolist() == [True] and one.slack.tolist() == [True]
    rest = solve_strap(DEV, zero_profile(), np.linspace(0, 2, 21))
    assert np.all(rest.x == 0.0) and np.all(rest.omega == 0.0) and rest.stuck.all() and rest.n_events == 0
    late = solve_strap(DEV, PULLS, [2.5, 8.0])
    full = solve_strap(DEV, PULLS, T8)
    assert rel_err(late.omega, full.omega[[2500, 8000]]) < 1e-12
    far = solve_strap(DEV, PULLS, np.linspace(0, 2, 201), strap_length=1e3)
    inf = solve_strap(DEV, PULLS, np.linspace(0, 2, 201), strap_length=math.inf)
    assert np.array_equal(far.omega, inf.omega) and inf.turnarounds.size == 0


@pytest.mark.parametrize("kwargs,match", [
    (dict(input="sampled"), "input must be one of continuous, held"),
    (dict(t_eval=[0.0, 2.0, 1.0]), "t_eval"),
    (dict(t_eval=[0.0, 1.0, 1.0]), "t_eval"),
    (dict(t_eval=[-1.0, 1.0]), "t_eval"),
    (dict(input="held"), "dt"),
    (dict(input="held", dt=1e-3, t_eval=[0.0, 0.0015]), "t_eval"),
    (dict(rtol=0.0), "rtol"),
    (dict(v0=float("nan")), "v0"),
    (dict(strap_length=0.0), "strap_length"),
])
def test_bad_input_raises_parameter_error(kwargs, match):
    args = dict(t_eval=np.linspace(0, 1, 11))
    args.update(kwargs)
    with pytest.raises(ParameterError, match=match):
        solve_strap(DEV, PULLS, args.pop("t_eval"), **args)


def test_bad_closed_form_input():
    with pytest.raises(ParameterError, match="friction"):
        linear_strap_response(DEV, [0.0, 1.0])
    with pytest.raises(ParameterError, match="force"):
        linear_strap_response(LOSSLESS, [0.0], force=float("inf"))
