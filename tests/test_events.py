"""Event-accurate stepping (`flywheel_mj.events`): stops, breakaways, slack ↔ taut and
turnarounds located inside steps; the fast path equals the plain loop; energy closes."""

import json
import math

import numpy as np
import pytest

from flywheel_mj import strap
from flywheel_mj.cli import main
from flywheel_mj.driver import simulate
from flywheel_mj.params import Device, ParameterError, Simulation
from flywheel_mj.profiles import ConstantPulse, PulseTrain, SinePulse, zero_profile
from flywheel_mj.reference import solve, solve_strap

STICKY = Device(damping=0.03, friction=0.1)
STICK_SLIP = PulseTrain(SinePulse(0.3, 2.0), (0.0, 4.5, 9.0))
STRAP = Device(mode="strap")
CONSTANT_PULL = PulseTrain(ConstantPulse(20.0, 8.0), (0.0,))


def rel_error(traj, ref):
    return float(np.max(np.abs(traj.omega - ref.omega)) / np.max(np.abs(ref.omega)))


@pytest.mark.parametrize("omega0", [5.0, 5.00037, 3.3333, 0.7123])
def test_coulomb_coast_down_stops_at_the_closed_form_time(omega0):
    """b = 0: ω falls at τ_c/I and stops at t = I·ω0/τ_c, wherever that falls in a step.
    The stop is the root of ω over the sub-step, bracketed to 1e-13·h and logged in grid
    time (k·h + offset, no accumulated clock), so its error is a few ulps of t; the issue's
    1e-9 s is the bound. After it the wheel is exactly still."""
    device = Device(damping=0.0, friction=0.2)
    traj = simulate(device, zero_profile(), Simulation(t_end=6.0, omega0=omega0))
    ((t_stop, kind),) = traj.meta["located_events"]
    assert kind == "stop"
    assert abs(t_stop - device.inertia * omega0 / device.friction) <= 1e-9
    after = traj.t > t_stop
    assert np.all(traj.omega[after] == 0.0)
    # and before it, the straight line ω0 − τ_c t/I: RK4 is exact on it, so what is left is
    # the round-off of summing the steps, at most one ulp of ω0 per step
    before = ~after
    line = omega0 - device.friction * traj.t[before] / device.inertia
    atol = np.count_nonzero(before) * np.finfo(float).eps * omega0
    np.testing.assert_allclose(traj.omega[before], line, rtol=0, atol=atol)


@pytest.mark.parametrize("input_mode", ["continuous", "held"])
def test_stick_slip_workout_agrees_with_the_event_ode(input_mode):
    """Stops from slipping and breakaways from rest, within and between reps: RK4 at 1 ms
    within 1e-8 of the event ODE (measured 6e-15 continuous, 6e-14 held); the fixed step
    misses by a step's friction impulse per stop (measured 1.8e-4, 3.9e-5)."""
    sim = Simulation(t_end=12.0, input=input_mode)
    traj = simulate(STICKY, STICK_SLIP, sim)
    ref = solve(STICKY, STICK_SLIP, traj.t, input=input_mode, dt=sim.dt)
    kinds = [k for _, k in traj.meta["located_events"]]
    # held input changes only at the grid points, so the breakaways fall on them, not inside
    assert kinds.count("stop") == 2 and kinds.count("breakaway") == (3 if input_mode == "continuous" else 0)
    assert rel_error(traj, ref) <= 1e-8
    off = simulate(STICKY, STICK_SLIP, sim.replace(events="off"))
    assert rel_error(off, ref) > 1e3 * rel_error(traj, ref)


