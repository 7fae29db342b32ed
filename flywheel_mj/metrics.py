"""Workout metrics: per rep and per session, from a `Trajectory`.

Per rep (the profile's window [start, end) plus nothing after it):
peak and mean user power (W), energy delivered (J, the work by the user over the
window), peak ω (rad/s), impulse ∫τ_user dt (N m s), and the time of peak power.
Per session: totals, the work-energy balance W = ΔK + D, and the axle's losses split by
law (viscous, quadratic drag, Coulomb) with the drag's share.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .trajectory import StrapTrajectory, Trajectory


@dataclass(frozen=True)
class RepMetrics:
    rep: int                  #: 1-based rep number
    start: float              #: s
    end: float                #: s
    peak_power: float         #: W, max of τ_user·ω over the window
    mean_power: float         #: W, energy / window duration
    energy: float             #: J, user work over the window
    peak_omega: float         #: rad/s, max |ω| over the window
    impulse: float            #: N m s, ∫τ_user dt over the window
    time_of_peak_power: float  #: s
    phases: "StrapPhases | None" = None  #: strap mode: concentric and eccentric phases
    person: "PersonRep | None" = None    #: drive = person: the rep as flywheel apps report it

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class StrapPhases:
    """Concentric (strap paying out) and eccentric (strap rewinding) parts of a rep.

    Powers are the user's, F_user·v: positive in the concentric phase; in the eccentric
    phase the user brakes the returning handle and the braking power −F_user·v is
    reported as a positive number.
    """

    concentric_duration: float      #: s
    concentric_peak_power: float    #: W
    concentric_mean_power: float    #: W
    eccentric_duration: float       #: s
    eccentric_peak_power: float     #: W (braking, positive)
    eccentric_mean_power: float     #: W (braking, positive)
    peak_power_ratio: float         #: eccentric : concentric peak power
    mean_power_ratio: float         #: eccentric : concentric mean power
    time_to_turnaround: float | None  #: s from the rep's start to θ = θ_end (None: none)
    peak_tension_at_turnaround: float | None  #: N, max T within `TURNAROUND_WINDOW` after it


@dataclass(frozen=True)
class PersonRep:
    """One rep of the person (drive = person), by the person's own phases: concentric from
    the pull's start to the turnaround (the handle turned back), eccentric from there to the
    handle at rest. Powers are the person's F·v, the eccentric ones as positive numbers (the
    power absorbed); works are Σ h·F̄·v̄ over the phase's steps (the integrator's weights)."""

    con_mean_power: float     #: W, con_work / concentric duration
    con_peak_power: float     #: W
    ecc_mean_power: float     #: W, ecc_work / eccentric duration
    ecc_peak_power: float     #: W
    ecc_con_ratio: float      #: eccentric over concentric peak power
    con_peak_force: float     #: N
    ecc_peak_force: float     #: N
    peak_handle_speed: float  #: m/s
    rep_duration: float       #: s
    con_work: float           #: J, done by the person
    ecc_work: float           #: J, absorbed by the person
    range_of_motion: float    #: m, farthest minus nearest handle position in the rep


def person_rep(traj, a: int, b: int, c: int) -> PersonRep:
    """`PersonRep` of the rep whose concentric steps are a..b−1 and eccentric b..c−1."""
    h, force, v = traj.dt, traj.force_user, traj.v
    power = force * v
    step_power = traj.force_step * traj.v_mid
    con_w = float(np.sum(h * step_power[a:b]))
    ecc_w = float(-np.sum(h * step_power[b:c]))
    con_t, ecc_t = (b - a) * h, (c - b) * h
    con_peak = float(np.max(power[a:b + 1]))
    ecc_peak = float(np.max(-power[b:c + 1]))
    x = traj.x[a:c + 1]
    return PersonRep(
        con_mean_power=con_w / con_t if con_t > 0 else 0.0, con_peak_power=con_peak,
        ecc_mean_power=ecc_w / ecc_t if ecc_t > 0 else 0.0, ecc_peak_power=ecc_peak,
        ecc_con_ratio=_ratio(ecc_peak, con_peak), con_peak_force=float(np.max(force[a:b + 1])),
        ecc_peak_force=float(np.max(force[b:c + 1])),
        peak_handle_speed=float(np.max(np.abs(v[a:c + 1]))), rep_duration=(c - a) * h,
        con_work=con_w, ecc_work=ecc_w, range_of_motion=float(np.max(x) - np.min(x)))


#: How long after the turnaround the strap's snap is looked for, s.
TURNAROUND_WINDOW = 0.25


@dataclass(frozen=True)
class SessionMetrics:
    duration: float           #: s
    work: float               #: J, total user work
    dissipated: float         #: J, total energy taken by friction
    delta_kinetic: float      #: J, K(t_end) − K(0)
    balance_residual: float   #: J, |W − ΔK − D|
    peak_power: float         #: W
    mean_power: float         #: W, work / duration
    peak_omega: float         #: rad/s
    final_omega: float        #: rad/s
    impulse: float            #: N m s
    reps: tuple[RepMetrics, ...]
    #: J, the axle's losses by law, each measured on its own (`Trajectory.axle_losses`)
    dissipated_viscous: float = 0.0
    dissipated_drag: float = 0.0
    dissipated_coulomb: float = 0.0
    #: the quadratic drag's share of the axle's losses (0..1; 0 with no losses)
    drag_share: float = 0.0

    def as_dict(self) -> dict:
        d = asdict(self)
        d["reps"] = [r.as_dict() for r in self.reps]
        return d


def _trapz(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if len(t) > 1 else 0.0


def rep_metrics(traj: Trajectory) -> tuple[RepMetrics, ...]:
    """Metrics for each rep window that starts inside the trajectory."""
    t, power, work = traj.t, traj.P, traj.work
    spans = traj.meta.get("rep_spans")
    out = []
    for i, (start, end) in enumerate(traj.windows):
        if start >= t[-1]:
            break
        k0 = int(np.searchsorted(t, start - 1e-12, side="left"))
        k1 = int(np.searchsorted(t, min(end, t[-1]) + 1e-12, side="right")) - 1
        k1 = max(k1, k0)
        sl = slice(k0, k1 + 1)
        p = power[sl]
        kp = int(np.argmax(p))
        energy = float(work[k1] - work[k0])
        span = t[k1] - t[k0]
        strap = isinstance(traj, StrapTrajectory)
        phases = _strap_phases(traj, k0, k1) if strap else None
        out.append(RepMetrics(
            rep=i + 1, start=float(start), end=float(end), peak_power=float(p[kp]),
            mean_power=energy / span if span > 0 else 0.0, energy=energy,
            peak_omega=float(np.max(np.abs(traj.omega[sl]))),
            impulse=_trapz(traj.force_user[sl] if isinstance(traj, StrapTrajectory)
                           else traj.tau_user[sl], t[sl]),
            time_of_peak_power=float(t[k0 + kp]), phases=phases,
            person=person_rep(traj, *spans[i]) if spans else None))
    return tuple(out)


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else float("nan")


def _strap_phases(traj, k0: int, k1: int) -> StrapPhases:
    """Split samples k0..k1 by the sign of the paid-out rate ṗ = −σ·r·ω."""
    from . import strap
    d = traj.device
    sl = slice(k0, k1 + 1)
    theta, omega, power, dt = traj.theta[sl], traj.omega[sl], traj.P[sl], traj.dt
    payout = -strap.side(theta, d) * d.pulley_radius * omega
    con, ecc = payout > 0, payout < 0
    con_t, ecc_t = con.sum() * dt, ecc.sum() * dt
    con_peak = float(power[con].max()) if con.any() else 0.0
    ecc_peak = float((-power[ecc]).max()) if ecc.any() else 0.0
    con_mean = float(power[con].sum() * dt / con_t) if con_t > 0 else 0.0
    ecc_mean = float(-power[ecc].sum() * dt / ecc_t) if ecc_t > 0 else 0.0
    above = theta > d.turnaround_angle
    cross = np.flatnonzero(above[1:] != above[:-1])
    t_turn = peak_t = None
    if cross.size:
        k = k0 + int(cross[0]) + 1
        t_turn = float(traj.t[k] - traj.t[k0])
        after = (traj.t >= traj.t[k]) & (traj.t <= traj.t[k] + TURNAROUND_WINDOW)
        peak_t = float(traj.tension[after].max())
    return StrapPhases(float(con_t), con_peak, con_mean, float(ecc_t), ecc_peak, ecc_mean,
                       _ratio(ecc_peak, con_peak), _ratio(ecc_mean, con_mean), t_turn, peak_t)


def session_metrics(traj: Trajectory) -> SessionMetrics:
    """Session totals and per-rep metrics of `traj`."""
    duration = float(traj.t[-1] - traj.t[0])
    work = float(traj.work[-1])
    losses = traj.axle_losses()
    total = sum(losses.values())
    return SessionMetrics(
        duration=duration, work=work, dissipated=float(traj.dissipated[-1]),
        delta_kinetic=float(traj.K[-1] - traj.K[0]), balance_residual=traj.balance_residual(),
        peak_power=float(np.max(traj.P)), mean_power=work / duration if duration > 0 else 0.0,
        peak_omega=float(np.max(np.abs(traj.omega))), final_omega=float(traj.omega[-1]),
        impulse=_trapz(traj.tau_user, traj.t), reps=rep_metrics(traj),
        dissipated_viscous=losses["viscous"], dissipated_drag=losses["drag"],
        dissipated_coulomb=losses["coulomb"], drag_share=losses["drag"] / total if total > 0 else 0.0)


def rep_table(metrics: SessionMetrics) -> str:
    """A short fixed-width table of the reps, for the terminal."""
    if metrics.reps and metrics.reps[0].person is not None:
        return _person_table(metrics)
    strap_mode = bool(metrics.reps) and metrics.reps[0].phases is not None
    unit = "N s" if strap_mode else "N m s"
    head = (f"{'rep':>3} {'start s':>8} {'peak P W':>9} {'mean P W':>9} {'energy J':>9} "
            f"{'peak ω rad/s':>12} {'impulse ' + unit:>13}")
    if strap_mode:
        head += f" {'con P W':>8} {'ecc P W':>8} {'ecc:con':>7} {'turn s':>7} {'T_turn N':>9}"
    lines = [head]
    for r in metrics.reps:
        line = (f"{r.rep:>3} {r.start:>8.3f} {r.peak_power:>9.3f} {r.mean_power:>9.3f} "
                f"{r.energy:>9.3f} {r.peak_omega:>12.4f} {r.impulse:>13.4f}")
        if r.phases is not None:
            ph = r.phases
            turn = "—" if ph.time_to_turnaround is None else f"{ph.time_to_turnaround:.3f}"
            tension = "—" if ph.peak_tension_at_turnaround is None else f"{ph.peak_tension_at_turnaround:.1f}"
            line += (f" {ph.concentric_peak_power:>8.2f} {ph.eccentric_peak_power:>8.2f} "
                     f"{ph.peak_power_ratio:>7.2f} {turn:>7} {tension:>9}")
        lines.append(line)
    lines.append(f"session: work {metrics.work:.4f} J, dissipated {metrics.dissipated:.4f} J, "
                 f"ΔK {metrics.delta_kinetic:.4f} J, balance residual {metrics.balance_residual:.2e} J")
    if metrics.dissipated_drag > 0:
        lines.append(f"axle losses: viscous {metrics.dissipated_viscous:.4f} J, drag "
                     f"{metrics.dissipated_drag:.4f} J ({metrics.drag_share:.1%}), Coulomb "
                     f"{metrics.dissipated_coulomb:.4f} J")
    return "\n".join(lines)


def _person_table(metrics: SessionMetrics) -> str:
    head = (f"{'rep':>3} {'start s':>8} {'dur s':>6} {'con P̄ W':>8} {'con P W':>8} {'ecc P̄ W':>8} "
            f"{'ecc P W':>8} {'ecc:con':>7} {'con F N':>8} {'ecc F N':>8} {'v m/s':>6} "
            f"{'con W J':>8} {'ecc W J':>8} {'ROM m':>6}")
    lines = [head]
    for r in metrics.reps:
        p = r.person
        assert p is not None  # a person's run: every rep has its person metrics
        lines.append(f"{r.rep:>3} {r.start:>8.3f} {p.rep_duration:>6.3f} {p.con_mean_power:>8.1f} "
                     f"{p.con_peak_power:>8.1f} {p.ecc_mean_power:>8.1f} {p.ecc_peak_power:>8.1f} "
                     f"{p.ecc_con_ratio:>7.2f} {p.con_peak_force:>8.1f} {p.ecc_peak_force:>8.1f} "
                     f"{p.peak_handle_speed:>6.3f} {p.con_work:>8.2f} {p.ecc_work:>8.2f} "
                     f"{p.range_of_motion:>6.3f}")
    lines.append(f"session: work {metrics.work:.4f} J, mean power {metrics.mean_power:.2f} W, "
                 f"dissipated {metrics.dissipated:.4f} J, ΔK {metrics.delta_kinetic:.4f} J, "
                 f"balance residual {metrics.balance_residual:.2e} J")
    return "\n".join(lines)
