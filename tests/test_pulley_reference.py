"""The pulley geometry in the strap reference: the winding law's closed forms, the housing's
stop against MuJoCo's own joint limit, the anchor's turnaround, the rigid limit on a drum
of changing radius, and the fast path against the plain one.

Tolerances, from the numerics:
- geometry identities are exact algebra evaluated in floating point: a few ulp of the
  largest term (L, r0·θ), 1e-12 relative or absolute in m;
- the stop law against MuJoCo: both sides evaluate the same formula, the constraint solver
  (Newton, one scalar constraint) is exact on a quadratic cost: 1e-12 of the larger
  acceleration;
- DOP853 at rtol 1e-11: solver-vs-solver and solver-vs-exact checks at 1e-9 of max|y| (the
  margin measured in tests/test_reference_strap.py);
- the fast path (matrix exponentials, exact per step up to round-off) against DOP853 at
  rtol 1e-11: 1e-9 of max|y|.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flywheel_mj.params import Device, ParameterError
from flywheel_mj.profiles import ConstantPulse, PulseTrain, SinePulse, zero_profile
from flywheel_mj.reference.pulley import PulleyGeometry
from flywheel_mj.reference.strap import STOP_IMPEDANCE, STOP_TIMECONST, solve_strap
from flywheel_mj.reference.strap_closed_form import rigid_strap

R0, L = 0.01, 0.5
GEOMETRIES = {
    "plain": PulleyGeometry.build(pulley_radius=R0, strap_length=L),
    "build-up": PulleyGeometry.build(pulley_radius=R0, strap_length=L, strap_thickness=1.5e-3),
    "wide cone": PulleyGeometry.build(pulley_radius=R0, strap_length=L, wound_radius=0.02),
    "narrow cone": PulleyGeometry.build(pulley_radius=R0, strap_length=L, wound_radius=0.006),
    "kink build-up": PulleyGeometry.build(pulley_radius=R0, strap_length=L, strap_thickness=1.5e-3,
                                          turnaround="kink"),
}


def rel_err(y, y_true):
    return float(np.max(np.abs(np.asarray(y) - y_true)) / np.max(np.abs(y_true)))


# ---------------------------------------------------------------- the winding law

@pytest.mark.parametrize("name", GEOMETRIES)
def test_full_wind_and_theta_end_are_exact(name):
    g = GEOMETRIES[name]
    te, rw = g.theta_end, g.wound_radius
    assert abs(float(g.payout(0.0)[0])) < 1e-15 and abs(float(g.payout(g.span)[0])) < 1e-14
    assert te * (R0 + rw) / 2 == pytest.approx(L, rel=1e-14)           # L = θ_end (r0 + R_w)/2
    assert float(g.payout(0.0)[1]) == pytest.approx(rw, rel=1e-14)     # lever arm R_w at home
    if name == "build-up":                                             # by area: t·L = π(R_w² − r0²)
        assert rw == pytest.approx(math.sqrt(R0**2 + 1.5e-3 * L / math.pi), rel=1e-14)
        assert g.kappa == 1.5e-3 / (2 * math.pi)
    if "cone" in name:
        assert rw == pytest.approx(0.02 if name == "wide cone" else 0.006, rel=1e-14)


@pytest.mark.parametrize("name", ["plain", "build-up", "wide cone"])
def test_anchor_half_turn(name):
    """p′ = r0·cos u over the half turn: 0 at θ_end + π/2 (the handle at L + r0, its farthest)
    and −r0 at θ_end + π; p, p′ continuous at both joins, p″ too on a plain drum (jump κ)."""
    g = GEOMETRIES[name]
    te = g.theta_end
    p, p1, _ = g.payout(te + math.pi / 2)
    # u = (θ_end + π/2) − θ_end carries the rounding of θ_end: p′ = r0·cos u ~ r0·ulp(θ_end)
    assert abs(float(p1)) < 4 * R0 * np.spacing(te + math.pi)
    assert float(p) == pytest.approx(L + R0, rel=1e-15) and g.farthest == L + R0
    assert float(g.payout(te + math.pi)[1]) == pytest.approx(-R0, rel=1e-14)
    for join in g.joins():
        eps = 1e-9
        (pa, p1a, p2a), (pb, p1b, p2b) = (np.asarray(g.payout(join + d)) for d in (-eps, eps))
        assert abs(pb - pa) < 2 * R0 * eps and abs(p1b - p1a) < 1e-8 * R0
        jump = abs(p2b - p2a)
        assert jump == pytest.approx(g.kappa, abs=1e-8 * R0)


@pytest.mark.parametrize("name", GEOMETRIES)
def test_smooth_pieces_reproduce_the_law(name):
    """`segments` (the reference's pieces, each one formula) against `payout` at random θ,
    the stop's extensions included (p = R_w·θ below 0, −R_w·(θ − span) above span)."""
    g = GEOMETRIES[name]
    rng = np.random.default_rng(1)
    theta = rng.uniform(-1.0, g.span + 1.0, 2000)
    segs = g.segments()
    assert segs[0].lo == -math.inf and segs[-1].hi == math.inf
    assert all(a.hi == b.lo for a, b in zip(segs, segs[1:]))
    want = np.array(g.payout(theta))
    for sg in segs:
        sel = (theta >= sg.lo) & (theta <= sg.hi)
        got = np.array(sg.payout(theta[sel]))
        np.testing.assert_allclose(got, want[:, sel], rtol=0, atol=1e-12)
    kinds = [sg.kind_hi for sg in segs[:-1]]
    assert kinds.count("turnaround") == 1


# ---------------------------------------------------------------- the housing's stop

def test_stop_law_is_mujocos_joint_limit():
    """A slide joint with the limit of models/flywheel.xml (range 0..1000, solreflimit
    "0.01 1", solimplimit "0.99 0.99 0.001"), a handle pushed into it at random states:
    MuJoCo's acceleration against a = a_unc + max(0, d(a_ref − a_unc)) with
    a_ref = −2/(d τ) v − 1/(d τ²) x, the law the reference integrates."""
    mujoco = pytest.importorskip("mujoco")
    xml = f"""<mujoco><option timestep="0.001" integrator="RK4"/><worldbody>
      <body><joint name="s" type="slide" axis="1 0 0" limited="true" range="0 1000"
        solreflimit="{STOP_TIMECONST} 1" solimplimit="{STOP_IMPEDANCE} {STOP_IMPEDANCE} 0.001"/>
        <geom type="sphere" size="0.01" mass="0.5" contype="0" conaffinity="0"/></body>
      <body><joint type="hinge" axis="0 0 1" frictionloss="0.02"/>
        <geom type="cylinder" size="0.1 0.01" mass="1" contype="0" conaffinity="0"/></body>
    </worldbody><actuator><motor joint="s"/></actuator></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    mass, dd, tau = 0.5, STOP_IMPEDANCE, STOP_TIMECONST
    active = 0
    for _ in range(300):
        x = -abs(rng.normal()) * 10.0 ** rng.uniform(-6, -2) * rng.choice([1, -1, 1])
        v, F = rng.normal() * 0.5, rng.normal() * 30
        d.qpos[0], d.qvel[0], d.ctrl[0], d.qvel[1] = x, v, F, rng.normal()
        mujoco.mj_forward(m, d)
        a_unc = F / mass
        a_ref = -2 / (dd * tau) * v - x / (dd * tau * tau)
        a = a_unc + (max(0.0, dd * (a_ref - a_unc)) if x < 0 else 0.0)
        active += a != a_unc
        assert d.qacc[0] == pytest.approx(a, rel=1e-12, abs=1e-12 * max(abs(a_unc), 1.0))
    assert active > 50            # the law was exercised on both sides of its max(0, ·)


SQUAT = Device(mode="strap", inertia=0.05, pulley_radius=0.015, strap_length=0.5, handle_mass=40.0,
               strap_stiffness=2e5, strap_damping=8000.0, damping=0.0, friction=0.0)


def test_the_wheel_is_stopped_through_the_fully_wound_strap():
    """A wheel rewinding at 20 rad/s with the handle 5 cm out: the strap winds fully, pulls
    the handle into the housing, stretches, and stops the wheel there (ω reverses while the
    stop pushes: the stretched strap throws it back); the handle never goes further in than
    the stop's own give, and the energy balance closes with the stop's work measured on
    its own."""
    dev = SQUAT.replace(friction=0.05, damping=0.01)
    g = dev.geometry
    th0 = g.span - 0.05 / g.r0               # 5 cm out on the second side
    t = np.arange(0, 1.0, 1e-4)
    sol = solve_strap(dev, zero_profile(), t, x0=float(g.payout(th0)[0]), theta0=th0, omega0=20.0)
    kinds = [k for _, k in sol.events]
    assert "end_stop" in kinds and sol.stop_force.max() > 0.0
    on, off = (dict((k, te) for te, k in sol.events)[k] for k in ("end_stop", "end_release"))
    reverse = [te for te, k in sol.events if k == "reverse"]
    assert len(reverse) == 1 and on < reverse[0] < off
    assert sol.theta.max() > g.span                 # stretched past the full wind
    # the push is MuJoCo's law (test above) wherever the handle is in: d·(m·a_ref − F + T)
    k_s, b_s = 1.0 / (STOP_IMPEDANCE * STOP_TIMECONST**2), 2.0 / (STOP_IMPEDANCE * STOP_TIMECONST)
    law = STOP_IMPEDANCE * (dev.handle_mass * (-b_s * sol.v - k_s * sol.x) - sol.force + sol.tension)
    inside = sol.stop_force > 0.0
    assert inside.sum() > 100 and np.all(sol.x[inside] < 1e-12)
    np.testing.assert_allclose(sol.stop_force[inside], law[inside], rtol=1e-12, atol=1e-9)
    # the stop holds the handle to within its give: |x| ≲ f/(m k_s) at the largest push
    assert sol.x.min() > -2.0 * sol.stop_force.max() / (dev.handle_mass * k_s)
    assert sol.theta.max() < g.span + 0.5
    # W_stop on its own: ∫ −f_stop·v dt by the trapezoid rule on 20000 samples from the
    # contact (where f_stop jumps by d·m·b_s·|v|) to the release (where it has eased to 0):
    # error ~ (h²/12)·∫|(f v)″|, h = 4.5 µs: below 1e-5 relative
    fine = on + np.linspace(0.0, off - on, 20001)
    s2 = solve_strap(dev, zero_profile(), np.concatenate(([0.0], fine)), x0=float(g.payout(th0)[0]),
                     theta0=th0, omega0=20.0)
    power = -s2.stop_force[1:] * s2.v[1:]
    assert s2.stop_force[-1] < 1e-9 * s2.stop_force.max() and s2.stop_force[1] > 0.0
    w_stop = float(np.sum(np.diff(fine) * 0.5 * (power[1:] + power[:-1])))
    assert sol.work_stop[-1] == pytest.approx(w_stop, rel=1e-5)    # measured 6.9e-7
    e0 = 0.5 * dev.inertia * 20.0**2
    assert np.max(np.abs(sol.energy_residual)) < 1e-9 * e0


def test_a_wheel_rewinding_through_the_full_wind_crosses_the_join_at_zero():
    """The strap workout on a cone narrowing as it winds (wound_radius 0.08 m < r0 0.12 m):
    at 4.81 s the handle is in the stop and the wheel still turns back through θ = 0, the
    join of the drum with the law past the full wind. A join is located in time to a few
    ulp of t, so θ lies within |ω|·ulp(t) of it either side; at θ = 0 the angle's own
    rounding scale is ~0, and without the tie of |ω|·ulp(t) the two pieces handed the
    state back and forth until the reference gave up ("no progress at t = 4.8057 s")."""
    t = np.arange(0, 5001) * 1e-3
    pulls = PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0))
    sol = solve_strap(Device(mode="strap", wound_radius=0.08), pulls, t, input="held", dt=1e-3)
    assert sol.theta.min() < -0.05                   # past the full wind, stretched in the stop
    assert "join" in [k for te, k in sol.events if 4.80 < te < 4.81]
    e0 = float(np.max(sol.kinetic_wheel))
    assert np.max(np.abs(sol.energy_residual)) < 1e-9 * e0


# ---------------------------------------------------------------- the turnaround

@pytest.mark.parametrize("v0,anchor_kN,kink_kN", [(0.8, 2.0, 12.8), (1.5, 6.2, 24.0), (2.5, 14.7, 40.0)])
def test_a_load_coasting_into_the_turnaround(v0, anchor_kN, kink_kN):
    """The squat-like device (I 0.05, r 0.015 m, L 0.5 m, 40 kg, k 2e5, c 8000), the load
    coasting out at v0 into the turnaround. Rigid strap over the anchor's half turn
    (p′ = r0 cos u, p″ = −r0 sin u): (I + m p′²)ω² is conserved and the tension
    T = m r0 ω² sin u · I/(I + m p′²), largest at u = π/2:
    T_rigid = (m v0²/r0)·(1 + m r0²/I). The strap's stiffness adds at most the overshoot of
    a (damped) oscillator whose load rises monotonically to its peak (Duhamel: the step
    response's peak, 1 + e^{−πζ/√(1−ζ²)} for ζ < 1, 1 for ζ ≥ 1; ζ = 1.54 here). With the
    kink the lever arm jumps and the damper's tension jumps with it: 6 to 13 times higher."""
    from flywheel_mj.reference.strap_closed_form import damping_ratio
    m, r0, inertia = SQUAT.handle_mass, SQUAT.pulley_radius, SQUAT.inertia
    zeta = damping_ratio(SQUAT)
    overshoot = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)) if zeta < 1 else 0.0
    bound = m * v0**2 / r0 * (1 + m * r0**2 / inertia) * (1 + overshoot)
    t = np.arange(0, 0.12, 1e-4)
    peaks = {}
    for turn in ("anchor", "kink"):
        dev = SQUAT.replace(turnaround=turn)
        th0 = dev.geometry.theta_end - 2.0
        start = dict(x0=float(dev.geometry.payout(th0)[0]), v0=v0, theta0=th0, omega0=v0 / r0)
        sol = solve_strap(dev, zero_profile(), t, **start)
        assert sol.turnarounds.size == 1
        # the kink's peak is the damper's jump at the turnaround itself: sample it there
        t_turn = float(sol.turnarounds[0])
        at = solve_strap(dev, zero_profile(), [0.0, t_turn, t_turn + 1e-12], **start)
        peaks[turn] = max(sol.tension.max(), at.tension.max())
    assert peaks["anchor"] <= bound
    assert peaks["anchor"] == pytest.approx(anchor_kN * 1e3, rel=0.01)     # the figures
    assert peaks["kink"] == pytest.approx(kink_kN * 1e3, rel=0.01)
    assert peaks["kink"] > 2.0 * bound


