"""Reps and strokes from a flywheel's impulse stream: the phases, and per phase the work
and the power of the person.

Speed. The per-revolution speed ω̄ (`Impulses.revolution_speed`: free of magnet-spacing
error) at the middle of each revolution window, its angle the window's middle angle, and
dω/dt the slope of ω̄ over ±1 revolution (one impulse each side for one impulse per turn).

Phases. On ω̄ the turning points are found as the loss fit finds them
(`fit.segments.turning_points`: a maximum or minimum counts once ω̄ has moved away from it
by the noise threshold). A rep (a stroke) runs from a minimum to the next minimum; its
maximum splits it into the driven phase (the pull, the drive: ω rising) and the other
(the eccentric phase of a yo-yo device, braked by the person through the rewinding strap;
a rower's recovery, the wheel running against its losses). A pause (`Impulses.run`) ends a
rep too. A driven phase shorter than `MIN_DRIVE_REV` revolutions is a bump of the speed
inside the other phase, not a rep: it is joined to the rep before it.

Work and power. The person's torque on the wheel is τ = I·dω/dt + τ_loss(ω), τ_loss =
b·ω + k·ω² + τ_c (the loss law, ω ≥ 0 as a sensor without direction sees it); power P =
τ·ω. Over a phase from ω_a to ω_b the work is exact in the endpoint speeds,
W = ½·I·(ω_b² − ω_a²) + ∫ τ_loss·ω dt (the integral by the trapezoid rule on the samples),
positive when the person drives the wheel; the second phase's work is reported as the
energy the person takes out of the wheel (positive for braking), as `metrics.PersonRep`
does. Mean power = work / duration; peak power = the largest P (driven phase) or −P
(second phase) on the samples.

A strap device (`PulleyGeometry`): the handle's farthest point, the turnaround, is where
the lever arm p′(θ) passes 0 (θ_end + π/2 for the anchor, θ_end for the kink): the wheel's
speed peaks there (the strap's torque changes sign), so each rep's angles are placed with
its ω maximum at the turnaround. Then x = p(θ), the handle speed v = p′(θ)·ω, the force
F = τ/p′(θ) (where |p′| is at least a quarter of the drum radius: at the turnaround τ/p′ is
0/0), the range of motion max x − min x. A yo-yo's wheel reverses between reps: each
rep starts and ends at rest, so its phases' work takes the kinetic energy there as 0 (not
that of the first revolution's mean speed, ½·I·π·dω/dt from rest: a large error). A rep that turns more before (or after) its
turnaround than the strap has wound is refused: that geometry does not fit the stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..params import ParameterError
from ..fit.impulses import Impulses
from ..fit.segments import turning_points

#: Lever arms below this fraction of the drum radius give no force (τ/p′ is 0/0 there).
FORCE_LEVER = 0.25
#: A driven phase must turn the wheel this many revolutions to count (`_merge_short_drives`).
MIN_DRIVE_REV = 2.0
#: Revolutions left out at each end of a recovery for its drag factor (the drive's end and
#: the next drive's start blur the revolution windows there).
RECOVERY_TRIM_REV = 1.0


@dataclass(frozen=True)
class Losses:
    """The wheel's loss law: damping b (N m s), drag k (N m s²), friction τ_c (N m)."""

    damping: float = 0.0
    drag: float = 0.0
    friction: float = 0.0

    def torque(self, omega):
        """Loss torque (N m) at speed omega ≥ 0 (rad/s)."""
        w = np.abs(np.asarray(omega, float))
        return self.damping * w + self.drag * w * w + self.friction * (w > 0)


@dataclass(frozen=True, eq=False)
class Speed:
    """The stream's speed samples: t (s), omega (rad/s), domega (rad/s²), angle (rad), run."""

    t: np.ndarray
    omega: np.ndarray
    domega: np.ndarray
    angle: np.ndarray
    run: np.ndarray


