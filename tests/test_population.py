"""Populations: the vectorized path against MuJoCo and the exact ODE, fatigue and braking in
the population's metrics, seeding and determinism across workers and Dask, bad input."""

import json

import numpy as np
import pytest

from flywheel_mj.cli import main
from flywheel_mj.config import load_config
from flywheel_mj.workout import build_profile
from flywheel_mj.driver import simulate
from flywheel_mj.metrics import session_metrics
from flywheel_mj.params import USER_FORCE_RANGE, USER_TORQUE_RANGE, Device, ParameterError, Simulation
from flywheel_mj.reference import solve
from flywheel_mj.metrics import BatchMetrics, metric_columns, metric_row
from flywheel_mj.studies.fast import InputBatch, run_batch
from flywheel_mj.studies.parallel import SKETCH_ALPHA, Summary
from flywheel_mj.studies.population import (PopulationSpec, disagreement_tolerance, load_population,
                                            reversals, run_bank, run_population, user_values)

SEED_LIKE = dict(profile="sine", amplitude=1.8, rep_duration=2.0, reps=3, rest=0.5)
USERS = [
    SEED_LIKE,
    dict(SEED_LIKE, fatigue_per_rep=0.1, noise_std=0.05, noise_lf_std=0.03, noise_seed=4),
    dict(SEED_LIKE, amplitude=1.0, rep_duration=1.5, rest=1.0, brake_amplitude=1.5, brake_duration=1.0),
    dict(SEED_LIKE, fatigue_rate=0.2, recovery_rate=0.1, brake_amplitude=0.5, brake_duration=0.4),
]
FV_USERS = [dict(SEED_LIKE, drive="force_velocity", omega_max=20.0),
            dict(SEED_LIKE, amplitude=0.5, rep_duration=1.0, rest=1.5, brake_amplitude=0.5,
                 brake_duration=1.0, drive="force_velocity", omega_max=10.0)]


def _fast(profiles, device, sim, *, bank=False):
    batch = InputBatch.from_profiles(profiles, sim.t_end)
    metrics = BatchMetrics(batch.windows(), sim, device.inertia)
    omega = None if bank else run_batch(batch, device, sim, metrics, keep_omega=True)
    if bank:
        run_bank(batch, device, sim, metrics)
    return batch, omega, metrics.result()


def test_vectorized_inputs_equal_the_profiles():
    """Every layer (pulses, per-rep fatigue, fatigue state, braking, white and low-frequency
    noise) evaluated across users equals each user's own profile to round-off (NumPy's sin
    takes other code paths on 2-D arrays: 1 ulp)."""
    users = [dict(u, rest=u["rest"] + 0.1 * i, rep_duration=u["rep_duration"] - 0.05 * i)
             for i, u in enumerate(USERS)]
    profiles = [build_profile(u) for u in users]
    t = np.arange(8001) * 1e-3
    u = InputBatch.from_profiles(profiles, 8.0)(t)
    for i, p in enumerate(profiles):
        np.testing.assert_allclose(u[:, i], p(t), rtol=1e-14, atol=1e-15)
    trap = [build_profile(dict(SEED_LIKE, profile="trapezoid", rise=0.1 * i, fall=0.3)) for i in range(3)]
    np.testing.assert_allclose(InputBatch.from_profiles(trap, 8.0)(t)[:, 2], trap[2](t), rtol=1e-14, atol=1e-15)


