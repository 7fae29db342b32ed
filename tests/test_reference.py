"""Physics tests of the analytic reference (flywheel_mj.reference).

How the tolerances follow from the numerics:
- closed forms are evaluated to ~1e-15 relative (series where they would cancel), so
  two closed-form routes agree to 1e-13, and so does the closed-form path of `solve`
  with the public closed forms (measured 5e-16; `RTOL`);
- DOP853 at rtol = atol = 1e-12 over ~10^3 steps keeps a global error of ~1e-12
  relative (measured 3e-13 on the seed workout); the checks use the scipy-style norm
  |y − y_true| / (atol + rtol·|y_true|) ≤ 1 with rtol = 1e-10 and an atol of 1e-10
  times the scale of y, i.e. 100× the solver tolerance;
- the energy balance is exact mathematics; what remains is quadrature (8-point Gauss
  on each output interval, ~1e-16) or DOP853's error (~1e-12 relative): 1e-10 of
  ∫|P| dt leaves a factor 100;
- convergence orders are fitted where the error is ≥ 1e-10, far above round-off
  (~1e-13 after 10^3 steps), so the fitted order is clean (measured within 0.005 for
  Euler, 0.022 for RK4, still leaving its pre-asymptotic range at 0.1 s): held to ±0.02
  and ±0.05.
"""

from __future__ import annotations

import decimal
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flywheel_mj.params import Device, ParameterError
from flywheel_mj.profiles import (ConstantPulse, PulseTrain, SinePulse, TrapezoidPulse,
                                  seed_workout, zero_profile)
from flywheel_mj.reference import (coastdown, constant_torque, fixed_rk4, phi, polynomial_torque,
                                   sine_pulse, solve, stop_time, tutorial_euler)

SEED = Device()
T_SEED = np.arange(8001) * 1e-3
METHODS = ("closed_form", "numeric")
#: the scaled error's rtol of each method of `solve` against the closed forms: round-off
#: for the closed forms' own path, 100× DOP853's tolerance for the numeric one
RTOL = {"closed_form": 1e-13, "numeric": 1e-10}


def scaled_error(y, y_true, *, rtol=1e-10, atol=None):
    """max |y − y_true| / (atol + rtol·|y_true|); atol defaults to rtol·max|y_true|."""
    y, y_true = np.asarray(y), np.asarray(y_true)
    if atol is None:
        atol = rtol * max(np.max(np.abs(y_true)), 1e-300)
    return float(np.max(np.abs(y - y_true) / (atol + rtol * np.abs(y_true))))


def tight_ivp(rhs, t, y0):
    sol = solve_ivp(rhs, (t[0], t[-1]), y0, method="DOP853", t_eval=t, rtol=1e-13, atol=1e-14)
    assert sol.success
    return sol.y


# ---------------------------------------------------------------- closed forms

def phi_decimal(n, z):
    """φ_n(z) in 50-digit decimal arithmetic: (e^z − Σ_{j<n} z^j/j!)/z^n."""
    with decimal.localcontext() as ctx:
        ctx.prec = 60
        zd = decimal.Decimal(z)
        head = sum(zd ** j / math.factorial(j) for j in range(n))
        return float((zd.exp() - head) / zd ** n)


def test_phi_matches_high_precision_on_both_sides_of_the_series_switch():
    z = np.concatenate([np.linspace(-60, 5, 130), np.linspace(-2.01, 2.01, 80), [1e-9, -1e-5]])
    for n in (1, 2, 3):
        exact = np.array([phi_decimal(n, x) for x in z])
        assert np.max(np.abs(phi(n, z) - exact) / exact) < 1e-14
    assert phi(1, 0.0) == 1.0 and phi(2, 0.0) == 0.5 and phi(3, 0.0) == pytest.approx(1 / 6, rel=1e-16)


