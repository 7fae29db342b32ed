"""The quadratic drag k·ω|ω|: its closed forms, the reference's held and continuous paths,
MuJoCo's native polynomial damping against them, the population's fast path, and the
metrics' split of the axle's losses by law."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flywheel_mj.workout import build_profile
from flywheel_mj.driver import simulate
from flywheel_mj.metrics import session_metrics
from flywheel_mj.params import Device, ParameterError, Simulation
from flywheel_mj.profiles import zero_profile
from flywheel_mj.reference import coastdown, solve, stop_time, zero_order_hold
from flywheel_mj.reference.quadratic_drag import slip, slip_stop

EPS = np.finfo(float).eps
I = 0.1


def _dop853(rhs, t, y0, **kw):
    """A DOP853 solution at rtol = atol = 1e-13: its own error is ~1e-12 of the values."""
    sol = solve_ivp(rhs, (0.0, float(t[-1])), y0, method="DOP853", rtol=1e-13, atol=1e-13,
                    t_eval=t, **kw)
    assert sol.success
    return sol


def test_the_three_textbook_coastdowns():
    """The forms the literature writes down, each evaluated directly (its own arithmetic):
    k alone ω0/(1 + kω0t/I); k with Coulomb √(τ_c/k)·tan(atan(ω0/q) − √(kτ_c)t/I); k with b
    the Bernoulli form b·ω0·e^{−bt/I}/(b + kω0(1 − e^{−bt/I})). Both sides are a few
    operations from exact: 1e-14 relative is ~50 ulp."""
    w0, k, tc, b = 120.0, 1.2e-4, 0.3, 0.02
    t = np.linspace(0.0, 20.0, 41)
    th, w = coastdown(t, inertia=I, damping=0.0, friction=0.0, drag=k, omega0=w0)
    np.testing.assert_allclose(w, w0 / (1 + k * w0 * t / I), rtol=1e-14)
    np.testing.assert_allclose(th, I / k * np.log1p(k * w0 * t / I), rtol=1e-14)

    q = math.sqrt(tc / k)
    t_stop = math.atan(w0 / q) * I / math.sqrt(k * tc)
    assert stop_time(inertia=I, damping=0.0, friction=tc, drag=k, omega0=w0) == pytest.approx(t_stop, rel=1e-14)
    ts = np.linspace(0.0, 0.999 * t_stop, 41)
    _, w = coastdown(ts, inertia=I, damping=0.0, friction=tc, drag=k, omega0=w0)
    expect = q * np.tan(math.atan(w0 / q) - math.sqrt(k * tc) * ts / I)
    np.testing.assert_allclose(w, expect, rtol=1e-14, atol=1e-14 * w0)

    e = np.exp(-b * t / I)
    _, w = coastdown(t, inertia=I, damping=b, friction=0.0, drag=k, omega0=w0)
    np.testing.assert_allclose(w, b * w0 * e / (b + k * w0 * (1 - e)), rtol=1e-14)


@pytest.mark.parametrize("c", [-40.0, -2.0, -0.05, 0.0, 3.0])
@pytest.mark.parametrize("beta", [0.0, 0.3, 5.0])
def test_slip_solves_the_riccati_equation(c, beta):
    """y' = c − βy − αy² for braking and driving c, both forms (D = β² + 4αc of either
    sign), against DOP853 (1e-12 of the values): 1e-10 relative to the speed scale, and the
    stop time makes y vanish (to 1e-12 of y0 after the 1e-12 s DOP853 can resolve)."""
    alpha, y0 = 2e-3, 80.0
    t_stop = float(slip_stop(y0, c, beta, alpha))
    horizon = 5.0 if math.isinf(t_stop) else 0.999 * t_stop
    t = np.linspace(0.0, horizon, 60)
    Y, y = slip(t, y0, c, beta, alpha)
    ref = _dop853(lambda _, s: [s[1], c - beta * s[1] - alpha * s[1] ** 2], t, [0.0, y0])
    scale = max(y0, np.max(np.abs(ref.y[1])))
    # 10× the reference's tolerance (measured 4.9e-14, 5.8e-14 of the scale)
    np.testing.assert_allclose(y, ref.y[1], rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(Y, ref.y[0], rtol=0, atol=1e-11 * scale * horizon)
    if c < 0.0:
        assert math.isfinite(t_stop)
        # the closed form at its own stop time: round-off of y0 (measured 4.8e-17)
        assert abs(float(slip(t_stop, y0, c, beta, alpha)[1])) < 16 * np.finfo(float).eps * y0
    else:
        assert math.isinf(t_stop)


def test_zero_drag_limit_is_the_linear_closed_form():
    """k → 0: the Riccati forms become the linear coast-down (no cancellation as k → 0)."""
    t = np.linspace(0.0, 10.0, 101)
    kw = dict(inertia=0.18, damping=0.03, friction=0.02, omega0=30.0)
    th0, w0 = coastdown(t, **kw)
    th1, w1 = coastdown(t, drag=1e-15, **kw)
    # the drag's own effect: k·ω0²·t/I ~ 5e-11 rad/s at most
    np.testing.assert_allclose(w1, w0, rtol=0, atol=1e-10)
    np.testing.assert_allclose(th1, th0, rtol=0, atol=1e-9)


def test_held_input_with_drag_is_the_exact_piecewise_solution():
    """zero_order_hold with drag against DOP853 on the same piecewise-constant torque, step
    by step (each step restarted at its breakpoint), through stops, sticking and reversals:
    1e-10 relative; and its dissipation equals the losses integrated on their own."""
    dev = Device(inertia=I, damping=0.01, friction=0.15, drag=5e-4)
    h, n = 0.02, 400
    taus = 3.0 * np.sin(np.arange(n) * h * 1.3) + 0.1 * np.sign(np.sin(np.arange(n) * h * 0.37))
    th, w, work, diss, events = zero_order_hold(taus, dt=h, inertia=dev.inertia, damping=dev.damping,
                                                friction=dev.friction, drag=dev.drag, omega0=0.0)
    assert events >= 2 and np.count_nonzero(w == 0.0) > 0 and np.any(w < 0) and np.any(w > 0)
    # independent reference: the reference solver's numeric path on the held profile
    grid = np.arange(n + 1) * h

    class Held:
        def __call__(self, t):
            return taus[np.clip((np.asarray(t) / h).astype(int), 0, n - 1)]

        def breakpoints(self):
            return list(grid[1:-1])
    ref = solve(dev, Held(), grid, omega0=0.0, method="numeric")
    scale = np.max(np.abs(ref.omega))
    # 10× the numeric reference's tolerance (measured 1.0e-13 to 1.6e-13)
    np.testing.assert_allclose(w, ref.omega, rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(th, ref.theta, rtol=0, atol=1e-11 * np.max(np.abs(ref.theta)))
    np.testing.assert_allclose(work, ref.work, rtol=0, atol=1e-11 * np.max(np.abs(ref.work)))
    np.testing.assert_allclose(diss, ref.dissipated, rtol=0, atol=1e-11 * ref.dissipated[-1])


def test_the_reference_uses_the_closed_form_coastdown_with_drag():
    dev = Device(inertia=I, damping=0.01, friction=0.05, drag=1e-4)
    t = np.linspace(0.0, 60.0, 601)
    closed = solve(dev, zero_profile(), t, omega0=120.0)
    numeric = solve(dev, zero_profile(), t, omega0=120.0, method="numeric")
    assert closed.method == "closed_form" and closed.n_events == numeric.n_events == 1
    # DOP853 at rtol 1e-12: 10× that (measured 1.7e-13, 2.6e-13)
    np.testing.assert_allclose(closed.omega, numeric.omega, rtol=0, atol=1e-11 * 120.0)
    np.testing.assert_allclose(closed.dissipated, numeric.dissipated, rtol=0, atol=1e-11 * closed.dissipated[-1])
    assert closed.stuck[-1] and not closed.stuck[0]
    with pytest.raises(ParameterError, match="coast-downs only"):
        solve(dev, build_profile({}), t, method="closed_form")


@pytest.mark.parametrize("device", [
    Device(inertia=0.18, damping=0.0, friction=0.0, drag=1e-3),      # k alone
    Device(inertia=0.18, damping=0.0, friction=1.0, drag=1e-3),      # tangent form, stops
    Device(inertia=0.18, damping=0.03, friction=0.2, drag=1e-3),     # Bernoulli form, stops
], ids=["drag", "drag+coulomb", "drag+b+coulomb"])
def test_mujoco_native_drag_matches_the_closed_form(device):
    """MuJoCo's polynomial joint damping with RK4 at 1 ms, the stop located: within 1e-9 of
    max ω (RK4's local error (h/τ)⁵ with τ = I/(kω0) = 3 s is ~1e-16 per step: what is left
    is the round-off of 12000 steps, at most 4·n·ε, 1.1e-11 of ω0; measured 2.3e-15)."""
    sim = Simulation(t_end=12.0, omega0=60.0)
    traj = simulate(device, zero_profile(), sim)
    _, w = coastdown(traj.t, inertia=device.inertia, damping=device.damping,
                     friction=device.friction, drag=device.drag, omega0=60.0)
    assert np.max(np.abs(traj.omega - w)) <= 4 * sim.n_steps * np.finfo(float).eps * 60.0
    if device.friction:
        t_stop = stop_time(inertia=device.inertia, damping=device.damping, friction=device.friction,
                           drag=device.drag, omega0=60.0)
        assert t_stop < 12.0 and np.all(traj.omega[traj.t > t_stop + 1e-3] == 0.0)


def test_the_fast_path_steps_each_user_with_drag_as_the_one_user_reference():
    """Both take `HeldStep` (checked against DOP853 in
    `test_held_input_with_drag_is_the_exact_piecewise_solution`); users stepped together,
    each stopping and reversing at its own steps, are each the one-user held reference bit
    for bit: the batch's masks and scatters mix no users."""
    from flywheel_mj.metrics import BatchMetrics
    from flywheel_mj.studies.fast import InputBatch, run_batch
    dev = Device(friction=0.3, drag=2e-3)
    sim = Simulation(t_end=8.0, input="held")   # two reps and most of a third: 5 reversals, 21 switches
    profiles = [build_profile(dict(profile="sine", amplitude=a, rep_duration=1.0, reps=3, rest=2.5,
                                   brake_amplitude=1.5, brake_duration=1.0, noise_std=0.3,
                                   noise_seed=seed)) for a, seed in ((1.0, 1), (1.3, 2))]
    batch = InputBatch.from_profiles(profiles, sim.t_end)
    omega = run_batch(batch, dev, sim, BatchMetrics(batch.windows(), sim, dev.inertia), keep_omega=True)
    for j, p in enumerate(profiles):
        ref = solve(dev, p, sim.times, input="held", dt=sim.dt)
        assert np.count_nonzero(ref.omega == 0.0) > 100
        np.testing.assert_array_equal(omega[:, j], ref.omega)


