"""The person as the drive (strap mode): the native closed-loop user of flywheel.input.

A squat-like device: a 15 mm shaft, 0.5 m of strap (k = 2e5 N/m, c = 8000 N s/m), the
person's 40 kg moving mass on the handle, no axle losses (so every joule is accounted for
by the strap's damper and the person)."""

import mujoco
import numpy as np
import pytest

from flywheel_mj.cli import main
from flywheel_mj.driver import simulate
from flywheel_mj.metrics import session_metrics
from flywheel_mj.model import compile_model, scene_path
from flywheel_mj.params import Device, ParameterError, Simulation
from flywheel_mj.person import BRAKE, CONCENTRIC, PERSON_USERDATA, SLOTS, Person

SQUAT = Device(mode="strap", inertia=0.05, pulley_radius=0.015, strap_length=0.5, handle_mass=40.0,
               damping=0.0, friction=0.0, strap_stiffness=2e5, strap_damping=8000.0)
SIM = Simulation(t_end=10.0)


@pytest.fixture(scope="module")
def squat():
    return simulate(SQUAT, Person(), SIM)


def test_the_person_completes_the_reps_it_was_given(squat):
    assert squat.meta["reps_completed"] == 7 and len(squat.meta["rep_spans"]) == 7
    assert len(session_metrics(squat).reps) == 7


def test_the_concentric_phase_ends_at_the_turnaround(squat):
    """Each rep pulls until the strap is fully out: with the anchor's half turn the paid-out
    length peaks at L + r0 (`PulleyGeometry.farthest`), the handle's farthest position is
    that plus the strap's stretch there, and the pull ends within a few steps after it (the
    person reacts when the handle turns back)."""
    far, h = SQUAT.geometry.farthest, SIM.dt
    assert far == SQUAT.strap_length + SQUAT.pulley_radius
    for a, b, _ in squat.meta["rep_spans"]:
        paid = squat.paid_out[a:b + 1]
        # p′ = 0 at the farthest point: the sampled peak lies within ½·r0·(ω·h)² of it, far
        # below one step's payout at the rep's peak speed
        assert abs(np.max(paid) - far) <= h * np.max(np.abs(squat.v[a:b + 1]))
        x_max = np.max(squat.x[a:b + 1])  # x = p(θ) + s with p ≤ L + r0: within the stretch
        assert far - 1e-3 * far <= x_max <= far + np.max(squat.stretch[a:b + 1]) + 1e-12
        turn = a + int(np.argmax(paid))
        assert 0 <= b - turn <= 50  # within 50 ms of the turnaround


def test_the_handle_comes_to_rest_near_the_start_each_rep(squat):
    """The brake's constant-deceleration rule F = m_eff·v²/(2·gap) lands the handle at
    stop_margin; the rep ends when the handle is at rest (|v| ≤ v_max/100) or has reached
    stop_margin, so within 1 cm of it. Its speed there is set by the rule's floor on the
    gap, 1e-3·L: inside it the deceleration is v²/(2·floor), so v² falls by e over the last
    floor and the handle arrives with at most √(2·a_max·floor/e), a_max = ecc·f_max/m_eff
    the brake's largest deceleration (rigid strap; measured 0.049 m/s against 0.066 m/s)."""
    person = Person()
    m_eff = SQUAT.handle_mass + SQUAT.inertia / SQUAT.pulley_radius**2
    a_max = person.eccentric_factor * person.f_max / m_eff
    v_floor = np.sqrt(2.0 * a_max * 1e-3 * SQUAT.strap_length / np.e)
    for a, _, c in squat.meta["rep_spans"]:
        assert abs(squat.x[c] - person.stop_margin) <= 0.01
        assert abs(squat.v[c]) <= v_floor < 0.05 * np.max(np.abs(squat.v[a:c]))


def test_energy_balance_closes_for_the_person(squat):
    """The person's work = ΔK_handle + ΔK_wheel + ΔU + the strap's dissipation (no axle
    losses): to round-off with the integrator-matched estimators."""
    m = session_metrics(squat)
    assert m.balance_residual <= m.balance_bound and m.work > 1000.0


def test_work_per_rep_rises_and_peak_speed_falls_with_inertia():
    """The literature's trend (doi:10.1519/JSC.0000000000001635; doi:10.1080/02640414.2020.1860472):
    a heavier wheel is pulled slower, through the same range, against more force."""
    works, speeds = [], []
    for inertia in (0.025, 0.05, 0.1):
        traj = simulate(SQUAT.replace(inertia=inertia), Person(reps=3), Simulation(t_end=5.0))
        reps = [r.person for r in session_metrics(traj).reps[1:]]
        works.append(np.mean([r.con_work for r in reps]))
        speeds.append(np.mean([r.peak_handle_speed for r in reps]))
    assert works[0] < works[1] < works[2]
    assert speeds[0] > speeds[1] > speeds[2]


