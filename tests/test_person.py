"""The person as the drive (strap mode): the native closed-loop user of flywheel.input.

A squat-like device: a 15 mm shaft, 0.5 m of strap (k = 2e5 N/m, c = 8000 N s/m), a 0.2 kg
handle that the default person, a 75 kg squatter, loads with 50 kg of moving body, no axle
losses (so every joule is accounted for by the strap's damper and the person). The laws'
closed forms are tested on the bare force (exercise none: no body, no weight held)."""

import mujoco
import numpy as np
import pytest

from flywheel_mj.cli import main
from flywheel_mj.driver import simulate
from flywheel_mj.metrics import session_metrics
from flywheel_mj.model import compile_model, scene_path, strap_config
from flywheel_mj.params import Device, ParameterError, Simulation
from flywheel_mj.person import BRAKE, CONCENTRIC, PERSON_USERDATA, SLOTS, Person

SQUAT = Device(mode="strap", inertia=0.05, pulley_radius=0.015, strap_length=0.5, handle_mass=0.2,
               damping=0.0, friction=0.0, strap_stiffness=2e5, strap_damping=8000.0)
#: for the bare force (exercise none): the handle carries 40 kg itself (a 0.2 kg handle on
#: this strap rings at √(k/m) = 1000 rad/s, beyond RK4's reach at 1 ms)
BARE = SQUAT.replace(handle_mass=40.0)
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
        # p′ = 0 at the farthest point, p = far − ½·r0·u² about it: the nearest sample lies
        # within half a step's turn ω·h/2 of it, so within ⅛·r0·(ω·h)²; held to ½·r0·(ω·h)²
        # (measured 1.9e-5 m against 1.1e-4)
        w = np.max(np.abs(squat.omega[a:b + 1]))
        assert abs(np.max(paid) - far) <= 0.5 * SQUAT.pulley_radius * (w * h) ** 2
        x_max = np.max(squat.x[a:b + 1])  # x = p(θ) + s with p ≤ L + r0: within the stretch
        assert far - 1e-3 * far <= x_max <= far + np.max(squat.stretch[a:b + 1]) + 1e-12
        turn = a + int(np.argmax(paid))
        assert 0 <= b - turn <= 50  # within 50 ms of the turnaround