@pytest.mark.parametrize("b", [0.03, 0.0, 2.0])
def test_constant_and_ramp_torque_solve_their_ode(b):
    I, tau, slope, w0 = 0.18, 0.7, -0.4, 1.5
    t = np.linspace(0, 5, 201)
    th, w = polynomial_torque(t, inertia=I, damping=b, tau=tau, slope=slope, omega0=w0, theta0=0.3)
    ref = tight_ivp(lambda s, y: [y[1], (tau + slope * s - b * y[1]) / I], t, [0.3, w0])
    assert scaled_error(w, ref[1]) < 1 and scaled_error(th, ref[0]) < 1
    th_c, w_c = constant_torque(t, inertia=I, damping=b, tau=tau, omega0=w0)
    ref = tight_ivp(lambda s, y: [y[1], (tau - b * y[1]) / I], t, [0.0, w0])
    assert scaled_error(w_c, ref[1]) < 1 and scaled_error(th_c, ref[0]) < 1


def test_constant_torque_is_continuous_in_b_to_zero():
    t = np.linspace(0, 3, 31)
    th0, w0 = constant_torque(t, inertia=0.18, damping=0.0, tau=1.0, omega0=2.0)
    assert scaled_error(w0, 2.0 + t / 0.18, rtol=1e-15) < 1
    th1, w1 = constant_torque(t, inertia=0.18, damping=1e-12, tau=1.0, omega0=2.0)
    assert scaled_error(w1, w0, rtol=1e-10) < 1 and scaled_error(th1, th0, rtol=1e-10) < 1


@pytest.mark.parametrize("b,bias,w0", [(0.03, -0.02, 1.0), (0.0, 0.0, 0.0), (5.0, 0.1, -2.0)])
def test_sine_pulse_solves_its_ode(b, bias, w0):
    I, A, T = 0.18, 1.8, 2.0
    t = np.linspace(0, T, 401)
    th, w = sine_pulse(t, inertia=I, damping=b, amplitude=A, duration=T, bias=bias, omega0=w0)
    ref = tight_ivp(lambda s, y: [y[1], (A * np.sin(np.pi * s / T) + bias - b * y[1]) / I], t, [0.0, w0])
    assert scaled_error(w, ref[1]) < 1 and scaled_error(th, ref[0]) < 1
    if b == 0.0 and bias == 0.0 and w0 == 0.0:   # ω(T) = 2 A T/(π I) exactly
        assert w[-1] == pytest.approx(2 * A * T / (math.pi * I), rel=1e-15)


@pytest.mark.parametrize("b,tc,w0", [(0.03, 0.02, 30.0), (0.0, 0.02, 3.0), (0.03, 0.0, 3.0), (3.0, 0.02, -30.0)])
def test_coastdown(b, tc, w0):
    I = 0.18
    ts = stop_time(inertia=I, damping=b, friction=tc, omega0=w0)
    t_end = 50.0 if math.isinf(ts) else 1.5 * ts
    t = np.linspace(0, t_end, 3001)
    th, w = coastdown(t, inertia=I, damping=b, friction=tc, omega0=w0)
    before = t < ts
    s = math.copysign(1.0, w0)
    ref = tight_ivp(lambda _, y: [y[1], -(b * y[1] + tc * s) / I], t[before], [0.0, w0])
    assert scaled_error(w[before], ref[1]) < 1 and scaled_error(th[before], ref[0]) < 1
    if not math.isinf(ts):
        assert np.all(w[~before] == 0.0) and np.all(th[~before] == th[-1])
        # energy: ½ I ω0² = b ∫ω² + τ_c |Δθ|; with b = 0 exactly τ_c |Δθ|
        if b == 0.0:
            assert tc * abs(th[-1]) == pytest.approx(0.5 * I * w0 ** 2, rel=1e-14)
        assert ts == pytest.approx(I / b * math.log1p(b * abs(w0) / tc) if b else I * abs(w0) / tc, rel=1e-15)


# ---------------------------------------------------------------- the solver

