"""Wheel design: mesh inertia against the closed forms, MuJoCo's compiled inertia against
trimesh's, designs solved for a target inertia, user meshes, and the command's bad input.

Tolerances. trimesh integrates the polygonal prism exactly (divergence theorem), so a
disk or annulus meets the closed form times the polygon factor 1 − (2/3)sin²(π/N)
(derived in flywheel_mj/design/wheels.py) to round-off: 1e-12. The spoked wheel's
circles have sides up to 1.25 steps of 2π/N, so its error is at most 1.25² times the
N-gon's and falls as 1/N². MuJoCo reads the STL's float32 vertices: 1e-7 relative, so
1e-6 is the bar for MuJoCo against trimesh.
"""

import json

import mujoco
import numpy as np
import pytest
import trimesh

from flywheel_mj import cli
from flywheel_mj.config import load_config
from flywheel_mj.design import (annulus_inertia, area_factor, disk, disk_inertia, from_mesh,
                                hoop_inertia, inertia_factor, rim, solve_for_target, spoked)
from flywheel_mj.design import mjcf
from flywheel_mj.driver import simulate
from flywheel_mj.params import Device, ParameterError, Simulation
from flywheel_mj.profiles import seed_workout


@pytest.fixture
def commands(monkeypatch):
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("flywheel_mj.design.command",))


@pytest.mark.parametrize("n", [16, 64, 128, 512])
def test_disk_and_annulus_meet_the_closed_forms_times_the_polygon_factor(n):
    d = disk(radius=0.2, thickness=0.03, mass=9.0, sections=n)
    assert d.inertia / disk_inertia(9.0, 0.2) == pytest.approx(inertia_factor(n), rel=1e-12)
    r = rim(radius=0.2, rim_width=0.05, thickness=0.03, mass=9.0, sections=n)
    assert r.inertia / annulus_inertia(9.0, 0.15, 0.2) == pytest.approx(inertia_factor(n), rel=1e-12)
    # at a given density both the area ratio and the inertia ratio enter
    dd = disk(radius=0.2, thickness=0.03, density=7850.0, sections=n)
    full = disk_inertia(7850.0 * np.pi * 0.04 * 0.03, 0.2)
    assert dd.inertia / full == pytest.approx(area_factor(n) * inertia_factor(n), rel=1e-12)
    assert d.mesh.is_watertight and r.mesh.is_watertight


def test_thin_rim_approaches_the_hoop():
    # annulus of mean radius R, width w: ½M(R₁² + R₂²) = M(R² + w²/4)
    R, w = 0.19, 0.02
    r = rim(radius=R + w / 2, rim_width=w, mass=9.0, sections=256)
    expected = hoop_inertia(9.0, R) * (1 + (w / (2 * R)) ** 2) * inertia_factor(256)
    assert r.inertia == pytest.approx(expected, rel=1e-12)


def test_spoked_wheel_meets_its_closed_form_to_second_order():
    errs = {}
    for n in (64, 128, 256):
        s = spoked(radius=0.2, mass=9.0, sections=n)
        assert s.mesh.is_watertight and s.mesh.is_winding_consistent
        assert np.allclose(s.mesh.center_mass, 0.0, atol=1e-12)
        errs[n] = s.inertia / s.closed_form - 1.0
        assert abs(errs[n]) <= 1.25**2 * (1.0 - inertia_factor(n))
    assert 3.5 < errs[64] / errs[128] < 4.5 and 3.5 < errs[128] / errs[256] < 4.5


@pytest.mark.parametrize("make", [
    lambda: disk(radius=0.2, mass=9.0),
    lambda: rim(radius=0.2, rim_width=0.02, mass=9.0),
    lambda: spoked(radius=0.2, mass=9.0, spokes=5),
])
@pytest.mark.parametrize("pulley_mass", [0.0, 1.5])
def test_mujoco_compiled_inertia_equals_trimesh(make, pulley_mass):
    wheel = make()
    model = mjcf.compile_wheel(mjcf.wheel_spec(wheel, pulley_mass=pulley_mass))
    expected = wheel.inertia + 0.5 * pulley_mass * Device().pulley_radius ** 2
    assert mjcf.axle_inertia(model) == pytest.approx(expected, rel=1e-6)
    assert model.geom("wheel_disk").type[0] == mujoco.mjtGeom.mjGEOM_MESH
    assert model.body("handle").mass[0] == pytest.approx(Device().handle_mass)


def test_legacy_mesh_inertia_would_fill_the_rim():
    # why inertia="exact": the legacy mode fills the hole of a rim (the notes: −38%)
    wheel = rim(radius=0.2, rim_width=0.02, mass=9.0)
    spec = mjcf.wheel_spec(wheel)
    spec.mesh(mjcf.MESH_NAME).inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_LEGACY
    legacy = mjcf.axle_inertia(spec.compile())
    assert legacy < 0.75 * wheel.inertia


def test_designed_model_simulates_like_the_designed_device():
    wheel = spoked(radius=0.2, mass=9.0)
    device = mjcf.designed_device(wheel)
    model = mjcf.compile_wheel(mjcf.wheel_spec(wheel))
    sim = Simulation(dt=1e-3, t_end=3.0, integrator="euler")
    a = simulate(device, seed_workout(), sim, model=model)
    b = simulate(device, seed_workout(), sim)
    # same ODE, inertias equal to ~1e-8: ω differs by about that fraction
    assert np.max(np.abs(a.omega - b.omega)) < 1e-6 * np.max(np.abs(b.omega))


