"""The reference solver for strap mode: handle + elastic strap + wheel, two degrees of freedom.

State: handle position x (m, 0 at home) and velocity v (m/s); wheel angle θ (rad, 0 at
home) and speed ω (rad/s). The strap pays out p(θ) = L − r·|θ − θ_end| (θ_end = L/r:
the yo-yo turnaround; past it the still-spinning wheel rewinds the strap on the other
side), σ = sign(θ − θ_end) (−1 before the turnaround; L = inf: p = rθ, σ = −1 always).

    s = x − p(θ),   ṡ = v + σ r ω,
    T = max(0, k s + c ṡ)   (strap_model "tension")   or   k s + c ṡ   ("linear"),
    m v̇ = F_user(t) − T,
    I ω̇ = −σ r T − b ω − τ_c sign(ω)   with true stick-slip of the wheel: stuck while
          ω = 0 and |σ r T| ≤ τ_c (θ fixed, the handle keeps moving), slipping when
          |σ r T| > τ_c.

Energies: W = ∫F v dt, K_h = ½mv², K_w = ½Iω², U = ½k(s⁺)² (tension) or ½ks² (linear),
D_s = ∫(T ṡ − dU/dt) dt, D_a = ∫(bω² + τ_c|ω|) dt, with W = ΔK_h + ΔK_w + ΔU + D_s + D_a.
W, D_a and Q are integrated with the state, Q = D_s (rate c ṡ²) for the linear strap,
Q = ∫T ṡ dt for the tension strap with D_s = Q − ΔU (T ṡ − dU/dt has a kink at s = 0;
D_s ≥ 0 in every phase: see `_make_rhs`).

Method. Time is cut at the profile's breakpoints (input = "continuous") or where the
held force changes (input = "held"), then into phases in which the right-hand side is
smooth: a phase fixes σ, slack/taut, stuck/slipping and the friction sign. Each phase
is integrated by scipy's DOP853 (8th order explicit, rtol 1e-11), stepped here so that
every step's dense output (a polynomial of degree 7) is searched for the phase's
boundaries: the turnaround θ = θ_end, k s + c ṡ = 0 (slack ↔ taut), ω = 0 (the wheel
stops: it sticks or reverses) and |r T| = τ_c (a stick phase ends). All crossings of
the polynomial are found, not only sign changes between step ends (the seed workout
has a 0.4 ms slack interval inside one step at t = 2.004 s).

Why DOP853 (measured on the seed workout and stiffer straps, against rtol 1e-13): the
strap's fast mode is a lightly damped oscillation (ζ = 0.40 at k = 2e4 N/m, 0.056 at
1e6 N/m with c = 50 N s/m; eigenvalues near the imaginary axis) that any method must
resolve to reach 1e-11, so an implicit method buys no larger step and pays a Newton
solve per step: scipy's Radau was 3-10x slower at k = 2e4 and 1e6 N/m. It only won
on a critically damped k = 1e7 N/m strap (0.13 s against 0.75 s for 2 s), and its
cubic dense output is too coarse for the event search above; it is not offered.
The step is capped at 2/|λ_fast| (see `_Strap`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import DOP853
from scipy.optimize import brentq

from ..errors import ParameterError, ReferenceFailed
from .closed_form import forcing_pieces
from .stickslip import INPUTS, check_t_eval, is_number, profile_values

_MAX_PHASES = 1_000_000          # Zeno guard (e.g. a wheel chattering about θ_end)
_MAX_ZERO_PHASES = 16            # consecutive zero-length phases before giving up


@dataclass(frozen=True)
class StrapSolution:
    """The strap-mode reference trajectory at the times t_eval; arrays of shape (n,).

    t (s); x, v: handle position (m) and velocity (m/s); theta, omega: wheel (rad,
    rad/s); stretch s = x − p(θ) (m), stretch_rate ṡ (m/s), tension T (N), paid_out
    p(θ) (m), force F_user (N; the held value for input = held); slack: T == 0 (tension
    model; all False for linear); stuck: the wheel is in a stick phase. work W,
    kinetic_handle, kinetic_wheel, potential U, dissipated_strap D_s, dissipated_axle
    D_a: J. Values at a switch time are those of the phase that starts there (T jumps
    at a turnaround when c > 0).

    turnarounds: times θ crossed θ_end (s), shape (n_turn,). events: (time s, kind)
    of every physical switch, kind in "taut", "slack", "turnaround", "stop" (the wheel
    sticks), "release", "reverse" (ω passes 0 slipping); n_events = len(events).
    nfev: right-hand-side evaluations; n_phases: ODE phases integrated.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    stretch: np.ndarray
    stretch_rate: np.ndarray
    tension: np.ndarray
    paid_out: np.ndarray
    force: np.ndarray
    slack: np.ndarray
    stuck: np.ndarray
    work: np.ndarray
    kinetic_handle: np.ndarray
    kinetic_wheel: np.ndarray
    potential: np.ndarray
    dissipated_strap: np.ndarray
    dissipated_axle: np.ndarray
    turnarounds: np.ndarray
    events: tuple
    n_events: int
    nfev: int
    n_phases: int

    @property
    def energy_residual(self) -> np.ndarray:
        """W − (ΔK_h + ΔK_w + ΔU + D_s + D_a), J, shape (n,); zero up to the solver error."""
        k0 = self.kinetic_handle[0] + self.kinetic_wheel[0] + self.potential[0]
        return self.work - self.work[0] - (
            self.kinetic_handle + self.kinetic_wheel + self.potential - k0
            + self.dissipated_strap - self.dissipated_strap[0]
            + self.dissipated_axle - self.dissipated_axle[0])