def test_fast_path_steps_each_user_as_the_one_user_reference():
    """Both take `HeldStep` (whose exactness `test_reference.py` checks against the
    continuous solver on the staircase); here, users stepped together, each stopping,
    sticking and reversing at its own steps (high friction, braking that turns the wheel
    back, a different noise each), are each the one-user held reference bit for bit: the
    batch's masks and scatters mix no users."""
    dev = Device(friction=0.3)
    sim = Simulation(t_end=12.0, input="held")
    profiles = [build_profile(dict(profile="sine", amplitude=a, rep_duration=1.0, reps=3, rest=2.5,
                                   brake_amplitude=1.5, brake_duration=1.0, noise_std=0.3,
                                   noise_seed=seed)) for a, seed in ((1.0, 1), (0.8, 2), (1.2, 3))]
    _, omega, _ = _fast(profiles, dev, sim)
    for j, p in enumerate(profiles):
        ref = solve(dev, p, sim.times, input="held", dt=sim.dt)
        assert np.count_nonzero(ref.omega == 0.0) > 1000 and reversals(ref.omega) >= 2
        np.testing.assert_array_equal(omega[:, j], ref.omega)


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_fast_path_agrees_with_mujoco_within_the_derived_tolerance(integrator):
    """ω at every sample within `disagreement_tolerance`: with the events located, the
    round-off of the run's steps (4·n·ε·ω_peak; measured with RK4 1.5e-13 to 3e-12 rad/s
    through the users' reversals) and Euler's first-order error; with the fixed step, the
    reversals' 2τ_c·h/I each as well, which the fixed step needs."""
    dev, sim = Device(), Simulation(integrator=integrator, input="held")
    profiles = [build_profile(u) for u in USERS]
    batch, omega, rows = _fast(profiles, dev, sim)
    tau_max = np.abs(batch(sim.times)).max(axis=0)
    for j, p in enumerate(profiles):
        traj = simulate(dev, p, sim)
        diff = np.abs(omega[:, j] - traj.omega).max()
        tol = disagreement_tolerance(dev, sim, tau_max=tau_max[j], omega_peak=np.abs(omega[:, j]).max(),
                                     reversals=reversals(omega[:, j]))
        assert diff <= tol, (j, diff, tol)
        if integrator == "rk4" and reversals(omega[:, j]) > 0:   # the fixed step needs its terms
            off = simulate(dev, p, sim.replace(events="off"))
            fixed = disagreement_tolerance(dev, sim.replace(events="off"), tau_max=tau_max[j],
                                           omega_peak=np.abs(omega[:, j]).max(),
                                           reversals=reversals(omega[:, j]))
            assert tol < np.abs(omega[:, j] - off.omega).max() <= fixed, j
        ref = metric_row(session_metrics(traj), 3)
        np.testing.assert_allclose(rows[j], ref, rtol=20 * tol / np.abs(omega[:, j]).max(), atol=1e-9)


def test_input_range_is_the_mjcf_actuators_and_both_paths_refuse_beyond_it():
    from flywheel_mj.model import USER_TORQUE, compile_model
    model = compile_model(Device())
    assert tuple(model.actuator_ctrlrange[model.actuator(USER_TORQUE).id]) == USER_TORQUE_RANGE
    assert tuple(model.actuator_ctrlrange[model.actuator("user_force").id]) == USER_FORCE_RANGE
    sim = Simulation(integrator="euler", input="held", t_end=0.5)
    with pytest.raises(ParameterError, match=r"amplitude must be finite and in \[-1000, 1000\] N m"):
        build_profile(dict(SEED_LIKE, amplitude=1500.0))  # the config refuses it first
    from flywheel_mj.profiles import make_profile
    profiles = [make_profile("sine", amplitude=1500.0, rep_duration=2.0, reps=3, rest=0.5)]
    for bank in (False, True):
        with pytest.raises(ParameterError, match=r"amplitude: the user input must stay within \[-1000, 1000\] N m"):
            _fast(profiles, Device(), sim, bank=bank)
    with pytest.raises(ParameterError, match=r"amplitude: the user input must stay within \[-1000, 1000\] N m"):
        simulate(Device(), profiles[0], sim)


def test_mujoco_bank_equals_simulate():
    """Users stepped together in one bank model = each one in `simulate` (held input), the
    force-velocity drive included: round-off only."""
    # the bank takes MuJoCo's fixed step (events are not located there: README)
    dev, sim = Device(), Simulation(integrator="rk4", input="held", t_end=4.0, events="off")
    for group in (USERS[:3], FV_USERS):
        profiles = [build_profile(u) for u in group]
        _, _, rows = _fast(profiles, dev, sim, bank=True)
        for j, p in enumerate(profiles):
            ref = metric_row(session_metrics(simulate(dev, p, sim)), 3)
            # round-off only (measured 3.5e-15 relative, 9e-14 absolute)
            np.testing.assert_allclose(rows[j], ref, rtol=1e-13, atol=1e-12)


