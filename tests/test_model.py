"""The MJCF: structure pinned, every element named, loads in every MuJoCo tool, ships in the package."""

import math
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from flywheel_mj.model import build_spec, compile_model, device_path, model_dir, scene_path, strap_config
from flywheel_mj.params import Device

REPO = Path(__file__).resolve().parents[1]


def test_structure_is_pinned():
    m = mujoco.MjModel.from_xml_path(str(scene_path()))
    assert (m.nq, m.nv, m.nu, m.ntendon, m.nsensor, m.nkey) == (2, 2, 2, 1, 13, 1)
    # the strap, two user inputs; 4 userdata slots per input, 2 for the strap's branch locks
    assert (m.nplugin, m.nuserdata) == (3, 33)  # 4 + 4 input, 2 strap locks, 22 person, 1 person lock
    assert [m.actuator(i).name for i in range(m.nu)] == ["user_torque", "user_force"]
    assert all(m.actuator_plugin[i] >= 0 for i in range(m.nu))
    assert [m.sensor(i).name for i in range(6, 13)] == [
        "strap_tension", "strap_stretch", "strap_stretch_rate", "strap_paid_out", "strap_lever_arm",
        "strap_torque", "strap_unclipped_tension"]
    assert m.ncam >= 2
    assert [m.joint(i).name for i in range(m.njnt)] == ["hinge", "handle_slide"]
    assert m.jnt_type[m.joint("hinge").id] == mujoco.mjtJoint.mjJNT_HINGE
    assert m.key("home").id == 0


def test_nothing_collides_and_the_contact_pipeline_is_off():
    """No geom of the device or its scene has a contact type or affinity, so the model turns
    MuJoCo's collision pipeline off (``<flag contact="disable"/>``): a run with it on again
    gives the same numbers bit for bit, through the strap's slack phases, joins and the
    housing's stop, and the wheel's stops."""
    from flywheel_mj.driver import simulate
    from flywheel_mj.params import Simulation
    from flywheel_mj.profiles import PulseTrain, SinePulse
    for path in (scene_path(), device_path()):
        m = mujoco.MjModel.from_xml_path(str(path))
        assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT, path.name
        assert not m.geom_contype.any() and not m.geom_conaffinity.any(), path.name
    device = Device(mode="strap")
    pulls, sim = PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5)), Simulation(t_end=4.5)
    off = simulate(device, pulls, sim)
    model = compile_model(device)
    model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    on = simulate(device, pulls, sim, model=model)
    assert len(off.meta["located_events"]) >= 10
    for name in ("theta", "omega", "x", "v", "tension"):
        assert np.array_equal(getattr(on, name), getattr(off, name)), name


@pytest.mark.parametrize("path", [scene_path(), device_path()], ids=lambda p: p.name)
def test_every_element_is_named(path):
    m = mujoco.MjModel.from_xml_path(str(path))
    for objtype, count in [(mujoco.mjtObj.mjOBJ_BODY, m.nbody), (mujoco.mjtObj.mjOBJ_JOINT, m.njnt),
                           (mujoco.mjtObj.mjOBJ_GEOM, m.ngeom), (mujoco.mjtObj.mjOBJ_SITE, m.nsite),
                           (mujoco.mjtObj.mjOBJ_TENDON, m.ntendon), (mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu),
                           (mujoco.mjtObj.mjOBJ_SENSOR, m.nsensor), (mujoco.mjtObj.mjOBJ_CAMERA, m.ncam)]:
        for i in range(1 if objtype == mujoco.mjtObj.mjOBJ_BODY else 0, count):
            assert mujoco.mj_id2name(m, objtype, i), f"unnamed {objtype.name} #{i} in {path.name}"


def test_xml_defaults_equal_the_default_strap_device():
    """The numbers in the XML are the seed device in strap mode, so the file alone is the
    default strap device (rigid mode detaches the strap: its k and c are 0)."""
    m_xml = mujoco.MjModel.from_xml_path(str(scene_path()))
    d = Device(mode="strap")
    m_spec = compile_model(d)
    i = m_xml.joint("hinge").dofadr[0]
    assert m_xml.dof_damping[i] == d.damping and m_xml.dof_frictionloss[i] == d.friction
    assert m_xml.dof_dampingpoly[i, 0] == 0.0  # no drag
    assert m_xml.body("wheel").inertia[1] == d.inertia
    assert m_xml.body("handle").mass[0] == d.handle_mass
    xml, spec = strap_config(m_xml), strap_config(m_spec)
    assert {k: float(xml[k]) for k in NUMERIC} == {k: float(spec[k]) for k in NUMERIC} == {
        "radius": d.pulley_radius, "length": d.strap_length, "stiffness": d.strap_stiffness,
        "damping": d.strap_damping}
    assert xml["model"] == spec["model"] == d.strap_model
    # the winding law: a plain drum (no build-up, no cone) with the anchor's half turn
    assert float(xml["thickness"]) == float(spec["thickness"]) == d.strap_thickness == 0.0
    assert xml["wound_radius"] == spec["wound_radius"] == "" and d.wound_radius is None
    assert xml["turnaround"] == spec["turnaround"] == d.turnaround == "anchor"