def test_a_strap_bouncing_through_turnarounds_is_fourth_order():
    """A constant 20 N pull for 8 s on the textbook kink: the strap goes through 8
    turnarounds and its slack ↔ taut switches. Located, what is left is RK4's own error on the strap's ringing after each
    kink (ω_n·h = 0.32 at 1 ms: the 1e-8 of the smooth rows is not reached at 1 ms,
    measured 5.0e-6), so the check is the order (4 ± 0.3 as dt halves) and the size, within
    twice `validate.ringing_bound`; the fixed step is 1e-2-ish and erratic in dt."""
    from flywheel_mj.validate import ringing_bound
    errors = []
    kink = STRAP.replace(turnaround="kink")
    for dt in (1e-3, 5e-4):
        sim = Simulation(dt=dt, input="held")
        traj = simulate(kink, CONSTANT_PULL, sim)
        ref = solve_strap(kink, CONSTANT_PULL, traj.t, input="held", dt=dt)
        assert sum(k == "turnaround" for _, k in traj.meta["located_events"]) == 8
        errors.append(np.max(np.abs(traj.omega - ref.omega)))
        assert errors[-1] <= 2 * ringing_bound(kink, ref, dt)
    assert math.log2(errors[0] / errors[1]) == pytest.approx(4.0, abs=0.3)
    off = simulate(kink, CONSTANT_PULL, Simulation(dt=5e-4, input="held", events="off"))
    assert np.max(np.abs(off.omega - ref.omega)) > 1e3 * errors[1]


@pytest.mark.parametrize("device,profile,sim", [
    (STICKY, STICK_SLIP, Simulation(t_end=12.0)),
    (STICKY, STICK_SLIP, Simulation(t_end=12.0, input="held", integrator="euler")),
    (STRAP, PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0)), Simulation()),
    (STRAP, CONSTANT_PULL, Simulation(input="held", t_end=4.0)),
], ids=["rigid-rk4", "rigid-euler-held", "strap-yoyo-rk4", "strap-constant-held"])
def test_fast_path_equals_plain_loop_with_events(device, profile, sim):
    """The rollout path runs in chunks and hands each event step to the same stepper as the
    plain loop, with the same warm start: the results are equal bit for bit."""
    fast = simulate(device, profile, sim, fast=True)
    plain = simulate(device, profile, sim, fast=False)
    assert fast.meta["located_events"] == plain.meta["located_events"]
    assert len(fast.meta["located_events"]) >= 2
    for name, column in fast.columns().items():
        np.testing.assert_array_equal(column, plain.columns()[name], err_msg=name)


def test_the_look_ahead_is_the_quadratics_first_root():
    """`_first_root_ahead` in closed form against numpy's roots of the same quadratic
    (Newton's backward form through three samples, expanded as a polynomial): ⌈n*⌉ of its
    smallest root n* > 0, or None. Random samples of mixed scales and the exact cases (a
    linear trend, a root on the grid, a double root at 0 that does not cross). Where the
    samples on the integer grid change sign, the look-ahead names that step or an earlier
    one (two roots inside one step: a phase shorter than a step)."""
    from numpy.polynomial import Polynomial

    from flywheel_mj.events import _first_root_ahead
    grid = np.arange(0, 4001, dtype=float)
    rng = np.random.default_rng(11)
    cases = [(3.0, 2.0, 1.0), (2.0, 1.0, 0.5), (-1.0, -0.5, -0.25), (1.0, 0.25, 0.0),
             (4.0, 1.0, 0.0), (1.0, 1.0, 1.0)]
    cases += [tuple(rng.normal(0.0, 1.0, 3) * 10.0 ** rng.integers(-6, 4)) for _ in range(3000)]
    ahead = 0
    for q0, q1, q2 in cases:
        d1, d2 = q2 - q1, q2 - 2.0 * q1 + q0
        N = Polynomial([0.0, 1.0])
        poly = q2 + d1 * N + 0.5 * d2 * N * (N + 1.0)
        roots = [r.real for r in poly.roots() if abs(r.imag) <= 1e-9 * max(1.0, abs(r.real))
                 and r.real > 0.0] if poly.degree() > 0 else []
        got = _first_root_ahead(q0, q1, q2)
        if not roots:
            assert got is None, (q0, q1, q2, got)
            continue
        n_star = min(roots)
        want = max(1, math.ceil(n_star))
        near = abs(n_star - round(n_star)) <= 1e-7 * max(1.0, n_star)   # round-off decides
        assert got is not None and (got == want or near and abs(got - want) <= 1), (q0, q1, q2, got, want)
        values = poly(grid)
        hit = (values[:-1] * values[1:] < 0.0) | ((values[1:] == 0.0) & (values[:-1] != 0.0))
        if hit.any():
            assert got <= int(np.argmax(hit)) + 1 + near
        ahead += 1
    assert ahead >= 1000   # most random cases have a root ahead
    assert _first_root_ahead(3.0, 2.0, 1.0) == 1 and _first_root_ahead(1.0, 1.0, 1.0) is None
    assert _first_root_ahead(4.0, 1.0, 0.0) is None    # q = n²: touches 0 at n = 0 only


