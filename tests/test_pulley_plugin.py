"""The strap plugin's winding law (anchor half turn, build-up, cone, kink), its branch
locks, the handle's end stop, and the plugins' config kept outside the physics state
(pickle, copy, foreign states, NaN in userdata, the person's phase per RK4 stage)."""

import math
import subprocess
import sys
import textwrap

import mujoco
import numpy as np
import pytest

from flywheel_mj import plugin
from flywheel_mj.driver import (CONTROL_SPEC, STATE_SPEC, Layout, configure, initial_state,
                                run_plain, simulate)
from flywheel_mj.model import STRAP_LOCK_SLOT, compile_model
from flywheel_mj.params import Device, Simulation
from flywheel_mj.person import PERSON_USERDATA, SLOTS, Person
from flywheel_mj.profiles import ConstantPulse, PulseTrain, SinePulse
from flywheel_mj.reference.pulley import ARC, FIRST, SECOND

EPS = np.finfo(float).eps
#: the piece lock's value of each piece (models/README.md)
LOCK = {FIRST: -1.0, SECOND: 1.0, ARC: 2.0}
#: a 20 mm shaft, 1.5 mm strap: the build-up of issue 21's example; a cone from 20 to 35 mm
GEOMETRIES = {
    "plain": dict(pulley_radius=0.02, strap_length=0.6),
    "build-up": dict(pulley_radius=0.01, strap_length=0.6, strap_thickness=0.0015),
    "cone": dict(pulley_radius=0.02, strap_length=0.6, wound_radius=0.035),
    "narrow cone": dict(pulley_radius=0.035, strap_length=0.6, wound_radius=0.02),
    "kink": dict(pulley_radius=0.02, strap_length=0.6, turnaround="kink"),
}


def device_of(name, **more):
    return Device(mode="strap", **GEOMETRIES[name], **more)


class Probe:
    """The plugin's sensors (p, p′) at a wheel angle, with an optional piece lock."""

    def __init__(self, device):
        self.device = device
        self.model = compile_model(device)
        self.data = mujoco.MjData(self.model)
        self.lay = Layout.of(self.model)

    def __call__(self, theta, piece=None):
        d = self.data
        d.userdata[:] = 0.0
        if piece is not None:
            d.userdata[STRAP_LOCK_SLOT + 1] = LOCK[piece]
        d.qpos[self.lay.hinge_qpos] = theta
        mujoco.mj_forward(self.model, d)
        return d.sensor("strap_paid_out").data[0], d.sensor("strap_lever_arm").data[0]


@pytest.mark.parametrize("name", list(GEOMETRIES))
def test_plugin_law_is_the_python_reference_at_random_states(name):
    """PulleyGeometry.payout (reference/pulley.py, written on its own) against the plugin's
    paid_out and lever_arm sensors, at random angles over two spans and past both full
    winds, with and without each piece lock. Both evaluate the same closed forms in double
    precision, the trigonometry through different libraries (numpy, libm): a few ulps of
    the largest term, L for p and R_w for p′."""
    device = device_of(name)
    g, probe = device.geometry, Probe(device)
    rng = np.random.default_rng(7)
    scale_p, scale_s = g.length + g.r0, max(g.r0, g.wound_radius)
    pieces = [None, FIRST, SECOND] + ([ARC] if g.turnaround == "anchor" else [])
    seen = set()
    for theta in rng.uniform(-0.5 * g.span, 1.5 * g.span, 300):
        for piece in pieces:
            p, slope = probe(theta, piece)
            want_p, want_s, _ = g.payout(theta, piece)
            assert p == pytest.approx(float(want_p), abs=8 * EPS * scale_p * (1 + abs(theta)))
            assert slope == pytest.approx(float(want_s), abs=8 * EPS * scale_s)
        seen.add(int(g.piece(theta)))
    assert seen == ({FIRST, ARC, SECOND} if g.turnaround == "anchor" else {FIRST, SECOND})