def test_the_farthest_handle_position_in_a_slow_pull():
    """A slow steady pull (40 N on the squat device's plain drum, the strap nearly rigid):
    the handle's farthest point is L + r0, reached where p′ = 0 (θ_end + π/2)."""
    dev = SQUAT.replace(handle_mass=0.5, strap_damping=400.0, friction=0.02, damping=0.01)
    t = np.arange(0, 3.0, 1e-3)
    sol = solve_strap(dev, PulseTrain(ConstantPulse(40.0, 3.0), (0.0,)), t)
    assert sol.turnarounds.size == 1
    g = dev.geometry
    k = int(np.argmax(sol.paid_out))
    assert sol.paid_out.max() == pytest.approx(L + dev.pulley_radius, rel=1e-6)
    assert sol.theta[k] == pytest.approx(g.theta_end + math.pi / 2, abs=0.05)
    # the handle follows p to the strap's stretch T/k (≤ 3 N/2e5 N/m) plus its dynamics
    assert sol.x.max() == pytest.approx(L + dev.pulley_radius, abs=1e-3)


# ---------------------------------------------------------------- the rigid limit, fast path

@pytest.mark.parametrize("name", ["build-up", "wide cone", "narrow cone"])
def test_stiff_strap_converges_to_the_variable_radius_rigid_limit(name):
    """k → ∞ on a drum of changing radius: (I + m p′²)ω̇ = p′F − m p′p″ω² − bω − τ_c;
    the gap is first order in the compliance: ×10 in k, ÷10 in max|Δω| (to 5%)."""
    g = GEOMETRIES[name]
    base = Device(mode="strap", inertia=0.05, pulley_radius=R0, strap_length=L, handle_mass=0.5,
                  strap_thickness=1.5e-3 if name == "build-up" else 0.0,
                  wound_radius=None if name == "build-up" else g.wound_radius)
    pull = PulseTrain(SinePulse(40.0, 1.0), (0.0,))
    t = np.arange(1001) * 1e-3
    rigid = rigid_strap(base, pull, t)
    assert rigid.theta.max() < g.theta_end and rigid.tension.min() > -1e-9
    errs = []
    for k in (1e6, 1e7):
        from flywheel_mj.reference.strap_closed_form import critical_damping
        dev = base.replace(strap_stiffness=k)
        dev = dev.replace(strap_damping=critical_damping(dev))
        sol = solve_strap(dev, pull, t)
        errs.append(float(np.max(np.abs(sol.omega - rigid.omega))))
    # the stiff strap lags the rigid limit by a stretch ∝ 1/k (measured 5.6e-7 of max ω at
    # 1e7 N/m), to first order: the next term, relative 1/k, is what the ratio misses
    # (measured 9.3e-5)
    assert errs[1] < 1e-5 * np.max(np.abs(rigid.omega))
    assert errs[0] / errs[1] == pytest.approx(10.0, rel=1e-3)


