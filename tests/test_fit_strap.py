"""Fitting the strap's k and c (and I, m) from a strap-mode trace: recovery from noisy
synthetic measurements, refusal of what the data cannot identify, the command.

The data are never made by the fit's own forward model (`solve_strap` driven by the
force interpolated linearly between its samples): they come from `solve_strap` on the
exact force profile (a sine pulse, from its formula) with tolerances 10x tighter than
the fit's, or from MuJoCo (`simulate`), then are made noisy. The traces are one pull
of 2.4 s (it includes the yo-yo turnaround at 1.18 s and the slack after the pull),
sampled at 250-500 Hz, to keep each fit to a few seconds.
"""

import json

import numpy as np
import pytest

from flywheel_mj import cli
from flywheel_mj.config import load_config
from flywheel_mj.fit import make_trace
from flywheel_mj.fit.data import read_trace
from flywheel_mj.fit.strap import RecordedForce, closed_form_guess, fit_strap, noise_level, stiffness_cap
from flywheel_mj.params import Device
from flywheel_mj.profiles import PulseTrain, SinePulse
from flywheel_mj.reference import solve_strap
from flywheel_mj.reference.strap_closed_form import damped_frequency, natural_frequency

#: Fits over the ODE: slow (still part of the default run).
pytestmark = pytest.mark.slow

#: k = 3000 N/m, c = 15 N s/m: the strap rings at 18.7 Hz, damping ratio 0.31
TRUTH = Device(mode="strap", strap_stiffness=3000.0, strap_damping=15.0)
#: the fits start from the defaults (k = 2e4 N/m, c = 50 N s/m), far from the truth
BASE = Device(mode="strap")
PULL = PulseTrain(SinePulse(15.0, 2.0), (0.0,))       # the strap workout's first rep, N
KC = ("strap_stiffness", "strap_damping")
#: noise of each channel: a load cell, a position sensor, a tachometer
NOISE = {"tension": 0.2, "x": 1e-4, "omega": 0.02}


@pytest.fixture
def commands(monkeypatch):
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("flywheel_mj.fit.command",))


def synthetic(device, dt, channels, *, t_end=2.4, seed=0, noise=NOISE):
    """The exact-force reference at the samples k·dt, with Gaussian noise, as a Trace."""
    t = np.arange(0, int(round(t_end / dt)) + 1) * dt
    ref = solve_strap(device, PULL, t, rtol=1e-12, atol=1e-13)
    rng = np.random.default_rng(seed)
    meas = {c: getattr(ref, c) + rng.normal(0.0, noise[c], t.size) for c in channels}
    return make_trace(t, force=PULL(t), strap=True, **meas), ref


def assert_within_intervals(result, names, truth=TRUTH):
    for n in names:
        e = result.estimates[n]
        assert e.identifiable, e.reason
        assert e.low <= getattr(truth, n) <= e.high, (n, e)


def test_recovers_k_and_c_from_noisy_tension_position_and_speed():
    tr, ref = synthetic(TRUTH, 0.002, ("tension", "x", "omega"))
    assert list(ref.turnarounds) and any(k == "slack" for _, k in ref.events)
    res = fit_strap(tr, params=KC, base=BASE)
    assert_within_intervals(res, KC)
    # the residual is the noise: its RMS within ±10% of σ (n = 1201: the RMS of n normal
    # samples has a relative spread 1/√(2n) = 2%); the weights are the residual RMS at the
    # first pass's optimum, which the second pass moves by a fraction of a standard error
    for c, sigma in NOISE.items():
        assert res.residual_rms[c] == pytest.approx(sigma, rel=0.1)
        assert res.sigma[c] == pytest.approx(res.residual_rms[c], rel=1e-3)
    # informative intervals: measured ±0.15% (k) and ±0.5% (c) at this noise; a fit that
    # did not use the transients would give tens of per cent
    assert res.estimates["strap_stiffness"].stderr < 0.01 * 3000.0
    assert res.estimates["strap_damping"].stderr < 0.01 * 15.0
    # the optimum is converged to a small fraction of its standard error
    assert res.extra["gauss_newton_step_in_stderr"] < 0.1
    assert res.device.strap_stiffness == res.estimates["strap_stiffness"].value


def test_tension_alone_identifies_k_and_c():
    # (over seeds 0, 2, 3, 7 the estimates were within 1.4, 2.0, 1.4, 1.2 standard errors
    # of the truth: seed 2's c just outside its 95% interval, as one seed in 20 must be)
    tr, _ = synthetic(TRUTH, 0.002, ("tension",), seed=0)
    res = fit_strap(tr, params=KC, base=BASE)
    assert res.channels == ("tension",)
    assert res.extra["first_guess_method"].startswith("grid")   # no x: no closed form
    assert_within_intervals(res, KC)


