"""Strap mode in MuJoCo: ringing, energy, slack, stiff limit, the yo-yo, fast path = loop."""

import math

import numpy as np
import pytest

from flywheel_mj import strap
from flywheel_mj.cli import main
from flywheel_mj.driver import initial_state, simulate
from flywheel_mj.model import compile_model
from flywheel_mj.params import Device, ParameterError, Simulation
from flywheel_mj.profiles import PulseTrain, SinePulse, zero_profile
from roundoff import step_impulse_error
from flywheel_mj.studies.strap import pluck_frequency

STRAP = Device(mode="strap")
PULLS = PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0))


@pytest.mark.parametrize("k,c", [(1e2, 0.1), (2e4, 1.0), (2e4, 50.0), (1e6, 50.0)])
def test_taut_linear_strap_rings_at_the_closed_form_frequency(k, c):
    """ω_d = √(k(1/m + r²/I))·√(1 − ζ²), from the trace of a pluck run at 100 steps a period
    (ω_d·h = 2π/100). Two errors bound it: RK4's relative frequency error (ω h)⁴/120 (1.3e-7,
    measured 1.30e-7 where the ringing is light), and timing the zero crossings of a
    decaying trace by linear interpolation, at most ζ·(ω h)²/8 (measured 8.6e-6 at ζ = 0.4)."""
    dev = STRAP.replace(strap_stiffness=k, strap_damping=c)
    zeta = strap.damping_ratio(dev)
    expected = strap.natural_frequency(dev) * math.sqrt(1 - zeta**2)
    wh = 2 * math.pi / 100
    tol = 2 * wh**4 / 120 + zeta * wh**2 / 8
    assert pluck_frequency(dev, 15.0) == pytest.approx(expected, rel=tol)


@pytest.mark.parametrize("integrator,input_mode", [("rk4", "continuous"), ("rk4", "held"),
                                                  ("euler", "held"), ("implicitfast", "held")])
def test_fast_path_equals_plain_loop_in_strap_mode(integrator, input_mode):
    sim = Simulation(integrator=integrator, input=input_mode, t_end=3.0)
    a = simulate(STRAP, PULLS, sim, fast=True)
    b = simulate(STRAP, PULLS, sim, fast=False)
    np.testing.assert_array_equal(a.omega, b.omega)
    np.testing.assert_array_equal(a.x, b.x)


@pytest.mark.parametrize("model", ["tension", "linear"])
def test_energy_balance_closes(model):
    traj = simulate(STRAP.replace(strap_model=model), PULLS, Simulation())
    scale = np.sum(np.abs(traj.force_step * traj.v_mid)) * traj.dt
    assert traj.balance_residual() <= traj.balance_bound() and scale > 1.0
    # The handle gets exactly what the integrator applied: m·Δv = h·(F̄ − T̄ + S̄), S̄ the
    # housing's stop (each rep's rewinding wheel pulls the handle into it)
    stop = traj.stop_step if len(traj.stop_step) else np.zeros(len(traj.force_step))
    assert stop.max() > 0.0
    # to the round-off of the two speeds and of the records (measured 7.4e-17 N s)
    error, bound = step_impulse_error(STRAP.handle_mass, traj.v, traj.dt,
                                      traj.force_step - traj.tension_step + stop,
                                      traj.force_step, traj.tension_step, stop)
    assert np.all(error <= bound)
    # Friction never feeds the wheel, except within a step where ω changes sign: there the
    # step's mean friction torque times its mean ω may come out slightly negative, by at
    # most τ_c·h·|Δω| (one step's friction impulse over the crossing).
    step = np.diff(traj.dissipated_axle)
    flips = np.signbit(traj.omega[1:]) != np.signbit(traj.omega[:-1])
    assert np.all(step[~flips] >= -1e-12)
    bound = STRAP.friction * traj.dt * np.abs(np.diff(traj.omega))
    assert np.all(step[flips] >= -bound[flips])


