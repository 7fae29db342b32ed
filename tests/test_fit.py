"""Fitting I, b, τ_c: recovery from synthetic measurements, spin-down closed forms,
refusal of what the data cannot identify, the trace reader's checks and the command.

The data are never made by the fit's own forward model (the held-input reference on
a 2 ms grid with the torque interpolated): they come from MuJoCo (`simulate`, RK4 with
the torque at its stage times) or from the exact closed-form reference at the sample
times, then are sampled slower than the model's step, quantized and/or made noisy.
"""

import json

import numpy as np
import pytest

from flywheel_mj import cli
from flywheel_mj.config import load_config
from flywheel_mj.driver import simulate
from flywheel_mj.fit import (exponential_fit, fit_trace, initial_guess, linear_fit, make_trace,
                             read_trace)
from flywheel_mj.params import Device, ParameterError, Simulation
from flywheel_mj.profiles import seed_workout
from flywheel_mj.reference import coastdown, solve, stop_time

#: Fits over the ODE: slow (still part of the default run).
pytestmark = pytest.mark.slow

TRUTH = Device()                     # I = 0.18 kg m², b = 0.03 N m s, τ_c = 0.02 N m
RIGID = ("inertia", "damping", "friction")


@pytest.fixture
def commands(monkeypatch):
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("flywheel_mj.fit.command",))


def assert_within_intervals(result, truth=TRUTH, names=RIGID):
    for n in names:
        e = result.estimates[n]
        assert e.identifiable, e.reason
        assert e.low <= getattr(truth, n) <= e.high, (n, e)


@pytest.fixture(scope="module")
def mujoco_workout():
    """The seed workout and a coast to rest, 25 s, simulated by MuJoCo at dt = 1 ms."""
    return simulate(TRUTH, seed_workout(), Simulation(dt=1e-3, t_end=25.0))


def test_recovers_rigid_parameters_from_noisy_mujoco_data(mujoco_workout):
    # 100 Hz (10 steps of dt), tachometer noise σ = 0.02 rad/s, seeded.
    tr = mujoco_workout
    t, w, tau = tr.t[::10], tr.omega[::10], tr.tau_user[::10]
    w = w + np.random.default_rng(0).normal(0.0, 0.02, w.size)
    res = fit_trace(make_trace(t, omega=w, tau=tau), params=RIGID, base=Device(inertia=1.0))
    assert_within_intervals(res)
    # the residual is the noise (σ = 0.02, n = 2501: its RMS within ±5% of σ)
    assert res.residual_rms == pytest.approx(0.02, rel=0.05)
    # intervals as narrow as 2501 samples of that noise allow: I and b to 0.1%, τ_c to 1%
    for n, rel in (("inertia", 1e-3), ("damping", 1e-3), ("friction", 1e-2)):
        e = res.estimates[n]
        assert (e.high - e.low) / 2 < rel * getattr(TRUTH, n)


def test_encoder_angle_sampled_slower_than_dt():
    # exact closed-form reference at 50 Hz, an encoder of 1024 counts/rev (floor), no noise
    # but quantization (q/√12 = 1.8e-3 rad RMS): the fit of θ recovers all three.
    t = np.arange(0, 1501) * 0.02                       # 30 s: at rest from t = 26.0 s
    ref = solve(TRUTH, seed_workout(), t)
    q = 2 * np.pi / 1024
    theta = np.floor(ref.theta / q) * q
    res = fit_trace(make_trace(t, theta=theta, tau=seed_workout()(t)), params=RIGID)
    assert res.signal == "theta"
    assert_within_intervals(res)
    assert res.residual_rms == pytest.approx(q / np.sqrt(12), rel=0.1)
    # the linear torque interpolation misses (Δt·π/T)²/12 of a sine pulse's impulse
    # (8.2e-5 at Δt = 20 ms, T = 2 s); the estimate counts kinks too: about twice that
    err = res.extra["torque_interpolation_error_rel"]
    assert 1.5 * (0.02 * np.pi / 2) ** 2 / 12 < err < 2.5 * (0.02 * np.pi / 2) ** 2 / 12
    assert res.extra["dropped_trailing_samples"] > 0     # the wheel ends at rest