def stream_speed(imp: Impulses) -> Speed:
    """Speed, acceleration and angle at each revolution window's middle (module docstring)."""
    tm, w, i = imp.revolution_speed()
    if w.size < 3:
        raise ParameterError(f"impulses {imp.source}: {imp.n} impulses are less than one revolution "
                             f"({imp.option} {imp.per_rev}): no speed to analyse")
    j = np.searchsorted(imp.count, imp.count[i] + imp.per_rev)
    angle = 0.5 * (imp.angle[i] + imp.angle[j])
    run = imp.run[i]
    dw = np.empty_like(w)
    h = max(imp.per_rev, 1)
    for r in np.unique(run):
        sel = np.flatnonzero(run == r)
        if sel.size < 2:
            dw[sel] = 0.0
            continue
        k = np.arange(sel.size)
        hi, lo = np.minimum(k + h, sel.size - 1), np.maximum(k - h, 0)
        dw[sel] = (w[sel][hi] - w[sel][lo]) / (tm[sel][hi] - tm[sel][lo])
    return Speed(tm, w, dw, angle, run)


@dataclass(frozen=True)
class Rep:
    """One rep or stroke: sample indices into `Speed` of its start, peak and end."""

    start: int
    peak: int
    end: int


def find_reps(speed: Speed, source: str = "<stream>") -> list[Rep]:
    """Reps from minimum to minimum (module docstring); ParameterError when the stream has
    no driven phase (ω never rises) or the wheel never slows down."""
    reps: list[Rep] = []
    fell = False
    for r in np.unique(speed.run):
        sel = np.flatnonzero(speed.run == r)
        w = speed.omega[sel]
        if w.size < 4:
            continue
        noise = 1.4826 * np.median(np.abs(np.diff(w, 2))) / math.sqrt(6.0)
        pts = turning_points(w, np.maximum(8.0 * noise, 0.01 * np.abs(w)))
        maxima = [i for i, kind in pts if kind == "max"]
        fell = fell or bool(maxima)
        # the run's start counts as a minimum before its first peak, its end after its last
        lows = ([0] if pts and pts[0][1] == "max" else []) + [i for i, kind in pts if kind in ("min", "end")]
        if pts and pts[-1][1] == "max":
            lows.append(w.size - 1)
        for a, c in zip(lows[:-1], lows[1:]):
            inside = [m for m in maxima if a < m < c]
            if inside:
                reps.append(Rep(int(sel[a]), int(sel[inside[0]]), int(sel[c])))
    reps = _merge_short_drives(reps, speed)
    rose = bool(reps)
    if not fell:
        raise ParameterError(f"impulses {source}: the wheel never slows down: no rep or stroke ends "
                             "(a speed that only rises)")
    if not rose:
        raise ParameterError(f"impulses {source}: no driven phase: the wheel's speed never rises (a "
                             "spin-down alone; `flywheel-mj fit` fits its losses)")
    return reps


def _merge_short_drives(reps: list[Rep], speed: Speed) -> list[Rep]:
    """A driven phase over less than `MIN_DRIVE_REV` revolutions is a bump in the other phase
    (the per-revolution speed cannot resolve a drive shorter than its window): the rep is
    joined to the one before it (its end becomes that rep's end), or dropped when first."""
    out: list[Rep] = []
    for rep in reps:
        turned = speed.angle[rep.peak] - speed.angle[rep.start]
        same_run = bool(out) and speed.run[out[-1].end] == speed.run[rep.start] and out[-1].end == rep.start
        if turned < MIN_DRIVE_REV * 2 * math.pi:
            if same_run:
                out[-1] = Rep(out[-1].start, out[-1].peak, rep.end)
            continue
        out.append(rep)
    return out


@dataclass
class PhaseWork:
    """Work (J), duration (s), mean and peak power (W) of one phase."""

    work: float
    duration: float
    mean_power: float
    peak_power: float