def test_linear_strap_dissipation_converges_to_c_sdot_squared():
    """D_strap → ∫c·ṡ² dt (no kinks: linear strap, no turnaround, no axle friction).

    The split of the work among handle, strap and wheel uses the step's mean speeds
    (v_k + v_{k+1})/2, a trapezoid rule: each term is second order in dt even under RK4
    (only their sum is exact), so the error must fall 4× when dt halves."""
    dev = STRAP.replace(strap_model="linear", strap_length=100.0, friction=0.0, strap_damping=5.0,
                        strap_stiffness=2e3)
    errors = []
    for dt in (4e-3, 2e-3):
        traj = simulate(dev, PulseTrain(SinePulse(15.0, 2.0), (0.0,)), Simulation(dt=dt, t_end=2.0))
        rate = dev.strap_damping * traj.stretch_rate**2
        # Simpson's rule (N even) for the exact-ish integral of the sampled rate.
        simpson = traj.dt / 3 * (rate[0] + rate[-1] + 4 * rate[1:-1:2].sum() + 2 * rate[2:-1:2].sum())
        errors.append(abs(traj.dissipated_strap[-1] - simpson))
    assert math.log2(errors[0] / errors[1]) == pytest.approx(2.0, abs=0.2)


def test_a_slack_strap_transmits_no_force():
    """Released toward the pulley with v0 < 0 and no force, 0.3 m out (clear of the housing
    for the 0.5 s), the handle coasts at constant v: the plugin records zero tension at every
    stage and the wheel stays still."""
    from flywheel_mj.driver import Layout, configure, run_plain
    dev = STRAP.replace(friction=0.0)
    m = compile_model(dev)
    sim = Simulation(t_end=0.5, integrator="rk4")
    configure(m, sim)
    lay = Layout.of(m)
    init = initial_state(m, v0=-0.3, x0=0.3, theta0=0.3 / dev.pulley_radius)
    states, sensors = run_plain(m, sim, init, np.zeros((sim.n_steps, m.nu + m.nuserdata)))
    assert np.all(states[:, lay.state_qvel + lay.handle_dof] == -0.3)
    tension_step = states[1:, lay.strap_record]
    assert np.all(tension_step == 0.0) and np.all(sensors[:, lay.sensors["strap_tension"]] == 0.0)
    assert np.all(sensors[1:, lay.sensors["strap_stretch"]] < 0.0)  # slack after the start (s = 0)
    assert np.max(np.abs(states[:, lay.state_qvel + lay.hinge_dof])) < 1e-12  # round-off


def test_stiff_strap_converges_to_the_rigid_device():
    """k → ∞ before the turnaround: the wheel follows the rigid device with I + m·r²."""
    diffs = []
    for k in (1e3, 1e4, 1e5):
        dev = STRAP.replace(strap_stiffness=k, strap_length=100.0)
        traj = simulate(dev, PulseTrain(SinePulse(15.0, 2.0), (0.0,)), Simulation(t_end=2.0))
        rigid = simulate(strap.rigid_limit(dev), PulseTrain(SinePulse(15.0 * 0.12, 2.0), (0.0,)),
                         Simulation(t_end=2.0))
        diffs.append(np.max(np.abs(traj.omega - rigid.omega)))
    assert diffs[2] < diffs[1] < diffs[0]
    assert diffs[2] < 1e-4  # compliance ~1/k: 2.5e-3 rad/s at 1e3 N/m, 4e-5 at 1e5


def test_the_yo_yo_reverses_the_handle_at_full_strap_length():
    """The textbook yo-yo (turnaround = kink): the lever arm jumps from +r to −r and the
    damper's tension with it (the anchor's smooth half turn: tests/test_pulley_reference.py)."""
    kink = STRAP.replace(turnaround="kink")
    traj = simulate(kink, PULLS, Simulation(t_end=2.0))
    theta_end = kink.turnaround_angle
    k = int(np.argmax(traj.theta > theta_end))
    assert k > 0, "the strap never reached its end"
    # x = p(θ) + s: p within one step's payout r·ω·h below L at the sample before θ_end, s
    # that sample's stretch (measured 4.6e-4 m off L, against 7.1e-4 + 8.8e-4)
    step = kink.pulley_radius * np.max(np.abs(traj.omega)) * 1e-3
    assert abs(traj.x[k - 1] - STRAP.strap_length) <= abs(traj.stretch[k - 1]) + step
    assert np.all(traj.v[k - 50:k] > 0)                     # pulled out ...
    assert np.any(traj.v[k:k + 200] < 0)                    # ... then yanked back
    assert np.all(traj.omega[k - 5:k + 50] > 0)             # the wheel keeps turning
    assert traj.tension[k:k + 100].max() > 3 * traj.tension[k - 100:k].max()  # the snap