def test_the_look_ahead_keeps_the_redone_steps_few():
    """The rollout path ends each chunk with the step an event is predicted in: of the seed
    strap workout's 8000 steps and 24 events, the rollout takes at most 2% more steps than
    the run has (each event's chunk stops at or just past it; without the look-ahead,
    chunks that doubled from 16 to 128 redid 1340 steps, 17%). Only the chunking changes:
    the trajectory is the plain loop's (the test above)."""
    import flywheel_mj.driver as driver
    rolled = []
    original = driver._rollout_chunk

    def counted(model, data, states, sensors, controls, k, c, warm):
        rolled.append(c)
        return original(model, data, states, sensors, controls, k, c, warm)

    try:
        driver._rollout_chunk = counted
        traj = simulate(STRAP, PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0)), Simulation())
    finally:
        driver._rollout_chunk = original
    steps = len(traj.t) - 1
    assert len(traj.meta["located_events"]) >= 20
    assert steps <= sum(rolled) <= 1.02 * steps
    assert len(rolled) <= steps / driver.CHUNK_STEPS[1] + 4 * len(traj.meta["located_events"])


@pytest.mark.parametrize("device,profile,t_end,events", [
    (STRAP, PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0)), 8.0, 20),
    (STICKY, STICK_SLIP, 12.0, 2),
])
def test_a_sample_from_data_is_the_samples_of_its_state(device, profile, t_end, events):
    """The stepper reads each sub-step's event functions from `data` in floats
    (`EventStepper.sample`); the chunk scan reads them from saved states as arrays
    (`samples`). Both must decide alike, so at every state of a run through every kind of
    event (the strap's slack, taut, joins, the housing's stop, a breakaway; the wheel's
    stops) they are equal exactly: the same numbers in the same arithmetic."""
    import mujoco

    from flywheel_mj.driver import (Layout, configure, control_matrix, initial_state, run_fast,
                                    step_inputs)
    from flywheel_mj.events import EventStepper
    from flywheel_mj.model import compile_model
    sim = Simulation(input="held", t_end=t_end)
    model = compile_model(device)
    configure(model, sim)
    lay = Layout.of(model)
    actuator = lay.user_force if device.mode == "strap" else lay.user_torque
    starts, stages = step_inputs(profile, sim)
    controls = control_matrix(model, actuator, starts, stages, sim, layout=lay)
    stepper = EventStepper(model, controls, actuator, dt=sim.dt, friction=device.friction,
                           inertia=device.inertia, strap=device.mode == "strap", layout=lay)
    states, _ = run_fast(model, sim, initial_state(model), controls, stepper)
    assert len(stepper.log) >= events
    data, full = mujoco.MjData(model), mujoco.mjtState.mjSTATE_FULLPHYSICS
    for k in range(0, len(states) - 1, 7):
        mujoco.mj_setState(model, data, states[k], full)
        data.ctrl[:], data.userdata[:] = controls[k, :model.nu], controls[k, model.nu:]
        mujoco.mj_forward(model, data)
        arrays = stepper.samples(states[k], data.sensordata)
        assert stepper.sample(data) == {key: float(v) for key, v in arrays.items()}, k