def phase_work(speed: Speed, a: int, b: int, inertia: float, losses: Losses, sign: float, *,
               from_rest: bool = False, to_rest: bool = False) -> PhaseWork:
    """The person's work over samples a..b: sign +1 for the driven phase, −1 for the energy
    taken out of the wheel (module docstring). from_rest / to_rest: the phase starts / ends
    with the wheel at rest (a yo-yo's reversal), its kinetic energy there 0 rather than that
    of the first revolution's mean speed."""
    t, w = speed.t[a:b + 1], speed.omega[a:b + 1]
    loss_power = losses.torque(w) * w
    w0, w1 = (0.0 if from_rest else w[0]), (0.0 if to_rest else w[-1])
    work = 0.5 * inertia * (w1 ** 2 - w0 ** 2) + float(np.sum(0.5 * (loss_power[1:] + loss_power[:-1])
                                                               * np.diff(t)))
    power = inertia * w * speed.domega[a:b + 1] + loss_power
    span = float(t[-1] - t[0])
    return PhaseWork(sign * work, span, sign * work / span if span > 0 else 0.0,
                     float(np.max(sign * power)))


def drag_factor(speed: Speed, a: int, b: int, inertia: float, per_rev_span: float) -> float | None:
    """k·1e6 of one recovery (N m s² × 1e6), from 1/ω̄ growing linearly in time under drag
    alone (d(1/ω)/dt = k/I), fitted over the recovery's samples `RECOVERY_TRIM_REV`
    revolutions away from its ends; None with fewer than 4 samples there."""
    t, w = speed.t[a:b + 1], speed.omega[a:b + 1]
    keep = (t > t[0] + per_rev_span) & (t < t[-1] - per_rev_span)
    if keep.sum() < 4:
        return None
    slope = np.polyfit(t[keep], 1.0 / w[keep], 1)[0]
    return float(inertia * slope * 1e6)


@dataclass
class Analysis:
    """Per rep: a dict of named values (reps.csv's rows); the device kind; notes."""

    kind: str                      #: "ergometer" or "strap"
    rows: list
    reps: list
    speed: Speed
    notes: dict = field(default_factory=dict)


def ergometer_rows(speed: Speed, reps, inertia: float, losses: Losses, rev_span) -> list[dict]:
    rows = []
    for n, rep in enumerate(reps):
        drive = phase_work(speed, rep.start, rep.peak, inertia, losses, 1.0)
        rec = phase_work(speed, rep.peak, rep.end, inertia, losses, -1.0)
        t0 = float(speed.t[rep.start])
        nxt = float(speed.t[reps[n + 1].start]) if n + 1 < len(reps) else float(speed.t[rep.end])
        stroke = nxt - t0
        rows.append({"stroke": n + 1, "t_start_s": t0, "drive_time_s": drive.duration,
                     "recovery_time_s": rec.duration, "stroke_rate_per_min": 60.0 / stroke if stroke > 0 else math.nan,
                     "drive_work_J": drive.work, "drive_mean_power_W": drive.mean_power,
                     "drive_peak_power_W": drive.peak_power, "recovery_work_J": rec.work,
                     "stroke_power_W": drive.work / stroke if stroke > 0 else math.nan,
                     "drag_factor": drag_factor(speed, rep.peak, rep.end, inertia, rev_span(rep.peak))})
    return rows


def turnaround_angle(geometry) -> float:
    """The wheel angle (rad) where the handle is farthest: the lever arm p′ passes 0."""
    from ..reference.pulley import PulleyGeometry
    g: PulleyGeometry = geometry
    return g.theta_end + (0.5 * math.pi if g.turnaround == "anchor" else 0.0)