@pytest.mark.parametrize("shape,solve,params", [
    ("disk", "radius", {"mass": 9.0}),
    ("disk", "mass", {"radius": 0.2}),
    ("rim", "rim_width", {"radius": 0.25, "mass": 5.0}),
    ("spoked", "radius", {"mass": 9.0}),
    ("spoked", "mass", {"radius": 0.2}),
    ("disk", "thickness", {"radius": 0.2, "density": 7850.0}),
])
def test_design_solved_for_a_target_inertia_hits_it(shape, solve, params):
    wheel = solve_for_target(shape, 0.18, solve, **params)
    # the root to rtol 1e-13 in the solved-for length, I ∝ its square at most: 2e-13 and
    # round-off (measured 2e-16)
    assert wheel.inertia == pytest.approx(0.18, rel=1e-12)
    model = mjcf.compile_wheel(mjcf.wheel_spec(wheel))
    assert mjcf.axle_inertia(model) == pytest.approx(0.18, rel=1e-6)


def test_unreachable_target_is_refused():
    with pytest.raises(ParameterError, match="cannot be reached"):
        solve_for_target("disk", 0.18, "thickness", radius=0.2, mass=9.0)   # I = ½MR² only


def test_user_mesh_in_stl_and_obj_on_any_axis(tmp_path):
    ring = trimesh.creation.annulus(r_min=0.15, r_max=0.2, height=0.03, sections=96)
    ref = rim(radius=0.2, rim_width=0.05, thickness=0.03, mass=4.0, sections=96).inertia
    stl = tmp_path / "ring.stl"
    ring.export(stl)
    assert from_mesh(stl, mass=4.0).inertia == pytest.approx(ref, rel=1e-6)   # float32 STL
    turned = ring.copy()
    turned.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    turned.apply_translation([0.01, 0.02, 0.03])                  # off-centre in the file
    obj = tmp_path / "ring_mm.obj"
    turned.copy().apply_scale(1000.0).export(obj)                 # in mm, axle along y
    wheel = from_mesh(obj, mass=4.0, axis="y", scale=1e-3)
    assert wheel.inertia == pytest.approx(ref, rel=1e-6)
    model = mjcf.compile_wheel(mjcf.wheel_spec(wheel))
    assert mjcf.axle_inertia(model) == pytest.approx(wheel.inertia, rel=1e-6)


def test_design_command_writes_model_config_and_picture(tmp_path, capsys, commands):
    out = tmp_path / "design"
    assert cli.main(["design", "--shape", "spoked", "--mass", "9", "--radius", "0.2",
                     "--spokes", "5", "--pulley-mass", "0.5", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "config.toml", "design.json", "wheel.png", "wheel.stl", "wheel.xml"]
    info = json.loads((out / "design.json").read_text())
    config = load_config(out / "config.toml")
    model = mujoco.MjModel.from_xml_path(str(out / "wheel.xml"))   # finds wheel.stl beside it
    assert mjcf.axle_inertia(model) == pytest.approx(config.device.inertia, rel=1e-6)
    assert config.device.inertia == pytest.approx(info["inertia_trimesh_kg_m2"] + 0.5 * 0.5 * 0.12**2)
    assert abs(info["mujoco"]["relative_difference"]) < 1e-6
    assert "inertia (trimesh)" in capsys.readouterr().out


def test_design_command_target_inertia(tmp_path, commands):
    out = tmp_path / "t"
    assert cli.main(["design", "--shape", "disk", "--mass", "9", "--target-inertia", "0.18",
                     "--out", str(out)]) == 0
    info = json.loads((out / "design.json").read_text())
    assert info["target"]["solved_for"] == "radius"
    assert load_config(out / "config.toml").device.inertia == pytest.approx(0.18, rel=1e-12)


def _open_mesh(tmp_path):
    mesh = trimesh.creation.cylinder(radius=0.2, height=0.03, sections=32)
    mesh.update_faces(np.arange(len(mesh.faces)) != 0)        # one face gone: a hole
    path = tmp_path / "open.stl"
    mesh.export(path)
    return str(path)


@pytest.mark.parametrize("argv,needle", [
    (["--shape", "disk", "--mass", "0", "--radius", "0.2"], "mass"),
    (["--shape", "disk", "--mass", "-9", "--radius", "0.2"], "mass"),
    (["--shape", "disk", "--density", "0", "--radius", "0.2"], "density"),
    (["--shape", "disk", "--mass", "9", "--density", "7850", "--radius", "0.2"], "exactly one"),
    (["--shape", "disk", "--mass", "9", "--radius", "-0.2"], "radius"),
    (["--shape", "spoked", "--mass", "9", "--radius", "0.2", "--spokes", "1"], "spokes"),
    (["--shape", "rim", "--mass", "9", "--radius", "0.2", "--rim-width", "0.3"], "rim_width"),
    (["--shape", "disk", "--mass", "9", "--radius", "0.2", "--hub-radius", "0.05"], "does not apply"),
    (["--shape", "disk", "--mass", "9", "--radius", "0.2", "--target-inertia", "0.18"], "nothing left"),
    (["--shape", "mesh", "--mass", "9", "--mesh", "OPEN"], "not watertight"),
    (["--shape", "mesh", "--mass", "9", "--mesh", "/nonexistent.stl"], "cannot read"),
])
def test_bad_design_input_exits_2_with_one_line(tmp_path, capsys, commands, argv, needle):
    argv = [_open_mesh(tmp_path) if a == "OPEN" else a for a in argv]
    out = tmp_path / "out"
    assert cli.main(["design", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err and err.startswith("flywheel-mj: error:")
    assert not out.exists()
