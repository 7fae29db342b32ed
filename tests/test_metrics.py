"""The workout metrics: one definition over (time, users), checked against closed forms, and
the streamed population form against the one-trajectory form.

A lossless wheel under a constant torque τ from rest has ω = τt/I exactly (RK4 and the held
step integrate a linear ω without error), so the power τω = τ²t/I is linear in t and
every trapezoid sum of it is exact: the energy over [a, b] is τ²(b² − a²)/(2I), the peak
power τ²b/I at the window's last sample, the impulse τ(b − a). The tolerances are the
round-off of the ~1e3 additions in the cumulative sums, relative 1e-12.
"""

import dataclasses

import numpy as np
import pytest

from flywheel_mj import Device, Simulation, simulate
from flywheel_mj.metrics import BatchMetrics, WindowMetrics, metric_columns, metric_row, session_metrics
from flywheel_mj.profiles import ConstantPulse, PulseTrain

TAU, INERTIA = 2.0, 0.05
DEV = Device(inertia=INERTIA, damping=0.0, friction=0.0)
#: reps of 0.3 s at 0.2 s, 0.7 s and 1.3 s (the last outside a 1.2 s run), the torque held
#: on from 0 to 1.2 s by a pulse covering the run
PROFILE = PulseTrain(ConstantPulse(TAU, 5.0), (0.0,))


def _reps():
    return [(0.2, 0.5), (0.7, 1.0), (1.3, 1.6)]


def test_rep_metrics_meet_the_closed_forms_of_a_uniformly_accelerated_wheel():
    sim = Simulation(dt=0.001, t_end=1.2, input="held")
    traj = simulate(DEV, PROFILE, sim)
    np.testing.assert_allclose(traj.omega, TAU * traj.t / INERTIA, rtol=1e-12, atol=1e-12)
    traj = dataclasses.replace(traj, windows=tuple(_reps()))
    m = session_metrics(traj)
    assert len(m.reps) == 2                                # the third starts after the run
    for rep, (a, b) in zip(m.reps, _reps()):
        energy = TAU**2 * (b * b - a * a) / (2 * INERTIA)
        assert rep.energy == pytest.approx(energy, rel=1e-12)
        assert rep.mean_power == pytest.approx(energy / (b - a), rel=1e-12)
        assert rep.peak_power == pytest.approx(TAU**2 * b / INERTIA, rel=1e-12)
        assert rep.time_of_peak_power == pytest.approx(b, abs=1e-12)
        assert rep.peak_omega == pytest.approx(TAU * b / INERTIA, rel=1e-12)
        assert rep.impulse == pytest.approx(TAU * (b - a), rel=1e-12)
    assert m.peak_energy == pytest.approx(0.5 * INERTIA * (TAU * 1.2 / INERTIA) ** 2, rel=1e-12)
    assert m.impulse == pytest.approx(TAU * 1.2, rel=1e-12)


def test_streamed_blocks_equal_one_block_bit_for_bit():
    """`WindowMetrics` fed in uneven blocks that share their edge samples gives exactly the
    numbers of one block: the block edges change nothing (the population's streaming)."""
    rng = np.random.default_rng(3)
    t = np.arange(501) * 0.002
    n = 5
    start = rng.uniform(0.0, 0.6, (3, n))
    end = start + rng.uniform(0.0, 0.5, (3, n))
    series = [rng.normal(size=(t.size, n)) for _ in range(2)]
    power, speed = series[0], np.abs(series[1])
    work, impulse = np.cumsum(power, axis=0), np.cumsum(series[1], axis=0)
    whole = WindowMetrics(t, start, end)
    whole.update(0, power, work, speed, impulse)
    parts = WindowMetrics(t, start, end)
    edges = [0, 7, 8, 130, 256, 400, 500]
    for ka, kb in zip(edges[:-1], edges[1:]):
        sl = slice(ka, kb + 1)
        parts.update(ka, power[sl], work[sl], speed[sl], impulse[sl])
    lean = WindowMetrics(t, start, end, peak_times=False)     # the population's form
    for ka, kb in zip(edges[:-1], edges[1:]):
        sl = slice(ka, kb + 1)
        lean.update(ka, power[sl], work[sl], speed[sl], impulse[sl])
    for name in ("peak_power", "k_peak", "peak_omega", "energy", "mean_power", "impulse"):
        np.testing.assert_array_equal(getattr(parts, name), getattr(whole, name), err_msg=name)
        if name != "k_peak":
            np.testing.assert_array_equal(getattr(lean, name), getattr(whole, name), err_msg=name)
    # and the definitions themselves, user by user, with plain NumPy
    for r in range(3):
        for i in range(n):
            k0, k1 = whole.k0[r, i], whole.k1[r, i]
            assert t[k0] >= start[r, i] - 1e-12 and (k0 == 0 or t[k0 - 1] < start[r, i] - 1e-12)
            assert whole.peak_power[r, i] == power[k0:k1 + 1, i].max()
            assert whole.k_peak[r, i] == k0 + np.argmax(power[k0:k1 + 1, i])
            assert whole.energy[r, i] == work[k1, i] - work[k0, i]