def test_zero_force_at_rest_stays_at_rest():
    traj = simulate(STRAP, zero_profile(), Simulation(t_end=1.0))
    assert np.all(traj.omega == 0.0) and np.all(traj.x == 0.0)


def test_strap_columns_in_the_csv(tmp_path):
    """The strap's columns are there, read back exactly (repr of every double), and say
    the kinematics: s = x − p(θ) (p = r·θ before the turnaround), P = F_user·v_handle,
    P_wheel = tau_user·omega, and the tension is what the strap's sensor reported."""
    traj = simulate(STRAP, PULLS, Simulation(t_end=0.5))
    traj.to_csv(tmp_path / "t.csv")
    data = np.genfromtxt(tmp_path / "t.csv", delimiter=",", names=True)
    for name in ("x_handle", "v_handle", "strap_stretch", "strap_tension", "F_user", "P_wheel"):
        assert name in data.dtype.names
    np.testing.assert_array_equal(data["strap_tension"], traj.tension)
    assert traj.theta.max() < STRAP.turnaround_angle  # before the turnaround: p = r·θ
    eps = np.finfo(float).eps
    np.testing.assert_allclose(data["strap_stretch"], data["x_handle"] - STRAP.pulley_radius * data["theta"],
                               rtol=0, atol=8 * eps * STRAP.strap_length)
    np.testing.assert_array_equal(data["P"], data["F_user"] * data["v_handle"])
    np.testing.assert_array_equal(data["P_wheel"], data["tau_user"] * data["omega"])
    assert data["strap_tension"].max() > 1.0


@pytest.mark.parametrize("kwargs,needle", [({"strap_stiffness": -1.0}, "strap_stiffness"),
                                           ({"handle_mass": 0.0}, "handle_mass"),
                                           ({"strap_length": 0.0}, "strap_length"),
                                           ({"mode": "elastic"}, "mode")])
def test_bad_strap_parameters(kwargs, needle):
    with pytest.raises(ParameterError, match=needle):
        Device(**kwargs)


