"""What a user sees of the pulley's geometry: the effective mass at the handle against a run,
`design`'s drum against its closed forms, `study sweep` over the pulley keys, the clip's exit
point, and their bad input.

Tolerances. `design` prints R_w and θ_end to 9 significant digits, so the printed numbers
meet the closed forms to 5e-9 relative plus round-off (1e-8 asserted). The run's effective
mass m + I·ω²/(v − ṡ)² uses the strap's own kinematics: the plugin's stretch is s = x − p(θ),
so v − ṡ = p′(θ)·ω up to round-off in the three speeds, eps·(|v| + |ṡ|)/|p′ω| ≈ 1e-15 on
samples where the wheel turns at a tenth of its peak speed or more (1e-9 asserted).
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from flywheel_mj import cli, strap
from flywheel_mj.driver import simulate
from flywheel_mj.metrics import metric_row, rep_table, session_metrics
from flywheel_mj.params import Device, Simulation
from flywheel_mj.profiles import PulseTrain, SinePulse
from flywheel_mj.reference.pulley import ARC, PulleyGeometry
from flywheel_mj.render.drum import exit_point

#: A strap that winds on itself on a 40 mm shaft (r0 = 20 mm), stiff enough to hold the
#: handle to the drum's speed, pulled once through its length.
BUILD_UP = Device(mode="strap", pulley_radius=0.02, strap_thickness=0.0015, strap_length=0.5,
                  inertia=0.05, handle_mass=0.5, strap_stiffness=2e5, strap_damping=500.0,
                  damping=0.0, friction=0.0)


@pytest.fixture
def commands(monkeypatch):
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("flywheel_mj.design.command",
                                                 "flywheel_mj.studies.command"))


def _printed(text: str, name: str) -> float:
    return float(re.search(rf"{re.escape(name)}\s+([-+0-9.e]+) ", text).group(1))


# -- the effective mass at the handle -----------------------------------------------------

@pytest.fixture(scope="module")
def pull():
    """One pull that unwinds the whole strap: 200 N for 0.6 s, then the wheel coasts."""
    return simulate(BUILD_UP, PulseTrain(SinePulse(200.0, 1.2), (0.0,)), Simulation(t_end=1.2))


def test_effective_mass_in_a_run_is_m_plus_i_over_the_exit_radius_squared(pull):
    """m + I·ω²/(v − ṡ)², measured from the run's own samples, is m + I/R(θ)² with R the
    radius of the last wound turn (`strap.effective_mass`), all along the first wound side."""
    d = BUILD_UP
    theta, omega = pull.theta, pull.omega
    wound = (theta < d.turnaround_angle) & (np.abs(omega) > 0.1 * np.max(np.abs(omega)))
    assert wound.sum() > 100
    payout = pull.v - pull.stretch_rate
    measured = d.handle_mass + d.inertia * omega[wound] ** 2 / payout[wound] ** 2
    expected = strap.effective_mass(theta[wound], d)
    # the same law on the run's own samples (the plugin's p′ against the package's R):
    # round-off, measured 4.4e-16 and 0; 1e-13 is some 500 ulp
    assert np.max(np.abs(measured / expected - 1.0)) < 1e-13
    # the handle speed R(θ)·ω of the taut strap: the strap's payout rate
    assert np.max(np.abs(strap.payout_rate(theta[wound], omega[wound], d) - payout[wound])) \
        < 1e-13 * np.max(np.abs(pull.v))


def test_the_pull_s_effective_mass_changes_by_the_radius_ratio_squared(pull):
    """summary.json's pull: m + I/R_w² at the start and m + I/r0² at the end, so their
    I/R² parts differ by (R_w/r0)² with R_w = √(r0² + t·L/π); the rep's values are those of
    the run's first and last concentric samples, and the measured mass lies between."""
    d, metrics = BUILD_UP, session_metrics(pull)
    r0, t, length = d.pulley_radius, d.strap_thickness, d.strap_length
    rw = math.sqrt(r0**2 + t * length / math.pi)
    g = metrics.pull
    assert g.wound_radius_m == pytest.approx(rw, rel=1e-14)
    assert (g.effective_mass_end_kg - d.handle_mass) / (g.effective_mass_start_kg - d.handle_mass) \
        == pytest.approx((rw / r0) ** 2, rel=1e-12)
    assert g.effective_mass_start_kg == pytest.approx(d.handle_mass + d.inertia / rw**2, rel=1e-14)
    ph = metrics.reps[0].phases
    assert g.effective_mass_start_kg <= ph.effective_mass_start_kg < ph.effective_mass_end_kg \
        <= g.effective_mass_end_kg
    # the pull reaches the turnaround: its last paying-out sample has the anchor's radius r0
    assert ph.effective_mass_end_kg == pytest.approx(g.effective_mass_end_kg, rel=1e-12)
    # the measured mass at the first well-resolved sample is within the pull's range too
    k = int(np.argmax(np.abs(pull.omega) > 0.1 * np.max(np.abs(pull.omega))))
    m_k = d.handle_mass + d.inertia * pull.omega[k] ** 2 / (pull.v[k] - pull.stretch_rate[k]) ** 2
    assert ph.effective_mass_start_kg <= m_k <= ph.effective_mass_end_kg
    assert ph.peak_strap_speed_m_per_s == pytest.approx(
        float(np.max(np.abs(strap.payout_rate(pull.theta, pull.omega, d)))), rel=1e-12)
    d_json = metrics.as_dict()
    assert set(d_json["pull"]) >= {"wound_radius_m", "anchor_radius_m", "turnaround_angle_rad",
                                    "effective_mass_start_kg", "effective_mass_end_kg",
                                    "effective_mass_ratio_start_over_end"}
    table = rep_table(metrics)
    assert "m0 kg" in table and f"{g.effective_mass_end_kg:.4g}" in table


