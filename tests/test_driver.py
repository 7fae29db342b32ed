"""The MuJoCo driver: fast path = plain loop, determinism, energy accounting, friction law."""

import mujoco
import numpy as np
import pytest

from flywheel_mj.driver import SimulationDiverged, simulate
from flywheel_mj.model import compile_model
from flywheel_mj.params import INPUT_MODES, INTEGRATORS, Device, ParameterError, Simulation
from flywheel_mj.profiles import ConstantPulse, PulseTrain, SinePulse, seed_workout, zero_profile

ALL_RUNS = [(i, m) for i in INTEGRATORS for m in INPUT_MODES]


@pytest.mark.parametrize("integrator,input_mode", ALL_RUNS)
def test_fast_path_equals_plain_loop_bit_for_bit(integrator, input_mode):
    sim = Simulation(integrator=integrator, input=input_mode, t_end=3.0)
    fast = simulate(sim=sim, fast=True)
    plain = simulate(sim=sim, fast=False)
    np.testing.assert_array_equal(fast.omega, plain.omega)
    np.testing.assert_array_equal(fast.theta, plain.theta)


def test_plain_loop_equals_a_hand_written_mj_step_loop():
    """The driver's loop adds nothing: same numbers as mj_step with ctrl = τ(t_k)."""
    sim = Simulation(integrator="euler", input="held", t_end=2.0, events="off")  # the fixed step
    traj = simulate(sim=sim)
    m = compile_model(Device())
    m.opt.timestep, m.opt.integrator = sim.dt, mujoco.mjtIntegrator.mjINT_EULER
    d = mujoco.MjData(m)
    tau = seed_workout()(np.arange(sim.n_steps) * sim.dt)
    omega = [d.qvel[0]]
    for k in range(sim.n_steps):
        d.ctrl[m.actuator("user_torque").id] = tau[k]
        mujoco.mj_step(m, d)
        omega.append(d.qvel[m.joint("hinge").dofadr[0]])
    np.testing.assert_array_equal(traj.omega, omega)


def test_rk4_stages_see_the_torque_at_their_own_times():
    """Continuous RK4 differs from held RK4, and is 4th order, not 1st, against the closed form."""
    dev = Device(friction=0.0)
    pulse = PulseTrain(SinePulse(1.8, 2.0), (0.0,))
    a, k = dev.damping / dev.inertia, np.pi / 2.0
    c = 1.8 / dev.inertia / (a * a + k * k)

    def exact(t):  # I ω' + b ω = τ0 sin(πt/T), ω(0) = 0, inside the pulse
        return c * (a * np.sin(k * t) - k * np.cos(k * t) + k * np.exp(-a * t))

    errors = []
    for dt in (0.1, 0.05):
        traj = simulate(dev, pulse, Simulation(dt=dt, t_end=2.0, integrator="rk4"))
        errors.append(np.max(np.abs(traj.omega - exact(traj.t))))
    # a smooth pulse, no event: RK4 in its asymptotic range already (measured 4.0013)
    assert np.log2(errors[0] / errors[1]) == pytest.approx(4.0, abs=0.05)
    held = simulate(dev, pulse, Simulation(dt=0.05, t_end=2.0, integrator="rk4", input="held"))
    assert np.max(np.abs(held.omega - exact(held.t))) > 100 * errors[1]


@pytest.mark.parametrize("integrator", [i for i in INTEGRATORS if i != "rk4"])
def test_one_stage_integrators_evaluate_the_input_once_at_the_step_start(integrator):
    """A one-stage integrator evaluates forces once per step, at t_k: the input plugin's
    record of what it applied is u(t_k) exactly, in either input mode, so the two modes
    give the same run (while RK4's record with continuous input is Simpson's average)."""
    profile = seed_workout()
    runs = [simulate(profile=profile, sim=Simulation(integrator=integrator, input=m, t_end=2.0))
            for m in INPUT_MODES]
    for run in runs:
        np.testing.assert_array_equal(run.tau_step, profile(run.t[:-1]))
    np.testing.assert_array_equal(runs[0].omega, runs[1].omega)
    rk4 = simulate(profile=profile, sim=Simulation(t_end=2.0))
    assert np.max(np.abs(rk4.tau_step - profile(rk4.t[:-1]))) > 1e-4