class _Strap:
    """The device constants as floats, plus the strap length actually used."""

    def __init__(self, dev, strap_length):
        self.m, self.I = float(dev.handle_mass), float(dev.inertia)
        self.b, self.tc = float(dev.damping), float(dev.friction)
        self.r, self.k, self.c = float(dev.pulley_radius), float(dev.strap_stiffness), float(dev.strap_damping)
        self.L = float(strap_length)
        self.finite = math.isfinite(self.L)
        self.th_end = self.L / self.r if self.finite else math.inf
        self.tension = dev.strap_model == "tension"
        # k = c = 0: T ≡ 0, the switching function vanishes identically: no slack events
        self.switching = self.tension and (self.k > 0.0 or self.c > 0.0)
        # The strap's fast mode (s̈ + c a ṡ + k a s = 0, a = 1/m + r²/I): |λ| = ω_n when
        # underdamped, the larger real root when overdamped. No step is longer than
        # 2/|λ|: once the ringing has decayed, DOP853 would otherwise grow its step to the
        # edge of its stability region, where its error estimate no longer controls the
        # fast mode (measured on a constant pull: 2e-7 relative error in v, not 3e-11).
        a = 1.0 / self.m + self.r ** 2 / self.I
        disc = (self.c * a) ** 2 - 4.0 * self.k * a
        lam = math.sqrt(self.k * a) if disc <= 0.0 else 0.5 * (self.c * a + math.sqrt(disc))
        self.max_step = 2.0 / lam if lam > 0.0 else math.inf

    def offset(self, sigma):
        """p(θ) = offset − σ r θ on the branch σ (σ = −1: p = rθ)."""
        return 0.0 if sigma < 0 else 2.0 * self.L


@dataclass
class _Phase:
    sigma: float = -1.0    # branch of p(θ)
    taut: bool = True      # tension model: T = k s + c ṡ (else T = 0); linear: always True
    stuck: bool = False    # wheel in a stick phase
    sf: float = 0.0        # friction sign of a slipping wheel (0 when τ_c = 0)

    def copy(self):
        return _Phase(self.sigma, self.taut, self.stuck, self.sf)


def _kinematics(P, ph, y):
    """(s, ṡ, k s + c ṡ) at the state y (scalars) on the phase's branch."""
    x, v, th, w = y[0], y[1], y[2], y[3]
    s = x - P.offset(ph.sigma) + ph.sigma * P.r * th
    sd = v + ph.sigma * P.r * w
    return s, sd, P.k * s + P.c * sd


def _tension(P, ph, g):
    return g if (ph.taut or not P.tension) else 0.0


