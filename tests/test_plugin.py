"""The engine plugins: the strap's law at sampled states, what they record per step,
threads, bad MJCF, registration through `import mujoco`, no global callback anywhere."""

import pathlib
import subprocess
import sys

import mujoco
import numpy as np
import pytest

import flywheel_mj
from flywheel_mj.driver import (CONTROL_SPEC, Layout, configure, control_matrix,
                                initial_state, run_fast, run_plain, step_inputs)
from flywheel_mj.model import compile_model, device_path, scene_path, strap_config
from flywheel_mj.params import Device, Simulation
from flywheel_mj.profiles import PulseTrain, SinePulse, seed_workout
from roundoff import step_impulse_error

EPS = np.finfo(float).eps
STRAP = Device(mode="strap", damping=0.0, friction=0.0)
PULLS = PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0))


def strap_law(device, theta, omega, x, v):
    """The strap's law with the textbook kink at the turnaround (``turnaround = "kink"``),
    written out independently of the plugin: (p, p′, s, ṡ, T)."""
    r, length = device.pulley_radius, device.strap_length
    theta_end = length / r
    sigma = 1.0 if theta > theta_end else -1.0
    p, slope = length - r * abs(theta - theta_end), -sigma * r
    s, sdot = x - p, v - slope * omega
    t = device.strap_stiffness * s + device.strap_damping * sdot
    return p, slope, s, sdot, (t if device.strap_model == "linear" or t > 0 else 0.0)


@pytest.mark.parametrize("strap_model", ["tension", "linear"])
def test_strap_plugin_is_the_law_at_sampled_states(strap_model):
    """Random states on both sides of the turnaround θ_end = L/r, taut and slack: the
    sensors and the passive forces equal the law. Each is the same few operations on
    doubles, so the tolerance is a few ulps of the largest term (k·|s| or c·|ṡ|). The
    textbook kink; the anchor's half turn, build-up and cone: tests/test_pulley_plugin.py."""
    device = STRAP.replace(strap_model=strap_model, turnaround="kink")
    model = compile_model(device)
    data = mujoco.MjData(model)
    lay = Layout.of(model)
    rng = np.random.default_rng(1)
    theta_end = device.turnaround_angle
    sides, slack = set(), 0
    for _ in range(400):
        theta = theta_end + rng.uniform(-3.0, 3.0)
        omega, v = rng.uniform(-20.0, 20.0), rng.uniform(-3.0, 3.0)
        p, slope, s, sdot, tension = strap_law(device, theta, omega, 0.0, v)
        x = p + rng.uniform(-0.01, 0.01)
        p, slope, s, sdot, tension = strap_law(device, theta, omega, x, v)
        data.qpos[lay.hinge_qpos], data.qvel[lay.hinge_dof] = theta, omega
        data.qpos[lay.handle_qpos], data.qvel[lay.handle_dof] = x, v
        mujoco.mj_forward(model, data)
        scale = device.strap_stiffness * abs(s) + device.strap_damping * abs(sdot)
        sensor = {name: data.sensor(name).data[0] for name in lay.sensors}
        assert sensor["strap_paid_out"] == pytest.approx(p, abs=4 * EPS * device.strap_length * theta_end)
        assert sensor["strap_lever_arm"] == slope
        assert sensor["strap_stretch"] == pytest.approx(s, abs=8 * EPS * device.strap_length * theta_end)
        assert sensor["strap_stretch_rate"] == pytest.approx(sdot, abs=4 * EPS * (abs(v) + abs(slope * omega)))
        assert sensor["strap_tension"] == pytest.approx(tension, abs=64 * EPS * scale)
        assert sensor["strap_torque"] == slope * sensor["strap_tension"]
        # generalized forces: −T on the handle, +p′·T on the wheel (no damping, no drag)
        assert data.qfrc_passive[lay.handle_dof] == -sensor["strap_tension"]
        assert data.qfrc_passive[lay.hinge_dof] == slope * sensor["strap_tension"]
        sides.add(slope > 0)
        slack += tension == 0.0
    assert sides == {True, False}
    if strap_model == "tension":
        assert 50 < slack < 350  # both taut and slack states were sampled
    else:
        assert slack == 0