def test_rigid_limit_on_a_plain_drum_is_the_rigid_device():
    from flywheel_mj.reference import rigid_limit, rigid_torque_profile, solve
    dev = Device(mode="strap", strap_length=100.0)
    pull = PulseTrain(SinePulse(15.0, 2.0), (0.0,))
    t = np.arange(2001) * 1e-3
    for kw in (dict(), dict(input="held", dt=1e-3)):
        a = solve(rigid_limit(dev), rigid_torque_profile(pull, dev), t, **kw)
        b = rigid_strap(dev, pull, t, **kw)
        # 10× the solvers' tolerance 1e-12 (measured 1.6e-14 and 5.1e-14)
        assert rel_err(b.omega, a.omega) < 1e-11 and np.array_equal(a.stuck, b.stuck)


@pytest.mark.parametrize("input_mode", ["continuous", "held"])
@pytest.mark.parametrize("turnaround", ["anchor", "kink"])
def test_fast_path_equals_the_plain_integration(input_mode, turnaround):
    """The seed strap workout (three pulls, turnarounds, slack, the stop, stick-slip): the
    matrix exponentials on the linear pieces against DOP853 everywhere; same events."""
    dev = Device(mode="strap", turnaround=turnaround)
    pulls = PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0))
    t = np.arange(8001) * 1e-3
    kw = dict(input=input_mode, dt=1e-3)
    fast = solve_strap(dev, pulls, t, **kw)
    plain = solve_strap(dev, pulls, t, fast=False, **kw)
    assert fast.n_fast > 1000 and plain.n_fast == 0
    assert [k for _, k in fast.events] == [k for _, k in plain.events]
    assert np.allclose([t for t, _ in fast.events], [t for t, _ in plain.events], rtol=0, atol=1e-9)
    # against DOP853 at rtol 1e-11: 100× that where the input's pieces are integrated
    # (continuous, measured 7.1e-11), 1e-11 where each held step is one phase (measured 6.6e-13)
    bound = 1e-9 if input_mode == "continuous" else 1e-11
    for name in ("x", "v", "theta", "omega", "work", "dissipated_axle", "work_stop", "tension"):
        assert rel_err(getattr(fast, name), getattr(plain, name)) < bound, name
    assert "end_stop" in {k for _, k in fast.events}