@pytest.mark.parametrize("name", ["plain", "build-up", "cone", "narrow cone"])
def test_p_and_lever_arm_continuous_at_the_joins(name):
    """At each join (θ_end, θ_end + π) the two pieces that meet there, evaluated at the join
    itself through the piece lock, give the same p and p′ (to round-off of L and R); p″,
    their central difference of p′ over ±δ, is continuous on a plain drum and jumps by κ
    otherwise (the difference's error is O(δ²·p‴) + ε·r0/δ: δ = 1e-4 rad keeps both below
    1e-7·r0)."""
    device = device_of(name)
    g, probe = device.geometry, Probe(device)
    delta = 1e-4
    for join, (before, after) in zip(g.joins(), [(FIRST, ARC), (ARC, SECOND)]):
        p0, s0 = probe(join, before)
        p1, s1 = probe(join, after)
        assert p1 == pytest.approx(p0, abs=16 * EPS * (g.length + g.r0))
        assert s1 == pytest.approx(s0, abs=16 * EPS * g.r0)
        assert s0 == pytest.approx(g.r0 if before == FIRST else -g.r0, abs=16 * EPS * g.r0)

        def curvature(piece, at=join):
            return (probe(at + delta, piece)[1] - probe(at - delta, piece)[1]) / (2 * delta)

        jump = curvature(after) - curvature(before)
        # FIRST → ARC: p″ goes from −κ to 0 (+κ); ARC → SECOND: from 0 to −κ (−κ)
        expected = g.kappa if before == FIRST else -g.kappa
        assert jump == pytest.approx(expected, abs=1e-7 * g.r0)
        if name == "plain":
            assert abs(jump) <= 1e-7 * g.r0


@pytest.mark.parametrize("name", ["plain", "build-up", "cone", "narrow cone"])
def test_lever_arm_zero_at_the_farthest_handle_and_minus_r0_at_the_half_turns_end(name):
    """p′ = r0·cos u: 0 at u = π/2 (to r0·|cos(fl(π/2))| ≈ 6e-17·r0 and the ulp of u), where
    p = L + r0 is the farthest; −r0 at u = π."""
    device = device_of(name)
    g, probe = device.geometry, Probe(device)
    p, slope = probe(g.theta_end + 0.5 * math.pi)
    assert abs(slope) <= 4 * EPS * g.r0 * (1 + g.theta_end)
    assert p == pytest.approx(g.length + g.r0, abs=8 * EPS * (g.length + g.r0))
    assert probe(g.theta_end + math.pi)[1] == pytest.approx(-g.r0, abs=8 * EPS * g.r0 * (1 + g.theta_end))


@pytest.mark.parametrize("name", ["build-up", "cone", "narrow cone"])
def test_full_wind_and_theta_end_exact(name):
    """p(0) = 0 (to the round-off of L) and the lever arm at θ = 0 is R_w: √(r0² + t·L/π)
    for the build-up, the given wound radius for a cone; at θ_end the strap is all out
    (p = L) and leaves at r0. θ_end: 2π(R_w − r0)/t for the build-up, 2L/(r0 + R_w) for the
    cone (each to a few ulps)."""
    device = device_of(name)
    g, probe = device.geometry, Probe(device)
    r0, length = device.pulley_radius, device.strap_length
    if device.strap_thickness > 0:
        t = device.strap_thickness
        wound = math.sqrt(r0 * r0 + t * length / math.pi)
        theta_end = 2 * math.pi * (wound - r0) / t
    else:
        wound = device.wound_radius
        theta_end = 2 * length / (r0 + wound)
    assert g.theta_end == pytest.approx(theta_end, rel=16 * EPS)
    p, slope = probe(0.0)
    assert abs(p) <= 8 * EPS * length
    assert slope == pytest.approx(wound, rel=16 * EPS)
    p, slope = probe(g.theta_end, FIRST)
    assert p == pytest.approx(length, abs=8 * EPS * length) and slope == pytest.approx(r0, rel=16 * EPS)
    # past the full wind: the constant radius R_w, p = R_w·θ < 0 (the strap stretched)
    p, slope = probe(-0.5)
    assert slope == pytest.approx(wound, rel=16 * EPS) and p == pytest.approx(-0.5 * wound, rel=1e-12)


BAD = [
    (dict(), 'key="thickness" value="-0.001"', "'thickness' must be a finite number in [0"),
    (dict(), 'key="wound_radius" value="0"', "'wound_radius' must be a finite number in (0"),
    (dict(), 'key="wound_radius" value="-0.02"', "'wound_radius' must be a finite number in (0"),
    (dict(), 'key="wound_radius" value="1e-10"', "'wound_radius' must be at least 0.0001 of 'radius'"),
    (dict(thickness="0.001"), 'key="wound_radius" value="0.05"',
     "attribute 'wound_radius' cannot be given with a thickness > 0"),
    (dict(), 'key="turnaround" value="loop"', "'turnaround' must be 'anchor' or 'kink'"),
]


