"""Fitting the loss law from impulse streams: synthetic rowing sessions made by the ODE
reference's closed-form coast-downs (`flywheel_mj.reference.coastdown`, with drag),
recorded by a sensor with magnet-spacing error, timing jitter, missed and doubled
impulses; the command's bad inputs.

The streams are not made by the fit's model: the impulse times are the roots of
θ(t) = magnet angle, solved by Newton's method on the closed forms to ~1e-13 s, with
strokes (a constant-acceleration drive, not a law) between the recoveries. Every
stream is seeded.
"""

import math

import numpy as np
import pytest

from flywheel_mj import cli
from flywheel_mj.fit.diagnostics import noise_floor
from flywheel_mj.fit.impulse_fit import fit_impulses
from flywheel_mj.fit.impulses import make_impulses
from flywheel_mj.fit.laws import LAWS, law_params
from flywheel_mj.fit.segments import find_segments
from flywheel_mj.params import ParameterError
from flywheel_mj.reference import coastdown

INERTIA = 0.1                                        # kg m²
MAGNETS = np.array([0.0, 0.02, 0.035, 0.01])         # rad: spacing error of 4 magnets
JITTER = 20e-6                                       # s, timing noise (1 σ)
#: a wheel of every kind; each term large enough to matter over 20..110 rad/s
LOSSES = {"damping": 0.004, "drag": 1.5e-4, "friction": 0.05}


def losses(law):
    return {n: (LOSSES[n] if n in law_params(law) else 0.0) for n in LOSSES}


def session(loss, *, strokes=4, recovery=2.0, drive=0.7, spin_down=14.0, omega_hi=110.0,
            per_rev=4, magnets=MAGNETS, jitter=JITTER, seed=0, missed=(), doubled=()):
    """Impulse times (s) of a rowing session: `strokes` drives (speed rising at a constant
    rate to omega_hi in `drive` s) each followed by a free recovery of `recovery` s, then a
    free spin-down of `spin_down` s. loss: damping, drag, friction (SI), I = INERTIA."""
    pieces, t0, th0, w = [], 0.0, 0.0, 0.6 * omega_hi
    for k in range(strokes + 1):
        acc = (omega_hi - w) / drive
        pieces.append((t0, "drive", th0, w, acc))
        th0, t0 = th0 + w * drive + 0.5 * acc * drive ** 2, t0 + drive
        span = spin_down if k == strokes else recovery
        pieces.append((t0, "free", th0, omega_hi, None))
        th, om = coastdown(span, inertia=INERTIA, omega0=omega_hi, **loss)
        t0, th0, w = t0 + span, th0 + float(th), float(om)
    starts = np.array([p[0] for p in pieces])

    def state(t):
        j = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(pieces) - 1)
        th, om = np.empty_like(t), np.empty_like(t)
        for i in np.unique(j):
            s, kind, a, w0, acc = pieces[i]
            m, u = j == i, t[j == i] - pieces[i][0]
            if kind == "drive":
                th[m], om[m] = a + w0 * u + 0.5 * acc * u ** 2, w0 + acc * u
            else:
                th_, om_ = coastdown(u, inertia=INERTIA, omega0=w0, theta0=a, **loss)
                th[m], om[m] = th_, om_
        return th, om

    grid = np.linspace(0.0, t0, 200001)
    th_grid, _ = state(grid)
    count = np.arange(int(th_grid[-1] / (2 * np.pi / per_rev)) - 1)
    target = 2 * np.pi * (count // per_rev) + 2 * np.pi * (count % per_rev) / per_rev + magnets[count % per_rev]
    t = np.interp(target, th_grid, grid)
    for _ in range(4):                                  # Newton on the closed forms
        th, om = state(t)
        t = t - (th - target) / om
    rng = np.random.default_rng(seed)
    t = t + rng.normal(0.0, jitter, t.size)
    t = np.delete(t, list(missed))
    return np.sort(np.concatenate([t, t[list(doubled)] + 1e-3])) if doubled else t


@pytest.fixture
def commands(monkeypatch):
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("flywheel_mj.fit.command",))


@pytest.fixture(scope="module")
def full_wheel():
    """All three losses; 3 missed and 2 doubled impulses; fitted with the true law."""
    t = session(LOSSES, missed=(300, 301, 800), doubled=(500, 1000))
    imp = make_impulses(t, 4)
    return imp, fit_impulses(imp, inertia=INERTIA, law="linear+quadratic+coulomb")


def test_missed_and_doubled_impulses_are_found(full_wheel):
    imp, _ = full_wheel
    # 300 and 301 are one double gap (2 missed), 800 one: the counts have gaps at them
    assert len(imp.missed) == 3 and len(imp.doubled) == 2 and not imp.pauses
    assert imp.pattern_period == 4                      # the magnets' spacing repeats per turn