def test_an_event_is_located_in_few_evaluations():
    """The root of each event function is found from MuJoCo's own sub-steps by a
    superlinear regula falsi (Anderson-Björck) that stops once the value past the root is
    its round-off: on the seed strap workout's 24 events (turnaround joins, slack ↔ taut,
    stops, the housing), at most 5 evaluations per location on average (the two ends of
    the step and about three iterates; Illinois, chasing the tension's ±1e-12 N sign
    noise to 1e-13 of the step, took 6.5)."""
    import flywheel_mj.events as events
    counts = []
    original = events.EventStepper._locate

    def counted(self, kind, *args):
        before = calls[0]
        tau = original(self, kind, *args)
        counts.append(calls[0] - before)
        return tau

    calls = [0]
    value = events.EventStepper._event_value

    def counted_value(self, *args):
        calls[0] += 1
        return value(self, *args)

    try:
        events.EventStepper._locate, events.EventStepper._event_value = counted, counted_value
        traj = simulate(STRAP, PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0)), Simulation(input="held"))
    finally:
        events.EventStepper._locate, events.EventStepper._event_value = original, value
    assert len(traj.meta["located_events"]) >= 20
    assert np.mean(counts) <= 5.0, np.mean(counts)


def test_energy_accounting_closes_across_events():
    """The sub-steps' stage-weighted records, weighted by their lengths, are what the
    integrator applied over the grid step: W = ΔK + ΔU + D still closes (D at the axle law
    by law, within the derived `balance_bound`), and the axle's dissipation,
    b·ω² + τ_c·|ω| ≥ 0, never decreases (to the round-off of a step's energy flow). The
    strap's own dissipation is where RK4's error sits, so it is not checked step by step."""
    traj = simulate(STRAP, PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0)), Simulation())
    scale = max(float(np.sum(np.abs(traj.force_step * traj.v_mid)) * traj.dt), 1.0)
    assert traj.balance_residual() <= traj.balance_bound() and scale > 1.0
    flow = traj.dt * (np.abs(traj.tau_step * traj.omega_mid) + traj.device.friction * np.abs(traj.omega_mid))
    assert np.all(np.diff(traj.dissipated_axle) >= -64 * np.finfo(float).eps * np.maximum(flow, 1e-300))
    assert len(traj.meta["located_events"]) > 10


def test_events_off_is_the_fixed_step():
    """events = off: no event is located, and the run is MuJoCo's fixed step as it is."""
    sim = Simulation(t_end=12.0, events="off")
    traj = simulate(STICKY, STICK_SLIP, sim)
    assert "located_events" not in traj.meta and traj.meta["events"] == "off"
    located = simulate(STICKY, STICK_SLIP, sim.replace(events="locate"))
    first = located.meta["located_events"][0][0]
    before = traj.t <= math.floor(first / sim.dt) * sim.dt
    np.testing.assert_array_equal(traj.omega[before], located.omega[before])  # no event yet
    with pytest.raises(ParameterError, match="events must be one of locate, off"):
        Simulation(events="sometimes")