@pytest.mark.parametrize("extra,config,message", BAD)
def test_bad_winding_config_is_refused_in_one_line(extra, config, message):
    """The model refuses to compile, MuJoCo's error naming the attribute and the range."""
    from flywheel_mj.model import device_path
    xml = device_path().read_text()
    anchor = '<config key="userdata" value="8"/>'
    lines = [f'<config {config}/>'] + [f'<config key="{k}" value="{v}"/>' for k, v in extra.items()]
    if "thickness" in config or "thickness" in extra:
        xml = xml.replace('<config key="thickness" value="0"/>', "")
    if "turnaround" in config:
        xml = xml.replace('<config key="turnaround" value="anchor"/>', "")
    xml = xml.replace(anchor, anchor + "".join(lines))
    with pytest.raises(ValueError) as err:
        mujoco.MjModel.from_xml_string(xml)
    text = str(err.value)
    assert message in text
    # one message (MuJoCo prints it once for each init it tried), one line
    assert len({line for line in text.splitlines() if "flywheel.strap" in line}) == 1


# -- the end stop --------------------------------------------------------------------------

#: The limit's constants (models/flywheel.xml): time constant τ (s), impedance d.
STOP_TAU, STOP_D = 0.01, 0.99


def penetration_bound(traj):
    """The deepest the handle can go into the stop, m. While the limit is active MuJoCo's
    soft constraint gives a = d·a_ref + (1 − d)·a_unc with a_ref = −(2/(dτ))·v − r/(dτ²)
    (constant impedance d), i.e. r″ + (2/τ)·r′ + r/τ² = (1 − d)·a_unc: critically damped
    with rate 1/τ. Entering at speed v0 the free response reaches v0·τ/e; the forced one,
    a convolution with the non-negative kernel t·e^(−t/τ) (integral τ²), stays within
    (1 − d)·τ²·max|a_unc|, a_unc = (F − T)/m; clipping the force at 0 only lets the handle
    out sooner. RK4 at h = τ/10 adds O((h/τ)⁴) relative: 1% covers it."""
    entering = (traj.x[:-1] >= 0.0) & (traj.x[1:] < 0.0)
    v0 = float(np.max(np.abs(np.concatenate([traj.v[:-1][entering], traj.v[1:][entering], [0.0]]))))
    a_unc = np.max(np.abs(traj.force_step - traj.tension_step)) / traj.device.handle_mass
    return 1.01 * (v0 * STOP_TAU / math.e + (1 - STOP_D) * STOP_TAU**2 * a_unc)


@pytest.mark.parametrize("case", ["strap workout", "person", "kink"])
def test_handle_stays_out_of_the_housing_but_for_the_limits_softness(case):
    """The default strap workout, a person's reps and the kink: the rewound strap pulls the
    handle into the stop, which holds it at x ≥ −penetration_bound (a few mm); without the
    stop the same runs went to x < −0.1 m (issue 21: −0.68 m of strap, −21 m after a
    person's last rep)."""
    device = Device(mode="strap", turnaround="kink" if case == "kink" else "anchor")
    if case == "person":
        profile = Person(reps=3, f_max=300.0, exercise="none")
    else:
        profile = PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0))
    traj = simulate(device, profile, Simulation(t_end=8.0))
    bound = penetration_bound(traj)
    assert traj.x.min() < 0.0  # the stop acted
    assert traj.x.min() >= -bound, (traj.x.min(), bound)
    assert bound < 0.02