def test_rigid_runs_have_no_pull():
    metrics = session_metrics(simulate(sim=Simulation(t_end=0.5)))
    assert metrics.pull is None and "pull" not in metrics.as_dict()
    assert "pull:" not in rep_table(metrics)


# -- strap.py reads the geometry ----------------------------------------------------------

def test_strap_kinematics_on_a_kinked_plain_drum_are_the_textbook_yo_yo():
    d = Device(mode="strap", turnaround="kink")
    theta = np.linspace(0.0, 2.0 * d.turnaround_angle, 101)
    r, length = d.pulley_radius, d.strap_length
    assert np.max(np.abs(strap.paid_out(theta, d) - (length - r * np.abs(theta - length / r)))) \
        < 4 * np.finfo(float).eps * length
    assert np.array_equal(strap.side(theta, d), np.where(theta > length / r, 1.0, -1.0))


@pytest.mark.parametrize("keys", [dict(strap_thickness=0.002), dict(wound_radius=0.05),
                                  dict(wound_radius=0.2), {}, dict(turnaround="kink", wound_radius=0.06)])
def test_the_clip_s_exit_point_is_the_lever_arm(keys):
    """Where the clip draws the strap leaving the drum: its height above the axle is the lever
    arm p′(θ) everywhere (+R on the home side, r0·cos u over the anchor's half turn, −R on the
    other side), and over the half turn it is the anchor itself, x = p(θ) − L."""
    d = Device(mode="strap", **keys)
    g = d.geometry
    rng = np.random.default_rng(3)
    for theta in rng.uniform(-0.1, g.span + 0.1, 200):
        x, z, w = exit_point(g, theta)
        p, slope, _ = g.payout(theta)
        assert z == pytest.approx(float(slope), abs=1e-15)
        if int(g.piece(theta)) == ARC:
            assert x == pytest.approx(float(p) - g.length, abs=1e-15) and w == 0.0
        else:
            assert x == 0.0 and abs(z) == pytest.approx(float(g.radius(theta)), abs=1e-15)


# -- design's drum --------------------------------------------------------------------------