@pytest.mark.parametrize("method", METHODS)
def test_solve_constant_torque(method):
    dev, t = SEED, np.linspace(0, 5, 501)
    sol = solve(dev, PulseTrain(ConstantPulse(1.0, 100.0), (0.0,)), t, method=method)
    th, w = constant_torque(t, inertia=dev.inertia, damping=dev.damping, tau=1.0 - dev.friction)
    rtol = RTOL[method]
    assert scaled_error(sol.omega, w, rtol=rtol) < 1 and scaled_error(sol.theta, th, rtol=rtol) < 1
    assert not sol.stuck.any() and sol.n_events == 0


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("b", [0.03, 0.0])
def test_solve_coastdown_stops_at_stop_time(method, b):
    dev = SEED.replace(damping=b)
    w0, t = 5.123, np.linspace(0, 60, 6001)     # stop time off the output grid
    sol = solve(dev, zero_profile(), t, omega0=w0, method=method)
    ts = stop_time(inertia=dev.inertia, damping=b, friction=dev.friction, omega0=w0)
    th, w = coastdown(t, inertia=dev.inertia, damping=b, friction=dev.friction, omega0=w0)
    rtol = RTOL[method]
    assert scaled_error(sol.omega, w, rtol=rtol) < 1 and scaled_error(sol.theta, th, rtol=rtol) < 1
    assert np.array_equal(sol.stuck, t >= ts) and np.all(sol.omega[t >= ts] == 0.0)
    assert sol.n_events == 1


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("b", [0.03, 0.0])
def test_solve_sine_pulse(method, b):
    # ω0 = 1 rad/s: the wheel slips forward throughout, friction sign fixed (bias −τ_c)
    dev, t = SEED.replace(damping=b), np.linspace(0, 2, 2001)
    sol = solve(dev, PulseTrain(SinePulse(1.8, 2.0), (0.0,)), t, omega0=1.0, method=method)
    th, w = sine_pulse(t, inertia=dev.inertia, damping=b, amplitude=1.8, duration=2.0,
                       bias=-dev.friction, omega0=1.0)
    rtol = RTOL[method]
    assert scaled_error(sol.omega, w, rtol=rtol) < 1 and scaled_error(sol.theta, th, rtol=rtol) < 1


@pytest.mark.parametrize("mode", ["closed_form", "numeric", "held"])
@pytest.mark.parametrize("pulse", [ConstantPulse(0.015, 3.0), SinePulse(0.0199, 2.0)])
def test_torque_below_friction_never_moves(mode, pulse):
    t = np.arange(4001) * 1e-3
    kw = dict(input="held", dt=1e-3) if mode == "held" else dict(method=mode)
    sol = solve(SEED, PulseTrain(pulse, (0.5,)), t, **kw)
    assert np.all(sol.omega == 0.0) and np.all(sol.theta == 0.0) and np.all(sol.work == 0.0)
    assert sol.stuck.all() and sol.n_events == 0
    assert np.array_equal(sol.friction, -sol.tau) and np.max(np.abs(sol.friction)) <= SEED.friction


def test_seed_workout_sticks_at_start_and_after_stopping():
    t = np.arange(40001) * 1e-3
    sol = solve(SEED, seed_workout(), t)
    t_release = math.asin(SEED.friction / 1.8) * 2.0 / math.pi           # 7.07 ms
    i7 = 7000
    t_stop = 7.0 + stop_time(inertia=SEED.inertia, damping=SEED.damping, friction=SEED.friction,
                             omega0=sol.omega[i7])
    assert 20.0 < t_stop < 40.0
    assert np.array_equal(sol.stuck, (t < t_release) | (t >= t_stop))
    assert np.all(sol.omega[sol.stuck] == 0.0) and np.all(sol.omega[~sol.stuck] > 0.0)
    assert np.max(np.abs(sol.friction[sol.stuck])) <= SEED.friction
    assert np.all(sol.friction[~sol.stuck] == -SEED.friction)
    assert sol.n_events == 2
    num = solve(SEED, seed_workout(), t, method="numeric")
    assert np.array_equal(num.stuck, sol.stuck) and num.n_events == 2
    assert scaled_error(num.omega, sol.omega) < 1


@pytest.mark.parametrize("mode", ["closed_form", "numeric", "held"])
@pytest.mark.parametrize("omega0", [0.0, -3.0])
def test_energy_balance(mode, omega0):
    # ω0 = −3: the first pulse stops the wheel and reverses it (a reversal event)
    kw = dict(input="held", dt=1e-3) if mode == "held" else dict(method=mode)
    sol = solve(SEED, seed_workout(), T_SEED, omega0=omega0, **kw)
    dk = 0.5 * SEED.inertia * (sol.omega ** 2 - omega0 ** 2)
    scale = np.trapezoid(np.abs(sol.tau * sol.omega), T_SEED)
    assert np.max(np.abs(sol.work - dk - sol.dissipated)) < 1e-10 * scale
    assert np.all(np.diff(sol.dissipated) >= 0.0)
    if omega0 < 0:
        assert sol.n_events == 1 and not sol.stuck.any()