def test_a_recorded_force_takes_the_fast_path_and_equals_the_plain_integration():
    """A force recorded at 500 Hz (`fit.strap.RecordedForce`, Akima's C1 cubic through the
    samples): each interval's cubic as the input's own linear system (F and its first three
    derivatives as states), the linear pieces by the matrix exponential, against DOP853
    everywhere at rtol 1e-13: the same events, the states and the energies to 1e-9 of their
    range (measured 3.9e-11 in v). DOP853 at its default rtol 1e-11 is the less accurate of
    the two here (3.1e-9 in v: Akima's second derivative jumps at every sample, inside its
    steps), so the comparison is with the tighter one."""
    from flywheel_mj.fit.strap import RecordedForce
    dev = Device(mode="strap")
    t = np.arange(1501) * 2e-3
    pulls = PulseTrain(SinePulse(15.0, 2.0), (0.0,))
    force = RecordedForce(t, pulls(t))
    fast = solve_strap(dev, force, t)
    plain = solve_strap(dev, force, t, fast=False, rtol=1e-13, atol=1e-14)
    assert fast.n_fast > 1000 and plain.n_fast == 0
    assert [k for _, k in fast.events] == [k for _, k in plain.events]
    assert {"turnaround", "slack", "taut"} <= {k for _, k in fast.events}
    assert np.allclose([t for t, _ in fast.events], [t for t, _ in plain.events], rtol=0, atol=1e-9)
    for name in ("x", "v", "theta", "omega", "work", "dissipated_axle", "tension"):
        assert rel_err(getattr(fast, name), getattr(plain, name)) < 1e-9, name


def test_a_strap_too_short_is_refused_at_once():
    with pytest.raises(ParameterError, match="strap_length"):
        solve_strap(Device(mode="strap", strap_length=1e-9), zero_profile(), [0.0, 1.0])