def test_the_person_runs_natively_in_a_plain_mujoco_loop(squat):
    """The person is the plugin's: the shipped MJCF with the person's userdata slots set by
    hand, stepped by mj_step with no package code, is the package's run bit for bit."""
    model = compile_model(SQUAT)
    model.opt.timestep = SIM.dt
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.userdata[PERSON_USERDATA:PERSON_USERDATA + len(SLOTS)] = Person().userdata(SQUAT)
    hinge = model.joint("hinge").dofadr[0]
    omega = [data.qvel[hinge]]
    for _ in range(SIM.n_steps):
        mujoco.mj_step(model, data)
        omega.append(data.qvel[hinge])
    fixed = simulate(SQUAT, Person(), SIM.replace(events="off"))  # MuJoCo's own fixed step
    np.testing.assert_array_equal(np.array(omega), fixed.omega)
    assert scene_path().name == "scene.xml"


def test_the_person_slots_are_the_mjcf_attribute():
    text = (scene_path().parent / "flywheel.xml").read_text()
    assert f'<config key="person" value="{PERSON_USERDATA}"/>' in text
    model = compile_model(SQUAT)
    assert model.nuserdata >= PERSON_USERDATA + len(SLOTS)


def test_fast_path_equals_the_plain_loop_for_the_person():
    a = simulate(SQUAT, Person(reps=2), Simulation(t_end=3.0))
    b = simulate(SQUAT, Person(reps=2), Simulation(t_end=3.0), fast=False)
    np.testing.assert_array_equal(a.omega, b.omega)
    assert np.array_equal(a.meta["phase"], b.meta["phase"])
    assert set(np.unique(a.meta["phase"])) >= {CONCENTRIC, BRAKE}