def _make_rhs(P, ph, force):
    """ODE right-hand side of the augmented state (x, v, θ, ω, W, Q, D_a) in one phase.

    Q: linear strap, D_s itself (rate c ṡ²); tension strap, the work done on the strap
    ∫T ṡ dt, and D_s = Q − (U − U(0)) (see `_assemble`): the rate T ṡ is smooth in each
    phase, while T ṡ − dU/dt has a kink at s = 0 that an event could miss (s may cross
    0 and back within one step of a slack phase).
    """
    m, I, b, r, k, c = P.m, P.I, P.b, P.r, P.k, P.c
    sg, off, tcs = ph.sigma, P.offset(ph.sigma), P.tc * ph.sf
    taut, stuck, linear = ph.taut or not P.tension, ph.stuck, not P.tension

    def rhs(t, y):
        x, v, th, w = y[:4].tolist()
        F = force(t)
        s = x - off + sg * r * th
        sd = v + sg * r * w
        # The strap dissipation rate T ṡ − dU/dt is c ṡ² for the linear strap, and for the
        # tension strap it is ≥ 0 in every phase:
        #  taut, s ≥ 0: c ṡ²;  taut, s < 0: U = 0 and T = k s + c ṡ > 0 with k s < 0, so
        #  c ṡ > 0, ṡ > 0 and the rate T ṡ > 0 (taking up slack: the snap loses energy);
        #  slack, s > 0: T = 0 and k s + c ṡ ≤ 0, so ṡ ≤ −k s/c < 0 and the rate
        #  −k s ṡ ≥ 0 (the stored energy is released while the damper keeps T at 0);
        #  slack, s ≤ 0: 0.  (c = 0: taut means s > 0, slack s ≤ 0: rate 0.)
        if taut:
            T = k * s + c * sd
            dq = c * sd * sd if linear else T * sd
        else:
            T = dq = 0.0
        if stuck:
            dth = dw = dda = 0.0
        else:
            dth = w
            dw = (-sg * r * T - b * w - tcs) / I
            dda = (b * w + tcs) * w
        return np.array((v, (F - T) / m, dth, dw, F * v, dq, dda))

    return rhs


_HYSTERESIS = 32 * np.finfo(float).eps     # relative to the rounding scale of each surface


def _event_set(P, ph, y0):
    """The surfaces bounding a phase as linear functions of the state: e = A y + e0.

    Returns (A (n, 7), e0 (n,), kinds). The phase lies where e > 0 and is left where e
    falls below 0. Each surface f(y) = 0 enters as e = side·f + δ, δ = 32 ulp of the
    magnitudes f is computed from (for k s + c ṡ: k(|x| + |p| + r|θ|) + c(|v| + r|ω|),
    ~1e-9 N, a time shift ~1e-13 s): right after an event the state sits on the
    surface, and the rounding of f there (one ulp of x is k·2e-16 m of tension) must
    not read as a crossing back.
    """
    r, k, c, tc = P.r, P.k, P.c, P.tc
    sg, off = ph.sigma, P.offset(ph.sigma)
    taut = ph.taut or not P.tension
    rows, consts, kinds = [], [], []
    x, v, th, w = (abs(float(q)) for q in y0[:4])
    g_row = np.array([k, c, k * sg * r, c * sg * r, 0.0, 0.0, 0.0])
    g_scale = k * (x + abs(off) + r * th) + c * (v + r * w)

    def add(row, const, side, scale, kind):
        rows.append(side * row)
        consts.append(side * const + _HYSTERESIS * scale)
        kinds.append(kind)

    unit = np.eye(7)
    if P.finite and not ph.stuck:
        add(unit[2], -P.th_end, sg, P.th_end + th, "turnaround")
    if tc > 0.0:
        if ph.stuck and taut:                            # |r T| = τ_c, T = k s + c ṡ
            for sign in (1.0, -1.0):
                add(sign * r * g_row, -sign * r * k * off - tc, -1.0, r * g_scale + tc, "release")
        elif not ph.stuck:
            add(ph.sf * unit[3], 0.0, 1.0, w, "stop")
    if P.switching:
        add(g_row, -k * off, 1.0 if ph.taut else -1.0, g_scale, "slack" if ph.taut else "taut")
    if not rows:
        return np.zeros((0, 7)), np.zeros(0), kinds
    return np.array(rows), np.array(consts), kinds


# Chebyshev interpolation of degree 7 on [t_old, t] of a step: the dense output of DOP853
# is a polynomial of degree 7 in t, so an event function linear in the state is one too,
# and its values at 8 Chebyshev nodes give it exactly.
_CHEB_N = 8
_CHEB_X = np.cos(np.pi * (np.arange(_CHEB_N) + 0.5) / _CHEB_N)[::-1]     # increasing, (−1, 1)
_CHEB_U = 0.5 * (_CHEB_X + 1.0)
_CHEB_M = (2.0 / _CHEB_N) * np.cos(np.outer(np.arange(_CHEB_N), np.arccos(_CHEB_X)))
_CHEB_M[0] *= 0.5