def test_the_strap_wound_full_stops_the_wheel_through_the_stop():
    """A wheel still turning as the strap rewinds fully on the other side of the drum (θ
    rises through the span 2θ_end + π, where p = 0 again): the handle is in the stop, the
    strap stretches past p = 0 (p < 0 with slope R_w) and its tension stops the wheel and
    turns it back, and the stop's recorded force is what holds the handle (m·Δv/h = F̄ − T̄
    + S̄ to round-off: tests/test_plugin.py). How far the wheel overshoots: the kinetic
    energy at the full wind, ½·I·ω² + ½·m·v², at most all stored in the strap, ½·k·s², and
    the handle's give in the stop on top: R_w·(θ − span) = s − x ≤ √((I·ω² + m·v²)/k) + |x|
    (the damper and the axle's losses only take from it; measured 16.3 mm against 18.0)."""
    from flywheel_mj.reference.pulley import PulleyGeometry
    device = Device(mode="strap", friction=0.0)
    g = PulleyGeometry.from_device(device)
    traj = simulate(device, PulseTrain(SinePulse(15.0, 2.0), (0.0,)), Simulation(t_end=4.0))
    assert traj.paid_out.min() < 0.0 and traj.stop_step.max() > 0.0
    full = int(np.argmax(traj.theta >= g.span))          # the first sample past the full wind
    assert full > 0 and traj.omega[full] > 0.0
    near = slice(full - 1, full + 1)                     # the samples either side of it
    energy = np.max(device.inertia * traj.omega[near] ** 2 + device.handle_mass * traj.v[near] ** 2)
    k = int(np.argmax(traj.theta))                        # where the wheel turns back
    overshoot = (traj.theta[k] - g.span) * g.wound_radius
    bound = np.sqrt(energy / device.strap_stiffness) + abs(traj.x.min())
    assert 0.0 < overshoot <= bound, (overshoot, bound)
    assert traj.omega[k - 1] > 0.0 >= traj.omega[k + 1]   # the stretched strap springs it back


# -- the config outside the physics state ----------------------------------------------------

PICKLE_SCRIPT = textwrap.dedent("""
    import copy, gc, pickle
    import mujoco, numpy as np
    from flywheel_mj.model import compile_model
    from flywheel_mj.params import Device
    m = compile_model(Device(mode="strap"))
    d = mujoco.MjData(m)
    d.ctrl[m.actuator("user_force").id] = 30.0
    for _ in range(100):
        mujoco.mj_step(m, d)
    u = pickle.loads(pickle.dumps(d))
    c = copy.copy(d)
    # the bindings' unpickling copies the plugin_data pointers verbatim
    print("same_pointer", bool(np.all(np.asarray(u.plugin_data) == np.asarray(d.plugin_data))))
    um = u.model
    for data in (d, u, c):
        model = m if data is not u else um
        for _ in range(300):
            mujoco.mj_step(model, data)
    print("pointer_own", bool(np.all(np.asarray(u.plugin_data) != np.asarray(d.plugin_data))))
    print("equal", bool(np.array_equal(d.qpos, u.qpos) and np.array_equal(d.qpos, c.qpos)
                        and np.array_equal(d.sensordata, u.sensordata)))
    del u, c
    gc.collect()
    for _ in range(10):
        mujoco.mj_step(m, d)
    del d
    gc.collect()
    print("done")
""")