def test_recorded_tension_is_what_rk4_applied_to_the_handle():
    """The user force F, the strap and the end stop act on the handle, so over each step
    m·Δv/h = F̄ − T̄ + S̄ with T̄ the plugin's stage-weighted tension (1/6, 1/3, 1/3, 1/6)
    and S̄ the stop's stage-weighted force (the joint limit's constraint force, which the
    plugin reads at the next evaluation and at `advance`): an independent check of the
    recorded values, to round-off of m·Δv/h (≈ m·ε·|v|/h). S̄ ≥ 0 (the limit only pushes),
    0 on steps whose ends both lie farther from x = 0 than 2·h·max|v| (no RK4 stage
    reaches the stop), and > 0 where the rewound strap pulls the handle into it."""
    sim = Simulation(t_end=6.0, input="continuous")
    from flywheel_mj.driver import simulate
    traj = simulate(STRAP, PULLS, sim)
    error, bound = step_impulse_error(STRAP.handle_mass, traj.v, sim.dt,
                                      traj.force_step - traj.tension_step + traj.stop_step,
                                      traj.force_step, traj.tension_step, traj.stop_step, floor=1e-3)
    assert np.all(error <= bound)
    clear = np.minimum(traj.x[1:], traj.x[:-1]) > 2 * sim.dt * np.max(np.abs(traj.v))
    assert clear.sum() > 0.5 * len(clear) and np.all(traj.stop_step[clear] == 0.0)
    assert np.all(traj.stop_step >= 0.0) and traj.stop_step.max() > 10.0 * np.max(traj.force_step)
    assert traj.theta.max() > STRAP.turnaround_angle and np.any(traj.tension_step == 0.0)
    # the wheel: I·Δω/h = τ̄ (lossless axle), τ̄ the recorded strap torque, to the round-off
    # of the two speeds (16 ulp each) and of the stage sums, whose floor is the run's scale
    # (measured: at most 3.7e-15 = 17 ulp of max|τ̄|, 6e-16 N m on the first step, where τ̄ is
    # 1e-3 N m; held to 64 ulp of max|τ̄|)
    error, bound = step_impulse_error(STRAP.inertia, traj.omega, sim.dt, traj.tau_step)
    assert np.all(error <= bound + 64 * EPS * sim.dt * np.max(np.abs(traj.tau_step)))


def test_rk4_stages_see_the_input_at_their_own_times():
    """Continuous input: the plugin's recorded force is Simpson's (u0 + 4·u_mid + u1)/6 of
    the profile at the stage times, not u(t_k): the quadratic through them is evaluated
    at s = 0, h/2, h (to a few ulps of |u|)."""
    device = Device(damping=0.0, friction=0.0)
    sim = Simulation(t_end=2.0)
    model = compile_model(device)
    configure(model, sim)
    lay = Layout.of(model)
    starts, stages = step_inputs(seed_workout(), sim)
    controls = control_matrix(model, lay.user_torque, starts, stages, sim)
    states, _ = run_fast(model, sim, initial_state(model), controls)
    applied = states[1:, lay.input_record(lay.user_torque)]
    simpson = (stages[:, 0] + 4 * stages[:, 1] + stages[:, 2]) / 6
    np.testing.assert_allclose(applied, simpson, rtol=0, atol=32 * EPS * np.max(np.abs(stages)))
    assert np.max(np.abs(applied - starts)) > 1e-4  # held input would have differed


def test_force_velocity_factor_held_or_at_each_stage():
    """u = 2 N m at ω0 = 10 rad/s, ω_max = 20 rad/s, one step: held, the factor is the
    start's 1 − ω0/ω_max over all four stages (applied 1.0 N m, to the round-off of the
    four weighted stage values); per stage, it follows ω through the step (less, since ω
    grows)."""
    device = Device(damping=0.0, friction=0.0)
    results = {}
    for mode in ("held", "continuous"):
        sim = Simulation(dt=1e-2, t_end=1e-2, input=mode)
        model = compile_model(device)
        configure(model, sim)
        lay = Layout.of(model)
        starts = np.array([2.0])
        stages = np.array([[2.0, 2.0, 2.0]]) if mode == "continuous" else None
        controls = control_matrix(model, lay.user_torque, starts, stages, sim, omega_max=20.0)
        states, _ = run_plain(model, sim, initial_state(model, omega0=10.0), controls)
        results[mode] = states[1, lay.input_record(lay.user_torque)]
    assert results["held"] == pytest.approx(1.0, rel=4 * EPS)
    assert 0.99 < results["continuous"] < 1.0


