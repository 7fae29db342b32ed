"""Realistic-user profiles: the fatigue state's ODE, seeded noise, CSV profiles, the drive."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flywheel_mj.config import load_config
from flywheel_mj.driver import simulate
from flywheel_mj.effort import FatigueState, ForceVelocity, Noisy, WithBraking, read_profile_csv
from flywheel_mj.params import ParameterError
from flywheel_mj.profiles import seed_workout
from flywheel_mj.reference import solve


def test_fatigue_state_solves_its_ode():
    """df/dt = a(1 − f) in reps, −r·f in rest, f(0) = 0: the piecewise closed form equals a
    tight numerical solution (rtol 1e-10 → agreement to ~1e-9)."""
    prof = FatigueState(seed_workout(), rate=0.3, recovery=0.2)
    windows = seed_workout().windows()

    def rhs(t, f):
        working = any(a <= t < b for a, b in windows)
        return [0.3 * (1 - f[0]) if working else -0.2 * f[0]]

    t = np.linspace(0, 8, 801)
    sol = solve_ivp(rhs, (0, 8), [0.0], t_eval=t, rtol=1e-10, atol=1e-12, max_step=0.01)
    np.testing.assert_allclose(prof.fatigue(t), sol.y[0], atol=1e-8)
    np.testing.assert_allclose(prof(t), seed_workout()(t) * (1 - prof.fatigue(t)))


def test_per_rep_fatigue_scales_each_rep():
    prof = seed_workout().fatigued(0.2)
    peaks = [prof(np.array([s + 1.0]))[0] for s in (0.0, 2.5, 5.0)]
    np.testing.assert_allclose(peaks, [1.8, 1.44, 1.152])


def test_noise_is_seeded_and_has_the_requested_spread():
    a, b = Noisy(seed_workout(), white=0.1, seed=7), Noisy(seed_workout(), white=0.1, seed=7)
    c = Noisy(seed_workout(), white=0.1, seed=8)
    t = np.linspace(0, 8, 8001)
    np.testing.assert_array_equal(a(t), b(t))
    assert not np.array_equal(a(t), c(t))
    grid = np.arange(0, 8, 0.01)  # the white draws sit on the 100 Hz grid
    assert np.std(a.noise(grid)) == pytest.approx(0.1, rel=0.15)  # 800 draws: ±5% (1σ)
    rest = (t > 2.0) & (t < 2.5)
    np.testing.assert_array_equal(a(t)[rest], 0.0)  # noise only during reps
    low = Noisy(seed_workout(), low=0.2, bandwidth=0.5, seed=1)
    power = np.abs(np.fft.rfft(low.noise(t) * np.hanning(t.size)))**2
    freqs = np.fft.rfftfreq(t.size, t[1] - t[0])
    # Nothing above the band but the Hann window's leakage (< 1e-6 of the power beyond
    # 4× the band, 16 frequency bins away).
    assert power[freqs > 2.0].sum() < 1e-6 * power.sum()


def test_braking_adds_negative_half_sines_after_each_pull():
    prof = WithBraking(seed_workout(), amplitude=0.6, duration=0.5)
    assert prof(np.array([2.25]))[0] == pytest.approx(-0.6)
    assert prof.windows()[0] == (0.0, 2.5)
    with pytest.raises(ParameterError, match="brake_duration"):
        WithBraking(seed_workout(), amplitude=0.6, duration=0.8)


def test_csv_profile(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("t [s],tau [N m]\n0,0\n1,2\n2,0\n")
    prof = read_profile_csv(path)
    np.testing.assert_allclose(prof(np.array([0.5, 1.0, 3.0])), [1.0, 2.0, 0.0])
    assert prof.windows() == ((0.0, 2.0),)
    cfg = load_config(None, ["profile=csv", f'profile_file="{path}"'])
    traj = simulate(cfg.device, cfg.profile, cfg.sim)
    # the ramps are linear between breakpoints on the time grid, which RK4's quadratic stage
    # input follows exactly: what remains is the DOP853 reference's own error (rtol = atol =
    # 1e-12; measured 2e-13 of max ω); 100× its tolerance allows its build-up over the run
    ref = solve(cfg.device, cfg.profile, traj.t)
    assert np.max(np.abs(traj.omega - ref.omega)) <= 1e-10 * np.max(ref.omega)
    assert np.max(ref.omega) > 9.0  # 2 N s of impulse (less friction) on I = 0.18 kg m²


@pytest.mark.parametrize("text,needle", [
    ("t [s],tau [N m]\n0,0\n1,\n", "missing"), ("t [s],tau [N m]\n0,0\n1,x\n", "non-numeric"),
    ("t [s],tau [N m]\n0,0\n2,1\n1,0\n", "increase"), ("t [ms],tau [N m]\n0,0\n1,1\n", "time must be in s"),
    ("t [s],F [N]\n0,0\n1,1\n", "N m"),
])
def test_csv_profile_errors(tmp_path, text, needle):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ParameterError, match=needle):
        read_profile_csv(path)


def test_force_velocity_is_closed_loop_and_matches_the_ode():
    drive = ForceVelocity(seed_workout(), omega_max=20.0)
    np.testing.assert_allclose(drive.torque_at(np.array([1.0, 1.0, 1.0]), np.array([0.0, 10.0, 30.0])),
                               [1.8, 0.9, 0.0])
    cfg = load_config(None, ["drive=force_velocity", "omega_max=20"])
    traj = simulate(cfg.device, cfg.profile, cfg.sim)
    ref = solve(cfg.device, cfg.profile, traj.t)
    # the gap is the DOP853 reference's (rtol = atol = 1e-12): measured 2.3e-12 of max ω at
    # dt = 1, 2 and 4 ms alike (RK4's own error would grow 16× per doubling); 100× its
    # tolerance allows its build-up over the run
    assert np.max(np.abs(traj.omega - ref.omega)) / np.max(ref.omega) < 1e-10
    open_loop = simulate(cfg.device, seed_workout(), cfg.sim)
    assert traj.omega.max() < open_loop.omega.max()  # a slower user, as the relation says
    np.testing.assert_allclose(traj.tau_user, drive.torque_at(traj.t, traj.omega))


@pytest.mark.parametrize("sets,needle", [
    (["drive=sprint"], "drive"), (["omega_max=5"], "omega_max"), (["noise_std=-1"], "noise_std"),
    (["noise_std=0.1", "noise_seed=-3"], "noise_seed"), (["fatigue_per_rep=1.5"], "fatigue_per_rep"),
    (["profile=csv"], "profile_file"), (["mode=strap", "drive=force_velocity"], "rigid"),
])
def test_effort_key_errors(sets, needle):
    with pytest.raises(ParameterError, match=needle):
        load_config(None, sets)


@pytest.mark.parametrize("kind", ["sine", "constant", "trapezoid"])
def test_closed_form_reference_honours_per_rep_fatigue(kind):
    """The reference's closed-form path scales each rep like the profile does (it agrees
    with the general numerical path, rtol 1e-12, to 1e-10 relative)."""
    from flywheel_mj.profiles import make_profile
    from flywheel_mj.params import Device
    prof = make_profile(kind).fatigued(0.25)
    t = np.arange(8001) * 1e-3
    exact = solve(Device(), prof, t)
    numeric = solve(Device(), prof, t, method="numeric")
    assert exact.method == "closed_form"
    np.testing.assert_allclose(exact.omega, numeric.omega, rtol=0, atol=1e-10 * numeric.omega.max())