def test_design_prints_the_build_up_s_closed_forms(tmp_path, capsys, commands):
    """A 40 mm shaft (r0 = 20 mm) and five turns of a 1.5 mm strap: R_w = 27.5 mm, θ_end = 10π,
    the I/R² part of the effective mass falling by (20/27.5)² = 0.53 over the pull."""
    r0, t, rw = 0.02, 0.0015, 0.0275
    length = math.pi * (rw**2 - r0**2) / t
    out = tmp_path / "d"
    assert cli.main(["design", "--shaft-diameter", "0.04", "--strap-thickness", str(t),
                     "--strap-length", repr(length), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    rw_closed = math.sqrt(r0**2 + t * length / math.pi)
    te_closed = 2.0 * length / (r0 + rw_closed)
    assert _printed(text, "R_w (fully wound)") == pytest.approx(rw_closed, rel=1e-8)
    assert _printed(text, "theta_end") == pytest.approx(te_closed, rel=1e-8)
    assert rw_closed == pytest.approx(rw, rel=1e-12) and te_closed == pytest.approx(10 * math.pi, rel=1e-12)
    info = json.loads((out / "design.json").read_text())["drum"]
    m = info["handle_mass_kg"]
    share = (info["effective_mass_start_kg"] - m) / (info["effective_mass_end_kg"] - m)
    assert share == pytest.approx((r0 / rw) ** 2, rel=1e-12) and round(share, 2) == 0.53
    assert info["turns"] == pytest.approx(5.0, rel=1e-12)
    from flywheel_mj.config import load_config
    device = load_config(out / "config.toml").device
    assert (device.mode, device.pulley_radius, device.strap_thickness) == ("strap", r0, t)


def test_design_prints_the_cone_s_closed_forms(tmp_path, capsys, commands):
    """A cone from r0 = 20 mm at the anchor to R_w = 10 mm: θ_end = 2L/(r0 + R_w)."""
    out = tmp_path / "d"
    assert cli.main(["design", "--cone-radii", "0.02", "0.01", "--strap-length", "0.5", "--shape", "disk",
                     "--mass", "9", "--radius", "0.2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert _printed(text, "R_w (fully wound)") == pytest.approx(0.01, rel=1e-8)
    assert _printed(text, "theta_end") == pytest.approx(2 * 0.5 / 0.03, rel=1e-8)
    info = json.loads((out / "design.json").read_text())
    drum, device_inertia = info["drum"], info["device_inertia_kg_m2"]
    assert drum["inertia_kg_m2"] == device_inertia     # the designed wheel's inertia
    assert drum["effective_mass_start_kg"] == pytest.approx(drum["handle_mass_kg"] + device_inertia / 0.01**2)
    assert (out / "wheel.xml").exists()


@pytest.mark.parametrize("argv,needle", [
    (["--shaft-diameter", "0.04", "--strap-thickness", "-0.001"], "--strap-thickness must be"),
    (["--shaft-diameter", "0", "--strap-thickness", "0.001"], "--shaft-diameter must be"),
    (["--cone-radii", "0.02", "-0.01"], "--cone-radii RW"),
    (["--cone-radii", "0", "0.01"], "--cone-radii R0"),
    (["--cone-radii", "0.02", "0.01", "--strap-thickness", "0.001"], "leave out --shaft-diameter"),
    (["--strap-length", "0", "--shaft-diameter", "0.04"], "--strap-length must be"),
    (["--strap-thickness", "0.2"], "--strap-thickness must be"),
    ([], "give --shape (the wheel) or the drum"),
    (["--shaft-diameter", "0.04", "--mass", "9"], "--mass designs a wheel"),
])
def test_bad_drum_input_exits_2_with_one_line(tmp_path, capsys, commands, argv, needle):
    out = tmp_path / "o"
    assert cli.main(["design", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not out.exists()


# -- study sweep over the pulley keys ------------------------------------------------------

SWEEP_SET = ["mode=strap", "pulley_radius=0.03", "strap_length=0.3", "inertia=0.02", "t_end=1.5",
             "rep_duration=1.0", "amplitude=60", "handle_mass=1", "strap_stiffness=2e5", "strap_damping=200"]


@pytest.mark.parametrize("vary,values", [
    ("strap_thickness=0:0.002:2", [0.0, 0.002]),
    ("wound_radius=0.02:0.04:2", [0.02, 0.04]),
    ("turnaround=anchor,kink", ["anchor", "kink"]),
])
def test_sweep_over_the_pulley_keys_runs_each_point_as_simulate(tmp_path, capsys, commands, vary, values):
    """Each sweep point is the run `simulate` makes with that key (metrics equal to the last
    bit: one run per point, deterministic); sweep.csv and sweep.json name the values."""
    out = tmp_path / "s"
    assert cli.main(["study", "sweep", "--vary", vary, "--workers", "1", "--out", str(out),
                     *sum((["--set", a] for a in SWEEP_SET), [])]) == 0
    key = vary.split("=")[0]
    lines = (out / "sweep.csv").read_text().splitlines()
    assert lines[0].startswith(f"{key},work,")
    found = json.loads((out / "sweep.json").read_text())
    assert found["keys"] == [key] and found["values"] == [values]
    from flywheel_mj.config import load_config
    rows = []
    for value, line in zip(values, lines[1:]):
        assert line.split(",")[0] == (value if isinstance(value, str) else repr(float(value)))
        config = load_config(None, SWEEP_SET + [f"{key}={value}"])
        session = session_metrics(simulate(config.device, config.profile, config.sim))
        row = np.array([float(x) for x in line.split(",")[1:]])
        expected = metric_row(session, len(session.reps))
        assert np.array_equal(row[:expected.size], expected)
        rows.append(row)
    assert not np.array_equal(rows[0], rows[1])      # the key changes the run
    assert f"trend along {key}" in capsys.readouterr().out


@pytest.mark.parametrize("vary,extra,needle", [
    ("turnaround=anchor,cone", [], "--vary turnaround takes distinct names from anchor, kink"),
    ("turnaround=kink,kink", [], "--vary turnaround takes distinct names"),
    ("strap_thickness=0.001:0.002:2", ["--set", "wound_radius=0.05"], "give one of them"),
    ("strap_thickness=-0.001:0.001:2", [], "values must be finite and ≥ 0"),
])
def test_bad_pulley_sweep_input_exits_2_with_one_line(tmp_path, capsys, commands, vary, extra, needle):
    out = tmp_path / "o"
    assert cli.main(["study", "sweep", "--vary", vary, "--set", "mode=strap", "--set", "t_end=0.5",
                     *extra, "--workers", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_geometry_of_the_device_is_the_one_implementation():
    d = BUILD_UP
    assert d.geometry == PulleyGeometry.from_device(d)
    theta = np.linspace(0.0, d.geometry.span, 50)
    assert np.array_equal(strap.paid_out(theta, d), d.geometry.payout(theta)[0])
    assert np.array_equal(strap.exit_radius(theta, d), d.geometry.radius(theta))


def test_the_person_s_table_shows_the_effective_mass_over_each_pull():
    """The person on a cone that starts wide (20 mm) and ends at the anchor's 10 mm: every rep
    pulls through to the turnaround, so its pull ends at m + I/r0², and starts heavier than
    m + I/R_w² only by the little strap the person leaves out between reps: the stop margin
    of 5 cm plus the 1 cm within which a rep ends (`flywheel_mj.person`)."""
    from flywheel_mj.person import Person
    d = Device(mode="strap", pulley_radius=0.010, wound_radius=0.020, strap_length=0.5, handle_mass=0.2,
               inertia=0.05, damping=0.01, friction=0.05, strap_stiffness=2e5, strap_damping=8000.0)
    traj = simulate(d, Person(reps=2), Simulation(t_end=3.0))
    d = traj.device   # with the squatter's moving body on the handle
    metrics = session_metrics(traj)
    g, reps = metrics.pull, metrics.reps
    assert len(reps) == 2
    for rep in reps:
        ph = rep.phases
        assert ph.effective_mass_end_kg == pytest.approx(g.effective_mass_end_kg, rel=1e-12)
        assert g.effective_mass_start_kg <= ph.effective_mass_start_kg
    # 6 cm of strap leave the drum within 0.06/r0 rad of the full wind (the radius is r0 or
    # more everywhere), and the effective mass rises as the radius falls towards r0
    worst = strap.effective_mass(0.06 / d.geometry.r0, d)
    assert reps[1].phases.effective_mass_start_kg <= worst
    table = rep_table(metrics)
    assert "m0 kg" in table.splitlines()[0]
    assert f"{reps[1].phases.effective_mass_start_kg:.4g}" in table.splitlines()[2]