def test_strap_study_command(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["study", "strap", "--stiffness", "1e3:1e5:3", "--set", "t_end=2.0",
                 "--workers", "1", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["strap_study.csv", "strap_study.png"]
    lines = (out / "strap_study.csv").read_text().splitlines()
    assert len(lines) == 4 and lines[0].startswith("stiffness,damping")
    assert main(["study", "strap", "--stiffness", "1e3:1e5:0", "--out", str(out)]) == 2
    assert main(["study", "strap", "--stiffness", "-1:1e5:3", "--out", str(tmp_path / "x")]) == 2


def test_an_unstable_strap_is_stopped_not_returned(tmp_path, monkeypatch):
    """Euler with an undamped k = 1e8 N/m at 1 ms rings at 2.3e4 rad/s: the run creates
    energy without ever reaching NaN; the energy check stops it and names dt. With the
    strap's damper the run is stopped too, by that check or by MuJoCo's own divergence at a
    located event's sub-steps (which of the two depends on where the events fall), each
    message naming dt."""
    from flywheel_mj.driver import SimulationDiverged
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SimulationDiverged, match="too stiff for dt"):
        simulate(STRAP.replace(strap_stiffness=1e8, strap_damping=0.0), PULLS,
                 Simulation(integrator="euler", t_end=3.0))
    with pytest.raises(SimulationDiverged, match="too stiff for dt|lower dt below"):
        simulate(STRAP.replace(strap_stiffness=1e8), PULLS, Simulation(integrator="euler", t_end=3.0))
    out = tmp_path / "o"
    assert main(["simulate", "--set", "mode=strap", "--set", "strap_stiffness=1e8", "--set",
                 "strap_damping=0", "--set", "integrator=euler", "--set", "t_end=3", "--out",
                 str(out)]) == 2
    assert not out.exists()


# ---------------------------------------------------------------- the agreement's switch

def test_agreement_off_runs_mujoco_alone(tmp_path, capsys, monkeypatch):
    """agreement = off: no ODE reference is solved (solve_strap would raise here), the
    summary says it was skipped, the printed table says so in one line."""
    import json

    import flywheel_mj.reference.strap as ref_strap
    from flywheel_mj.agreement import agreement

    def refuse(*a, **k):
        raise AssertionError("the reference ran")
    monkeypatch.setattr(ref_strap, "solve_strap", refuse)
    sim = Simulation(t_end=0.5, agreement="off")
    assert agreement(simulate(STRAP, PULLS, sim), PULLS) is None
    out = tmp_path / "off"
    assert main(["simulate", "--set", "mode=strap", "--set", "agreement=off", "--set", "t_end=0.5",
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agreement_with_ode"] == {"skipped": "agreement = off: MuJoCo only"}
    assert "agreement = off" in capsys.readouterr().out


def test_a_strap_too_short_is_refused_before_the_run(tmp_path, capsys):
    """strap_length = 1e-9 m (θ_end = 8e-9 rad): refused in one line naming the key and its
    lower limit, before MuJoCo runs (within a second of CPU), no folder left behind."""
    import time
    out = tmp_path / "short"
    t0 = time.process_time()
    assert main(["simulate", "--set", "mode=strap", "--set", "strap_length=1e-9",
                 "--out", str(out)]) == 2
    assert time.process_time() - t0 < 1.0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "strap_length must be at least" in err[0] and not out.exists()


def test_an_agreement_outside_the_validated_bound_warns():
    """A run compared with the reference of a strap 1% stiffer than the one MuJoCo ran:
    the difference is physics, far outside the 1e-8 relative that validate holds a smooth
    RK4 strap run to, and one `FlywheelWarning` (the command's `flywheel-mj: warning:`
    line) says so; the run's own reference is within the bound and says nothing."""
    import dataclasses
    import warnings

    from flywheel_mj.agreement import compare, reference_for, warn_outside
    from flywheel_mj.errors import FlywheelWarning
    dev = STRAP.replace(friction=0.0, strap_length=100.0)
    traj = simulate(dev, PULLS, Simulation(t_end=1.0))
    own = compare(traj, reference_for(traj, PULLS))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert not warn_outside(traj, own)
        other = dataclasses.replace(traj, device=dev.replace(strap_stiffness=1.01 * dev.strap_stiffness))
        assert warn_outside(traj, compare(traj, reference_for(other, PULLS)))
    assert [w.category for w in caught] == [FlywheelWarning]
    line = str(caught[0].message)
    assert "\n" not in line and line.startswith("MuJoCo is") and "validate holds" in line


def test_the_agreement_of_a_wheel_that_never_turns_has_no_relative_error():
    """A pull too weak to break the wheel away (0.01 N: 1.2 mN m on the 0.12 m drum against
    the 0.02 N m of friction; a cone narrowing to a nanometre did the same before such cones
    were refused, `Device`'s wound_radius floor): the wheel does not turn in the reference
    (exactly stuck) nor in MuJoCo (~1e-21 rad/s of round-off), and their difference has no
    scale to be relative to. The printed line says so instead of "inf relative";
    summary.json writes null (the JSON of an undefined ratio), and the bound it is held to is
    absolute below 1 rad/s (`validate.run_bound`)."""
    import warnings

    from flywheel_mj.agreement import agreement
    idle = PulseTrain(SinePulse(0.01, 2.0), (0.0,))
    traj = simulate(STRAP, idle, Simulation(t_end=0.5))
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # nor is it warned of as outside validate's bound
        agree = agreement(traj, idle)
    assert np.max(np.abs(agree.reference.omega)) == 0.0
    line = agree.summary()
    assert "inf" not in line and "the reference's ω is 0 throughout" in line
    assert agree.max_abs_omega < 1e-20