def test_runs_are_deterministic():
    a = simulate()
    b = simulate()
    np.testing.assert_array_equal(a.omega, b.omega)
    np.testing.assert_array_equal(a.theta, b.theta)


@pytest.mark.parametrize("integrator,input_mode", ALL_RUNS)
def test_lossless_work_equals_kinetic_energy(integrator, input_mode):
    """b = τ_c = 0: W = ΔK with W summed from τ̄ and ω alone (no friction residual)."""
    dev = Device(damping=0.0, friction=0.0)
    traj = simulate(dev, seed_workout(), Simulation(integrator=integrator, input=input_mode))
    scale = np.sum(np.abs(traj.tau_step * traj.omega_mid)) * traj.dt
    # the round-off of summing the run's n steps, at most 8·n·ε of the scale (measured 2.4e-15)
    assert abs(traj.work[-1] - traj.K[-1]) <= 8 * traj.t.size * np.finfo(float).eps * scale
    # The exact lossless answer: each pulse adds 2τ0T/(πI) to ω. RK4 with the input at its
    # stage times gets it to round-off; a held (or once-per-step) input is a left Riemann sum
    # of ∫τ dt, off by (h²/12)·(τ'(T) − τ'(0)) = −(h²/12)·π·τ0/T per sine pulse (the h/2
    # term vanishes, τ = 0 at both ends): 2.06e-7 of each pulse's ∫τ = 2τ0T/π, so 4.1e-7 in
    # K ∝ ω² (measured 4.11e-7); 1e-6 bounds it.
    omega_exact = 3 * 2 * 1.8 * 2.0 / (np.pi * dev.inertia)
    assert traj.K[-1] == pytest.approx(0.5 * dev.inertia * omega_exact**2, rel=1e-6 if input_mode == "held"
                                       or integrator != "rk4" else 1e-12)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_lossless_zero_torque_keeps_omega_exactly(integrator):
    traj = simulate(Device(damping=0.0, friction=0.0), zero_profile(),
                    Simulation(integrator=integrator, t_end=2.0, omega0=5.0))
    assert np.all(traj.omega == 5.0)
    # θ summed over 2000 steps: at most n·ε relative (4.4e-13; measured 1.9e-14)
    np.testing.assert_allclose(traj.theta, 5.0 * traj.t, rtol=traj.t.size * np.finfo(float).eps, atol=0)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_friction_follows_the_coulomb_and_viscous_law_while_slipping(integrator):
    """τ_f = −bω̄ − τ_c·sign(ω̄) over every step where the wheel slips; D never decreases."""
    dev = Device()
    traj = simulate(dev, seed_workout(), Simulation(integrator=integrator))
    w = traj.omega_mid
    slipping = np.abs(w) > 1e-3
    expected = -dev.damping * w - dev.friction * np.sign(w)
    # Euler treats damping implicitly (−bω_{k+1}): it differs from −bω̄ by O(b·|Δω|) ≲ 0.03 ·
    # 0.01 rad/s per step (measured 1.3e-4 N m). RK4's stages average it: by the O(h²) gap
    # b·h²·|ω''|/12 ≲ 5e-8 N m with |ω''| ≤ 20 rad/s³ (measured 4.0e-8), held to 2e-7.
    atol = 5e-4 if integrator == "euler" else 2e-7
    np.testing.assert_allclose(traj.tau_friction_step[slipping], expected[slipping], atol=atol)
    assert np.all(np.diff(traj.dissipated) >= -1e-12)
    assert traj.balance_residual() <= traj.balance_bound()


def test_the_wheel_does_not_move_under_a_torque_below_friction():
    dev = Device(friction=0.1)
    traj = simulate(dev, PulseTrain(ConstantPulse(0.05, 2.0), (0.0,)), Simulation(t_end=2.0))
    # MuJoCo's frictionloss is a soft constraint, but its no-slip pass holds a stuck wheel
    # still to ~1e-19 rad/s (measured 1.85e-20): below the stuck speed the stepper uses
    from flywheel_mj.events import STUCK_SPEED
    assert np.max(np.abs(traj.omega)) < STUCK_SPEED