def _first_exit(A, e0, dense, ta, tb):
    """Earliest time in [ta, tb] at which some e = A y + e0 falls below 0 along the step's
    dense output, as (t, index), or None. Every crossing of the polynomial is found (not
    only a sign change between the step's ends: a short slack interval inside one step
    is not missed); the time is then refined by brentq on the dense output itself."""
    h = tb - ta
    E = A @ dense(ta + h * _CHEB_U) + e0[:, None]
    C = E @ _CHEB_M.T
    best = None
    for j in np.flatnonzero(C[:, 0] - np.abs(C[:, 1:]).sum(axis=1) <= 0.0):   # may reach 0
        c = np.polynomial.chebyshev.chebtrim(C[j], tol=0.0)
        roots = np.polynomial.chebyshev.chebroots(c) if c.size > 1 else np.zeros(0)
        real = np.sort(roots.real[np.abs(roots.imag) <= 1e-7])
        real = np.clip(real[(real > -1.0 - 1e-9) & (real < 1.0 + 1e-9)], -1.0, 1.0)
        edges = np.concatenate(([-1.0], real, [1.0]))
        mids = 0.5 * (edges[:-1] + edges[1:])
        vals = np.polynomial.chebyshev.chebval(mids, c)
        fn = lambda t, a=A[j], b=e0[j]: float(a @ dense(t) + b)
        for q in np.flatnonzero(vals < 0.0):
            t_left = ta if q == 0 else ta + h * 0.5 * (mids[q - 1] + 1.0)
            t_right = ta + h * 0.5 * (mids[q] + 1.0)
            if fn(t_right) >= 0.0:                         # an artefact of the fit
                continue
            f_left = fn(t_left)
            t_hit = t_left if f_left <= 0.0 else brentq(fn, t_left, t_right, xtol=1e-300,
                                                       rtol=4 * np.finfo(float).eps)
            if best is None or t_hit < best[0]:
                best = (t_hit, int(j))
            break
    return best


def _initial_taut(P, ph, y, F):
    """Slack or taut at a state where the branch may just have changed: sign of k s + c ṡ,
    tie broken by its rate with T = 0 (an exact tie: slack, the event flips it at once)."""
    if not P.switching:
        return True
    s, sd, g = _kinematics(P, ph, y)
    if g != 0.0:
        return g > 0.0
    wdot = 0.0 if ph.stuck else (-P.b * y[3] - P.tc * ph.sf) / P.I
    return P.k * sd + P.c * (F / P.m + ph.sigma * P.r * wdot) > 0.0


def _initial_phase(P, y, F):
    """The phase at the initial state y (F: the force at t = 0, N)."""
    th, w = y[2], y[3]
    ph = _Phase()
    if P.finite and (th > P.th_end or (th == P.th_end and w > 0.0)):
        ph.sigma = 1.0
    if P.tc > 0.0:
        ph.stuck = w == 0.0        # provisional, for the tie-break of slack/taut
    ph.taut = _initial_taut(P, ph, y, F)
    if P.tc > 0.0:
        tau_s = -ph.sigma * P.r * _tension(P, ph, _kinematics(P, ph, y)[2])
        if w != 0.0:
            ph.stuck, ph.sf = False, math.copysign(1.0, w)
        elif abs(tau_s) <= P.tc:
            ph.stuck, ph.sf = True, 0.0
        else:
            ph.stuck, ph.sf = False, math.copysign(1.0, tau_s)
    return ph


def _after_event(P, ph, kind, y, F):
    """The phase that starts at an event of the given kind (y may be adjusted in place)."""
    ph = ph.copy()
    if kind == "turnaround":           # ṡ jumps by 2 r ω: re-decide slack/taut
        ph.sigma = -ph.sigma
        ph.taut = _initial_taut(P, ph, y, F)
    elif kind in ("slack", "taut"):
        ph.taut = kind == "taut"
    elif kind == "stop":
        y[3] = 0.0
        tau_s = -ph.sigma * P.r * _tension(P, ph, _kinematics(P, ph, y)[2])
        if abs(tau_s) <= P.tc:
            ph.stuck, ph.sf = True, 0.0
        else:
            ph.sf, kind = math.copysign(1.0, tau_s), "reverse"
    elif kind == "release":
        tau_s = -ph.sigma * P.r * _tension(P, ph, _kinematics(P, ph, y)[2])
        ph.stuck, ph.sf = False, math.copysign(1.0, tau_s)
    return ph, kind


