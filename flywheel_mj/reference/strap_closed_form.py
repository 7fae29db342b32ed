"""Closed forms for strap mode: the taut linear strap and the stiff-strap (rigid) limit.

With the strap taut and linear (T = k s + c ṡ) and before the turnaround (p = rθ), the
handle and the wheel (as an equivalent mass M = I/r² at the strap) are a linear
two-mass system. With b = 0 it splits into the motion of the centre of mass,
(m + M)·Ẍ = F, and the stretch s = x − rθ, a damped oscillator

    s̈ + c·a·ṡ + k·a·s = F/m,      a = 1/m + r²/I,

so ω_n = √(k a) (`natural_frequency`) and ζ = c a/(2 ω_n) (`damping_ratio`): the two
bodies ring against each other about their common motion. As k → ∞ the strap
becomes rigid: x = rθ, the device is a single wheel of inertia I + m r² driven by the
torque r·F (`rigid_limit`, `rigid_torque_profile`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple, cast

import numpy as np
from scipy.linalg import expm

from ..params import ParameterError
from ..profiles import ConstantPulse, PulseTrain, SinePulse, TrapezoidPulse


def _a(device) -> float:
    return 1.0 / device.handle_mass + device.pulley_radius ** 2 / device.inertia


def natural_frequency(device) -> float:
    """ω_n = √(k (1/m + r²/I)), rad/s: the taut linear strap with b = τ_c = 0."""
    return math.sqrt(device.strap_stiffness * _a(device))


def damping_ratio(device) -> float:
    """ζ = c (1/m + r²/I)/(2 ω_n), dimensionless; inf when strap_stiffness = 0."""
    wn = natural_frequency(device)
    return device.strap_damping * _a(device) / (2.0 * wn) if wn > 0.0 else math.inf


def critical_damping(device) -> float:
    """The strap damping c (N s/m) for which ζ = 1: c = 2 ω_n/(1/m + r²/I)."""
    return 2.0 * natural_frequency(device) / _a(device)


def damped_frequency(device) -> float:
    """ω_d = ω_n √(1 − ζ²), rad/s, the ringing frequency of the damped strap (0 if ζ ≥ 1)."""
    zeta = damping_ratio(device)
    return natural_frequency(device) * math.sqrt(max(0.0, 1.0 - zeta * zeta))


class LinearStrapResponse(NamedTuple):
    """Arrays of the shape of t: x (m), v (m/s), theta (rad), omega (rad/s), stretch s
    (m), stretch_rate ṡ (m/s), tension T = k s + c ṡ (N)."""

    x: np.ndarray
    v: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    stretch: np.ndarray
    stretch_rate: np.ndarray
    tension: np.ndarray


def _oscillator(t, alpha, wn2, y0, y1):
    """y'' + 2α y' + ω_n² y = 0 from y(0) = y0, y'(0) = y1: (y, y') at t ≥ 0 (any shape).

    y = e^{−αt}[y0 C + (y1 + α y0) S], y' = e^{−αt}[y1 C − (α y1 + ω_n² y0) S] with
    C = cos βt, S = sin βt/β, β² = ω_n² − α² (cosh/sinh when β² < 0); series in β²t²
    where that is below 1 (near critical damping), e^{−αt} folded into the
    exponentials of the overdamped case so that nothing overflows.
    """
    t = np.asarray(t, dtype=float)
    beta2 = wn2 - alpha * alpha
    q = beta2 * t * t
    small = np.abs(q) < 1.0
    # series: C = Σ (−q)^j/(2j)!, S/t = Σ (−q)^j/(2j+1)!
    qs = np.where(small, q, 0.0)
    c_ser, s_ser, term_c, term_s = np.ones_like(t), np.ones_like(t), np.ones_like(t), np.ones_like(t)
    for j in range(1, 20):
        term_c = term_c * (-qs) / ((2 * j - 1) * (2 * j))
        term_s = term_s * (-qs) / ((2 * j) * (2 * j + 1))
        c_ser, s_ser = c_ser + term_c, s_ser + term_s
    decay = np.exp(-alpha * t)
    eC, eS = decay * c_ser, decay * s_ser * t
    if not small.all():
        if beta2 > 0.0:
            beta = math.sqrt(beta2)
            eC_big, eS_big = decay * np.cos(beta * t), decay * np.sin(beta * t) / beta
        else:
            gam = math.sqrt(-beta2)
            lead = np.exp((gam - alpha) * t)          # the slow exponential, ≤ 1
            fast = np.exp(-2.0 * gam * t)
            eC_big, eS_big = 0.5 * lead * (1.0 + fast), -0.5 * lead * np.expm1(-2.0 * gam * t) / gam
        eC, eS = np.where(small, eC, eC_big), np.where(small, eS, eS_big)
    y = y0 * eC + (y1 + alpha * y0) * eS
    yd = y1 * eC - (alpha * y1 + wn2 * y0) * eS
    return y, yd


def linear_strap_response(device, t, *, force: float = 0.0, x0: float = 0.0, v0: float = 0.0,
                          theta0: float = 0.0, omega0: float = 0.0) -> LinearStrapResponse:
    """Exact response of the taut linear strap to a constant handle force (N).

    The state (x0 m, v0 m/s, theta0 rad, omega0 rad/s) is given at t = 0; t in s
    (any shape, ≥ 0). The strap law is T = k s + c ṡ whatever device.strap_model says
    (so it also describes a "tension" strap that stays taut), and p = rθ (before the
    turnaround: valid while θ ≤ θ_end; set strap_length = inf in `solve_strap` to
    compare over any time). Free response from an initial stretch: force = 0, x0 = s0.

    b = 0: modal closed form (centre of mass + damped oscillator; ~1e-15 relative).
    b > 0: the matrix exponential of the 4-state linear system (scipy expm, ~1e-13).
    Coulomb friction has no closed form here: device.friction must be 0.
    """
    if device.friction != 0.0:
        raise ParameterError("linear_strap_response needs friction = 0 N m (Coulomb friction has no "
                             f"closed form; got {device.friction:g})")
    for name, val in (("force", force), ("x0", x0), ("v0", v0), ("theta0", theta0), ("omega0", omega0)):
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
            raise ParameterError(f"{name} must be a finite number (got {val!r})")
    t = np.asarray(t, dtype=float)
    if np.any(~np.isfinite(t)) or np.any(t < 0):
        raise ParameterError("t must be finite times >= 0 s")
    m, I, b, r = device.handle_mass, device.inertia, device.damping, device.pulley_radius
    k, c, F = device.strap_stiffness, device.strap_damping, float(force)
    if b == 0.0 and k > 0.0:
        M = I / r ** 2                               # the wheel as a mass at the strap, kg
        Mt = m + M
        u0, ud0 = r * theta0, r * omega0
        X0, V0 = (m * x0 + M * u0) / Mt, (m * v0 + M * ud0) / Mt
        X, V = X0 + V0 * t + 0.5 * F / Mt * t * t, V0 + F / Mt * t
        a = _a(device)
        s_eq = F / (m * k * a)
        y, yd = _oscillator(t, 0.5 * c * a, k * a, (x0 - u0) - s_eq, v0 - ud0)
        s, sd = s_eq + y, yd
        x, v = X + (M / Mt) * s, V + (M / Mt) * sd
        theta, omega = (X - (m / Mt) * s) / r, (V - (m / Mt) * sd) / r
    else:
        A = np.zeros((5, 5))
        A[0, 1] = A[2, 3] = 1.0
        A[1, :4] = np.array([-k, -c, k * r, c * r]) / m
        A[1, 4] = F / m
        A[3, :4] = np.array([k * r, c * r, -k * r * r, -c * r * r - b]) / I
        flat = t.reshape(-1)
        E = expm(flat[:, None, None] * A) if flat.size else np.zeros((0, 5, 5))
        z = E @ np.array([x0, v0, theta0, omega0, 1.0])
        x, v, theta, omega = (z[:, j].reshape(t.shape) for j in range(4))
        s, sd = x - r * theta, v - r * omega
    return LinearStrapResponse(x, v, theta, omega, s, sd, k * s + c * sd)


def rigid_limit(device):
    """The rigid device a stiff strap converges to (k → ∞, before the turnaround).

    Returns a `Device` in mode "rigid" with inertia I + m r² (the handle rides the
    strap at x = rθ) and the same axle damping and friction; drive it with the torque
    r·F_user (`rigid_torque_profile`).
    """
    return device.replace(inertia=device.inertia + device.handle_mass * device.pulley_radius ** 2,
                          mode="rigid")


class _ScaledProfile:
    """scale · profile(t), with the profile's breakpoints and windows."""

    def __init__(self, profile, scale):
        self.profile, self.scale = profile, float(scale)

    def __call__(self, t):
        return self.scale * np.asarray(self.profile(t), dtype=float)

    def breakpoints(self):
        bps = getattr(self.profile, "breakpoints", None)
        return tuple(bps()) if callable(bps) else ()


def rigid_torque_profile(profile, device):
    """The torque profile r·F_user(t) (N m) for the `rigid_limit` device.

    A PulseTrain of sine, constant or trapezoid pulses stays one (amplitude × r, so the
    rigid reference uses its closed forms); any other callable is wrapped.
    """
    r = device.pulley_radius
    if type(profile) is PulseTrain and type(profile.pulse) in (SinePulse, ConstantPulse, TrapezoidPulse):
        pulse = cast(SinePulse | ConstantPulse | TrapezoidPulse, profile.pulse)  # the dataclasses just checked
        return dataclasses.replace(profile, pulse=dataclasses.replace(pulse, amplitude=pulse.amplitude * r))
    return _ScaledProfile(profile, r)


@dataclasses.dataclass(frozen=True)
class RigidStrapSolution:
    """The rigid-strap limit at the times t: theta (rad), omega (rad/s), x = p(θ) (m),
    v = p′ω (m/s), tension (N, the strap force that keeps the handle on p(θ)), stuck, work
    W = ∫F v dt (J, integrated with the state), events (none: the limit's only switches
    are the wheel's stops)."""

    t: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    x: np.ndarray
    v: np.ndarray
    tension: np.ndarray
    stuck: np.ndarray
    work: np.ndarray
    events: tuple = ()


def rigid_strap(device, profile, t_eval, *, input: str = "continuous", dt: float | None = None,
                theta0: float = 0.0, omega0: float = 0.0, rtol: float = 1e-12,
                atol: float = 1e-12) -> RigidStrapSolution:
    """The limit k → ∞ of the strap on any drum (`PulleyGeometry`): the handle rides the
    strap, x = p(θ), so v = p′ω and v̇ = p′ω̇ + p″ω², and with T = F − m v̇ the wheel is one
    degree of freedom

        (I + m p′²)·ω̇ = p′·F − m·p′·p″·ω² − b ω − τ_c sign(ω)

    (stuck while ω = 0 and |p′F| ≤ τ_c). On a plain drum before the turnaround (p′ = r,
    p″ = 0) it is `rigid_limit`. Integrated by DOP853 (rtol 1e-12) with a restart at each
    join of the geometry, at each stop of the wheel and, for input = "held" (dt in s), at
    each step. Valid while the strap is taut (T > 0) and the handle off the housing."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    from .pulley import PulleyGeometry
    from .stickslip import check_t_eval, profile_values
    t_eval = check_t_eval(t_eval)
    geo = PulleyGeometry.from_device(device)
    segs = geo.segments()
    m, inertia, b, tc = device.handle_mass, device.inertia, device.damping, device.friction
    if input == "held":
        if dt is None or dt <= 0:
            raise ParameterError(f"dt must be a number > 0 s for input = held (got {dt!r})")
        n = int(round(t_eval[-1] / dt))
        held = profile_values(profile, np.arange(n + 1) * dt)
        cuts = np.arange(n + 1) * dt

        def force(t):
            return held[min(int(np.floor(t / dt + 1e-9)), n)]
    else:
        bps = getattr(profile, "breakpoints", None)
        inner = sorted(x for x in (bps() if callable(bps) else ()) if 0.0 < x < t_eval[-1])
        cuts = np.array([0.0, *inner, float(t_eval[-1])])

        def force(t):
            return float(profile(t))
    out = np.zeros((3, t_eval.size))
    stuck_out = np.zeros(t_eval.size, dtype=bool)
    y = np.array([float(theta0), float(omega0), 0.0])

    def seg_of(theta, omega):
        for j, sg in enumerate(segs):
            if sg.lo <= theta < sg.hi or (theta == sg.hi and omega <= 0.0):
                return j
        return len(segs) - 1

    def run(a, c, fa):
        nonlocal y
        t = a
        released = False
        while t < c:
            j = seg_of(y[0], y[1])
            sg = segs[j]
            _, p1, _ = sg.payout(y[0])
            if y[1] == 0.0 and not released and abs(p1 * fa(t)) <= tc:   # stuck until |p′F| > τ_c
                grid = np.linspace(t, c, 257)
                over = np.flatnonzero([abs(p1 * fa(u)) > tc for u in grid])
                t_rel = c if not over.size else brentq(
                    lambda u, p1=p1: abs(p1 * fa(u)) - tc, grid[over[0] - 1], grid[over[0]], xtol=1e-15)
                sel = (t_eval >= t) & (t_eval < t_rel)
                out[:, sel] = y[:, None]
                stuck_out[sel] = True
                if t_rel >= c:
                    return
                t, released = float(t_rel), True
                continue
            sf = math.copysign(1.0, y[1]) if y[1] != 0.0 else math.copysign(1.0, p1 * fa(t))

            def rhs(tt, yy, sg=sg, sf=sf):
                _, q1, q2 = sg.payout(yy[0])
                q1, q2 = float(q1), float(q2)
                return [yy[1], (q1 * fa(tt) - m * q1 * q2 * yy[1] ** 2 - b * yy[1] - tc * sf)
                        / (inertia + m * q1 * q1), fa(tt) * q1 * yy[1]]
            events: list[Any] = []
            for bound in (sg.lo, sg.hi):
                if math.isfinite(bound):
                    ev: Any = (lambda tt, yy, bound=bound: yy[0] - bound)
                    ev.terminal = True
                    events.append(ev)
            if tc > 0.0:
                stop: Any = (lambda tt, yy, sf=sf, t=t: sf * yy[1] + (1e-300 if tt == t else 0.0))
                stop.terminal, stop.direction = True, -1
                events.append(stop)
            sel = (t_eval >= t) & (t_eval <= c)
            sol = solve_ivp(rhs, (t, c), y, method="DOP853", rtol=rtol, atol=atol, dense_output=True,
                            events=events or None)
            t_new = float(sol.t[-1])
            sel &= t_eval < t_new if sol.status == 1 else sel
            if sel.any():
                out[:, sel] = sol.sol(t_eval[sel])
            y = sol.y[:, -1].copy()
            if sol.status == 1:
                fired = [k for k, te in enumerate(sol.t_events) if te.size]
                if tc > 0.0 and fired and fired[-1] == len(events) - 1:
                    y[1], released = 0.0, False
                else:                                         # a join: step past it
                    y[0] = np.nextafter(y[0], math.copysign(math.inf, y[1]))
            t = t_new if t_new > t else np.nextafter(t, math.inf)
    for a, c in zip(cuts[:-1], cuts[1:]):
        run(float(a), float(c), force if input == "continuous" else (lambda t, F=force(a): F))
    last = t_eval >= cuts[-1]
    out[:, last] = y[:, None]
    theta, omega, work = out
    p = np.zeros_like(theta)
    p1 = np.zeros_like(theta)
    p2 = np.zeros_like(theta)
    for sg in segs:
        sel = (theta >= sg.lo) & (theta <= sg.hi)
        p[sel], p1[sel], p2[sel] = sg.payout(theta[sel])
    F = profile_values(profile, t_eval) if input == "continuous" else \
        np.asarray([force(t) for t in t_eval])
    wdot = (p1 * F - m * p1 * p2 * omega ** 2 - b * omega
            - tc * np.sign(omega)) / (inertia + m * p1 * p1)
    wdot = np.where(stuck_out, 0.0, wdot)
    tension = F - m * (p1 * wdot + p2 * omega ** 2)
    return RigidStrapSolution(t_eval.copy(), theta, omega, p, p1 * omega, tension, stuck_out, work)