def test_fatigue_lowers_each_reps_peak_power_in_the_population():
    """Reps that start from rest (b and τ_c stop the wheel in the rests): with per-rep fatigue
    or the fatigue state each rep's peak power is lower than the one before; without, equal."""
    dev, sim = Device(damping=0.5, friction=0.1), Simulation(t_end=20.0, input="held")
    base = dict(SEED_LIKE, reps=4, rest=3.0)
    profiles = [build_profile(base), build_profile(dict(base, fatigue_per_rep=0.08)),
                build_profile(dict(base, fatigue_rate=0.1, recovery_rate=0.02))]
    _, omega, rows = _fast(profiles, dev, sim)
    peaks = rows[:, [metric_columns(4).index(f"rep{r}_peak_power") for r in range(1, 5)]]
    starts = [int(round(s / sim.dt)) for s in (2.0 + 3.0 * np.arange(1, 4) + 2.0 * np.arange(0, 3))]
    assert np.all(omega[starts] == 0.0)
    np.testing.assert_allclose(peaks[0], peaks[0, 0], rtol=1e-14)   # round-off (measured 6.7e-16)
    for row in peaks[1:]:
        assert np.all(np.diff(row) < 0)
    ratio = peaks[1, 1:] / peaks[1, :-1]
    np.testing.assert_allclose(ratio, 0.92**2, rtol=1e-2)  # P ∝ τ·ω ∝ τ² from rest (but for τ_c)


def test_braking_returns_energy_and_slows_the_wheel_faster_than_coasting():
    dev, sim = Device(), Simulation(t_end=4.0, input="held")
    one = dict(SEED_LIKE, reps=1, rest=0.0)
    coast, brake = (build_profile(one), build_profile(dict(one, brake_amplitude=0.8, brake_duration=1.0)))
    batch, omega, _ = _fast([coast, brake], dev, sim)
    tau = batch(sim.times)
    window = (sim.times > 2.0) & (sim.times < 3.0)
    assert np.min(tau[window, 1] * omega[window, 1]) < -1.0      # W: the user takes energy back
    assert np.all(tau[window, 0] * omega[window, 0] == 0.0)
    k = int(round(3.0 / sim.dt))
    # Both slip forward (same Coulomb torque): I·dΔω/dt = τ_brake − b·Δω, so the braked wheel
    # is slower by the brake's impulse, damped: Δω(3 s) = ∫ τ_brake(t)·e^{−b(3 − t)/I} dt / I,
    # the held torque of each step times the decay's exact integral over it: round-off
    # (a left sum of the decay was off by b·h/(2I) = 8.3e-5)
    t, c, h = sim.times[:k], dev.damping / dev.inertia, sim.dt
    decay = np.exp(-c * (3.0 - t - h)) * -np.expm1(-c * h) / c
    expected = np.sum((tau[:k, 0] - tau[:k, 1]) * decay) / dev.inertia
    assert omega[k, 0] - omega[k, 1] == pytest.approx(expected, rel=1e-10)
    decel = (omega[int(round(2.0 / sim.dt))] - omega[k]) / 1.0   # mean over the braking phase, rad/s²
    assert decel[1] > decel[0] + 2.0


def test_same_seed_same_users_and_noise():
    spec = PopulationSpec.parse(None)
    a, b = user_values(spec, 17), user_values(spec, 17)
    assert a == b and user_values(spec, 18) != a
    assert user_values(spec.replace(seed=1), 17) != a
    wk = dict(SEED_LIKE, noise_std=0.1)
    t = np.arange(3000) * 1e-3
    noise = [build_profile(dict(wk, noise_seed=user_values(spec, 5)["noise_seed"]))(t) for _ in range(2)]
    np.testing.assert_array_equal(*noise)


def _population(tmp_path, name, *args):
    out = tmp_path / name
    assert main(["study", "population", "--n", "24", "--seed", "3", "--out", str(out), "--set", "t_end=3.0",
                 "--config", str(tmp_path / "pop.toml"), *args]) == 0
    return out


POP_TOML = """
[workout]
fatigue_per_rep = 0.05
[population]
chunk = 5
check_users = 2
amplitude = {dist = "normal", mean = 1.8, std = 0.3, min = 0.5}
rest = {dist = "uniform", low = 0.2, high = 0.6}
noise_std = {dist = "lognormal", median = 0.05, sigma = 0.3}
"""


def test_population_results_do_not_depend_on_workers(tmp_path):
    (tmp_path / "pop.toml").write_text(POP_TOML)
    one = _population(tmp_path, "one", "--workers", "1")
    two = _population(tmp_path, "two", "--workers", "2")
    assert sorted(p.name for p in one.iterdir()) == ["population.csv", "population.png", "population_summary.json"]
    assert (one / "population.csv").read_bytes() == (two / "population.csv").read_bytes()
    s1, s2 = (json.loads((d / "population_summary.json").read_text()) for d in (one, two))
    assert s1["metrics"] == s2["metrics"] and s1["cross_check"]["passed"]
    lines = (one / "population.csv").read_text().splitlines()
    assert len(lines) == 25 and lines[0].startswith("user,amplitude,noise_std,rest,noise_seed,work")