def _continuous_segments(profile, t_end):
    """[(a, c, F(t) as a float function)] covering [0, t_end], cut at the breakpoints."""
    scales = getattr(profile, "scales", ())      # per-rep factors: forcing_pieces ignores them
    pieces = forcing_pieces(profile, t_end) if all(x == 1.0 for x in scales) else None
    if pieces is not None:                       # pulse trains: the formulas, fast
        segs: list[tuple[float, float, Callable[..., float]]] = []
        for a, c, kw in pieces:
            tau, slope, amp, freq, origin = (kw[n] for n in ("tau", "slope", "amplitude", "freq", "origin"))
            fn: Callable[..., float]
            if amp:
                fn = (lambda t, a=a, tau=tau, slope=slope, amp=amp, freq=freq, origin=origin:
                      tau + slope * (t - a) + amp * math.sin(freq * (t - origin)))
            else:
                fn = lambda t, a=a, tau=tau, slope=slope: tau + slope * (t - a)
            segs.append((a, c, fn))
        return segs
    bps = getattr(profile, "breakpoints", None)
    inner = sorted({float(x) for x in (bps() if callable(bps) else ()) if 0.0 < x < t_end})
    cuts = [0.0] + inner + [t_end]
    segs = []
    for a, c in zip(cuts, cuts[1:]):
        eps = 8.0 * np.spacing(max(abs(a), abs(c), 1.0))
        lo, hi = (a + eps, c - eps) if c - a > 4 * eps else ((a + c) / 2,) * 2
        segs.append((a, c, lambda t, lo=lo, hi=hi: float(profile(min(max(t, lo), hi)))))
    return segs


def _held_segments(forces, dt):
    """Runs of equal held force: [(k0·dt, k1·dt, constant F)]."""
    forces = np.asarray(forces, dtype=float)
    change = np.flatnonzero(np.diff(forces) != 0.0) + 1
    starts = np.concatenate(([0], change))
    ends = np.concatenate((change, [forces.size]))
    return [(k0 * dt, k1 * dt, lambda t, f=float(forces[k0]): f)
            for k0, k1 in zip(starts.tolist(), ends.tolist())]


class _Outputs:
    """The solution at the output times t_out (s, sorted), filled in time order."""

    def __init__(self, P, t_out):
        n = t_out.size
        self.P, self.t, self.i = P, t_out, 0
        self.Y = np.zeros((7, n))
        self.sigma, self.taut, self.stuck = np.full(n, -1.0), np.ones(n, dtype=bool), np.zeros(n, dtype=bool)

    def take(self, ph, t_end, values):
        """Outputs at t_out < t_end (all remaining if t_end is None) from values(times)."""
        i = self.i
        j = self.t.size if t_end is None else i + int(np.searchsorted(self.t[i:], t_end, side="left"))
        if j > i:
            self.Y[:, i:j] = values(self.t[i:j])
            self.sigma[i:j], self.taut[i:j], self.stuck[i:j] = ph.sigma, ph.taut or not self.P.tension, ph.stuck
            self.i = j


def _run_phase(P, ph, force, t0, y0, t_bound, rtol, atol, out):
    """Integrate one phase from (t0, y0) until it is left or t_bound is reached.

    Returns (t_end, y_end, kind of the event ending it or None, nfev).
    """
    A, e0, kinds = _event_set(P, ph, y0)
    if kinds:
        start = A @ y0 + e0
        if (start < 0.0).any():                          # not on the phase's side: leave now
            return t0, y0.copy(), kinds[int(np.argmin(start))], 0
    # first try the whole stretch (at most max_step): a held input's step is one phase,
    # which one DOP853 step covers, and the solver's own start-up guess costs an evaluation
    # and norms per phase; a long stretch shrinks it by the error control as ever
    first = min(t_bound - t0, P.max_step)
    solver = DOP853(_make_rhs(P, ph, force), t0, y0, t_bound, rtol=rtol, atol=atol,
                    max_step=P.max_step, first_step=first if first > 0.0 else None)
    while True:
        solver.step()
        if solver.status == "failed":
            raise ReferenceFailed(f"strap reference: the ODE solver failed at t = {solver.t:g} s")
        ta, tb, dense = solver.t_old, solver.t, solver.dense_output()
        hit = _first_exit(A, e0, dense, ta, tb) if kinds else None
        if hit is not None:
            t_hit = hit[0]
            out.take(ph, t_hit, dense)
            return t_hit, dense(t_hit), kinds[hit[1]], solver.nfev
        out.take(ph, tb, dense)
        if solver.status == "finished":
            return tb, solver.y.copy(), None, solver.nfev