def test_closed_form_guess_is_exact_but_for_the_differences():
    # T = k s + c ṡ over the taut samples, ṡ by central differences of s: their error is
    # (h²/6)·s''' relative, about 1e-3 at 1 kHz for this ringing (2π·18.7 Hz)²·h²/6 = 2.3e-3;
    # noise-free samples
    t = np.arange(0, 2401) * 1e-3
    ref = solve_strap(TRUTH, PULL, t, rtol=1e-12, atol=1e-13)
    tr = make_trace(t, force=PULL(t), tension=ref.tension, x=ref.x, theta=ref.theta, strap=True)
    k, c = closed_form_guess(tr, BASE)
    bound = (2 * np.pi * 18.7e-3) ** 2 / 6
    assert k == pytest.approx(3000.0, rel=bound) and c == pytest.approx(15.0, rel=bound)


def test_noise_level_of_white_noise_on_a_smooth_signal():
    # MAD of second differences: the estimator's relative spread at n = 5000 is about
    # 1.65/√n = 2.3%; ±8% is 3.5 of that. The jump (a turnaround) is ignored by the median.
    t = np.linspace(0.0, 2.0, 5000)
    y = 15 * np.sin(np.pi * t / 2) + 30 * (t > 1.2) + np.random.default_rng(5).normal(0, 0.2, t.size)
    assert noise_level(y) == pytest.approx(0.2, rel=0.08)


@pytest.mark.slow
def test_refuses_k_and_c_from_speed_alone_with_a_stiff_strap():
    # k = 1e6 N/m: the strap rings at 350 Hz, above the 250 Hz Nyquist frequency of 500 Hz
    # samples, and the wheel sees the ringing reduced by m r²/I = 0.016
    stiff = Device(mode="strap", strap_stiffness=1e6, strap_damping=200.0)
    assert damped_frequency(stiff) / (2 * np.pi) > 250.0
    # 0.6 s of the pull (300 samples): enough to refuse, and the stiff trial straps of the
    # search cost 3 s instead of 40 s over 1.4 s (the verdict is the same at both lengths)
    tr, _ = synthetic(stiff, 0.002, ("omega",), t_end=0.6, seed=3)
    # started at the truth (also the cheap start: a search from the soft default strap
    # spends most of its time solving very stiff trial straps), and still refused
    # (k and c together: with c held at its true value, ω alone gives k to ±2%)
    res = fit_strap(tr, params=KC, base=stiff)
    for n in KC:
        e = res.estimates[n]
        assert not e.identifiable and e.value is None and "not identifiable" in e.reason, e
        assert "through the wheel" in e.reason and "strap tension" in e.reason
        assert getattr(res.device, n) == getattr(stiff, n)      # no number put in


def test_refuses_k_and_c_when_sampled_below_the_ringing():
    # tension at 25 Hz of a strap ringing at 46 Hz (the default k, c): the samples see the
    # quasi-static T = F − m a, whatever k and c are
    assert damped_frequency(BASE) / (2 * np.pi) > 12.5
    tr, _ = synthetic(BASE, 0.04, ("tension",), seed=4)
    res = fit_strap(tr, params=KC, base=BASE.replace(strap_stiffness=1e4, strap_damping=30.0))
    for n in KC:
        e = res.estimates[n]
        assert not e.identifiable and "Nyquist" in e.reason, e