def test_batch_metrics_of_one_user_are_the_trajectory_metrics():
    """The population's streamed metrics of a held run equal `metric_row` of the same run's
    `session_metrics`: one definition, so to the round-off of the cumulative work's
    different summation order (relative 1e-12)."""
    sim = Simulation(dt=0.001, t_end=1.2, input="held")
    traj = simulate(DEV, PROFILE, sim)
    traj = dataclasses.replace(traj, windows=tuple(_reps()))
    windows = np.array(_reps())[:, None, :]
    batch = BatchMetrics(windows, sim, INERTIA)
    tau = np.full((sim.n_steps + 1, 1), TAU)
    for ka in range(0, sim.n_steps, 256):
        kb = min(ka + 256, sim.n_steps)
        batch.update(ka, tau[ka:kb + 1], traj.omega[ka:kb + 1, None])
    row = batch.result()[0]
    ref = metric_row(session_metrics(traj), 3)
    assert len(row) == len(metric_columns(3))
    assert np.isnan(row[-4:]).all() and np.isnan(ref[-4:]).all()      # the rep after the run
    np.testing.assert_allclose(row[:-4], ref[:-4], rtol=1e-12)


@pytest.mark.parametrize("turnaround,offset", [("anchor", 0.5 * np.pi), ("kink", 0.0)])
def test_strap_phases_turn_where_the_lever_arm_changes_sign(turnaround, offset):
    """The concentric phase lasts while the strap pays out, ṗ = p′(θ)·ω > 0. A pull of 0.3 s
    sets the wheel spinning; it coasts on through the turnaround, rewinding the strap, until
    the fully wound strap turns it back; over a rep window that ends before that, the wheel
    turns one way, so the concentric phase is the samples with ω > 0 before the lever arm p′
    changes sign: at the anchor's θ_end + π/2 (the handle at its farthest, L + r0) or at the
    kink's θ_end; the rest of the window is eccentric. The turnaround's time is that of the
    first sample past it, on the run's own grid."""
    from flywheel_mj.profiles import SinePulse
    dev = Device(mode="strap", turnaround=turnaround, pulley_radius=0.05, strap_length=0.3,
                 inertia=0.05, strap_stiffness=2e5, strap_damping=200.0, handle_mass=1.0)
    traj = simulate(dev, PulseTrain(SinePulse(150.0, 0.3), (0.0,)), Simulation(t_end=1.0))
    # the wheel starts from rest; the last sample before it turns back ends the window
    first = int(np.argmax(traj.omega > 0))
    last = first + int(np.argmax(traj.omega[first:] <= 0)) - 1
    traj = dataclasses.replace(traj, windows=((0.0, float(traj.t[last])),))
    turn = dev.turnaround_angle + offset
    k = int(np.argmax(traj.theta > turn))
    assert traj.theta[k] > turn >= traj.theta[k - 1] and k < last
    ph = session_metrics(traj).reps[0].phases
    assert ph.time_to_turnaround == pytest.approx(traj.t[k] - traj.t[0], abs=1e-12)
    assert ph.concentric_duration == pytest.approx((k - first) * traj.dt, abs=1e-12)
    assert ph.eccentric_duration == pytest.approx((last + 1 - k) * traj.dt, abs=1e-12)