def test_the_switch_is_a_set_key_and_recorded_in_the_summary(tmp_path, capsys):
    assert main(["simulate", "--set", "events=off", "--set", "t_end=1", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["parameters"]["simulation"]["events"] == "off"
    assert main(["simulate", "--set", "events=maybe", "--out", str(tmp_path / "x")]) == 2
    assert "events must be one of locate, off" in capsys.readouterr().err


def test_one_stage_integrators_stay_first_order_across_located_events():
    """Euler on the stick-slip workout with its stops and breakaways located: first order
    (1 ± 0.1) as dt halves, like the smooth rows."""
    errors = []
    for dt in (2e-3, 1e-3):
        sim = Simulation(dt=dt, t_end=12.0, integrator="euler")
        traj = simulate(STICKY, STICK_SLIP, sim)
        errors.append(np.max(np.abs(traj.omega - solve(STICKY, STICK_SLIP, traj.t).omega)))
    assert math.log2(errors[0] / errors[1]) == pytest.approx(1.0, abs=0.1)


def test_the_strap_ringing_is_what_limits_rk4_after_a_kink():
    """The strap's natural frequency sets RK4's error after the kinks: at 1 ms ω_n·h ≈ 0.32
    for the default strap (the estimate `ringing_bound` uses)."""
    assert strap.natural_frequency(STRAP) * 1e-3 == pytest.approx(0.319, abs=1e-3)


def test_only_the_remaining_kinks_are_located():
    """The anchor's half turn has no kink: on a plain drum with an undamped strap nothing
    is located at the joins (p is C2 there, and so is the tension k·s); with the strap's
    damper (c·ṡ holds p′, whose slope jumps there: the damper's tension is C1) or a strap
    that builds up (κ ≠ 0, p″ jumps by κ) both joins of each half turn are; the kink's
    turnaround is; the end stop's entry and release are, as are the strap's slack ↔ taut
    switches."""
    pulls = PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0))

    def kinds(device):
        out: dict[str, int] = {}
        for _, kind in simulate(device, pulls, Simulation()).meta["located_events"]:
            out[kind] = out.get(kind, 0) + 1
        return out

    plain, built, kink = kinds(STRAP), kinds(STRAP.replace(strap_thickness=0.004)), kinds(
        STRAP.replace(turnaround="kink"))
    undamped = kinds(STRAP.replace(strap_damping=0.0))
    assert "join" not in undamped and "turnaround" not in undamped
    for found in (plain, built):
        assert found["join"] >= 4 and found["join"] % 2 == 0 and "turnaround" not in found
    assert kink["turnaround"] >= 3 and "join" not in kink
    for found in (plain, built, kink, undamped):
        assert found["end_stop"] >= 1 and found["end_release"] >= 1
        assert found["slack"] >= 1 and found["taut"] >= 1


def test_through_the_end_stop_rk4_keeps_its_order_with_events_located():
    """The strap workout: the rewound strap pulls the handle into the end stop (the limit's
    force jumps by its damping term as x crosses 0, located) and lets it out. MuJoCo's runs
    at 1, 0.5 and 0.25 ms converge at order 4 ± 0.3 (measured 3.97): the entry is on the
    limit's branch from its first stage; the limit's push easing to 0 inside the housing
    (a kink of its force, MuJoCo clamping it there) is located too (stop_eased)."""
    pulls = PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0))
    runs = [simulate(STRAP, pulls, Simulation(dt=dt)) for dt in (1e-3, 5e-4, 2.5e-4)]
    e1 = np.max(np.abs(runs[0].omega - runs[1].omega[::2]))
    e2 = np.max(np.abs(runs[1].omega[::2] - runs[2].omega[::4]))
    assert math.log2(e1 / e2) == pytest.approx(4.0, abs=0.3)
    assert any(kind == "end_stop" for _, kind in runs[0].meta["located_events"])


def test_a_heavy_handle_leaves_the_housing_at_rk4s_order():
    """A 50 kg handle (a person's body) slams 5 mm into the housing's soft stop and is
    pushed out: the limit's push eases to 0 while x < 0, a kink of its force that MuJoCo
    clamps there. Located (stop_eased), MuJoCo against the strap reference converges at
    order 4 ± 0.3 as dt halves twice (measured 3.91 and 4.09: 3.5e-4, 2.3e-5, 1.4e-6
    relative); not located, the error did not converge (orders 1.63 and 0.18, a floor of
    1.3e-3 relative: the kink's step error depends on where it falls in the step)."""
    from flywheel_mj.reference import solve_strap
    dev = STRAP.replace(handle_mass=50.0, friction=0.0, damping=0.0)
    pulls = PulseTrain(SinePulse(300.0, 2.0), (0.0, 2.5, 5.0))
    errs = []
    for dt in (1e-3, 5e-4, 2.5e-4):
        run = simulate(dev, pulls, Simulation(dt=dt, t_end=4.0))
        ref = solve_strap(dev, pulls, run.t)
        errs.append(np.max(np.abs(run.omega - ref.omega)) / np.max(np.abs(ref.omega)))
        assert "stop_eased" in {kind for _, kind in run.meta["located_events"]}
    for coarse, fine in zip(errs, errs[1:]):
        assert math.log2(coarse / fine) == pytest.approx(4.0, abs=0.3), errs