def test_axle_losses_split_by_law():
    """Each law's loss measured on its own (trapezoid of bω² and k|ω|³, τ_c·Σ|Δθ|) adds up
    to the axle's total, which the integrator fixes, within the trapezoid's error: h²/12 ×
    ∫|d²(bω² + k|ω|³)/dt²|, bounded here by 1e-6 of the total at h = 1 ms."""
    dev = Device(drag=1e-3)
    traj = simulate(dev)
    m = session_metrics(traj)
    parts = m.dissipated_viscous + m.dissipated_drag + m.dissipated_coulomb
    assert parts == pytest.approx(m.dissipated, rel=1e-6)
    assert 0.0 < m.drag_share < 1.0 and m.drag_share == pytest.approx(m.dissipated_drag / parts)
    alone = session_metrics(simulate(Device(damping=0.0, friction=0.0, drag=1e-3), zero_profile(),
                                     Simulation(t_end=4.0, omega0=50.0)))
    assert alone.drag_share == 1.0 and alone.dissipated_drag == pytest.approx(alone.dissipated, rel=1e-6)
    assert session_metrics(simulate()).drag_share == 0.0


def test_initial_state_and_the_drag_factor():
    dev = Device(drag=1.2e-4)
    assert dev.drag_factor == pytest.approx(120.0, rel=1e-15)
    traj = simulate(dev, zero_profile(), Simulation(t_end=0.5, omega0=-20.0, theta0=3.0))
    assert traj.omega[0] == -20.0 and traj.theta[0] == 3.0 and traj.theta[-1] < 3.0
    with pytest.raises(ParameterError, match="theta0 must be 0 in the strap mode"):
        simulate(Device(mode="strap"), sim=Simulation(theta0=1.0))
    with pytest.raises(ParameterError, match=r"drag must be finite and in \[0, 1000\]"):
        Device(drag=-1e-4)