def test_fit_command_on_a_strap_trajectory_csv(tmp_path, capsys, commands):
    # `simulate` in strap mode (MuJoCo, RK4, dt = 1 ms), its trajectory.csv as it is
    sim = tmp_path / "sim"
    assert cli.main(["simulate", "--set", "mode=strap", "--set", "strap_stiffness=3000",
                     "--set", "strap_damping=15", "--set", "rep_starts=[0.0]", "--set", "t_end=2.4",
                     "--out", str(sim)]) == 0
    out, cfg = tmp_path / "fit", tmp_path / "fitted.toml"
    assert cli.main(["fit", str(sim / "trajectory.csv"), "--mode", "strap", "--out", str(out),
                     "--write-config", str(cfg)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["fit.png", "summary.json"]
    summary = json.loads((out / "summary.json").read_text())
    fit = summary["fit"]
    assert fit["mode"] == "strap" and fit["channels"] == ["tension", "x", "omega"]
    # The data are MuJoCo's (RK4, the anchor's half turn, its events located: its tension
    # within 9.8e-6 N of the ODE's, 1.0e-6 N RMS), the fit's model the ODE driven by the
    # recorded force: what is left is the fit's own model error (on the ODE's noise-free
    # trace of this pull it gives the same 3000.0024, 14.99961), a residual that is not
    # noise (measured 4.2e-5 N RMS), so the intervals do not describe the estimates. A systematic tension error of that size moves each estimate by about it
    # over that parameter's share of the tension (k·s 26 N, c·ṡ 1.9 N RMS over the taut
    # samples: 1.6e-6 and 2.2e-5 relative), times the scaled Jacobian's condition (8.2) for
    # their correlation: held to 1.5e-5 and 2e-4 (measured 6.7e-7 and 2.6e-5), the
    # residual to 1e-4 N. The same run with `events = off` (its slack switches and the
    # housing's stop stepped over) fits c 4.7e-4 off with a residual of 8.4e-4 N: it fails.
    est = fit["estimates"]
    assert est["strap_stiffness"]["value"] == pytest.approx(3000.0, rel=1.5e-5)
    assert est["strap_damping"]["value"] == pytest.approx(15.0, rel=2e-4)
    assert fit["residual_rms"]["tension"] <= 1e-4
    fitted = load_config(cfg)
    assert fitted.device.mode == "strap"
    assert fitted.device.strap_stiffness == pytest.approx(est["strap_stiffness"]["value"], rel=1e-9)
    assert fitted.device.strap_damping == pytest.approx(est["strap_damping"]["value"], rel=1e-9)
    assert "strap_stiffness" in capsys.readouterr().out
    # and `simulate --config` takes it
    assert cli.main(["simulate", "--config", str(cfg), "--set", "t_end=0.2", "--out",
                     str(tmp_path / "again")]) == 0
    again = read_trace(tmp_path / "again" / "trajectory.csv", strap=True)
    assert again.tension is not None and np.max(again.tension) > 0


@pytest.fixture
def strap_csv(tmp_path):
    """A short strap trace as `simulate` writes it (t, F_user, strap_tension, omega)."""
    t = np.arange(0, 101) * 0.004
    ref = solve_strap(TRUTH, PULL, t)
    path = tmp_path / "strap.csv"
    rows = "\n".join(f"{a:.17g},{f:.17g},{T:.17g},{w:.17g}"
                     for a, f, T, w in zip(t, PULL(t), ref.tension, ref.omega))
    path.write_text("t,F_user,strap_tension,omega\n" + rows + "\n")
    return path


@pytest.mark.parametrize("argv,needle", [
    (["--mode", "strap", "--channels", "tension,torque"], "channels must be distinct names"),
    (["--mode", "strap", "--channels", "x"], "no x_handle column"),
    (["--mode", "rigid", "--params", "strap_stiffness"], "strap mode"),
    (["--mode", "rigid", "--strap-damping", "10"], "strap mode"),
    (["--mode", "strap", "--params", "strap_stiffness,spring"], "unknown spring"),
    (["--mode", "strap", "--params", "strap_damping", "--strap-damping", "10"], "fitted"),
    (["--mode", "strap", "--signal", "omega"], "--channels"),
])
def test_bad_strap_fit_input_exits_2_with_one_line(tmp_path, capsys, commands, strap_csv, argv, needle):
    out = tmp_path / "o"
    assert cli.main(["fit", str(strap_csv), "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err and err.startswith("flywheel-mj: error:"), err
    assert not out.exists()


def test_strap_fit_needs_the_force_column(tmp_path, capsys, commands):
    path = tmp_path / "noforce.csv"
    path.write_text("t,strap_tension,omega\n" + "\n".join(f"{0.01 * i:g},1,2" for i in range(20)) + "\n")
    assert cli.main(["fit", str(path), "--mode", "strap", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "F_user" in err


def test_stiffness_search_stops_where_the_strap_rings_at_twice_the_sampling_rate():
    tr, _ = synthetic(TRUTH, 0.002, ("tension",), t_end=0.2)
    cap = stiffness_cap(tr, TRUTH)
    assert natural_frequency(TRUTH.replace(strap_stiffness=cap)) / (2 * np.pi) == pytest.approx(1000.0, rel=1e-12)


def test_recorded_force_is_akimas_cubic_and_smooth_between_samples():
    # through every sample; the scalar path (the integrator's) equals scipy's array path
    # to round-off; constant outside the record; a continuous slope (one smooth stretch:
    # no breakpoints); a straight line is reproduced exactly (Akima is exact on lines)
    t = np.linspace(0.0, 2.0, 201)
    f = RecordedForce(t, PULL(t))
    assert np.array_equal(f(t), PULL(t)) and f.breakpoints().size == 0
    s = np.linspace(-0.1, 2.1, 997)
    assert max(abs(f(float(x)) - f(np.array([x]))[0]) for x in s) < 1e-13
    assert f(-0.1) == PULL(t)[0] and f(2.1) == PULL(t)[-1]
    # slope continuity at the samples: left and right one-sided differences agree to their
    # truncation error |f''|·eps/2 ≈ 37 N/s² · 1e-7 s / 2 ≈ 2e-6 N/s (+ round-off 15 N·1e-16/1e-7);
    # straight lines between the samples would differ by the slope change, ~0.4 N/s here
    eps = 1e-7
    right = np.array([(f(float(x) + eps) - f(float(x))) / eps for x in t[1:-1]])
    left = np.array([(f(float(x)) - f(float(x) - eps)) / eps for x in t[1:-1]])
    assert np.max(np.abs(right - left)) < 1e-5
    line = RecordedForce(t, 3.0 * t - 1.0)
    assert np.allclose(line(s[(s > 0) & (s < 2)]), 3.0 * s[(s > 0) & (s < 2)] - 1.0, rtol=0, atol=1e-12)