@pytest.mark.parametrize("key,value,needle", [
    ("v_max", "0", "v_max"), ("v_max", "-1", "v_max"), ("eccentric_factor", "0.9", "eccentric_factor"),
    ("brake_onset", "1.5", "brake_onset"), ("brake_onset", "-0.1", "brake_onset"),
    ("f_max", "2e4", "f_max"), ("reps", "2.5", "reps"), ("fatigue_per_rep", "1", "fatigue_per_rep"),
    ("force_rise_time", "-0.1", "force_rise_time"), ("force_fall_time", "11", "force_fall_time"),
])
def test_bad_person_input_is_one_line_exit_2(tmp_path, capsys, key, value, needle):
    out = tmp_path / "out"
    argv = ["simulate", "--set", "mode=strap", "--set", "drive=person", "--set", f"{key}={value}",
            "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and not out.exists()


def test_the_person_needs_the_strap_mode(tmp_path, capsys):
    assert main(["simulate", "--set", "drive=person", "--out", str(tmp_path / "o")]) == 2
    assert "mode = strap" in capsys.readouterr().err
    with pytest.raises(ParameterError, match="mode = strap"):
        simulate(Device(), Person())
    with pytest.raises(ParameterError, match="only to drive = person"):
        main_args = ["simulate", "--set", "f_max=100", "--out", str(tmp_path / "p")]
        from flywheel_mj.config import load_config
        load_config(None, main_args[2:3])


def test_a_seeded_population_of_people_is_reproducible(tmp_path):
    """`study population` with drive = person draws f_max, v_max, brake onset and fatigue
    per user, from (seed, user) only: two runs, on 1 and 2 workers, give the same rows; a
    different seed gives different people."""
    cfg = tmp_path / "people.toml"
    cfg.write_text(
        '[device]\nmode = "strap"\ninertia = 0.05\npulley_radius = 0.015\nstrap_length = 0.5\n'
        'handle_mass = 40.0\ndamping = 0.0\nfriction = 0.0\nstrap_stiffness = 2e5\n'
        'strap_damping = 8000.0\n[workout]\ndrive = "person"\nreps = 2\n[simulation]\nt_end = 4.0\n'
        '[population]\nn = 2\nchunk = 1\n'   # one chunk per worker with 2 workers
        'f_max = {dist = "normal", mean = 2400, std = 300, min = 1500, max = 3500}\n'
        'v_max = {dist = "uniform", low = 2.5, high = 3.5}\n'
        'brake_onset = {dist = "uniform", low = 0.8, high = 1.0}\n'
        'fatigue_per_rep = {dist = "uniform", low = 0.0, high = 0.05}\n')
    runs = []
    for workers, seed in ((1, 0), (2, 0), (1, 1)):
        out = tmp_path / f"w{workers}s{seed}"
        assert main(["study", "population", "--config", str(cfg), "--workers", str(workers),
                     "--seed", str(seed), "--out", str(out)]) == 0
        runs.append((out / "population.csv").read_text())
    assert runs[0] == runs[1] and runs[0] != runs[2]
    header = runs[0].splitlines()[0].split(",")
    assert {"f_max", "v_max", "brake_onset", "fatigue_per_rep", "ecc_con_ratio", "work_per_rep"} <= set(header)


def test_a_sweep_of_people_over_inertia(tmp_path):
    """`study sweep` with drive = person has the per-person columns, and along inertia the
    work per rep rises and the peak handle speed falls (the literature's direction)."""
    from flywheel_mj.studies.sweep import run_sweep, trends
    cfg = tmp_path / "squat.toml"
    cfg.write_text(
        '[device]\nmode = "strap"\ninertia = 0.05\npulley_radius = 0.015\nstrap_length = 0.5\n'
        'handle_mass = 40.0\ndamping = 0.0\nfriction = 0.0\nstrap_stiffness = 2e5\n'
        'strap_damping = 8000.0\n[workout]\ndrive = "person"\nreps = 3\n[simulation]\nt_end = 5.0\n')
    result = run_sweep(str(cfg), [], [("inertia", np.array([0.025, 0.05, 0.1]))], workers=1)
    found = trends(result)
    assert "ecc_con_ratio" in result.columns
    assert found["work_per_rep"] == "rises" and found["peak_handle_speed"] == "falls"
    assert found["ecc_con_ratio"] == "rises"


@pytest.mark.parametrize("curve", [0.0, 0.4, -0.3])
def test_the_strength_curve_shapes_the_force_over_the_range(curve):
    """At rest at the start (x = 0, v = 0) the person pulls f_max·(1 − c); at a given speed
    the force scales with 1 + c·(2x/L − 1) along the range."""
    person = Person(reps=1, strength_curve=curve)
    traj = simulate(SQUAT, person, Simulation(t_end=3.0))
    assert traj.force_user[0] == pytest.approx(person.f_max * (1.0 - curve), rel=1e-12)
    a, b, _ = traj.meta["rep_spans"][0]
    k = a + (b - a) // 2
    fv = 1.0 - traj.v[k] / person.v_max
    shape = 1.0 + curve * (2.0 * traj.x[k] / SQUAT.strap_length - 1.0)
    assert traj.force_user[k] == pytest.approx(person.f_max * fv * shape, rel=1e-12)


def test_the_force_rises_and_falls_with_the_persons_activation():
    """With force_rise_time τr and force_fall_time τf the person's law is scaled by a
    first-order activation a(t) from its value at the last phase switch (plugin/input.c):
    in the first pull (from rest, a = 0 at its start t_a) F = f_max·fv(v)·(1 − e^{−(t − t_a)/τr}),
    fv = 1 − max(v, 0)/v_max; after the pull (release, from t_b) the concentric law fades,
    F = f_max·fv(v)·a_b·e^{−(t − t_b)/τf} with a_b = 1 − e^{−(t_b − t_a)/τr}: the force is
    continuous at both switches. Each sample is the law at its own state and time, so they
    agree to round-off (a few ulp of exp and the products: 1e-12 relative). τr = 0.1 s is
    of the order of the time to peak force of a fast leg press or squat (the rate of force
    development over 0-100 ms, Maffiuletti et al. 2016, Eur J Appl Physiol 116:1091)."""
    rise, fall = 0.1, 0.05
    person = Person(reps=1, brake_onset=0.5, force_rise_time=rise, force_fall_time=fall)
    traj = simulate(SQUAT, person, Simulation(t_end=1.5))
    a, b, _ = traj.meta["rep_spans"][0]
    t, v, F = traj.t, traj.v, traj.force_user
    fv = 1.0 - np.maximum(v, 0.0) / person.v_max
    con = slice(a, b)
    np.testing.assert_allclose(F[con], person.f_max * fv[con] * (1.0 - np.exp(-(t[con] - t[a]) / rise)),
                               rtol=1e-12, atol=1e-9)
    a_b = 1.0 - np.exp(-(t[b] - t[a]) / rise)
    release = np.flatnonzero(traj.x[b:] > person.brake_onset * SQUAT.strap_length)
    rel = slice(b, b + int(release[-1]))                # until the brake takes over
    assert rel.stop - rel.start > 10
    np.testing.assert_allclose(F[rel], person.f_max * fv[rel] * a_b * np.exp(-(t[rel] - t[b]) / fall),
                               rtol=1e-12, atol=1e-9)
    # and without them the force jumps: f_max at once, 0 at once after the pull
    at_once = simulate(SQUAT, Person(reps=1, brake_onset=0.5), Simulation(t_end=1.5))
    a0, b0, _ = at_once.meta["rep_spans"][0]
    assert at_once.force_user[a0] == pytest.approx(Person().f_max) and at_once.force_user[b0 + 1] == 0.0
    assert F[a] == 0.0 and F[b] > 0.5 * person.f_max * a_b