def test_k_b_and_coulomb_recovered_within_their_intervals(full_wheel):
    _, res = full_wheel
    for n, truth in LOSSES.items():
        e = res.estimates[n]
        assert e.identifiable, e.reason
        assert e.low <= truth <= e.high, (n, e)
        assert (e.high - e.low) / 2 < 0.2 * truth       # and the intervals say something
    assert res.comparison.widen == 1.0                  # white residual: nothing widened
    # the residual is the jitter: RMS within 5% of σ (n ≈ 1500 residuals: the RMS of n normal
    # draws has a relative sd of 1/√(2n) ≈ 1.8%); the floor, a MAD of ~600 third differences,
    # has a relative sd of about 1.17/√600 ≈ 5%: within 15%
    assert res.fit.rms == pytest.approx(JITTER, rel=0.05)
    assert res.comparison.floor == pytest.approx(JITTER, rel=0.15)
    # the magnet offsets come back to a few jitter-angles: ω·σ/√(impulses per magnet) ≈ 1e-4 rad
    assert np.max(np.abs(res.fit.magnet_offsets - MAGNETS)) < 1e-3
    segs = res.segments
    assert len(segs) == 5 and segs[-1].kind == "spin-down"


def test_noise_floor_needs_no_law():
    # jitter alone, doubled: the floor follows it (±15% as above) whatever the losses
    imp = make_impulses(session(losses("quadratic"), jitter=2 * JITTER, seed=2), 4)
    assert noise_floor(imp, find_segments(imp)) == pytest.approx(2 * JITTER, rel=0.15)


@pytest.mark.slow
def test_a_quadratic_wheel_fitted_with_the_linear_law_gets_the_lack_of_fit_verdict():
    imp = make_impulses(session(losses("quadratic"), seed=1), 4)
    res = fit_impulses(imp, inertia=INERTIA, law="linear", scatter=True)
    comp = res.comparison
    assert comp.chosen == "linear" and comp.best == "quadratic"
    assert comp.verdict.startswith("the linear law does not describe this wheel: a quadratic term (k) lowers")
    # over 110 → 20 rad/s an exponential misses a 1/(1 + ct) decay by far more than the jitter
    assert comp.scores["linear"].floor_ratio > 100 and comp.scores["quadratic"].floor_ratio < 1.3
    assert comp.scores["linear"].structured and comp.widen > 1.0
    # the per-segment b grows with the segment's mean speed: the quadratic law's mark
    assert res.scatter["damping"]["speed_correlation"] > 0.9


@pytest.mark.slow
def test_wrong_law_refusals_name_the_law():
    # Coulomb asked of an exponential law on a quadratic+Coulomb wheel: refused or not,
    # any refusal names the wrong law as its cause
    imp = make_impulses(session(losses("quadratic+coulomb"), seed=3), 4)
    res = fit_impulses(imp, inertia=INERTIA, law="linear+coulomb", scatter=False)
    refused = [e for e in res.estimates.values() if not e.identifiable]
    assert refused
    for e in refused:
        assert "the cause is the linear+coulomb law" in e.reason


@pytest.mark.slow          # six laws fitted per case, ~1 s each when the BLAS threads compete
@pytest.mark.parametrize("law", LAWS)
def test_auto_picks_the_true_law(law):
    imp = make_impulses(session(losses(law), seed=10 + LAWS.index(law)), 4)
    res = fit_impulses(imp, inertia=INERTIA, law="auto", scatter=False)
    assert res.comparison.chosen == law, res.comparison.auto_reason
    assert res.comparison.auto_reason.startswith(f"auto picks {law}")