def test_pickle_and_copy_of_an_mjdata_with_the_plugins(tmp_path):
    """In a fresh process (a double free would abort it): an unpickled MjData holds the
    original's plugin_data pointers (checked: the claim of the old comment holds), yet
    runs on its own config, equal bit for bit to the original and to a copy.copy, and all
    three are freed without a crash."""
    out = subprocess.run([sys.executable, "-c", PICKLE_SCRIPT], capture_output=True, text=True,
                         cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = dict(line.split(" ", 1) for line in out.stdout.strip().splitlines() if " " in line)
    assert lines == {"same_pointer": "True", "pointer_own": "True", "equal": "True"}, out.stdout
    assert out.stdout.strip().endswith("done")


def test_a_state_from_another_strap_does_not_change_this_models_law():
    """mj_setState with a full physics state (plugin state included) from a model with
    another strap (k, c, r, L, turnaround): this model's tension is still its own law,
    bit for bit what a data that never saw the foreign state gives."""
    mine = compile_model(Device(mode="strap"))
    other = compile_model(Device(mode="strap", strap_stiffness=9e4, strap_damping=5.0,
                                 pulley_radius=0.05, strap_length=0.9, turnaround="kink"))
    lay = Layout.of(mine)
    donor = mujoco.MjData(other)
    donor.qpos[:] = [2.0, 0.3]
    donor.qvel[:] = [3.0, 0.1]
    mujoco.mj_step(other, donor)
    state = np.empty(mujoco.mj_stateSize(other, STATE_SPEC))
    mujoco.mj_getState(other, donor, state, STATE_SPEC)
    assert len(state) == lay.nstate
    foreign, fresh = mujoco.MjData(mine), mujoco.MjData(mine)
    mujoco.mj_setState(mine, foreign, state, STATE_SPEC)
    fresh.qpos[:], fresh.qvel[:], fresh.time = foreign.qpos, foreign.qvel, foreign.time
    for d in (foreign, fresh):
        mujoco.mj_forward(mine, d)
    assert foreign.sensor("strap_tension").data[0] == fresh.sensor("strap_tension").data[0]
    assert foreign.sensor("strap_tension").data[0] != donor.sensor("strap_tension").data[0]


@pytest.mark.parametrize("slot,value,message", [
    (STRAP_LOCK_SLOT, math.nan, "userdata[8] (the tension-law lock) must be -1, 0 or 1 (got nan)"),
    (STRAP_LOCK_SLOT + 1, math.nan, "userdata[9] (the piece lock) must be -1, 0, 1 or 2 (got nan)"),
    (STRAP_LOCK_SLOT + 1, 0.5, "userdata[9] (the piece lock) must be -1, 0, 1 or 2 (got 0.5)"),
    (STRAP_LOCK_SLOT, 1e300, "userdata[8] (the tension-law lock) must be -1, 0 or 1 (got 1e+300)"),
    (4, math.nan, "userdata[4] (input, slot 0) is not finite"),
    (6, math.inf, "userdata[6] (input, slot 2) is not finite"),
    (PERSON_USERDATA + 3, math.nan, "userdata[13] (person, slot 3) is not finite"),
])
def test_a_nan_in_userdata_is_a_mujoco_warning(slot, value, message):
    """A value that is no lock, or a non-finite input or person slot: mju_warning with the
    slot and what it holds; the law as stated (or a plain ctrl, or no person's force) is
    used, so the state stays finite."""
    device = Device(mode="strap")
    model = compile_model(device)
    d = mujoco.MjData(model)
    if slot >= PERSON_USERDATA:
        d.userdata[PERSON_USERDATA:PERSON_USERDATA + len(SLOTS)] = Person().userdata(device)
    d.userdata[slot] = value
    d.ctrl[model.actuator("user_force").id] = 10.0
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        for _ in range(3):
            mujoco.mj_step(model, d)
    finally:
        mujoco.set_mju_user_warning(previous)
    assert messages and all(message in m for m in messages), messages
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


def test_a_bad_phase_in_the_plugin_state_is_a_warning():
    """The person's phase is read from the plugin state, which mj_setState writes: a NaN
    there is reported (and the person is done), never cast to int."""
    device = Device(mode="strap")
    model = compile_model(device)
    lay = Layout.of(model)
    d = mujoco.MjData(model)
    d.userdata[PERSON_USERDATA:PERSON_USERDATA + len(SLOTS)] = Person().userdata(device)
    state = np.empty(lay.nstate)
    mujoco.mj_getState(model, d, state, STATE_SPEC)
    phase = lay.state_plugin + lay.input_state[lay.user_force] + plugin.state_index(
        plugin.INPUT_PLUGIN, "phase")
    state[phase] = math.nan
    mujoco.mj_setState(model, d, state, STATE_SPEC)
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        mujoco.mj_step(model, d)
    finally:
        mujoco.set_mju_user_warning(previous)
    assert messages and "the person's phase in the plugin state is not a phase (nan)" in messages[0]


def test_the_persons_phase_is_the_same_at_all_four_rk4_stages():
    """The phase as each RK4 evaluation leaves it, logged by a control callback at the next
    evaluation (MuJoCo calls mjcb_control before the actuators, so the callback at stage
    j sees the phase after stage j − 1, and the next step's first sees stage 4's): within
    each step the four values are equal, and the phase changes between steps (≥ 4 times
    over 3 reps). With the phase updated whenever d->time changed it changed at stages 2
    and 4."""
    device = Device(mode="strap")
    sim = Simulation(t_end=6.0)
    model = compile_model(device)
    configure(model, sim)
    lay = Layout.of(model)
    d = mujoco.MjData(model)
    mujoco.mj_setState(model, d, initial_state(model), STATE_SPEC)
    d.userdata[PERSON_USERDATA:PERSON_USERDATA + len(SLOTS)] = Person(reps=3, f_max=300.0, exercise="none").userdata(device)
    phase = model.plugin_stateadr[model.actuator_plugin[lay.user_force]] + plugin.state_index(
        plugin.INPUT_PLUGIN, "phase")
    seen: list[float] = []
    mujoco.set_mjcb_control(lambda m, data: seen.append(float(data.plugin_state[phase])))
    try:
        for _ in range(sim.n_steps):
            mujoco.mj_step(model, d)
    finally:
        mujoco.set_mjcb_control(None)
    seen.append(float(d.plugin_state[phase]))
    # evaluations 4k .. 4k + 3 belong to step k; the phase after its stages: seen[4k + 1 .. 4k + 4]
    after = np.array(seen[1:1 + 4 * sim.n_steps]).reshape(sim.n_steps, 4)
    assert np.all(after == after[:, :1])
    assert np.count_nonzero(np.diff(after[:, 0])) >= 4


def test_rollout_of_a_person_on_two_threads_equals_the_plain_loop():
    """The person's phase machine and the strap under `mujoco.rollout` with 2 threads on one
    model (each thread its own MjData, each with its own config): bit for bit the plain
    `mj_step` loop, for users of different strength."""
    device = Device(mode="strap")
    sim = Simulation(t_end=4.0)
    model = compile_model(device)
    configure(model, sim)
    lay = Layout.of(model)
    users = [Person(reps=2, f_max=f, exercise="none") for f in (150.0, 300.0, 600.0, 900.0)]
    controls = np.zeros((len(users), sim.n_steps, model.nu + model.nuserdata))
    for i, user in enumerate(users):
        controls[i, :, model.nu + PERSON_USERDATA:model.nu + PERSON_USERDATA + len(SLOTS)] = user.userdata(device)
    inits = np.array([initial_state(model)] * len(users))
    state = np.empty((len(users), sim.n_steps, lay.nstate))
    datas = [mujoco.MjData(model) for _ in range(2)]
    mujoco.rollout.rollout(model, datas, inits, controls, control_spec=CONTROL_SPEC,
                           nstep=sim.n_steps, state=state)
    for i in range(len(users)):
        plain, _ = run_plain(model, sim, inits[i], controls[i])
        np.testing.assert_array_equal(plain[1:], state[i])
    assert np.ptp(state[:, -1, lay.state_qpos + lay.hinge_qpos]) > 1.0  # users differ


def test_input_actuator_needs_a_nonzero_gear():
    """gear is (nout × 6), read at the actuator's output address: a zero gear is refused."""
    from flywheel_mj.model import device_path
    xml = device_path().read_text()
    old = 'joint="handle_slide" gear="1"'
    assert old in xml
    with pytest.raises(ValueError, match="actuator 'user_force' must have a finite non-zero gear"):
        mujoco.MjModel.from_xml_string(xml.replace(old, 'joint="handle_slide" gear="0"'))


def test_plugin_state_layout_comes_from_the_library():
    """The driver reads the records where the compiled library says they are."""
    from flywheel_mj import driver
    assert driver.LAST_STRAP == plugin.state_index(plugin.STRAP_PLUGIN, "last")
    assert driver.LAST_INPUT == plugin.state_index(plugin.INPUT_PLUGIN, "last")
    model = compile_model(Device(mode="strap"))
    strap = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_PLUGIN, "strap"))
    nstate = model.plugin_stateadr[strap + 1] - model.plugin_stateadr[strap] if strap + 1 < model.nplugin \
        else model.npluginstate - model.plugin_stateadr[strap]
    assert nstate == plugin.state_index(plugin.STRAP_PLUGIN, "nstate")
    with pytest.raises(KeyError):
        plugin.state_index(plugin.STRAP_PLUGIN, "nothing")