def test_numeric_path_agrees_with_closed_form():
    profiles = [seed_workout(), PulseTrain(TrapezoidPulse(1.1, 0.3, 0.5, 0.4), (0.2, 1.6, 4.0)),
                PulseTrain(ConstantPulse(-0.8, 0.7), (0.5, 3.0))]
    dev = SEED.replace(friction=0.15)        # enough friction to stop between reps
    for prof in profiles:
        a = solve(dev, prof, T_SEED, method="closed_form")
        b = solve(dev, prof, T_SEED, method="numeric")
        assert a.method == "closed_form" and b.method == "numeric" and b.nfev > 0
        assert scaled_error(b.omega, a.omega) < 1 and scaled_error(b.theta, a.theta) < 1
        assert scaled_error(b.work, a.work) < 1 and scaled_error(b.dissipated, a.dissipated) < 1
        assert np.array_equal(a.stuck, b.stuck) and a.n_events == b.n_events
    # a plain callable has no breakpoints: DOP853 steps over the kinks, still 1e-10
    prof = seed_workout()
    c = solve(SEED, lambda t: prof(t), T_SEED)
    assert c.method == "numeric"
    assert scaled_error(c.omega, solve(SEED, prof, T_SEED).omega) < 1


def test_lossless_seed_final_kinetic_energy():
    dev = SEED.replace(damping=0.0, friction=0.0)
    sol = solve(dev, seed_workout(), T_SEED)
    k_end = 0.5 * dev.inertia * sol.omega[-1] ** 2
    w_end = 3 * 2 * 1.8 * 2.0 / (math.pi * dev.inertia)       # ω gains 2 τ0 T/(π I) per pulse
    assert k_end == pytest.approx(0.5 * dev.inertia * w_end ** 2, rel=1e-14)  # 131.312254 J
    assert sol.work[-1] == pytest.approx(k_end, rel=1e-14) and np.all(sol.dissipated == 0.0)
    assert not sol.stuck.any() and sol.n_events == 0


def test_held_lossless_is_the_exact_recursion():
    dev, dt = SEED.replace(damping=0.0, friction=0.0), 1e-3
    sol = solve(dev, seed_workout(), T_SEED, input="held", dt=dt)
    tau = seed_workout()(T_SEED)
    w, th = np.zeros_like(T_SEED), np.zeros_like(T_SEED)
    for k in range(T_SEED.size - 1):
        w[k + 1] = w[k] + tau[k] * dt / dev.inertia
        th[k + 1] = th[k] + w[k] * dt + 0.5 * tau[k] * dt * dt / dev.inertia
    # 8000 additions: round-off ≤ ~1e-13 relative to max|ω|
    assert scaled_error(sol.omega, w, rtol=1e-13) < 1 and scaled_error(sol.theta, th, rtol=1e-13) < 1
    assert np.array_equal(sol.tau, tau)


class Staircase:
    """τ_k held over [t_k, t_k+1): the held input written as a continuous profile."""

    def __init__(self, taus, dt):
        self.taus, self.grid = np.asarray(taus), np.arange(len(taus)) * dt

    def __call__(self, t):
        k = np.clip(np.searchsorted(self.grid, t, side="right") - 1, 0, len(self.taus) - 1)
        return self.taus[k]

    def breakpoints(self):
        return tuple(self.grid[1:])


def test_held_equals_continuous_solve_of_the_staircase():
    # big friction and a coarse step: stops inside steps, sticks, releases mid-run
    dev, dt = SEED.replace(friction=0.3), 0.1
    t = np.arange(161) * dt
    held = solve(dev, seed_workout(), t, input="held", dt=dt)
    stair = solve(dev, Staircase(seed_workout()(t), dt), t)
    assert stair.method == "numeric"
    assert held.stuck[:2].all() and held.stuck[-1] and held.n_events >= 2
    assert np.array_equal(held.stuck, stair.stuck) and held.n_events == stair.n_events
    for name in ("omega", "theta", "work", "dissipated"):
        assert scaled_error(getattr(held, name), getattr(stair, name)) < 1, name
    # a subset of the grid gives the same values
    sub = solve(dev, seed_workout(), t[::7], input="held", dt=dt)
    assert np.array_equal(sub.omega, held.omega[::7])