def test_spin_down_closed_forms_are_exact_in_their_limits():
    t = np.arange(0, 2001) * 0.005
    _, w = coastdown(t, inertia=0.18, damping=0.03, friction=0.0, omega0=30.0)
    k, w0 = exponential_fit(t, w)                       # viscous only: ω0·exp(−bt/I)
    assert k == pytest.approx(0.03 / 0.18, rel=1e-12) and w0 == pytest.approx(30.0, rel=1e-12)
    _, w = coastdown(t, inertia=0.18, damping=0.0, friction=0.02, omega0=30.0)
    c, w0 = linear_fit(t, w)                            # Coulomb only: ω0 − τ_c t/I
    assert c == pytest.approx(0.02 / 0.18, rel=1e-12) and w0 == pytest.approx(30.0, rel=1e-12)


@pytest.mark.parametrize("dt", [0.01, 0.002])
def test_spin_down_first_guess_has_the_trapezoid_error(dt):
    # Both losses, to rest and beyond. The integral regression ω = ω0 − k∫ω − c·t is exact
    # but for the trapezoid rule: relative error (k·dt)²/12 with k = b/I.
    t = np.arange(0, int(round(30 / dt)) + 1) * dt
    _, w = coastdown(t, inertia=0.18, damping=0.03, friction=0.02, omega0=30.0)
    g = initial_guess(make_trace(t, omega=w), ("damping", "friction"), TRUTH)
    tol = 1.5 * (0.03 / 0.18 * dt) ** 2 / 12
    assert g["damping"] == pytest.approx(0.03, rel=tol)
    assert g["friction"] == pytest.approx(0.02, rel=tol)
    assert g["omega0"] == pytest.approx(30.0, rel=tol)


def test_spin_down_from_an_encoder_recovers_damping_and_friction():
    # 50 Hz, 2048 counts/rev, from 30 rad/s to rest (t* = 23 s) and 7 s at rest
    assert stop_time(inertia=0.18, damping=0.03, friction=0.02, omega0=30.0) < 23.0
    t = np.arange(0, 1501) * 0.02
    theta, _ = coastdown(t, inertia=0.18, damping=0.03, friction=0.02, omega0=30.0)
    q = 2 * np.pi / 2048
    res = fit_trace(make_trace(t, theta=np.floor(theta / q) * q), params=("damping", "friction"))
    assert res.spin_down and res.fixed == {"inertia": 0.18}
    assert_within_intervals(res, names=("damping", "friction"))


def test_refuses_friction_without_low_speed_data():
    # 2 s of a spin-down from 30 rad/s: viscous torque ≈ 0.9 N m, Coulomb 0.02 N m, and its
    # linear decay indistinguishable from the exponential's curvature over 2 s
    t = np.arange(0, 201) * 0.01
    _, w = coastdown(t, inertia=0.18, damping=0.03, friction=0.02, omega0=30.0)
    w = w + np.random.default_rng(3).normal(0.0, 0.05, w.size)
    res = fit_trace(make_trace(t, omega=w), params=("damping", "friction"))
    f = res.estimates["friction"]
    assert not f.identifiable and f.value is None and "not identifiable" in f.reason
    assert "low speed" in f.reason
    assert res.estimates["damping"].identifiable
    assert res.device.friction == TRUTH.friction        # not replaced by a number


def test_refuses_inertia_from_a_spin_down():
    # no torque: scaling I, b, τ_c together leaves ω(t) unchanged (rank-deficient Jacobian)
    t = np.arange(0, 1001) * 0.02
    _, w = coastdown(t, inertia=0.18, damping=0.03, friction=0.02, omega0=30.0)
    res = fit_trace(make_trace(t, omega=w + np.random.default_rng(4).normal(0, 0.02, w.size)),
                    params=RIGID)
    for n in RIGID:
        assert not res.estimates[n].identifiable
        assert "--inertia" in res.estimates[n].reason
    assert res.estimates["omega0"].identifiable           # the start speed still is