def test_constant_pull_anchor_plain_drum_is_fourth_order_without_events():
    """Fixed-step RK4 (events = off) on the anchor geometry of a plain drum: p is C2 at both
    joins, so nothing needs locating (issue 21: 6.2e-8 at 1 ms, order 4.0 against the ODE).
    Among MuJoCo runs at dt, dt/2, dt/4 the differences fall by 2⁴ (order 4 ± 0.3); the
    kink's fixed step at the same settings does not converge at order 4."""
    device = Device(mode="strap", friction=0.0, damping=0.0, inertia=0.1, pulley_radius=0.05,
                    strap_length=0.6, handle_mass=0.3, strap_stiffness=8000.0, strap_damping=20.0)
    pull = PulseTrain(ConstantPulse(20.0, 8.0), (0.0,))

    def order(dev):
        runs = [simulate(dev, pull, Simulation(dt=dt, input="held", events="off"))
                for dt in (1e-3, 5e-4, 2.5e-4)]
        e1 = np.max(np.abs(runs[0].omega - runs[1].omega[::2]))
        e2 = np.max(np.abs(runs[1].omega[::2] - runs[2].omega[::4]))
        return math.log2(e1 / e2), e1 / np.max(np.abs(runs[0].omega)), runs[0]

    p, rel, run = order(device)
    assert p == pytest.approx(4.0, abs=0.3)
    assert rel < 1e-7
    assert run.theta.max() > device.geometry.theta_end + math.pi  # through the half turn
    p_kink, _, _ = order(device.replace(turnaround="kink"))
    assert p_kink < 3.0


