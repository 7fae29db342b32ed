"""The person in the ODE reference (`flywheel_mj.reference.person`), written on its own,
against MuJoCo's plugin: the same law and phase machine, and the same run."""

import mujoco
import numpy as np
import pytest

from flywheel_mj.driver import simulate
from flywheel_mj.model import USER_FORCE, compile_model, person_lock_slot
from flywheel_mj.params import Device, Simulation
from flywheel_mj.person import CONCENTRIC, PERSON_USERDATA, REST, SLOTS, Person
from flywheel_mj.plugin import INPUT_PLUGIN, state_index
from flywheel_mj.reference.person import PersonLaw, solve_person

#: the squat-like device with axle losses, the default squatter (body, weight, rise and fall
#: times, the late brake with its floor)
DEVICE = Device(mode="strap", pulley_radius=0.015, strap_length=0.5, handle_mass=0.2, damping=0.01,
                friction=0.05, strap_stiffness=2e5, strap_damping=8000.0, inertia=0.05)


@pytest.mark.parametrize("person", [
    Person(reps=2),
    Person(reps=2, exercise="row", hill_curvature=0.3, fatigue_per_rep=0.1, brake_firmness=1.0,
           brake_onset=1.0, force_rise_time=0.0),
    Person(reps=2, exercise="knee_extension", strength_curve=0.4, rest=0.2005, eccentric_speed=1.0),
], ids=["squat", "row", "knee_extension"])
def test_the_reference_law_is_the_plugins_at_every_sample(person):
    """Replaying MuJoCo's own states: at each sample t_k the Python law decides its phase from
    (x_k, v_k) and gives the force that the plugin's sensor read there (the sensor pass is
    the step's first evaluation at t_k, which decides the phase): the same phase at every
    step, the same force to a few ulp of the largest force (the two evaluate one formula in
    a different order of operations: 1e-12 relative). The rest, 0.2005 s, ends between step
    starts: one ending on a step start is a tie of t ≥ t_end + rest that the samples' k·dt
    and MuJoCo's accumulated time break either way. The bare-force exercises ride a 40 kg
    handle (a light one rings beyond RK4's reach on this strap)."""
    dev = DEVICE.replace(handle_mass=40.0) if person.exercise != "squat" else DEVICE
    traj = simulate(dev, person, Simulation(t_end=3.0, events="off"))
    law = PersonLaw(person, person.loaded(dev))
    phases, forces = [], []
    for k in range(len(traj.t) - 1):
        law.decide(float(traj.t[k]), float(traj.x[k]), float(traj.v[k]))
        phases.append(law.phase)
        forces.append(law.force(float(traj.t[k]), float(traj.x[k]), float(traj.v[k])))
    assert np.array_equal(np.array(phases), traj.meta["phase"])
    assert traj.meta["reps_completed"] == 2
    scale = np.max(np.abs(traj.force_user))
    np.testing.assert_allclose(forces, traj.force_user[:-1], rtol=0, atol=1e-12 * scale)


@pytest.fixture(scope="module")
def runs():
    person, T, dt = Person(reps=2), 3.0, 1e-3
    sol, phase, reps = solve_person(DEVICE, person, dt, int(round(T / dt)))
    return sol, phase, reps, simulate(DEVICE, person, Simulation(dt=dt, t_end=T))


def test_the_reference_runs_the_same_reps_as_mujoco(runs):
    """The same phase in every step (the person decides at the step starts, from states
    that differ by the integrators' errors only), and the reference's own energy account
    closes: its energies are integrated with the state, so it closes to round-off (measured
    3.4e-15 of the work; held to 1e-9, as the strap reference's own energy checks). How
    closely the runs agree, and at which order as dt halves, is `validate`'s row "person,
    squat"."""
    sol, phase, reps, traj = runs
    assert np.array_equal(phase, traj.meta["phase"]) and reps[-1] == 2
    assert abs(sol.energy_residual[-1]) <= 1e-9 * sol.work[-1]


def test_the_lock_keeps_the_grid_steps_decision():
    """The person's decision lock (userdata slot `person_lock_slot`): with it at 1 a step's
    start decides nothing, so the person, resting at t = 0, never starts the rep due at
    5 ms; with it at 0 the step that starts at 5 ms starts it."""
    person = Person(reps=1, start=0.005)
    model = compile_model(person.loaded(DEVICE))
    lock = person_lock_slot(model, USER_FORCE)
    instance = int(model.actuator_plugin[model.actuator(USER_FORCE).id])
    phase_at = int(model.plugin_stateadr[instance]) + state_index(INPUT_PLUGIN, "phase")
    seen = {}
    for value in (0.0, 1.0):
        data = mujoco.MjData(model)
        data.userdata[PERSON_USERDATA:PERSON_USERDATA + len(SLOTS)] = person.userdata(DEVICE)
        mujoco.mj_step(model, data)  # the first use decides (rest), whatever the lock
        data.userdata[lock] = value
        for _ in range(20):
            mujoco.mj_step(model, data)
        seen[value] = int(data.plugin_state[phase_at])
    assert lock == 32 and seen == {0.0: CONCENTRIC, 1.0: REST}