@pytest.mark.slow
def test_dask_run_equals_local_run(tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed "
                                      '(pip install "flywheel-mj[dask]")')
    (tmp_path / "pop.toml").write_text(POP_TOML)
    local = _population(tmp_path, "local", "--workers", "1")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, host="127.0.0.1",
                                  protocol="tcp", dashboard_address=None) as cluster:
        remote = _population(tmp_path, "dask", "--scheduler", cluster.scheduler_address)
    assert (local / "population.csv").read_bytes() == (remote / "population.csv").read_bytes()


def test_population_in_mujoco_matches_the_fast_path(tmp_path):
    config, spec = load_population(None, ["t_end=2.0", "integrator=euler"])
    spec = spec.replace(n=6, chunk=4, check_users=2)
    fast, mj = (run_population(config, spec, mujoco=m, workers=1) for m in (False, True))
    assert mj.check["passed"] and mj.check["max_run_metric_difference"] < 1e-13   # measured 1.7e-15
    for name in ("work", "peak_omega"):
        a, b = fast.summary.as_dict()[name]["mean"], mj.summary.as_dict()[name]["mean"]
        assert a == pytest.approx(b, rel=1e-3)


def test_summary_statistics_stream_in_bounded_memory():
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.lognormal(1.0, 0.5, 5000), rng.normal(0.0, 2.0, 5000)])
    s = Summary(["a", "b"])
    for chunk in np.array_split(x, 7):
        s.add(chunk)
    d = s.as_dict()
    assert d["a"]["mean"] == pytest.approx(x[:, 0].mean(), rel=1e-12)
    assert d["b"]["std"] == pytest.approx(x[:, 1].std(ddof=1), rel=1e-12)
    for j, name in enumerate("ab"):
        for p in (5, 50, 95):
            exact = np.sort(x[:, j])
            lo, hi = exact[int(np.floor(p / 100 * 4999)) - 1], exact[int(np.ceil(p / 100 * 4999)) + 1]
            est = d[name][f"p{p}"]
            # the sketch's relative accuracy α on |x|, for either sign of the quantile
            lo, hi = min(lo, hi), max(lo, hi)
            assert lo - 2 * SKETCH_ALPHA * abs(lo) - 1e-12 <= est <= hi + 2 * SKETCH_ALPHA * abs(hi) + 1e-12
    assert sum(len(b) for b in s.buckets) < 5000


@pytest.mark.parametrize("table,needle", [
    ('amplitude = {dist = "normal", mean = 1.8, std = -0.1}', "std ≥ 0"),
    ('rest = {dist = "uniform", low = 1.0, high = 0.5}', "low < high"),
    ('amplitude = {dist = "lognormal", median = 0.0, sigma = 0.1}', "median > 0"),
    ('amplitude = {dist = "poisson", lam = 1}', "dist = one of"),
    ('inertia = {dist = "constant", value = 0.2}', "not a key a population can draw"),
    ('rest = {dist = "normal", mean = -5.0, std = 0.0}', "user 0"),
    ("n = 0", "n must be an integer ≥ 1"),
])
def test_bad_population_input_is_one_line_exit_2(tmp_path, capsys, table, needle):
    (tmp_path / "bad.toml").write_text(f"[population]\n{table}\n")
    assert main(["study", "population", "--config", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_n_below_one_and_bad_csv_profile_exit_2(tmp_path, capsys):
    assert main(["study", "population", "--n", "0", "--out", str(tmp_path / "o")]) == 2
    assert "--n must be ≥ 1" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("t [s], tau [N m]\n0, 0\n0.5, x\n1.0, 0\n")
    (tmp_path / "c.toml").write_text(f'[workout]\nprofile = "csv"\nprofile_file = "{bad}"\n[population]\n'
                                     'noise_std = {dist = "constant", value = 0.1}\n')
    assert main(["study", "population", "--config", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "non-numeric cell in row 3" in err and len(err.splitlines()) == 1


def test_population_needs_the_rigid_mode():
    config = load_config(None, ["mode=strap"])
    with pytest.raises(ParameterError, match="rigid mode"):
        run_population(config, PopulationSpec.parse(None).replace(n=2), workers=1)