def _integrate(P, segments, t_out, y0, rtol, atol):
    """Event-driven integration over the segments; outputs at t_out (sorted, within range).

    Returns (outputs, events, nfev, n_phases).
    """
    out = _Outputs(P, t_out)
    y = np.array(y0, dtype=float)
    ph = _initial_phase(P, y, segments[0][2](segments[0][0]))
    events, nfev, n_phases, zero_run = [], 0, 0, 0
    entered, t_phase = None, segments[0][0]   # kind and time of the event that began the phase
    for a, c, force in segments:
        t = a
        while t < c:
            n_phases += 1
            if n_phases > _MAX_PHASES:
                raise ReferenceFailed(f"strap reference: more than {_MAX_PHASES} phases by t = {t:.17g} s "
                                   "(Zeno-like switching?)")
            t_new, y_new, kind, nf = _run_phase(P, ph, force, t, y, c, rtol, atol, out)
            nfev += nf
            if ph.stuck:                                 # exact: θ, ω, D_a do not move
                y_new[2], y_new[3], y_new[6] = y[2], 0.0, y[6]
            zero_run = zero_run + 1 if t_new <= t else 0
            if zero_run > _MAX_ZERO_PHASES:
                raise ReferenceFailed(f"strap reference: no progress at t = {t:.17g} s ({kind})")
            instant = t_new - t_phase <= 1e-12 * max(1.0, abs(t_phase))
            t, y = t_new, y_new
            if kind is not None:
                ph, kind = _after_event(P, ph, kind, y, force(t))
                # a tie broken the wrong way (slack at once taut again, or the initial
                # phase left at once) is no physical switch: record neither
                if instant and kind in ("slack", "taut") and (
                        entered is None or entered in ("slack", "taut")):
                    if entered is not None:
                        events.pop()
                    entered = None if entered is None else events[-1][1] if events else None
                else:
                    events.append((float(t), kind))
                    entered = kind
                t_phase = t
    out.take(ph, None, lambda times: np.repeat(y[:, None], times.size, axis=1))
    return out, events, nfev, n_phases


