"""The strap study: the same workout for a range of strap stiffness and damping.

For each strap: peak tension, the tension's ringing frequency measured from the trace of a
pluck (`pluck_frequency`) against the closed form, the energy lost in the strap and delivered to the wheel, peak
wheel speed, the difference from the rigid device (before the first turnaround), and
concentric and eccentric power. Each strap is run at dt and dt/2: where the results
differ by more than `CONVERGENCE_TOL` (or the run diverges) dt is halved until they
agree, and the row says which dt it needed: too stiff for the chosen dt is detected by
measurement, not guessed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np

from .. import strap as strap_physics
from ..driver import SimulationDiverged, simulate
from ..metrics import session_metrics
from ..params import Device, Simulation
from ..profiles import ConstantPulse, PulseTrain
from ..trajectory import StrapTrajectory

#: Relative change between dt and dt/2, of each of peak |ω|, final ω, the user's work and
#: the strap's dissipation, below which a run counts as converged. (The sampled peak
#: tension is no measure of convergence: at the turnaround ṡ jumps by 2rω, so the damper's
#: tension jumps by 2crω, and its sampled maximum depends on where a sample falls.)
CONVERGENCE_TOL = 0.01


def _summary_values(traj) -> np.ndarray:
    return np.array([np.abs(traj.omega).max(), traj.omega[-1], traj.work[-1], traj.dissipated_strap[-1]])
#: At most this many halvings of dt per strap.
MAX_HALVINGS = 5


@dataclass(frozen=True)
class StrapRow:
    stiffness: float            #: N/m
    damping: float              #: N s/m
    natural_frequency: float    #: rad/s, √(k(1/m + r²/I))
    damping_ratio: float
    damped_frequency: float     #: rad/s, ω_n√(1 − ζ²) (nan if ζ ≥ 1)
    measured_frequency: float   #: rad/s, from the tension trace of a pluck (nan: overdamped)
    peak_tension: float         #: N
    strap_dissipated: float     #: J
    wheel_energy: float         #: J, delivered to the wheel by the strap
    peak_omega: float           #: rad/s
    rigid_difference: float     #: rad/s, max|ω − ω_rigid| before the first turnaround
    concentric_power: float     #: W, mean over reps of the concentric mean power
    eccentric_power: float      #: W, mean over reps of the eccentric (braking) mean power
    dt: float                   #: s, the dt the row's numbers come from
    converged: bool
    warning: str                #: empty, or why dt had to shrink

    def as_dict(self) -> dict:
        return asdict(self)


def ringing_frequency(t: np.ndarray, signal: np.ndarray) -> float:
    """Angular frequency (rad/s) of a damped oscillation in `signal`.

    The extrema of e^(−ζω_n t)·cos(ω_d t + φ) plus a constant are spaced exactly π/ω_d,
    so the zero crossings of d(signal)/dt (central differences, crossings interpolated
    linearly) are timed, and π/ω_d is the least-squares slope of crossing time against
    crossing number (the first crossing, shaped by the start, is left out). nan when
    fewer than 4 crossings remain.
    """
    y = np.gradient(signal, t)
    k = np.flatnonzero(np.signbit(y[1:]) != np.signbit(y[:-1]))
    # Keep the crossings while the lobes between them stand above round-off (1e-8 of the
    # largest): past that the ringing has decayed and crossings are noise.
    lobes = [np.max(np.abs(y[a:b + 1])) for a, b in zip(k[:-1], k[1:])]
    big = np.flatnonzero(np.asarray(lobes) < 1e-8 * np.max(np.abs(y)))
    if big.size:
        k = k[:big[0] + 1]
    k = k[1:]
    if len(k) < 4:
        return float("nan")
    crossings = t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])
    slope = np.polyfit(np.arange(len(crossings)), crossings, 1)[0]
    return float(math.pi / slope)


def pluck_frequency(device: Device, force: float, *, periods: float = 8.0) -> float:
    """The strap's ringing frequency measured in MuJoCo, rad/s.

    The pluck: the taut linear strap with a free wheel (b = τ_c = 0: the closed form's
    assumptions), a step force `force` (N) on the handle from rest; the tension rings
    about its mean while the whole device accelerates. Run at 100 steps per period of
    the closed-form damped frequency (RK4) for `periods` periods or until the ringing
    has decayed to 1e-6 of its start, and timed from the tension trace by
    `ringing_frequency`. nan if the strap is overdamped (ζ ≥ 1).
    """
    zeta = strap_physics.damping_ratio(device)
    if zeta >= 1.0:
        return float("nan")
    wd = strap_physics.natural_frequency(device) * math.sqrt(1.0 - zeta**2)
    period = 2 * math.pi / wd
    decay_periods = math.log(1e6) * math.sqrt(1.0 - zeta**2) / (2 * math.pi * max(zeta, 1e-12))
    n = int(round(max(3.0, min(periods, decay_periods)) * 100))
    dt = period / 100.0
    free = device.replace(damping=0.0, friction=0.0, strap_model="linear", mode="strap",
                          strap_length=1e3)  # no turnaround during the pluck
    traj = simulate(free, PulseTrain(ConstantPulse(force, 2 * n * dt), (0.0,)),
                    Simulation(dt=dt, t_end=n * dt, integrator="rk4"))
    assert isinstance(traj, StrapTrajectory)
    return ringing_frequency(traj.t, traj.tension)


def _run_converged(device: Device, profile, sim: Simulation):
    """Run at dt, dt/2, ... until two successive runs agree; returns (traj, converged, note)."""
    previous = None
    dt = sim.dt
    first_problem = ""
    for halving in range(MAX_HALVINGS + 2):
        try:
            traj = simulate(device, profile, sim.replace(dt=dt))
        except SimulationDiverged:
            first_problem = first_problem or f"diverges at dt = {dt:g} s"
            previous, dt = None, dt / 2
            continue
        if previous is not None:
            a, b = _summary_values(traj), _summary_values(previous)
            change = float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-6)))
            if change <= CONVERGENCE_TOL:
                note = "" if halving == 1 else (
                    f"too stiff for dt = {sim.dt:g} s with {sim.integrator} "
                    f"({first_problem}); "
                    f"dt = {previous.sim.dt:g} s converges")
                return previous, True, note
            first_problem = first_problem or (
                f"peak ω, work or strap dissipation change by {100 * change:.1f}% when dt "
                f"halves from {previous.sim.dt:g} s")
        previous, dt = traj, dt / 2
    note = (f"too stiff for dt = {sim.dt:g} s with {sim.integrator}: not converged down to dt = "
            f"{dt * 2:g} s ({first_problem})")
    if previous is None:
        raise SimulationDiverged(f"strap k = {device.strap_stiffness:g} N/m {first_problem} and below")
    return previous, False, note


def strap_row(device: Device, profile: PulseTrain, sim: Simulation) -> StrapRow:
    """Run one strap and measure it."""
    traj, converged, note = _run_converged(device, profile, sim)
    wn = strap_physics.natural_frequency(device)
    zeta = strap_physics.damping_ratio(device)
    wd = wn * math.sqrt(1.0 - zeta**2) if zeta < 1.0 else float("nan")
    above = traj.theta > device.turnaround_angle
    cross = np.flatnonzero(above[1:] != above[:-1])
    k_turn = int(cross[0]) if cross.size else len(traj.t) - 1  # last sample before the kink
    measured = pluck_frequency(device, float(np.max(np.abs(profile(traj.t)))) or 1.0)
    rigid_dev = strap_physics.rigid_limit(device)
    rigid = simulate(rigid_dev, strap_physics.rigid_torque_profile(profile, device), traj.sim)
    metrics = session_metrics(traj)
    phases = [r.phases for r in metrics.reps if r.phases is not None]
    return StrapRow(
        stiffness=device.strap_stiffness, damping=device.strap_damping, natural_frequency=wn,
        damping_ratio=zeta, damped_frequency=wd, measured_frequency=measured,
        peak_tension=float(traj.tension.max()), strap_dissipated=float(traj.dissipated_strap[-1]),
        wheel_energy=float(traj.wheel_work[-1]), peak_omega=float(np.abs(traj.omega).max()),
        rigid_difference=float(np.max(np.abs(traj.omega[:k_turn + 1] - rigid.omega[:k_turn + 1]))),
        concentric_power=float(np.mean([p.concentric_mean_power for p in phases])) if phases else 0.0,
        eccentric_power=float(np.mean([p.eccentric_mean_power for p in phases])) if phases else 0.0,
        dt=traj.sim.dt, converged=converged, warning=note)


def _row_job(args):
    return strap_row(*args)


def run_strap_study(device: Device, profile: PulseTrain, sim: Simulation, stiffness, damping, *,
                    workers: int | None = None,
                    progress: Callable[[int, int], None] | None = None) -> list[StrapRow]:
    """Every (k, c) of the grid, in processes (`parallel.ordered_map`). Rows in grid order,
    k fastest."""
    from .parallel import ordered_map
    jobs = [(device.replace(mode="strap", strap_stiffness=float(k), strap_damping=float(c)), profile, sim)
            for c in damping for k in stiffness]
    rows: list[StrapRow] = []
    for i, row in enumerate(ordered_map(_row_job, jobs, workers=workers)):
        rows.append(row)
        if progress:
            progress(i + 1, len(jobs))
    return rows