@pytest.mark.parametrize("keys,config", [
    ({"strap_thickness": 0.0015}, {"thickness": "0.0015", "wound_radius": "", "turnaround": "anchor"}),
    ({"wound_radius": 0.05, "turnaround": "kink"},
     {"thickness": "0.0", "wound_radius": "0.05", "turnaround": "kink"}),
])
def test_spec_writes_the_winding_keys(keys, config):
    """Device → plugin config: strap_thickness → thickness, wound_radius → wound_radius (only
    when given), turnaround → turnaround."""
    written = strap_config(compile_model(Device(mode="strap", **keys)))
    assert {k: written[k] for k in config} == config


def test_handle_end_stop_is_the_native_limit():
    """handle_slide: limited to x ≥ 0, solref (10 ms, critically damped), solimp constant 0.99,
    the constants the reference's stop law restates; in the file and in every compiled device."""
    for m in (mujoco.MjModel.from_xml_path(str(device_path())), compile_model(Device(mode="strap"))):
        j = m.joint("handle_slide").id
        assert m.jnt_limited[j] == 1
        assert list(m.jnt_range[j]) == [0.0, 1000.0]
        assert list(m.jnt_solref[j]) == [0.01, 1.0]
        assert list(m.jnt_solimp[j, :3]) == [0.99, 0.99, 0.001]
        assert m.jnt_margin[j] == 0.0


NUMERIC = ("radius", "length", "stiffness", "damping")


@pytest.mark.parametrize("device", [Device(), Device(inertia=1e-3, pulley_radius=0.02, drag=1e-4),
                                    Device(inertia=50.0, damping=0.0, friction=0.0, pulley_radius=0.5)])
def test_spec_applies_every_parameter(device):
    m = compile_model(device)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    hinge, slide = m.joint("hinge").dofadr[0], m.joint("handle_slide").dofadr[0]
    assert full[hinge, hinge] == pytest.approx(device.inertia, rel=1e-12)
    assert full[slide, slide] == pytest.approx(device.handle_mass, rel=1e-12)
    assert m.dof_damping[hinge] == device.damping and m.dof_frictionloss[hinge] == device.friction
    assert m.dof_dampingpoly[hinge, 0] == device.drag
    # The strap's stretch is x − p(θ): p = r·θ before the turnaround (plain drum, θ_end = L/r),
    # L + r·sin(θ − θ_end) over the anchor's half turn (the third device, θ_end = 0.8 rad).
    d.qpos[m.joint("hinge").qposadr[0]] = 2.0
    d.qpos[m.joint("handle_slide").qposadr[0]] = 0.1
    mujoco.mj_forward(m, d)
    theta_end = device.strap_length / device.pulley_radius
    assert device.turnaround == "anchor" and theta_end == device.turnaround_angle
    if 2.0 <= theta_end:
        paid_out = device.pulley_radius * 2.0
    else:
        assert 2.0 - theta_end < math.pi
        paid_out = device.strap_length + device.pulley_radius * math.sin(2.0 - theta_end)
    assert d.sensor("strap_paid_out").data[0] == pytest.approx(paid_out, abs=1e-15)
    assert d.sensor("strap_stretch").data[0] == pytest.approx(0.1 - paid_out, abs=1e-15)


def test_every_scene_steps_without_warning():
    """Menagerie's check: repeatable controls inside each actuator's range, no warning."""
    for path in sorted(model_dir().glob("*.xml")):
        m = mujoco.MjModel.from_xml_path(str(path))
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        rng = np.random.default_rng(0)
        lo, hi = m.actuator_ctrlrange.T
        for integrator in (mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_RK4):
            m.opt.integrator = integrator
            for _ in range(500):
                d.ctrl[:] = lo + (hi - lo) * rng.random(m.nu) * 0.01 + 0.495 * (hi - lo)
                mujoco.mj_step(m, d)
            assert not np.any(d.warning.number), f"{path.name}: {d.warning.number}"
            assert np.all(np.isfinite(d.qpos))