def test_rollout_on_two_threads_equals_one_thread():
    """Several users (initial speeds, handle offsets, forces) in one rollout: nthread = 2
    gives the single-threaded states and sensors bit for bit."""
    device = Device(mode="strap")
    sim = Simulation(t_end=1.5, input="held")
    model = compile_model(device)
    configure(model, sim)
    lay = Layout.of(model)
    inits = np.array([initial_state(model, omega0=w, x0=x) for w, x in
                      [(0.0, 0.0), (3.0, 0.01), (-2.0, -0.02), (8.0, 0.0), (1.0, 0.005), (0.5, 0.0)]])
    rng = np.random.default_rng(3)
    controls = np.zeros((len(inits), sim.n_steps, model.nu + model.nuserdata))
    controls[:, :, lay.user_force] = rng.uniform(0.0, 40.0, (len(inits), 1))
    out = {}
    for nthread in (None, 2):
        datas = [mujoco.MjData(model) for _ in range(nthread or 1)]
        state = np.empty((len(inits), sim.n_steps, lay.nstate))
        sensordata = np.empty((len(inits), sim.n_steps, model.nsensordata))
        mujoco.rollout.rollout(model, datas, inits, controls, control_spec=CONTROL_SPEC,
                               nstep=sim.n_steps, state=state, sensordata=sensordata)
        out[nthread] = state, sensordata
    np.testing.assert_array_equal(out[None][0], out[2][0])
    np.testing.assert_array_equal(out[None][1], out[2][1])
    assert np.ptp(out[2][0][:, -1, lay.state_qvel + lay.hinge_dof]) > 1.0  # users differ
    # and each user equals the driver's own single run
    states, _ = run_plain(model, sim, inits[2], controls[2])
    np.testing.assert_array_equal(states[1:], out[2][0][2])


def test_mujoco_batch_runs_the_device():
    """`mujoco.batch` (which refuses Python callbacks) steps the strap device: the same
    states as a plain mj_step loop."""
    from mujoco import batch
    model = compile_model(Device(mode="strap"))
    lay = Layout.of(model)
    b = batch.Batch(model, nsim=3, nthread=2)
    b.reset(keyframe=model.key("home").id)
    ctrl = np.array([[0.0, 10.0], [0.0, 25.0], [0.0, 40.0]])
    plain = []
    for force in ctrl[:, 1]:
        d = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
        d.ctrl[lay.user_force] = force
        for _ in range(600):
            mujoco.mj_step(model, d)
        plain.append(d.qvel.copy())
    b.ctrl[:] = ctrl
    b.step(nstep=600)
    np.testing.assert_array_equal(np.asarray(b.qvel), np.array(plain))
    assert not np.any(np.asarray(b.status))


def test_no_global_callback_in_the_package():
    """No source sets a global callback, and a strap run (fast and plain paths, events
    located) leaves every physics callback of the process unset."""
    sources = sorted(pathlib.Path(flywheel_mj.__file__).parent.rglob("*.py"))
    assert sources
    assert not [p for p in sources if "set_mjcb" in p.read_text()]
    from flywheel_mj.driver import simulate
    for fast in (True, False):
        simulate(STRAP, PULLS, Simulation(t_end=3.0), fast=fast)
        for name in ("passive", "control", "act_bias", "act_dyn", "act_gain", "sensor"):
            assert getattr(mujoco, f"get_mjcb_{name}")() is None, name