def solve_strap(device, profile, t_eval, *, input: str = "continuous", dt: float | None = None,
                x0: float = 0.0, v0: float = 0.0, theta0: float = 0.0, omega0: float = 0.0,
                rtol: float = 1e-11, atol: float = 1e-12, strap_length: float | None = None) -> StrapSolution:
    """Solve the strap-mode ODE (handle, strap, wheel with stick-slip) from t = 0.

    device: a `Device` (inertia, damping, friction, pulley_radius, handle_mass,
    strap_stiffness, strap_damping, strap_length, strap_model; its `mode` is not
    looked at). profile: F_user(t) in N, callable on arrays; its ``breakpoints()``
    (if any) are never stepped over (pulse trains of sine/constant/trapezoid pulses
    are evaluated from their formulas, any other callable through itself). t_eval:
    output times, shape (n,), strictly increasing, ≥ 0 s.

    input = "continuous": F_user(t) as given. input = "held": F_user(k·dt) held over
    [k·dt, (k+1)·dt) (zero-order hold; dt in s required; t_eval on that grid), each
    run of equal held values integrated as one smooth stretch: as exact as continuous.
    x0 (m), v0 (m/s), theta0 (rad), omega0 (rad/s): the state at t = 0; W, D_s, D_a
    start at 0. rtol, atol: DOP853 tolerances on the augmented state (x, v, θ, ω, W,
    Q, D_a) (Q: the strap's dissipation, or its work ∫T ṡ dt for the tension model).
    strap_length: overrides device.strap_length (m); math.inf: no turnaround (p = rθ).

    Raises ParameterError on bad input; RuntimeError if the solver fails or events
    accumulate without progress (Zeno-like switching).
    """
    if input not in INPUTS:
        raise ParameterError(f"input must be one of {', '.join(INPUTS)} (got {input!r})")
    for name, val in (("rtol", rtol), ("atol", atol)):
        if not is_number(val) or val <= 0:
            raise ParameterError(f"{name} must be a finite number > 0 (got {val!r})")
    for name, val, unit in (("x0", x0, "m"), ("v0", v0, "m/s"), ("theta0", theta0, "rad"),
                            ("omega0", omega0, "rad/s")):
        if not is_number(val):
            raise ParameterError(f"{name} must be a finite number in {unit} (got {val!r})")
    if strap_length is None:
        strap_length = device.strap_length
    if isinstance(strap_length, bool) or not isinstance(strap_length, (int, float)) \
            or math.isnan(strap_length) or strap_length <= 0:
        raise ParameterError(f"strap_length must be a number > 0 m or inf (got {strap_length!r})")
    if not callable(profile):
        raise ParameterError(f"profile must be callable as profile(t) -> N (got {profile!r})")
    t_eval = check_t_eval(t_eval)
    P = _Strap(device, strap_length)
    y0 = (float(x0), float(v0), float(theta0), float(omega0), 0.0, 0.0, 0.0)
    t_end = float(t_eval[-1])
    if input == "held":
        if not is_number(dt) or dt <= 0:
            raise ParameterError(f"dt must be a number > 0 s for input = held (got {dt!r})")
        dt = float(dt)
        k_idx = np.rint(t_eval / dt)
        if np.any(np.abs(t_eval - k_idx * dt) > 1e-9 * dt + 4e-16 * t_eval):
            raise ParameterError(f"t_eval must lie on the grid k*dt for input = held (dt = {dt:g} s)")
        k_idx = k_idx.astype(np.int64)
        n_steps = int(k_idx[-1])
        held = profile_values(profile, np.arange(n_steps + 1) * dt)
        t_out = k_idx * dt
        segments = _held_segments(held[:-1], dt) if n_steps else [(0.0, 0.0, lambda t: float(held[0]))]
        force = held[k_idx]
    else:
        t_out = t_eval
        segments = _continuous_segments(profile, t_end) if t_end > 0 else [
            (0.0, 0.0, lambda t: float(profile_values(profile, np.zeros(1))[0]))]
        force = profile_values(profile, t_eval)
    out, events, nfev, n_phases = _integrate(P, segments, t_out, y0, rtol, atol)
    p0 = P.L - P.r * abs(theta0 - P.th_end) if P.finite else P.r * theta0
    u0 = 0.5 * P.k * max(x0 - p0, 0.0) ** 2
    return _assemble(P, t_eval, out, force, events, nfev, n_phases, u0)


def _assemble(P, t_eval, out, force, events, nfev, n_phases, u0):
    """Derived quantities from the integrated state; u0: tension strap's U at t = 0 (J)."""
    x, v, th, w, work, q, da = out.Y
    sig, taut, stuck = out.sigma, out.taut, out.stuck
    off = np.where(sig < 0, 0.0, 2.0 * P.L if P.finite else 0.0)
    p = off - sig * P.r * th
    s = x - p
    sd = v + sig * P.r * w
    g = P.k * s + P.c * sd
    if P.tension:
        T = np.where(taut, np.maximum(g, 0.0), 0.0)
        slack = T == 0.0
        U = 0.5 * P.k * np.maximum(s, 0.0) ** 2
        ds = q - (U - u0)              # D_s = ∫T ṡ dt − ΔU
    else:
        T, slack, U, ds = g, np.zeros(x.shape, dtype=bool), 0.5 * P.k * s * s, q
    turn = np.array([te for te, kind in events if kind == "turnaround"])
    return StrapSolution(
        t=t_eval.copy(), x=x, v=v, theta=th, omega=w, stretch=s, stretch_rate=sd, tension=T,
        paid_out=p, force=np.asarray(force, dtype=float), slack=slack, stuck=stuck, work=work,
        kinetic_handle=0.5 * P.m * v * v, kinetic_wheel=0.5 * P.I * w * w, potential=U,
        dissipated_strap=ds, dissipated_axle=da, turnarounds=turn, events=tuple(events),
        n_events=len(events), nfev=nfev, n_phases=n_phases)