def test_every_rep_ends_with_the_handle_stopped_in_a_bounded_time(squat):
    """The brake ends when the handle stops (v ≥ 0) or reaches stop_margin, at the first
    step start after either: one step of the brake's deceleration from v = 0 or one step's
    travel from x_stop. Its time is bounded: the brake force is at least firmness × the
    eccentric strength beyond the weight held, F_min = firmness·(f_max − W) (the strength
    E(u) ≥ f_max), and it reaches that after the activation's rise: with the strap taut the
    handle and the wheel (m_eff = m + I/r², constant radius) lose momentum m_eff·|v| at
    F_min or more, so the brake lasts at most 3·τr + m_eff·|v_b|/(F_min·(1 − e^{-3})), v_b
    the speed at the brake's start (the handle alone, with the strap slack, stops sooner)."""
    person, dev = Person(), squat.device
    m_eff = dev.handle_mass + dev.inertia / dev.pulley_radius**2
    f_min = person.brake_firmness * (person.f_max - person.weight)
    h, phase = SIM.dt, squat.meta["phase"]
    for _, b, c in squat.meta["rep_spans"]:
        brake = b + int(np.flatnonzero(phase[b:c] == BRAKE)[0])
        dv = np.max(np.abs(np.diff(squat.v[brake:c + 1]))) + 1e-12
        stopped = -dv <= squat.v[c] and squat.v[c - 1] < 0.0 <= squat.v[c] + dv
        at_stop = squat.x[c] <= person.stop_margin < squat.x[c - 1] + 1e-12
        assert stopped or at_stop, (squat.v[c - 1:c + 1], squat.x[c - 1:c + 1])
        bound = 3 * person.force_rise_time + m_eff * abs(squat.v[brake]) / (f_min * (1 - np.exp(-3)))
        assert (c - brake) * h <= bound, ((c - brake) * h, bound)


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
    model = compile_model(Person().loaded(SQUAT))  # the body on the handle, as the run's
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
    # the body and the eccentric, and the checks against the device
    ("exercise", "bench", "exercise must be one of squat, knee_extension, row, none"),
    ("body_mass", "-1", "body_mass must be finite and in [0, 500] kg"),
    ("eccentric_speed", "0", "eccentric_speed must be finite and in (0, 100] m/s"),
    ("brake_firmness", "0", "brake_firmness must be finite and in (0, 1]"),
    ("reaction_time", "-1", "reaction_time must be finite and in [0, 10] s"),
    ("body_compliance", "-1e-5", "body_compliance must be finite and in [0, 0.01] m/N"),
    ("v_max", "1e-9", "v_max = 1e-09 m/s is too slow for this device"),
    ("f_max", "300", "cannot hold the body"),
    ("strength_curve", "0.9", "the person cannot start the pull"),
])
def test_bad_person_input_is_one_line_exit_2(tmp_path, capsys, key, value, needle):
    out = tmp_path / "out"
    argv = ["simulate", "--set", "mode=strap", "--set", "drive=person", "--set", f"{key}={value}",
            "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and not out.exists()


def test_simulate_compares_the_person_with_its_reference(tmp_path, capsys):
    """`simulate` with the person computes the person's ODE reference (`solve_person` on the
    run's own device) and reports the gap: here `validate`'s scenario "person, squat" (the
    default squatter, two reps, 2.55 s), held there to 1e-6 relative in ω (measured 4.7e-7);
    with agreement = off it is skipped."""
    import json
    sets = ["mode=strap", "drive=person", "inertia=0.05", "pulley_radius=0.015", "strap_length=0.5",
            "damping=0.01", "friction=0.05", "strap_stiffness=2e5", "strap_damping=8000",
            "reps=2", "t_end=2.55"]
    argv = ["simulate", *[a for kv in sets for a in ("--set", kv)], "--out", str(tmp_path / "on")]
    assert main(argv) == 0
    summary = json.loads((tmp_path / "on" / "summary.json").read_text())
    assert 0.0 < summary["agreement_with_ode"]["max_rel_omega"] < 1e-6
    assert "agreement with the ODE" in capsys.readouterr().out
    assert main([*argv[:-1], str(tmp_path / "off"), "--set", "agreement=off"]) == 0
    summary = json.loads((tmp_path / "off" / "summary.json").read_text())
    assert summary["agreement_with_ode"] == {"skipped": "agreement = off: MuJoCo only"}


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
        'handle_mass = 0.2\ndamping = 0.0\nfriction = 0.0\nstrap_stiffness = 2e5\n'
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
    work per rep rises and the peak handle speed falls (the literature's direction; the
    eccentric:concentric ratio, which tends to rise there, doi:10.1080/02640414.2020.1860472,
    peaks at 0.025 kg m² in the model: not asserted)."""
    from flywheel_mj.studies.sweep import run_sweep, trends
    cfg = tmp_path / "squat.toml"
    cfg.write_text(
        '[device]\nmode = "strap"\ninertia = 0.05\npulley_radius = 0.015\nstrap_length = 0.5\n'
        'handle_mass = 0.2\ndamping = 0.0\nfriction = 0.0\nstrap_stiffness = 2e5\n'
        'strap_damping = 8000.0\n[workout]\ndrive = "person"\nreps = 3\n[simulation]\nt_end = 5.0\n')
    result = run_sweep(str(cfg), [], [("inertia", np.array([0.025, 0.05, 0.1]))], workers=1)
    found = trends(result)
    assert "ecc_con_ratio" in result.columns
    assert found["work_per_rep"] == "rises" and found["peak_handle_speed"] == "falls"


@pytest.mark.parametrize("curve", [0.0, 0.4, -0.3])
def test_the_strength_curve_shapes_the_force_over_the_range(curve):
    """At rest at the start (x = 0, v = 0) the person pulls f_max·(1 − c); at a given speed
    the force scales with 1 + c·(2x/L − 1) along the range."""
    person = Person(reps=1, strength_curve=curve, exercise="none", force_rise_time=0.0)
    traj = simulate(BARE, person, Simulation(t_end=3.0))
    assert traj.force_user[0] == pytest.approx(person.f_max * (1.0 - curve), rel=1e-12)
    a, b, _ = traj.meta["rep_spans"][0]
    k = a + (b - a) // 2
    fv = 1.0 - traj.v[k] / person.v_max
    shape = 1.0 + curve * (2.0 * traj.x[k] / BARE.strap_length - 1.0)
    assert traj.force_user[k] == pytest.approx(person.f_max * fv * shape, rel=1e-12)
    # past the strap's end the curve holds its value at x = L, and past the farthest point
    # L + r0 (only the stretch takes the handle there) the push tapers, 1 − (x − L − r0)/r0
    L, r0 = BARE.strap_length, BARE.pulley_radius
    con = np.arange(a, b)
    out = con[(traj.x[con] > L) & (traj.v[con] > 0)]
    assert out.size and np.max(traj.x[out]) > L + r0
    reach = np.clip(1.0 - (traj.x[out] - L - r0) / r0, 0.0, 1.0)
    expect = person.f_max * (1.0 - traj.v[out] / person.v_max) * (1.0 + curve) * reach
    np.testing.assert_allclose(traj.force_user[out], expect, rtol=1e-12, atol=1e-9)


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
    person = Person(reps=1, brake_onset=0.5, force_rise_time=rise, force_fall_time=fall,
                    exercise="none")
    traj = simulate(BARE, person, Simulation(t_end=1.5))
    a, b, _ = traj.meta["rep_spans"][0]
    t, v, F = traj.t, traj.v, traj.force_user
    fv = 1.0 - np.maximum(v, 0.0) / person.v_max
    # (and the reach past the farthest point, 1 − (x − L − r0)/r0: the strength curve test)
    fv = fv * np.clip(1.0 - (traj.x - BARE.strap_length - BARE.pulley_radius) / BARE.pulley_radius, 0.0, 1.0)
    con = slice(a, b)
    np.testing.assert_allclose(F[con], person.f_max * fv[con] * (1.0 - np.exp(-(t[con] - t[a]) / rise)),
                               rtol=1e-12, atol=1e-9)
    a_b = 1.0 - np.exp(-(t[b] - t[a]) / rise)
    release = np.flatnonzero(traj.x[b:] > person.brake_onset * BARE.strap_length)
    rel = slice(b, b + int(release[-1]))                # until the brake takes over
    assert rel.stop - rel.start > 10
    np.testing.assert_allclose(F[rel], person.f_max * fv[rel] * a_b * np.exp(-(t[rel] - t[b]) / fall),
                               rtol=1e-12, atol=1e-9)
    # and without them the force jumps: f_max at once, 0 at once after the pull
    at_once = simulate(BARE, Person(reps=1, brake_onset=0.5, exercise="none", force_rise_time=0.0,
                                     force_fall_time=0.0), Simulation(t_end=1.5))
    a0, b0, _ = at_once.meta["rep_spans"][0]
    assert at_once.force_user[a0] == pytest.approx(Person().f_max) and at_once.force_user[b0 + 1] == 0.0
    assert F[a] == 0.0 and F[b] > 0.0


# -- the body, the eccentric and the defaults (issue: a person who moves like one) ----------

def test_the_body_rides_on_the_handle_and_its_weight_is_held():
    """A squatter of 75 kg: 0.67 of the body moves with the handle (the model's handle body
    carries it) and the legs hold 0.75 of its weight along the pull, so at rest at the start
    (x = 0, v = 0, the force at once) the strap gets f_max·(1 − c) − W; a row holds none."""
    from flywheel_mj.exercise import EXERCISES, STANDARD_GRAVITY
    for name in ("squat", "row"):
        person = Person(reps=1, exercise=name, body_mass=75.0, force_rise_time=0.0)
        ex = EXERCISES[name]
        traj = simulate(SQUAT, person, Simulation(t_end=0.01))
        assert traj.device.handle_mass == SQUAT.handle_mass + ex.moving_fraction * 75.0
        model = compile_model(traj.device)
        assert model.body_mass[model.body("handle").id] == traj.device.handle_mass
        weight = ex.weight_fraction * 75.0 * STANDARD_GRAVITY
        assert person.weight == pytest.approx(weight, rel=1e-15)
        assert traj.force_user[0] == pytest.approx(
            person.f_max * (1.0 - ex.strength_curve) - weight, rel=1e-12)


def test_the_body_gives_in_series_with_the_strap():
    """`body_compliance` C in series with the strap: the run's strap is k' = 1/(1/k + C) with
    the strap's time constant, c'/k' = c/k (one spring-damper, exactly), what the compiled
    model and the plugin carry; a rigid body (C = 0) or no moving body (exercise none) leaves
    the device's strap; a model of the bare strap with the body's mass is refused."""
    person = Person(reps=1)
    k, c, C = SQUAT.strap_stiffness, SQUAT.strap_damping, person.body_compliance
    run = person.loaded(SQUAT)
    assert run.strap_stiffness == pytest.approx(1.0 / (1.0 / k + C), rel=1e-15)
    assert run.strap_damping / run.strap_stiffness == pytest.approx(c / k, rel=1e-15)
    assert run.handle_mass == SQUAT.handle_mass + person.moving_mass
    for same in (Person(body_compliance=0.0), Person(exercise="none")):
        loaded = same.loaded(SQUAT)
        assert (loaded.strap_stiffness, loaded.strap_damping) == (k, c)
    model = compile_model(run)
    assert float(strap_config(model)["stiffness"]) == run.strap_stiffness
    bare = compile_model(SQUAT.replace(handle_mass=run.handle_mass))
    with pytest.raises(ParameterError, match="in series with the person's body"):
        simulate(SQUAT, person, Simulation(t_end=0.01), model=bare)


def test_a_handle_that_rings_on_the_bodys_give_still_ends_its_reps():
    """On the lightest wheel (0.0125 kg m²) the wheel cannot turn the 50 kg body round and
    the let-go handle rings about a standstill on the body's give: the waits fire on headway
    (1% of the range in the reaction time), not on speed, so all 7 reps end in 20 s (with a
    speed threshold it was 1 of 7); and the reference's law, replaying the run, decides the
    same phases (a reaction time of 0.2005 s ends between step starts: one ending on a step
    start is a tie that the samples' k·dt and MuJoCo's accumulated time break either way)."""
    from flywheel_mj.reference.person import PersonLaw
    dev = SQUAT.replace(inertia=0.0125, damping=0.01, friction=0.05)  # the inertia study's
    person = Person(reaction_time=0.2005)
    traj = simulate(dev, person, Simulation(t_end=20.0))
    assert traj.meta["reps_completed"] == 7
    law = PersonLaw(person, person.loaded(dev))
    phases = []
    for k in range(len(traj.t) - 1):
        law.decide(float(traj.t[k]), float(traj.x[k]), float(traj.v[k]))
        phases.append(law.phase)
    assert np.array_equal(np.array(phases), traj.meta["phase"])


def test_the_eccentric_strength_rises_with_the_lengthening_speed():
    """A brake at full strength (firmness 1, from the turnaround) on the bare force: at each
    brake sample below the plan... the force is f_max·E(u), E(u) = ecc − (ecc − 1)·v_e/(v_e + u)
    at the lengthening speed u = −v, wherever the plan asks for more (here: everywhere, the
    firmness is 1)."""
    person = Person(reps=1, exercise="none", brake_firmness=1.0, brake_onset=1.0,
                    force_rise_time=0.0, force_fall_time=0.0, eccentric_factor=1.5,
                    eccentric_speed=0.4)
    traj = simulate(BARE, person, Simulation(t_end=2.0))
    phase = traj.meta["phase"]
    brake = np.flatnonzero((phase == BRAKE) & (traj.v[:-1] < 0))
    assert brake.size > 10
    u = -traj.v[brake]
    e = person.eccentric_factor - (person.eccentric_factor - 1) * person.eccentric_speed / (
        person.eccentric_speed + u)
    np.testing.assert_allclose(traj.force_user[brake], person.f_max * e, rtol=1e-12)
    assert np.ptp(e) > 0.1   # the speed changed the strength


def test_a_slow_person_is_refused_when_the_wheel_cannot_turn_the_strap_round():
    """v_max so small that the wheel's kinetic energy at the pull's end, ½·(I + m·r0²)·
    (v_top/r0)², cannot pay the Coulomb friction π·τ_c of the anchor's half turn: refused,
    with the least v_max accepted; at that least value (× 1.01) it is accepted."""
    dev = Device(mode="strap")
    with pytest.raises(ParameterError, match=r"v_max = 1e-09 m/s is too slow .* accepted v_max > "):
        Person(v_max=1e-9).check_device(dev)
    try:
        Person(v_max=1e-9).check_device(dev)
    except ParameterError as err:
        least = float(str(err).rsplit(">", 1)[1].split()[0])
    Person(v_max=1.01 * least).check_device(dev)
    with pytest.raises(ParameterError, match="too slow"):
        Person(v_max=0.99 * least).check_device(dev)
    with pytest.raises(ParameterError, match="cannot hold the body"):
        Person(f_max=500.0, body_mass=75.0)
    # and the strength at the range's start, f_max·(1 − c), must beat the weight held
    with pytest.raises(ParameterError, match="cannot start the pull"):
        Person(strength_curve=0.8).check_device(dev)        # 480 N against 552 N
    Person(strength_curve=0.7).check_device(dev)            # 720 N


@pytest.fixture(scope="module")
def default_person():
    """`flywheel-mj simulate --set mode=strap --set drive=person` on the package's defaults."""
    return simulate(Device(mode="strap"), Person(reps=4), Simulation(t_end=6.0))


def test_the_default_person_never_outruns_v_max(default_person):
    assert default_person.meta["reps_completed"] == 4
    assert np.max(np.abs(default_person.v)) < Person().v_max


def test_the_default_persons_range_is_the_straps_and_the_anchors_half_turn(default_person):
    """Each rep's farthest handle position is the strap's farthest point L + r0 plus the
    strap's stretch there (k = 2e4 N/m: the stretch s = T/k at the rep's peak tension)."""
    traj, dev = default_person, default_person.device
    far = dev.strap_length + dev.pulley_radius
    for a, _, c in traj.meta["rep_spans"]:
        x_max = np.max(traj.x[a:c])
        assert far - 1e-3 <= x_max <= far + np.max(traj.stretch[a:c]) + 1e-12


def test_the_default_persons_concentric_power_is_hundreds_of_watts(default_person):
    """Of the order of hundreds of watts, as flywheel squats are (belt squat at 0.07 kg m²:
    449-484 W concentric, doi:10.1519/JSC.0000000000005357)."""
    reps = [r.person for r in session_metrics(default_person).reps]
    assert all(100.0 < r.con_mean_power < 1000.0 for r in reps)


def test_the_phases_and_person_blocks_give_one_number_per_metric(default_person):
    """A person's rep: the strap phases' durations and powers are the person's own."""
    for r in session_metrics(default_person).reps:
        ph, p = r.phases, r.person
        assert (ph.concentric_peak_power, ph.concentric_mean_power, ph.eccentric_peak_power,
                ph.eccentric_mean_power, ph.peak_power_ratio) == (
            p.con_peak_power, p.con_mean_power, p.ecc_peak_power, p.ecc_mean_power, p.ecc_con_ratio)
        assert ph.concentric_duration + ph.eccentric_duration == pytest.approx(p.rep_duration, rel=1e-12)


def test_a_wheel_that_stalls_at_the_turnaround_still_ends_every_rep():
    """A light wheel (0.0125 kg m²) with the kink: the wheel stops at the dead point θ_end
    with the person still pushing against the stretched strap, the handle standing at its far
    end (before the reaction time, 0 of 7 reps completed in 20 s here: the pull waited for
    v < 0 for ever). With no headway (1% of the range) for the reaction time, the person lets
    go; a released handle that makes no headway in as long ends the rep: every rep ends. A rigid body (body_compliance 0): with the body's give the released
    handle leaves the stalled wheel with a slack strap and coasts in at 0.12 m/s, which is
    headway (no wait fires): that rep ends at the brake onset, 3 s later."""
    dev = SQUAT.replace(inertia=0.0125, turnaround="kink", damping=0.01, friction=0.05)
    traj = simulate(dev, Person(reps=3, body_compliance=0.0), Simulation(t_end=8.0))
    assert traj.meta["reps_completed"] == 3
    # without the waits (a reaction time longer than the run) the first pull never ends
    stuck = simulate(dev, Person(reps=3, reaction_time=10.0, body_compliance=0.0), Simulation(t_end=8.0))
    assert stuck.meta["reps_completed"] == 0


def test_a_sweep_over_the_exercise(tmp_path):
    """`--vary exercise=squat,row`: one point per exercise, named in the grid; the squat's
    50 kg of moving body makes its pull slower than the row's 9 kg."""
    from flywheel_mj.studies.sweep import parse_vary, run_sweep
    cfg = tmp_path / "x.toml"
    cfg.write_text('[device]\nmode = "strap"\ninertia = 0.05\npulley_radius = 0.015\nstrap_length = 0.5\n'
                   'handle_mass = 0.2\nstrap_stiffness = 2e5\nstrap_damping = 8000.0\n'
                   '[workout]\ndrive = "person"\nreps = 2\n[simulation]\nt_end = 3.0\n')
    result = run_sweep(str(cfg), [], [parse_vary("exercise=squat,row")], workers=1)
    assert list(result.grid[:, 0]) == ["squat", "row"]
    speed = result.rows[:, list(result.columns).index("peak_handle_speed")]
    assert speed[0] < speed[1]
    with pytest.raises(ParameterError, match="--vary exercise takes distinct names from squat"):
        parse_vary("exercise=squat,bench")