def test_loads_in_dm_control_mjcf():
    """dm_control.mjcf parses the scene, plugins included, and its physics is the device:
    a pull on the handle tensions the strap (the plugin's sensor) and turns the wheel."""
    from dm_control import mjcf
    root = mjcf.from_path(str(scene_path()))
    physics = mjcf.Physics.from_mjcf_model(root)
    physics.named.data.ctrl["user_force"] = 30.0
    for _ in range(200):
        physics.step()
    assert physics.named.data.sensordata["strap_tension"][0] > 1.0
    assert physics.named.data.qvel["hinge"][0] > 0.1 and physics.named.data.qpos["handle_slide"][0] > 0.0
    assert {c.name for c in root.find_all("camera")} >= {"front", "perspective"}


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("FLYWHEEL_MJ_TEST_INSTALLED") == "1",
                    reason="the suite itself runs from the installed wheel (scripts/test.sh, tests/test_wheel.py)")
def test_the_wheel_carries_the_plugin_and_the_models_and_runs_installed(tmp_path):
    """`pip wheel` (what `python -m build` does) gives a platform wheel with the compiled
    plugin and the MJCF inside; installed from it, outside the checkout, with this
    checkout's editable install out of sight (no site initialisation), the package loads
    its own plugin library and runs the strap device."""
    import site
    import sysconfig
    import zipfile
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(wheels),
                    str(REPO)], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    (wheel,) = wheels.glob("flywheel_mj-*.whl")
    assert not wheel.name.endswith("-none-any.whl"), wheel.name  # a platform wheel
    names = zipfile.ZipFile(wheel).namelist()
    assert any(n.startswith("flywheel_mj/_plugin") and n.endswith(".so") for n in names)
    assert {"flywheel_mj/models/scene.xml", "flywheel_mj/models/flywheel.xml",
            "flywheel_mj/models/README.md"} <= set(names)
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--target",
                    str(target), str(wheel)], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    code = ("import mujoco, flywheel_mj.model as m, flywheel_mj.plugin as p\n"
            "from flywheel_mj import Device, Simulation, simulate\n"
            "from flywheel_mj.profiles import PulseTrain, SinePulse\n"
            "tr = simulate(Device(mode='strap'), PulseTrain(SinePulse(15.0, 2.0), (0.0,)), Simulation(t_end=1.0))\n"
            "print(m.scene_path()); print(p.library_path()); print(tr.tension.max())")
    paths = [str(target)] + [p for p in (sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"],
                                         *site.getsitepackages()) if p]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(dict.fromkeys(paths))}
    out = subprocess.run([sys.executable, "-S", "-c", code], cwd=tmp_path, env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    scene, library, peak_tension = Path(out[0]), Path(out[1]), float(out[2])
    assert scene.is_relative_to(target) and library.is_relative_to(target), out
    assert (scene.parent / "README.md").is_file()
    assert peak_tension > 10.0  # the strap plugin acted
    # Run from inside the checkout, `flywheel_mj` is the checkout's package, whose folder
    # holds no `models` package: the lookup falls back to the repository's models/.
    out = subprocess.run([sys.executable, "-S", "-c", code], cwd=REPO, env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    assert Path(out[0]) == REPO / "models" / "scene.xml" and float(out[2]) > 10.0


def test_polynomial_joint_damping_is_native_drag():
    """MuJoCo 4.0.1's joint damping="b k" gives the passive torque −(b·ω + k·ω|ω|): the law
    the drag k (N m s²) follows, checked at ω of both signs (to round-off)."""
    m = build_spec(Device(drag=1e-4)).compile()
    d = mujoco.MjData(m)
    dof = m.joint("hinge").dofadr[0]
    for omega in (100.0, -37.5, 0.25):
        d.qvel[dof] = omega
        mujoco.mj_forward(m, d)
        expected = -(0.03 * omega + 1e-4 * omega * abs(omega))
        assert d.qfrc_passive[dof] == pytest.approx(expected, rel=4 * np.finfo(float).eps)
    assert m.dof_dampingpoly[dof, 0] == 1e-4


def test_the_force_velocity_factor_is_mujocos_affine_gain():
    """The input plugin's factor u·max(0, 1 − ω/ω_max) is what a native `general` actuator
    with gaintype affine (gainprm 1 0 −1/ω_max) and forcerange [0, ∞) gives a pulling input
    (Euler, held: one force evaluation per step at the step's start); the plugin exists for
    the stage-time input that native actuators cannot take."""
    from flywheel_mj.driver import simulate
    from flywheel_mj.effort import ForceVelocity
    from flywheel_mj.params import Simulation
    from flywheel_mj.profiles import seed_workout
    device, sim, omega_max = Device(), Simulation(integrator="euler", input="held"), 12.0
    traj = simulate(device, ForceVelocity(seed_workout(), omega_max), sim)
    spec = build_spec(device)
    old = spec.actuator("user_torque")
    spec.delete(old)
    a = spec.add_actuator(name="user_torque", target="hinge", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gaintype=mujoco.mjtGain.mjGAIN_AFFINE, forcelimited=1,
                          forcerange=[0.0, 1e3], ctrlrange=[-1e3, 1e3], ctrllimited=1)
    a.gainprm[:3] = [1.0, 0.0, -1.0 / omega_max]
    m = spec.compile()
    m.opt.timestep, m.opt.integrator = sim.dt, mujoco.mjtIntegrator.mjINT_EULER
    m.dof_solref[m.joint("hinge").dofadr[0], 0] = 2 * sim.dt
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    u = seed_workout()(np.arange(sim.n_steps) * sim.dt)
    omega = [0.0]
    for k in range(sim.n_steps):
        d.ctrl[m.actuator("user_torque").id] = u[k]
        mujoco.mj_step(m, d)
        omega.append(d.qvel[m.joint("hinge").dofadr[0]])
    assert np.all(u >= 0.0) and traj.omega.max() > 0.5 * omega_max  # the factor matters
    # gain·ctrl with gain = 1 − ω/ω_max against ctrl·(1 − ω/ω_max): a few ulps per step
    np.testing.assert_allclose(omega, traj.omega, rtol=0, atol=1e-12 * traj.omega.max())


def test_the_mjx_variant_has_no_plugin_and_is_the_rigid_device():
    """MJX runs no engine plugin: the variant is the rigid device with native motors and no
    no-slip pass. Plain MuJoCo on it follows `simulate` of the full device to within the
    creep of a friction constraint without the no-slip pass (measured 1.0e-8 rad/s on the
    seed workout; bound 1e-6 rad/s, the creep speed of the soft friction under a torque
    below τ_c is ~5.6e-8 rad/s)."""
    from flywheel_mj.driver import simulate
    from flywheel_mj.mjx_variant import mjx_model
    from flywheel_mj.params import ParameterError, Simulation
    from flywheel_mj.profiles import seed_workout
    m = mjx_model(Device())
    assert (m.nplugin, m.nuserdata, m.opt.noslip_iterations) == (0, 0, 0)
    assert not m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET
    sim = Simulation(input="held")
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    tau = seed_workout()(np.arange(sim.n_steps) * sim.dt)
    omega = []
    for u in tau:
        d.ctrl[m.actuator("user_torque").id] = u
        mujoco.mj_step(m, d)
        omega.append(d.qvel[m.joint("hinge").dofadr[0]])
    full = simulate(Device(), seed_workout(), sim).omega[1:]
    assert np.max(np.abs(np.array(omega) - full)) < 1e-6
    with pytest.raises(ParameterError, match="rigid mode only"):
        mjx_model(Device(mode="strap"))


def test_the_model_folder_has_its_card_license_and_picture():
    """Menagerie's check: a model folder ships its README (model card), LICENSE, scene and
    a picture of the model, and the card shows the picture."""
    folder = model_dir()
    for name in ("README.md", "LICENSE", "scene.xml", "flywheel.xml", "flywheel.png"):
        assert (folder / name).is_file(), name
    assert "flywheel.png" in (folder / "README.md").read_text()
    assert (folder / "flywheel.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_userdata_slots_are_read_from_the_model():
    """The driver finds the input's and the strap locks' userdata slots in the compiled
    model's plugin config; the shipped file's are the module's constants, and a model
    whose XML moves them is followed."""
    from flywheel_mj.model import INPUT_SLOTS, STRAP_LOCK_SLOT, input_slot, strap_lock_slot
    m = compile_model(Device(mode="strap"))
    assert {name: input_slot(m, name) for name in INPUT_SLOTS} == INPUT_SLOTS
    assert strap_lock_slot(m) == STRAP_LOCK_SLOT
    xml = device_path().read_text().replace('<config key="userdata" value="8"/>',
                                            '<config key="userdata" value="20"/>')
    moved = mujoco.MjModel.from_xml_string(xml)
    assert strap_lock_slot(moved) == 20