BAD_CONFIGS = [
    ('key="stiffness" value="2e4"', 'key="stiffness" value="-5"', "'stiffness' must be a finite number in [0"),
    ('key="stiffness" value="2e4"', 'key="stiffness" value="stiff"', "'stiffness' must be a finite number"),
    ('<config key="damping" value="50"/>', '', "missing attribute 'damping'"),
    ('key="radius" value="0.12"', 'key="radius" value="0"', "'radius' must be a finite number in (0"),
    ('key="hinge" value="hinge"', 'key="hinge" value="handle_slide"', "'hinge' must name a hinge joint"),
    ('key="model" value="tension"', 'key="model" value="rope"', "'model' must be 'tension' or 'linear'"),
    ('name="strap_paid_out"', 'name="strap_length"', "sensor 'strap_length' must be named"),
    # slots past nuserdata = 33: the input's 4 from 30, the strap's 2 from 32, the person's 22
    # from 12, the person's lock at 33
    ('<config key="userdata" value="4"/>', '<config key="userdata" value="30"/>', "'userdata' must be -1 or an integer"),
    ('<config key="userdata" value="8"/>', '<config key="userdata" value="32"/>', "'userdata' must be -1 or an integer"),
    ('<config key="person" value="10"/>', '<config key="person" value="12"/>', "'person' must be -1 or an integer"),
    ('<config key="lock" value="32"/>', '<config key="lock" value="33"/>', "'lock' must be -1 or an integer"),
    ('<config key="person" value="10"/>', '<config key="person" value="1.5"/>', "'person' must be -1 or an integer"),
]


@pytest.mark.parametrize("old,new,message", BAD_CONFIGS)
def test_bad_plugin_config_is_a_compile_error_naming_the_attribute(old, new, message):
    xml = device_path().read_text()
    assert old in xml
    with pytest.raises(ValueError) as err:
        mujoco.MjModel.from_xml_string(xml.replace(old, new))
    assert message in str(err.value)


def test_strap_config_reads_the_compiled_attributes():
    model = compile_model(Device(mode="strap", strap_stiffness=1234.5, strap_damping=6.5,
                                 pulley_radius=0.1, strap_length=0.75, strap_model="linear"))
    config = strap_config(model)
    assert (float(config["stiffness"]), float(config["damping"])) == (1234.5, 6.5)
    assert (float(config["radius"]), float(config["length"]), config["model"]) == (0.1, 0.75, "linear")
    rigid = strap_config(compile_model(Device()))
    assert float(rigid["stiffness"]) == float(rigid["damping"]) == 0.0  # rigid mode: no strap force


def test_import_mujoco_registers_the_plugins_in_a_fresh_process(tmp_path):
    """The `mujoco.plugins` entry point: a plain script that never imports flywheel_mj
    compiles and steps the shipped scene (strap sensors live), and mujoco's import did not
    change MUJOCO_GL."""
    code = ("import os, mujoco, sys\n"
            f"m = mujoco.MjModel.from_xml_path({str(scene_path())!r})\n"
            "d = mujoco.MjData(m); d.ctrl[m.actuator('user_force').id] = 30.0\n"
            "[mujoco.mj_step(m, d) for _ in range(200)]\n"
            "print(d.sensor('strap_tension').data[0] > 1.0, 'flywheel_mj.plugin' in sys.modules,\n"
            "      os.environ.get('MUJOCO_GL'))\n")
    env = {k: v for k, v in __import__("os").environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=tmp_path, env=env).stdout.split()
    assert out == ["True", "True", "None"]


def test_load_on_its_own_imports_mujoco_first(tmp_path):
    """`flywheel_mj.plugin.load()` in a process that has not imported mujoco: the library
    links against libmujoco, which only ``import mujoco`` puts in the process."""
    code = ("import sys, flywheel_mj.plugin as p\n"
            "lib = p.load()\n"
            "print('mujoco' in sys.modules, lib.flywheel_mj_plugin_registered(), p.load() is lib)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=tmp_path).stdout.split()
    assert out == ["True", "1", "True"]


def test_the_plugin_checks_the_engine_version():
    """The library was compiled against the headers of the running engine: its ABI code,
    the engine's mj_version() and the wheel's version string are one version (4.0.1 →
    4000001), and the library says so in the message it would give on a mismatch."""
    from flywheel_mj import plugin
    lib = plugin.load()
    assert lib.flywheel_mj_plugin_abi() == mujoco.mj_version()
    assert lib.flywheel_mj_plugin_registered() == 1
    assert plugin.load() is lib  # once per process
    major, minor, patch = (int(v) for v in mujoco.__version__.split(".")[:3])
    assert mujoco.mj_version() == 1_000_000 * major + 1_000 * minor + patch
    assert plugin._version(lib.flywheel_mj_plugin_abi()) == mujoco.__version__
    assert plugin._running_version(lib) == mujoco.__version__