def strap_rows(speed: Speed, reps, inertia: float, losses: Losses, geometry, per_rev: int,
               source: str = "<stream>") -> list[dict]:
    """Per rep the person's summary (`metrics.PersonRep`'s names) from the stream and the
    pulley geometry (module docstring)."""
    th_turn = turnaround_angle(geometry)
    slack = 2 * math.pi / per_rev + 0.05 * th_turn       # one impulse and 5% of the wound angle
    r0 = geometry.r0
    rows = []
    for n, rep in enumerate(reps):
        sl = slice(rep.start, rep.end + 1)
        theta = th_turn + speed.angle[sl] - speed.angle[rep.peak]
        before, after = th_turn - theta[0], theta[-1] - th_turn
        if before > th_turn + slack or after > th_turn + slack:
            raise ParameterError(f"impulses {source}: the pulley geometry does not fit rep {n + 1}: it turns "
                                 f"{before:.3g} rad to its turnaround and {after:.3g} rad after it, but the strap "
                                 f"is wound over {th_turn:.3g} rad (check the keys strap_length, pulley_radius, "
                                 "strap_thickness, wound_radius, turnaround: --set KEY=VALUE or --config)")
        x, dp, _ = geometry.payout(theta)
        w = speed.omega[sl]
        tau = inertia * speed.domega[sl] + losses.torque(w)
        v = dp * w
        lever = np.abs(dp) >= FORCE_LEVER * r0
        force = np.where(lever, tau / np.where(lever, dp, 1.0), np.nan)
        con = phase_work(speed, rep.start, rep.peak, inertia, losses, 1.0, from_rest=True)
        ecc = phase_work(speed, rep.peak, rep.end, inertia, losses, -1.0, to_rest=True)
        k = rep.peak - rep.start
        t0 = float(speed.t[rep.start])
        nxt = float(speed.t[reps[n + 1].start]) if n + 1 < len(reps) else float(speed.t[rep.end])
        con_f, ecc_f = force[:k + 1], force[k:]
        rows.append({
            "rep": n + 1, "t_start_s": t0, "con_duration_s": con.duration, "ecc_duration_s": ecc.duration,
            "rate_per_min": 60.0 / (nxt - t0) if nxt > t0 else math.nan,
            "con_work": con.work, "ecc_work": ecc.work, "con_mean_power": con.mean_power,
            "con_peak_power": con.peak_power, "ecc_mean_power": ecc.mean_power, "ecc_peak_power": ecc.peak_power,
            "ecc_con_ratio": ecc.peak_power / con.peak_power if con.peak_power > 0 else math.nan,
            "con_peak_force": float(np.nanmax(con_f)) if np.isfinite(con_f).any() else math.nan,
            # braking on the rewinding side: τ < 0 and p′ < 0, the strap still pulled (F > 0)
            "ecc_peak_force": float(np.nanmax(ecc_f)) if np.isfinite(ecc_f).any() else math.nan,
            "peak_handle_speed": float(np.max(np.abs(v))), "rep_duration": float(speed.t[rep.end] - t0),
            "range_of_motion": float(np.max(x) - np.min(x))})
    return rows


def analyze(imp: Impulses, *, inertia: float, losses: Losses, geometry=None) -> Analysis:
    """Reps or strokes of `imp` (module docstring): a strap device when `geometry` (a
    `PulleyGeometry`) is given, an ergometer otherwise."""
    if not (math.isfinite(inertia) and inertia > 0):
        raise ParameterError(f"--inertia must be > 0 kg m^2 (got {inertia!r})")
    speed = stream_speed(imp)
    reps = find_reps(speed, imp.source)
    tm, w = speed.t, speed.omega

    def rev_span(i):
        return RECOVERY_TRIM_REV * 2 * math.pi / max(w[i], 1e-9)
    if geometry is None:
        rows = ergometer_rows(speed, reps, inertia, losses, rev_span)
        kind = "ergometer"
    else:
        rows = strap_rows(speed, reps, inertia, losses, geometry, imp.per_rev, imp.source)
        kind = "strap"
    return Analysis(kind, rows, reps, speed, {"samples": int(tm.size)})
