"""`flywheel-mj validate`: every tolerance of the cross-validation is met, and a miss fails."""

import pytest

from flywheel_mj import cli, validate
from flywheel_mj.validate import Check, Report, Row


@pytest.fixture(scope="module")
def report(validation_report):
    return validation_report


def rows(report, scenario, integrator=None, input_mode=None, events="locate"):
    return [r for r in report.rows if r.scenario == scenario and r.events == events
            and integrator in (None, r.integrator) and input_mode in (None, r.input)]


def test_every_row_passes(report):
    failed = [(r.scenario, r.integrator, r.input, [c.name for c in r.checks if not c.passed])
              for r in report.rows if not r.passed]
    assert not failed


def test_rk4_continuous_against_closed_forms(report):
    for scenario in ("seed, viscous only", "constant torque", "viscous coast-down"):
        (row,) = rows(report, scenario, "rk4", "continuous")
        assert row.max_rel_omega <= 1e-9
        assert row.order == pytest.approx(4.0, abs=0.3)


def test_drag_rows_against_the_quadratic_closed_forms(report):
    """MuJoCo's native polynomial damping against the Riccati closed forms (and, under the
    seed workout, the DOP853 reference): RK4 within 1e-9 relative in both input modes, with
    the stops located, and fourth order."""
    names = [s.name for s in validate.SCENARIOS if s.device.drag > 0]
    assert len(names) == 5
    for scenario in names:
        for row in rows(report, scenario, "rk4"):
            assert row.max_rel_omega <= 1e-9, (scenario, row.input)
            assert row.order == pytest.approx(4.0, abs=0.3), (scenario, row.input)
    stopping = [r for n in names for r in rows(report, n, "rk4") if r.n_stops]
    assert len(stopping) == 4  # the two coast-downs that stop, in both input modes


@pytest.mark.parametrize("integrator", ["euler", "implicitfast", "discrete"])
def test_one_stage_integrators_are_first_order(report, integrator):
    for scenario in ("seed, viscous only", "lossless", "constant torque", "viscous coast-down"):
        (row,) = rows(report, scenario, integrator, "continuous")
        assert row.order == pytest.approx(1.0, abs=0.1)


def test_coulomb_friction_rows(report):
    """Events located: every RK4 row with Coulomb friction within 1e-8 and fourth order;
    the fixed step: within its one-step friction impulse per stop."""
    (seed,) = rows(report, "seed", "rk4", "continuous")
    assert seed.n_stops == 0 and seed.max_rel_omega <= 1e-8
    for scenario in ("seed", "force-velocity", "stick-slip", "Coulomb coast-down"):
        for row in rows(report, scenario, "rk4"):
            assert row.max_rel_omega <= 1e-8, (scenario, row.input)
            assert row.order is None or row.order == pytest.approx(4.0, abs=0.3)
    for row in rows(report, "stick-slip", "rk4", events="off"):
        assert row.n_stops == 2
        bound = validate.STICKY.friction * validate.DT / (validate.STICKY.inertia * row.omega_scale)
        assert row.max_rel_omega <= bound


def test_held_input_and_lossless_rows(report):
    for scenario in ("seed, viscous only", "constant torque", "viscous coast-down", "lossless"):
        (row,) = rows(report, scenario, "rk4", "held")
        assert row.max_rel_omega <= 1e-9
    for row in rows(report, "lossless, zero torque"):
        assert row.max_abs_omega == 0.0
    for row in rows(report, "lossless"):
        assert row.balance_residual <= 1e-9 * row.work_scale


def test_a_missed_tolerance_exits_1(monkeypatch, capsys):
    bad = Row("made up", "rk4", "continuous", "locate", "closed form", 1.0, 1.0, 1.0, 0.0, 1.0, None,
              checks=[Check("max rel ω error", 1.0, 0.0, 1e-9, "test")])
    monkeypatch.setattr(validate, "run_validation", lambda **kw: Report([bad]))
    assert cli.main(["validate"]) == 1
    assert "FAIL: max rel ω error" in capsys.readouterr().out