@pytest.mark.parametrize("damping,friction,drag", [(0.0, 0.0, 1e-3), (0.03, 0.0, 1e-3), (0.0, 1.0, 1e-3),
                                                   (0.03, 0.2, 1e-3), (0.03, 0.2, 0.0)])
@pytest.mark.parametrize("omega0", [60.0, -5.0, 0.0])
def test_a_held_input_of_no_torque_is_the_closed_form_coastdown(damping, friction, drag, omega0):
    """`zero_order_hold` of torques that are all 0 takes the coast-down's closed form at the
    steps' ends instead of the steps' chain (`HeldStep.run`, one step at a time with drag):
    the same solution. Both are exact to round-off: the chain rounds at each of its 1,500
    steps (10 ms, 15 s: the wheels with friction stop inside), a few ulp of ω each, so
    1,500 · 4 · eps ≈ 1.3e-12 of the scale bounds their difference (measured ≤ 3e-13 over
    12,000 steps of 1 ms); the stop counted alike (one switch, slip to stick)."""
    from flywheel_mj.reference.closed_form import held_columns
    from flywheel_mj.reference.held_step import HeldStep
    kw = dict(inertia=0.18, damping=damping, friction=friction, drag=drag)
    taus, dt = np.zeros(1500), 1e-2
    theta, omega, work, diss, n_events = zero_order_hold(taus, dt=dt, omega0=omega0, **kw)
    chain = held_columns(0.18, friction, taus, *HeldStep(dt=dt, **kw).run(omega0, taus))
    tol = 1500 * 4 * EPS
    for got, want in zip((theta, omega, work, diss), chain[:4]):
        assert np.max(np.abs(got - want)) <= tol * max(np.max(np.abs(want)), abs(omega0), 1e-300)
    assert n_events == chain[4]
    assert (n_events == 1) == (friction > 0.0 and omega0 != 0.0 and omega[-1] == 0.0)