def test_divergence_is_reported_not_hidden(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working folder
    dev = Device(inertia=1e-6, damping=1e3)  # b·dt/I = 1e6: explicit damping blows up
    with pytest.raises(SimulationDiverged, match="dt"):
        simulate(dev, seed_workout(), Simulation(integrator="rk4", input="held", dt=0.01))


def test_torque_outside_the_actuator_range_is_refused():
    with pytest.raises(ParameterError, match="amplitude"):
        simulate(profile=PulseTrain(SinePulse(5000.0, 2.0), (0.0,)))


def test_trajectory_columns_and_units():
    traj = simulate(sim=Simulation(t_end=1.0))
    cols = traj.columns()
    assert list(cols)[:11] == ["t", "theta", "omega", "tau_user", "tau_applied", "tau_viscous",
                               "tau_drag", "tau_coulomb", "tau_net", "L", "K"]
    assert all(len(v) == 1001 for v in cols.values())
    assert cols["t"][0] == 0.0 and cols["t"][-1] == pytest.approx(1.0)
    np.testing.assert_allclose(cols["L"], traj.device.inertia * cols["omega"], rtol=4 * np.finfo(float).eps)
    np.testing.assert_allclose(cols["P"], cols["tau_user"] * cols["omega"])


def test_the_csv_torques_add_up_and_each_is_its_law():
    """Over every step (the first row too) tau_applied + tau_viscous + tau_drag + tau_coulomb
    = tau_net, each measured on its own (tau_coulomb: MuJoCo's constraint torque at the
    step's start), within the O(h²) gap between RK4's stage-weighted damping and the laws
    at ω̄: about (b + 2k|ω|)·h²·|ω''|/12 with |ω''| ≤ 20 rad/s³ in the seed workout, ~1e-7
    N m; 1e-6 N m allows for the input's kinks (8e-8 N m measured, with and without Coulomb
    friction); plus, while the wheel is stuck, the holding torque's change over the step,
    which RK4's later stages see."""
    for dev in (Device(drag=1e-3), Device(friction=0.0, drag=1e-3)):
        cols = simulate(dev, seed_workout(), Simulation()).columns()
        parts = cols["tau_applied"] + cols["tau_viscous"] + cols["tau_drag"] + cols["tau_coulomb"]
        gap = np.abs(parts - cols["tau_net"])[:-1]
        assert np.all(gap <= np.abs(np.diff(cols["tau_coulomb"])) + 1e-6)
        w = cols["omega"]
        if dev.friction == 0.0:   # no friction constraint at all: nothing to measure
            assert np.all(cols["tau_coulomb"] == 0.0)
        else:   # the constraint's force is clamped at ±τ_c while slipping: τ_c itself
            slipping = np.abs(w[:-1]) > 1e-2
            np.testing.assert_allclose(cols["tau_coulomb"][:-1][slipping],
                                       -dev.friction * np.sign(w[:-1][slipping]), rtol=0,
                                       atol=4 * np.finfo(float).eps * dev.friction)


@pytest.mark.parametrize("mode", ["rigid", "strap"])
@pytest.mark.parametrize("events", ["off", "locate"])
def test_progress_reports_do_not_change_the_run(monkeypatch, mode, events):
    """A long run reports progress between rollout chunks, each started from the previous
    one's warm start: bit for bit the run without reports, which ends at (n, n)."""
    from flywheel_mj import driver
    monkeypatch.setattr(driver, "PROGRESS_STEPS", 1500)
    sim = Simulation(events=events, t_end=4.0)
    plain = simulate(Device(mode=mode), sim=sim)
    calls = []
    reported = simulate(Device(mode=mode), sim=sim, progress=lambda d, n: calls.append((d, n)))
    assert np.array_equal(plain.omega, reported.omega) and np.array_equal(plain.theta, reported.theta)
    assert len(calls) >= 3 and calls[-1] == (4000, 4000)
    assert all(a[0] <= b[0] for a, b in zip(calls, calls[1:]))