def test_strap_rows(report):
    (linear,) = rows(report, "strap, linear", "rk4", "continuous")
    assert linear.max_rel_omega <= 1e-8 and linear.order == pytest.approx(4.0, abs=0.3)
    for slack in rows(report, "strap, slack phases", "rk4"):  # switches located
        assert slack.max_rel_omega <= 1e-8 and slack.order == pytest.approx(4.0, abs=0.3)
    kink = "strap, yo-yo (kink)"
    assert validate.KINK.turnaround == "kink"
    for row in rows(report, kink, "rk4"):  # kinks located: RK4's error on the ringing
        assert 0 < row.max_abs_omega <= 2 * row.bound and row.order == pytest.approx(4.0, abs=0.3)
    for row in rows(report, kink, events="off"):
        assert 0 < row.max_abs_omega <= row.bound  # the turnaround's kink, per step
    for row in rows(report, "strap, stiff vs rigid", "rk4"):
        assert row.max_abs_omega <= row.bound == pytest.approx(validate.stiff_bound(
            validate.STIFF, 15.0, 2.0))
    for row in rows(report, "strap, stiff build-up", "rk4"):   # against rigid_strap, R(θ)
        assert row.reference == "rigid ODE, R(θ)" and 0 < row.max_abs_omega <= row.bound


def test_anchor_rows(report):
    """The anchor's half turn through four or more turnarounds, on a plain drum, a strap
    that builds up and a cone: RK4 within 1e-8 relative, fourth order (issue: 1e-8, 4 ± 0.3)."""
    for scenario in ("strap, anchor swing", "strap, anchor, build-up", "strap, anchor, cone"):
        for row in rows(report, scenario, "rk4"):
            assert row.max_rel_omega <= 1e-8 and row.order == pytest.approx(4.0, abs=0.3), scenario
    from flywheel_mj.reference import solve_strap
    import numpy as np
    sol = solve_strap(validate.ANCHOR, validate.SWING, np.arange(8001) * 1e-3)
    assert sol.turnarounds.size >= 4 and not sol.stop_force.any() and sol.x.min() >= 0.0


def test_stop_row(report):
    """The seed strap workout on the anchor: the wheel is stopped through the wound strap,
    the handle held by the stop within twice its static give (1 − d)·τ²·f/m (measured 0.80
    of that; the give once read d·τ²·f/m, 99 times larger, and the depth was 0.008 of it);
    RK4 fourth order with the contacts located, its error within 3 × `ringing_bound`
    (measured 2.4 ×)."""
    for row in rows(report, "strap, stop", "rk4"):
        assert row.order == pytest.approx(4.0, abs=0.3) and 0.3 < row.stop_depth <= 1.0
        assert row.bound > 0.0 and row.max_abs_omega <= 3 * row.bound
        assert {"max |Δω| / (3 × ringing estimate)", "handle past the housing / the stop's give"} <= {
            c.name for c in row.checks}


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_the_independent_balance_catches_a_wrong_torque(integrator):
    """The rigid balance is checked with each term measured on its own: the work of the
    applied torque, ΔK, and each loss law integrated from the samples. It holds for the
    run as MuJoCo made it, and fails by orders of magnitude for a record whose torque is
    doubled or whose damping is off by 10% (the old residual, D taken as the rest of I·Δω,
    is round-off for both)."""
    import dataclasses

    from flywheel_mj.driver import simulate
    from flywheel_mj.params import Device, Simulation
    traj = simulate(Device(drag=1e-3), sim=Simulation(integrator=integrator))
    residual, bound = validate.independent_balance(traj)
    assert residual <= bound
    doubled = dataclasses.replace(traj, tau_step=2.0 * traj.tau_step)
    residual, bound = validate.independent_balance(doubled)
    assert residual > 100 * bound
    wrong_b = dataclasses.replace(traj, device=traj.device.replace(damping=1.1 * traj.device.damping))
    residual, bound = validate.independent_balance(wrong_b)
    assert residual > 10 * bound