def test_the_command_fits_an_interval_file_and_replays_it(tmp_path, capsys, commands):
    t = session(losses("quadratic"), strokes=2, seed=4)
    path = tmp_path / "intervals.txt"
    path.write_text("\n".join(f"{d:.9f}" for d in np.diff(t)) + "\n")
    out = tmp_path / "fit"
    assert cli.main(["fit", str(path), "--impulses-per-rev", "4", "--inertia", str(INERTIA),
                     "--replay", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["fit.png", "replay.png", "summary.json"]
    text = capsys.readouterr().out
    assert "law: quadratic (auto picks quadratic" in text and "drag factor" in text
    import json
    s = json.loads((out / "summary.json").read_text())
    df = s["fit"]["drag_factor"]
    assert df["low"] <= 150.0 <= df["high"]
    # MuJoCo (RK4, dt = 1 ms) replays the fitted spin-down: its angle leaves the closed form
    # by RK4's global error (measured 2.1e-6 rad), far below a magnet's angle (π/2 here)
    assert s["replay"]["max_mujoco_minus_ode_rad"] < 1e-5


def _pattern_stream():
    return session(losses("quadratic"), strokes=1, seed=5)


@pytest.mark.parametrize("text,argv,needle", [
    ("", [], "empty file"),
    ("# only a comment\n", [], "empty file"),
    ("t_impulse\n0.5\n", [], "a single impulse"),
    ("0.02\n0.021\n-0.02\n0.02\n", [], "line 3: interval -0.02 s"),
    ("0.02\n0\n0.02\n", [], "line 2: interval 0 s"),
    ("0.02\n0.021\nabc\n", [], "line 3 is not a number"),
    ("t_impulse\n0.1\n0.2\n0.15\n", [], "must increase strictly"),
    ("PATTERN", ["--impulses-per-rev", "3"], "repeats every 4 impulses"),
    ("PATTERN", ["--impulses-per-rev", "2.5"], "whole number"),
    ("PATTERN", ["--impulses-per-rev", "8"], "the wheel has 4 magnets, not 8"),
    ("PATTERN", ["--impulses-per-rev", "2"], "must be a multiple of 4"),
    ("PATTERN", ["--impulses-per-rev", "4", "--params", "inertia"], "--inertia"),
    ("0.02\n0.021\n", ["--inertia", None], "give --inertia"),
])
def test_bad_impulse_input_exits_2_with_one_line(tmp_path, capsys, commands, text, argv, needle):
    path = tmp_path / "impulses.csv"
    if text == "PATTERN":
        text = "\n".join(f"{d:.9f}" for d in np.diff(_pattern_stream())) + "\n"
    path.write_text(text)
    out = tmp_path / "out"
    args = ["fit", str(path), "--out", str(out)]
    if "--impulses-per-rev" not in argv:
        args += ["--impulses-per-rev", "4"]
    if argv[:1] == ["--inertia"]:
        argv = []
    elif "--params" not in argv:
        args += ["--inertia", str(INERTIA)]
    assert cli.main(args + argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("flywheel-mj: error:") and needle in err, err
    assert not out.exists()


def test_make_impulses_refuses_non_increasing_times():
    with pytest.raises(ParameterError, match="increase strictly"):
        make_impulses([0.0, 0.1, 0.1, 0.2], 1)
    assert math.isfinite(make_impulses(np.arange(10) * 0.1, 1).t[-1])


@pytest.mark.parametrize("loss", [dict(damping=0.004), dict(drag=1.5e-4), dict(damping=0.004, friction=0.05),
                                  dict(drag=1.5e-4, friction=0.05), dict(damping=0.004, drag=1.5e-4, friction=0.05),
                                  dict(damping=0.004, friction=2.0)])
def test_every_segments_coast_down_in_one_pass_equals_the_loop(loss):
    """`coast_angle` (all segments at once) against `reference.coastdown` segment by
    segment: the same closed forms, so equal to round-off (1e-12 relative to the angles);
    the last case stops within its span (held at the stop)."""
    from flywheel_mj.fit.laws import coast_angle
    rng = np.random.default_rng(1)
    w0 = rng.uniform(5.0, 120.0, 7)
    taus = [np.sort(rng.uniform(0.0, 3.0, 40)) for _ in w0]
    seg = np.concatenate([np.full(t.size, k) for k, t in enumerate(taus)])
    full = {"damping": 0.0, "drag": 0.0, "friction": 0.0, **loss}
    got = coast_angle(np.concatenate(taus), seg, w0, inertia=INERTIA, **full)
    want = np.concatenate([coastdown(t, inertia=INERTIA, omega0=w, **full)[0] for t, w in zip(taus, w0)])
    assert np.max(np.abs(got - want)) <= 1e-12 * np.max(np.abs(want))
    per_seg = coast_angle(np.concatenate(taus), seg, w0, inertia=INERTIA,
                          **{k: np.full(w0.size, v) for k, v in full.items()})
    assert np.array_equal(per_seg, got)


def test_block_arrow_solve_equals_the_dense_solve():
    """`schur_solve` (each segment's unknowns eliminated first) against numpy's dense solve of
    the same symmetric positive definite system: equal to round-off."""
    from flywheel_mj.fit.laws import schur_solve
    rng = np.random.default_rng(2)
    S, q, g, m = 9, 2, 5, 3
    J = rng.normal(size=(200, S * q + g))
    seg = rng.integers(0, S, 200)
    for k in range(S):                                    # each local column lives on its segment's rows
        J[seg != k, k * q:(k + 1) * q] = 0.0
    H = J.T @ J
    b = rng.normal(size=(S * q + g, m))
    HLL = np.stack([H[k * q:(k + 1) * q, k * q:(k + 1) * q] for k in range(S)])
    HLG = np.stack([H[k * q:(k + 1) * q, S * q:] for k in range(S)])
    xL, xG = schur_solve(HLL, HLG, H[S * q:, S * q:], b[:S * q].reshape(S, q, m), b[S * q:])
    x = np.linalg.solve(H, b)
    # two factorisations of one well-conditioned matrix (κ ≈ 46): κ·ε ≈ 1e-14, measured 7.4e-15
    assert np.allclose(np.concatenate([xL.reshape(S * q, m), xG]), x, rtol=1e-12, atol=1e-14)