def test_baseline_convergence_orders():
    dev, prof = SEED.replace(friction=0.0), PulseTrain(SinePulse(1.8, 2.0), (0.0,))

    def orders(fn, dts):
        errs = []
        for dt in dts:
            t, _, w = fn(dev, prof, dt=dt, t_end=2.0)
            errs.append(np.max(np.abs(w - sine_pulse(t, inertia=dev.inertia, damping=dev.damping,
                                                      amplitude=1.8, duration=2.0)[1])))
        errs = np.array(errs)
        assert errs[-1] > 1e-10                 # well above round-off
        return np.log2(errs[:-1] / errs[1:])

    assert np.all(np.abs(orders(tutorial_euler, [0.02, 0.01, 0.005, 0.0025]) - 1.0) < 0.02)
    assert np.all(np.abs(orders(fixed_rk4, [0.1, 0.05, 0.025, 0.0125]) - 4.0) < 0.05)


def test_naive_sign_ode_chatters_where_the_reference_sticks():
    prof = PulseTrain(ConstantPulse(0.015, 10.0), (0.0,))
    for fn in (tutorial_euler, fixed_rk4):
        _, _, w = fn(SEED, prof, dt=1e-3, t_end=1.0)
        assert 0.0 < np.max(np.abs(w)) < 10 * 1e-3 * SEED.friction / SEED.inertia
    assert np.all(solve(SEED, prof, np.linspace(0, 1, 101)).omega == 0.0)


def test_edge_cases():
    t = np.linspace(0, 10, 101)
    rest = solve(SEED, zero_profile(), t)
    assert np.all(rest.omega == 0) and rest.stuck.all() and rest.n_events == 0
    lossless = solve(SEED.replace(damping=0.0, friction=0.0), zero_profile(), t, omega0=2.0)
    assert np.array_equal(lossless.omega, np.full_like(t, 2.0))
    assert scaled_error(lossless.theta, 2.0 * t, rtol=1e-15) < 1 and not lossless.stuck.any()
    viscous = solve(SEED.replace(friction=0.0), zero_profile(), t, omega0=2.0)
    assert scaled_error(viscous.omega, 2.0 * np.exp(-SEED.damping / SEED.inertia * t)) < 1
    assert not viscous.stuck.any() and viscous.n_events == 0
    one = solve(SEED, seed_workout(), [0.0])
    assert one.omega.tolist() == [0.0] and one.stuck.tolist() == [True]
    late = solve(SEED, seed_workout(), [3.0, 8.0])
    assert np.array_equal(late.omega, solve(SEED, seed_workout(), T_SEED).omega[[3000, 8000]])


@pytest.mark.parametrize("kwargs,match", [
    (dict(t_eval=[0.0, 2.0, 1.0]), "t_eval"),
    (dict(t_eval=[[0.0, 1.0]]), "t_eval"),
    (dict(t_eval=[-1.0, 1.0]), "t_eval"),
    (dict(t_eval=[]), "t_eval"),
    (dict(input="sampled"), "input must be one of continuous, held"),
    (dict(input="held"), "dt"),
    (dict(input="held", dt=-1e-3), "dt"),
    (dict(input="held", dt=1e-3, t_eval=[0.0, 0.0015]), "t_eval"),
    (dict(method="rk45"), "method must be one of auto, closed_form, numeric"),
    (dict(rtol=0.0), "rtol"),
    (dict(omega0=float("nan")), "omega0"),
])
def test_bad_input_raises_parameter_error(kwargs, match):
    args = dict(t_eval=T_SEED)
    args.update(kwargs)
    with pytest.raises(ParameterError, match=match) as err:
        solve(SEED, seed_workout(), args.pop("t_eval"), **args)
    assert "\n" not in str(err.value)


def test_bad_method_and_baseline_input():
    with pytest.raises(ParameterError, match="closed_form"):
        solve(SEED, lambda t: 0.0 * t, T_SEED, method="closed_form")
    with pytest.raises(ParameterError, match="dt"):
        tutorial_euler(SEED, seed_workout(), dt=0.0, t_end=1.0)
