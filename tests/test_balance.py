"""The energy balance W = ΔK + D with every term measured on its own: W from the torque the
integrator applied, ΔK from the end speeds, the viscous and drag losses law by law from the
samples, the Coulomb loss from MuJoCo's own constraint torque on the hinge. It is not an
identity: it holds within its derived bound for the run as MuJoCo made it, and a wrong term
breaks it."""

import dataclasses

import numpy as np
import pytest

from flywheel_mj.driver import simulate
from flywheel_mj.params import Device, Simulation
from flywheel_mj.profiles import PulseTrain, SinePulse, seed_workout


@pytest.fixture(scope="module")
def seed_runs():
    return {integrator: simulate(Device(drag=1e-3), seed_workout(), Simulation(integrator=integrator))
            for integrator in ("rk4", "euler")}


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_the_balance_holds_within_its_bound_and_is_no_identity(seed_runs, integrator):
    traj = seed_runs[integrator]
    residual, bound = traj.balance_residual(), traj.balance_bound()
    assert residual <= bound
    assert residual > 1e3 * np.finfo(float).eps * traj.work[-1]  # quadrature error, not round-off


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_a_wrong_coulomb_torque_breaks_it(seed_runs, integrator):
    """The Coulomb term is measured (`tau_constraint`), not the rest of I·Δω: a quarter more
    of it than MuJoCo applied, or none, and the balance fails by far (Euler's bound carries
    its first-order implicit damping: a 10% error there is 9× the bound, at RK4 thousands)."""
    traj = seed_runs[integrator]
    for factor in (1.25, 0.0):
        wrong = dataclasses.replace(traj, measure_constraint=lambda f=factor: f * traj.tau_constraint)
        assert wrong.balance_residual() > 10 * wrong.balance_bound(), factor


def test_the_measured_coulomb_torque_is_the_law_while_slipping(seed_runs):
    """MuJoCo's frictionloss with noslip: −τ_c·sign ω on a slipping wheel (the constraint's
    force clamped at its bound: τ_c itself, measured exactly; held to 4 ulp), and within ±τ_c
    while stuck."""
    traj = seed_runs["rk4"]
    tau_c = traj.device.friction
    slipping = np.abs(traj.omega) > 1e-3
    ulp4 = 4 * np.finfo(float).eps * tau_c
    np.testing.assert_allclose(traj.tau_constraint[slipping], -tau_c * np.sign(traj.omega[slipping]),
                               rtol=0, atol=ulp4)
    assert np.all(np.abs(traj.tau_constraint) <= tau_c + ulp4)
    assert not np.all(slipping)  # the breakaway at t ≈ 7 ms: a stuck start


def test_the_strap_balance_takes_the_axle_law_by_law():
    traj = simulate(Device(mode="strap"), PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5)), Simulation(t_end=4.0))
    assert traj.balance_residual() <= traj.balance_bound()
    wrong = dataclasses.replace(traj, device=traj.device.replace(damping=1.1 * traj.device.damping))
    assert wrong.balance_residual() > 10 * wrong.balance_bound()


def test_the_csv_coulomb_column_is_the_measured_torque(seed_runs):
    traj = seed_runs["rk4"]
    cols = traj.columns()
    np.testing.assert_array_equal(cols["tau_coulomb"][:-1], traj.tau_constraint[:-1])


@pytest.mark.parametrize("mode", ["rigid", "strap"])
def test_the_batched_measurement_is_the_plain_forward_loop(mode):
    """`driver.constraint_torque` runs every state's `mj_forward` in one `mujoco.batch.Batch`
    (the states copied into its rows component by component): bit for bit a loop over one
    MjData that sets each state and its step's input and calls `mj_forward` cold (its warm
    start cleared, as the batch's rows have it), on a run with stuck and slipping stretches
    and, in strap mode, the plugins' state in the rows."""
    import mujoco

    from flywheel_mj.driver import CONTROL_SPEC, STATE_SPEC, configure
    device = Device(friction=0.1) if mode == "rigid" else Device(mode="strap", friction=0.1)
    pulls = PulseTrain(SinePulse(0.3 if mode == "rigid" else 15.0, 2.0), (0.0, 2.5))
    traj = simulate(device, pulls, Simulation(t_end=4.0))
    model, sim, states, controls, dof = traj.measure_constraint.args
    configure(model, sim)
    data = mujoco.MjData(model)
    loop = np.empty(len(states))
    for k, state in enumerate(states):
        mujoco.mj_resetData(model, data)
        mujoco.mj_setState(model, data, state, STATE_SPEC)
        mujoco.mj_setState(model, data, controls[min(k, len(controls) - 1)], CONTROL_SPEC)
        mujoco.mj_forward(model, data)
        loop[k] = data.qfrc_constraint[dof]
    stuck = np.abs(loop) < 0.1 * device.friction
    assert stuck.any() and (~stuck).any()
    np.testing.assert_array_equal(traj.tau_constraint, loop)