def test_the_end_stop_is_the_stated_soft_limit_law():
    """MuJoCo's limit on handle_slide at random states, against the law the reference
    restates (models/README.md): for x < 0, a_ref = −b·v − k·x with b = 2/(d·τ),
    k = 1/(d·τ²); f = max(0, (a_ref − a_unc)/(A + R)), R = A·(1 − d)/d, A = 1/m;
    a = a_unc + A·f; nothing for x ≥ 0. The rigid mode leaves only the user force on the
    handle (a_unc = F/m). MuJoCo's solver reaches the same numbers to its round-off: the
    terms are up to b·|v| and k·|x| (≈ 1e3·a), so 1e-12 of the largest term."""
    device = Device(handle_mass=0.2)
    model = compile_model(device)
    d = mujoco.MjData(model)
    dof = model.joint("handle_slide").dofadr[0]
    force = model.actuator("user_force").id
    mass, A = device.handle_mass, 1.0 / device.handle_mass
    b, k, R = 2.0 / (STOP_D * STOP_TAU), 1.0 / (STOP_D * STOP_TAU**2), A * (1 - STOP_D) / STOP_D
    rng = np.random.default_rng(11)
    clipped = pushed = 0
    for _ in range(300):
        x, v, f_user = rng.uniform(-5e-3, 2e-3), rng.uniform(-2.0, 2.0), rng.uniform(-80.0, 40.0)
        d.qpos[:] = [0.0, x]
        d.qvel[:] = [0.0, v]
        d.ctrl[force] = f_user
        mujoco.mj_forward(model, d)
        a_unc = f_user / mass
        f = max(0.0, (-b * v - k * x - a_unc) / (A + R)) if x < 0 else 0.0
        scale = b * abs(v) + k * abs(x) + abs(a_unc)
        assert d.qacc[dof] == pytest.approx(a_unc + A * f, abs=1e-12 * scale)
        assert d.qfrc_constraint[dof] == pytest.approx(f, abs=1e-12 * scale * mass)
        clipped += x < 0 and f == 0.0
        pushed += f > 0.0
    assert clipped > 10 and pushed > 100


def test_the_farthest_handle_is_l_plus_r0_in_a_slow_run():
    """A light constant pull (5 N) through the anchor's half turn: the paid-out length peaks at
    L + r0 (sampled at the grid, within r0·(ω·h)²/2 of the peak of r0·cos), where the lever
    arm passes 0; the handle goes past L (the kink's farthest) by about r0 (its farthest is
    within the strap's largest stretch of L + r0)."""
    device = Device(mode="strap", friction=0.0)
    sim = Simulation(t_end=3.0)
    traj = simulate(device, PulseTrain(ConstantPulse(5.0, 3.0), (0.0,)), sim)
    g = device.geometry
    k = int(np.argmax(traj.paid_out))
    w = float(np.max(np.abs(traj.omega)))
    assert traj.theta.max() > g.theta_end + 0.5 * math.pi
    assert abs(traj.paid_out[k] - (g.length + g.r0)) <= g.r0 * (w * sim.dt) ** 2 / 2
    assert abs(traj.theta[k] - (g.theta_end + 0.5 * math.pi)) <= w * sim.dt
    assert abs(traj.x.max() - (g.length + g.r0)) <= np.max(np.abs(traj.stretch))
    assert np.max(np.abs(traj.stretch)) < 0.01 * g.r0