def test_fit_command_reads_a_trajectory_csv_as_is(tmp_path, capsys, commands):
    tr = simulate(TRUTH, seed_workout(), Simulation(dt=1e-3, t_end=12.0))
    csv_path = tmp_path / "trajectory.csv"
    tr.to_csv(csv_path)
    out, cfg = tmp_path / "fit", tmp_path / "fitted.toml"
    assert cli.main(["fit", str(csv_path), "--out", str(out), "--write-config", str(cfg)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["fit.png", "summary.json"]
    summary = json.loads((out / "summary.json").read_text())
    # noise-free MuJoCo data, its events located: what is left is each parameter's share of
    # a tiny mismatch, least for the inertia that every rep shows (measured 2.0e-7, 1.3e-6,
    # 2.0e-5), held to about 5 times that
    bounds = {"inertia": 1e-6, "damping": 1e-5, "friction": 1e-4}
    for n in RIGID:
        assert summary["fit"]["estimates"][n]["value"] == pytest.approx(getattr(TRUTH, n), rel=bounds[n])
    fitted = load_config(cfg)
    assert fitted.device.inertia == pytest.approx(0.18, rel=bounds["inertia"])
    assert "inertia" in capsys.readouterr().out


def test_units_in_the_header_are_converted(tmp_path):
    t = np.arange(0, 51) * 0.02
    _, w = coastdown(t, inertia=0.18, damping=0.03, friction=0.02, omega0=30.0)
    path = tmp_path / "rpm.csv"
    rows = "\n".join(f"{1000 * a:.6f},{b * 60 / (2 * np.pi):.9f},0" for a, b in zip(t, w))
    path.write_text("# a comment\ntime [ms],speed (rpm),torque [N m]\n" + rows + "\n")
    trace = read_trace(path)
    assert np.allclose(trace.t, t) and np.allclose(trace.omega, w, rtol=1e-8)
    assert not trace.has_torque


@pytest.mark.parametrize("text,needle", [
    ("t,omega\n0,1\n0.1,0.9\n0.2,0.8\n", "too few"),
    ("t,omega\n0,1\n0.2,0.9\n0.1,0.8\n0.3,0.7\n0.4,0.6\n", "increase strictly"),
    ("t,omega\n0,1\n0.1,nan\n0.2,0.8\n0.3,0.7\n0.4,0.6\n", "NaN"),
    ("t,omega\n0,1\n0.1,\n0.2,0.8\n0.3,0.7\n0.4,0.6\n", "not a number"),
    ("t,torque\n0,1\n0.1,2\n", "no omega or theta"),
    ("t,omega [furlong/fortnight]\n0,1\n0.1,2\n", "unit"),
])
def test_bad_traces_exit_2_with_one_line(tmp_path, capsys, commands, text, needle):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    out = tmp_path / "out"
    assert cli.main(["fit", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err and err.startswith("flywheel-mj: error:")
    assert not out.exists()


@pytest.mark.parametrize("argv,needle", [
    (["--params", "inertia,strap_stiffness"], "strap"),
    (["--params", "damping,damping"], "distinct"),
    (["--params", "damping", "--damping", "0.1"], "fitted"),
    (["--inertia", "-1", "--params", "damping"], "inertia"),
])
def test_bad_fit_options_exit_2(tmp_path, capsys, commands, argv, needle):
    t = np.arange(0, 101) * 0.02
    _, w = coastdown(t, inertia=0.18, damping=0.03, friction=0.02, omega0=30.0)
    path = tmp_path / "ok.csv"
    path.write_text("t,omega\n" + "\n".join(f"{a:.17g},{b:.17g}" for a, b in zip(t, w)) + "\n")
    assert cli.main(["fit", str(path), "--out", str(tmp_path / "o"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err


def test_too_few_points_counts_the_start_speed():
    with pytest.raises(ParameterError, match="need at least 5"):
        fit_trace(make_trace([0.0, 0.1, 0.2, 0.3], omega=[3.0, 2.9, 2.8, 2.7], tau=[1, 1, 1, 1]))


# -- the person from per-inertia means (fit --person) ----------------------------------------

PERSON_DEVICE = dict(mode="strap", pulley_radius=0.015, strap_length=0.5, handle_mass=0.2,
                     damping=0.01, friction=0.05, strap_stiffness=2e5, strap_damping=8000.0)


def _person_table(tmp_path, person, inertias, names, sim):
    from flywheel_mj.fit.person import predict
    from flywheel_mj.params import Device
    got = predict(person, Device(**PERSON_DEVICE), np.array(inertias), sim.replace(events="off"), names)
    path = tmp_path / "means.csv"
    rows = ["inertia," + ",".join(names)]
    rows += [f"{i!r}," + ",".join(repr(float(got[n][k])) for n in names) for k, i in enumerate(inertias)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_fit_person_recovers_f_max_and_v_max_from_synthetic_means(tmp_path):
    """Means made by a known person (1900 N, 2.4 m/s) on two wheels, fitted from the
    defaults (2400 N, 3 m/s): recovered within 1%. The model's metrics move in small steps
    where a phase switch crosses a step start (about dt/T_rep ≈ 1e-3 of a rep), so the
    least-squares minimum is flat to ~1e-3 relative: 1% leaves a factor 10."""
    from flywheel_mj.fit.person import fit_person, read_table
    from flywheel_mj.params import Device, Simulation
    from flywheel_mj.person import Person
    sim = Simulation(t_end=4.0)
    truth = Person(reps=3, f_max=1900.0, v_max=2.4)
    path = _person_table(tmp_path, truth, (0.03, 0.08), ("con_mean_power", "peak_handle_speed"), sim)
    fit = fit_person(read_table(path), Device(**PERSON_DEVICE), Person(reps=3), ("f_max", "v_max"), sim)
    est = {e.name: e for e in fit.estimates}
    assert est["f_max"].value == pytest.approx(1900.0, rel=1e-2)
    assert est["v_max"].value == pytest.approx(2.4, rel=1e-2)
    assert all(not e.reason for e in fit.estimates)


def test_fit_person_refuses_a_key_the_table_cannot_fix(tmp_path):
    """The bare force (exercise none) has no body: its body_mass changes nothing, so the fit
    refuses it with the reason (its column of the Jacobian is exactly 0) and fits f_max."""
    from flywheel_mj.fit.person import fit_person, read_table, predict
    from flywheel_mj.params import Device, Simulation
    from flywheel_mj.person import Person
    sim = Simulation(t_end=3.0, events="off")
    dev = Device(**{**PERSON_DEVICE, "handle_mass": 40.0})
    got = predict(Person(reps=2, f_max=2000.0, exercise="none"), dev, np.array([0.03, 0.08]), sim,
                  ("con_peak_force",))
    path = tmp_path / "means.csv"
    path.write_text("inertia,con_peak_force\n" + "".join(
        f"{i!r},{float(v)!r}\n" for i, v in zip((0.03, 0.08), got["con_peak_force"])))
    fit = fit_person(read_table(path), dev, Person(reps=2, exercise="none"), ("f_max", "body_mass"), sim)
    est = {e.name: e for e in fit.estimates}
    assert est["f_max"].value == pytest.approx(2000.0, rel=1e-2) and not est["f_max"].reason
    assert "do not change with it" in est["body_mass"].reason and est["body_mass"].value == 75.0


@pytest.mark.parametrize("text,needle", [
    ("", "needs a header and at least one row"),
    ("inertia,power\n0.05,100\n", "unknown column 'power'"),
    ("con_mean_power\n100\n", "no inertia column"),
    ("inertia,con_mean_power\n0.05,abc\n", "row 2, con_mean_power: not a number ('abc')"),
    ("inertia,con_mean_power\n-1,100\n", "inertia must be in (0, 1000] kg m^2"),
    ("inertia,sd_con_work\n0.05,3\n", "no metric column"),
])
def test_fit_person_bad_table_is_one_line_exit_2(tmp_path, capsys, text, needle):
    from flywheel_mj.cli import main
    path = tmp_path / "t.csv"
    path.write_text(text)
    out = tmp_path / "o"
    assert main(["fit", "--person", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err
    assert not out.exists()
