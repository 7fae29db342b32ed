"""The reference solver for strap mode: handle + elastic strap + wheel, two degrees of freedom.

State: handle position x (m, 0 at home, against the housing) and velocity v (m/s); wheel
angle θ (rad, 0 at home: the strap fully wound) and speed ω (rad/s). The strap pays out
p(θ) (m), the law of `flywheel_mj.reference.pulley.PulleyGeometry` (the anchor's half turn
or the kink, a plain drum, a strap that builds up, a cone; past the full wind the strap is
stretched with the slope ±R_w). strap_length = inf: p = r0·θ, no turnaround.

    s = x − p(θ),   ṡ = v − p′(θ)·ω,
    T = max(0, k s + c ṡ)   (strap_model "tension")   or   k s + c ṡ   ("linear"),
    m v̇ = F_user(t) − T + f_stop,
    I ω̇ = p′(θ)·T − b ω − τ_c sign(ω)   with true stick-slip of the wheel: stuck while
          ω = 0 and |p′ T| ≤ τ_c (θ fixed, the handle keeps moving), slipping when
          |p′ T| > τ_c.

The end stop (the handle against the housing, x ≥ 0) is MuJoCo's native joint limit of
models/flywheel.xml (solreflimit = (τ_s, 1), solimplimit = (d, d, ·): a constant impedance),
whose law for one scalar limit on the handle's DOF (inverse mass A = 1/m, decoupled from
the hinge) is, with a_unc = (F − T)/m and a_ref = −b_s v − k_s x (b_s = 2/(d τ_s),
k_s = 1/(d τ_s²)): f_stop = max(0, d·m·(a_ref − a_unc)) while x < 0, else 0
(`STOP_TIMECONST`, `STOP_IMPEDANCE`; measured against MuJoCo to round-off in the tests).

Energies: W = ∫F v dt, K_h = ½mv², K_w = ½Iω², U = ½k(s⁺)² (tension) or ½ks² (linear),
D_s = ∫(T ṡ − dU/dt) dt, D_a = ∫(bω² + τ_c|ω|) dt, W_stop = ∫−f_stop·v dt (the work the
handle does on the stop), with W = ΔK_h + ΔK_w + ΔU + D_s + D_a + W_stop. W, Q, D_a and
W_stop are integrated with the state, Q = D_s (rate c ṡ²) for the linear strap, Q = ∫T ṡ
dt for the tension strap with D_s = Q − ΔU.

Method. Time is cut at the profile's breakpoints (input = "continuous") or at every step
(input = "held"), then into phases in which the right-hand side is smooth: a phase fixes
the piece of the geometry (`PulleyGeometry.segments`: the joins, where p″ jumps or, for
the kink, p′; the anchor's turnaround θ_end + π/2 is a boundary too, so that it is
recorded), slack/taut, the stop on or off, stuck/slipping and the friction sign. A phase is
integrated by scipy's DOP853 (8th order, rtol 1e-11), every step's dense output searched
for the phase's boundaries (all crossings of its degree-7 interpolant, not only sign
changes between step ends), each located to round-off by brentq. A phase that one output
step covers (a held input's step; an output step on a nonlinear piece with a continuous
input) is first tried as DOP853 steps on floats (`dop853_step`: the solver's tableau and
acceptance test; `_float_steps`: as many equal steps as it accepts, none longer than the
solver's), kept where no event function can reach 0 inside them; the solver goes on from
the last one kept where one may.

Held input, the fast path. Between events with held input F, a phase on a linear piece of
the law (a plain drum's side, the stop's extension) is a linear system in z = (x, v, θ, ω,
F, 1): ż = A z, one step is z(h) = e^{Ah} z(0), and each energy rate is a quadratic form
zᵀMz whose integral over the step is z(0)ᵀ(∫₀ʰ e^{Aᵀs} M e^{As} ds) z(0), taken from one
matrix exponential of [[−Aᵀ, M], [0, A]]·h (C. F. Van Loan, "Computing integrals
involving the matrix exponential", IEEE Trans. Autom. Control 23 (1978) 395-404). The
propagators are computed once per kind of phase and step. A step is taken this way when
no event function (linear in z) can reach 0 inside it: each is checked at sub-steps short
against the system's fastest rate, with its cubic Hermite interpolant between them (values
and slopes from the same propagators); a step that may hold an event, and every step of a
nonlinear piece (the anchor's arc, a strap that builds up, a cone), is integrated as above.
A pulse train's pieces (a constant, a ramp, a sine) and a recorded force's cubic pieces are
inputs of the same kind: their own linear system appended to z.

Why DOP853 (measured on the seed workout and stiffer straps, against rtol 1e-13): the
strap's fast mode is a lightly damped oscillation that any method must resolve to reach
1e-11, so an implicit method buys no larger step and pays a Newton solve per step: scipy's
Radau was 3-10x slower at k = 2e4 and 1e6 N/m. The step is capped at 2/|λ_fast|.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import DOP853
from scipy.linalg import expm
from scipy.optimize import brentq

from ..errors import ParameterError, ReferenceFailed
from .closed_form import forcing_pieces
from .dop853_step import STAGES as _DOP_STAGES, dop853_step
from .pulley import PulleyGeometry, Segment
from .stickslip import INPUTS, check_t_eval, is_number, profile_values

_MAX_PHASES = 1_000_000          # Zeno guard (e.g. a wheel chattering about a join)
_MAX_ZERO_PHASES = 16            # consecutive zero-length phases before giving up
_NY = 8                          # x, v, θ, ω, W, Q, D_a, W_stop

#: The end stop's law (models/flywheel.xml, the handle's joint limit): time constant τ_s (s)
#: of solreflimit = "τ_s 1" (critically damped), constant impedance d of solimplimit.
STOP_TIMECONST = 0.01
STOP_IMPEDANCE = 0.99

#: Below this many wheel turns between the full winds, the strap is refused: its events
#: (slack, taut, the stop, the joins) would follow each other too closely to be integrated.
_MIN_SPAN = 1e-3


@dataclass(frozen=True)
class StrapSolution:
    """The strap-mode reference trajectory at the times t_eval; arrays of shape (n,).

    t (s); x, v: handle position (m) and velocity (m/s); theta, omega: wheel (rad,
    rad/s); stretch s = x − p(θ) (m), stretch_rate ṡ (m/s), tension T (N), paid_out
    p(θ) (m), lever_arm p′(θ) (m/rad), force F_user (N; the held value for input = held);
    stop_force: the housing's push on the handle (N, ≥ 0); slack: T == 0 (tension model;
    all False for linear); stuck: the wheel is in a stick phase. work W, kinetic_handle,
    kinetic_wheel, potential U, dissipated_strap D_s, dissipated_axle D_a, work_stop
    W_stop: J. Values at a switch time are those of the phase that starts there.

    turnarounds: times θ crossed the turnaround (θ_end for the kink, θ_end + π/2 for the
    anchor) (s). events: (time s, kind) of every physical switch, kind in "taut", "slack",
    "turnaround", "join" (a piece of the law changes formula), "end_stop" (the stop takes
    the handle), "end_release", "stop" (the wheel sticks), "breakaway", "reverse" (ω passes
    0 slipping), the names `flywheel_mj.events` gives the same switches in MuJoCo;
    n_events = len(events). nfev: right-hand-side evaluations; n_phases: ODE
    phases integrated; n_fast: held steps taken by the matrix exponential.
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
    lever_arm: np.ndarray
    force: np.ndarray
    stop_force: np.ndarray
    slack: np.ndarray
    stuck: np.ndarray
    work: np.ndarray
    kinetic_handle: np.ndarray
    kinetic_wheel: np.ndarray
    potential: np.ndarray
    dissipated_strap: np.ndarray
    dissipated_axle: np.ndarray
    work_stop: np.ndarray
    turnarounds: np.ndarray
    events: tuple
    n_events: int
    nfev: int
    n_phases: int
    n_fast: int = 0

    @property
    def energy_residual(self) -> np.ndarray:
        """W − (ΔK_h + ΔK_w + ΔU + D_s + D_a + W_stop), J, shape (n,); zero up to the
        solver error."""
        k0 = self.kinetic_handle[0] + self.kinetic_wheel[0] + self.potential[0]
        return self.work - self.work[0] - (
            self.kinetic_handle + self.kinetic_wheel + self.potential - k0
            + self.dissipated_strap - self.dissipated_strap[0]
            + self.dissipated_axle - self.dissipated_axle[0]
            + self.work_stop - self.work_stop[0])


class _Strap:
    """The device constants as floats, the geometry's pieces and the stop's law."""

    def __init__(self, dev, strap_length):
        self.m, self.I = float(dev.handle_mass), float(dev.inertia)
        self.b, self.tc = float(dev.damping), float(dev.friction)
        self.r, self.k, self.c = float(dev.pulley_radius), float(dev.strap_stiffness), float(dev.strap_damping)
        self.L = float(strap_length)
        self.finite = math.isfinite(self.L)
        self.geometry: PulleyGeometry | None = None
        if self.finite:
            self.geometry = PulleyGeometry.build(
                pulley_radius=self.r, strap_length=self.L,
                strap_thickness=float(getattr(dev, "strap_thickness", 0.0)),
                wound_radius=getattr(dev, "wound_radius", None),
                turnaround=getattr(dev, "turnaround", "anchor"))
            self.segs: tuple[Segment, ...] = self.geometry.segments()
            self.th_end = self.geometry.theta_end
            self.r_max = max(self.r, self.geometry.wound_radius)
        else:
            self.segs = (Segment(-math.inf, math.inf, "poly", 0.0, 0.0, self.r, 0.0),)
            self.th_end, self.r_max = math.inf, self.r
        self.tension = dev.strap_model == "tension"
        # k = c = 0: T ≡ 0, the switching function vanishes identically: no slack events
        self.switching = self.tension and (self.k > 0.0 or self.c > 0.0)
        d, tau = STOP_IMPEDANCE, STOP_TIMECONST
        self.d, self.bs, self.ks = d, 2.0 / (d * tau), 1.0 / (d * d * tau * tau) * d
        # The strap's fast mode (s̈ + c a ṡ + k a s = 0, a = 1/m + R²/I at the largest R):
        # no step is longer than 2/|λ|: once the ringing has decayed, DOP853 would otherwise
        # grow its step to the edge of its stability region, where its error estimate no
        # longer controls the fast mode (measured: 2e-7 relative error in v, not 3e-11).
        # The stop's own mode (k_s, b_s: |λ| = 1/τ_s, critically damped) caps it too.
        a = 1.0 / self.m + self.r_max ** 2 / self.I
        disc = (self.c * a) ** 2 - 4.0 * self.k * a
        lam = math.sqrt(self.k * a) if disc <= 0.0 else 0.5 * (self.c * a + math.sqrt(disc))
        lam = max(lam, 2.0 / tau)
        self.max_step = 2.0 / lam
        self.seen = {"g": 0.0, "m": 0.0}       # the largest scales of the surfaces so far
        self.pieces = 1                        # steps per output step on floats (`_float_steps`)

    def seg_at(self, theta, omega):
        """The piece holding θ; on a boundary, the one ω moves into (ω = 0: the one towards
        the middle of the law, where a pull or the rewinding wheel takes it)."""
        segs = self.segs
        for j, sg in enumerate(segs):
            if sg.lo < theta < sg.hi or (theta == sg.lo == -math.inf):
                return j
            if theta == sg.hi and j + 1 < len(segs):
                middle = 0.5 * self.geometry.span if self.geometry is not None else math.inf
                up = omega > 0.0 or (omega == 0.0 and theta < middle)
                return j + 1 if up else j
        return len(segs) - 1

    def stop_accel(self, x, v):
        """a_ref = −b_s v − k_s x of the stop (m/s²)."""
        return -self.bs * v - self.ks * x


@dataclass
class _Phase:
    seg: int = 0           # piece of the law (index into _Strap.segs)
    taut: bool = True      # tension model: T = k s + c ṡ (else T = 0); linear: always True
    stuck: bool = False    # wheel in a stick phase
    sf: float = 0.0        # friction sign of a slipping wheel (0 when τ_c = 0)
    stop: bool = False     # the housing's stop pushes the handle (x < 0)

    def copy(self):
        return _Phase(self.seg, self.taut, self.stuck, self.sf, self.stop)

    def key(self):
        return (self.seg, self.taut, self.stuck, self.sf, self.stop)


def _kinematics(P, ph, y):
    """(s, ṡ, k s + c ṡ, p′) at the state y (scalars) on the phase's piece."""
    p, p1, _ = P.segs[ph.seg].payout(float(y[2]))
    s = y[0] - p
    sd = y[1] - p1 * y[3]
    return s, sd, P.k * s + P.c * sd, p1


def _tension(P, ph, g):
    return g if (ph.taut or not P.tension) else 0.0


def _stop_margin(P, ph, y, F, T):
    """a_ref − a_unc (m/s²): the stop pushes while this is > 0 and x < 0."""
    return P.stop_accel(y[0], y[1]) - (F - T) / P.m


def _make_rhs(P, ph, force):
    """ODE right-hand side of the augmented state (x, v, θ, ω, W, Q, D_a, W_stop) in one phase.

    Q: linear strap, D_s itself (rate c ṡ²); tension strap, the work done on the strap
    ∫T ṡ dt, and D_s = Q − (U − U(0)) (see `_assemble`): the rate T ṡ is smooth in each
    phase, while T ṡ − dU/dt has a kink at s = 0 that an event could miss.

    Returns (rhs, core): rhs(t, y) -> the rates as an array (scipy's solver), core(t, x, v,
    θ, ω) -> the same rates as a tuple of floats (`dop853_step`).
    """
    m, I, b, k, c = P.m, P.I, P.b, P.k, P.c
    seg, tcs = P.segs[ph.seg], P.tc * ph.sf
    taut, stuck, linear, stop = ph.taut or not P.tension, ph.stuck, not P.tension, ph.stop
    d, bs, ks = P.d, P.bs, P.ks
    arc = seg.kind == "arc"
    ta, c0, c1, c2 = seg.theta_a, seg.c0, seg.c1, seg.c2
    sin, cos = math.sin, math.cos
    law = getattr(force, "of_state", None)    # a closed loop: F(t, x, v) (`reference.person`)

    def core(t, x, v, th, w):
        # a float F (a pulse's formula gives a NumPy scalar): the arithmetic stays in floats
        F = float(force(t)) if law is None else law(t, x, v)
        u = th - ta
        if arc:
            p, p1 = c0 + c1 * sin(u), c1 * cos(u)
        else:
            p, p1 = c0 + u * (c1 + 0.5 * c2 * u), c1 + c2 * u
        s = x - p
        sd = v - p1 * w
        if taut:
            T = k * s + c * sd
            dq = c * sd * sd if linear else T * sd
        else:
            T = dq = 0.0
        a_unc = (F - T) / m
        f = d * m * (-bs * v - ks * x - a_unc) if stop else 0.0
        if stuck:
            dth = dw = dda = 0.0
        else:
            dth = w
            dw = (p1 * T - b * w - tcs) / I
            dda = (b * w + tcs) * w
        return (v, a_unc + f / m, dth, dw, F * v, dq, dda, -f * v)

    def rhs(t, y):
        return np.array(core(t, *y[:4].tolist()))

    return rhs, core


_HYSTERESIS = 32 * np.finfo(float).eps     # relative to the rounding scale of each surface
#: |x| (m) within which a handle at the housing is taken as at x = 0 (its velocity decides):
#: a located contact leaves x a few ulp either side of 0
_X_TIE = 1e-13


def _event_set(P, ph, y0, force_at, t0: float = 0.0):
    """The surfaces bounding a phase: (fn, point, kinds), fn(Y (8, n), t (n,)) -> e (n_ev, n),
    point(y, t) -> [e] the same at one state y (a sequence of floats, its first four read)
    and time t (s), in floats (the per-step checks).

    The phase lies where e > 0 and is left where e falls below 0. Each surface f(y) = 0
    enters as e = side·f + δ, δ = 32 ulp of the magnitudes f is computed from: right after
    an event the state sits on the surface, and the rounding of f there must not read as a
    crossing back. A join of the winding law is located in time to a few ulp of t0 (the
    phase's start, s), so θ lies within |ω|·ulp(t) of it on either side: its δ adds 32 of
    those (it decides where the join is θ = 0, the full wind, whose own ulp is ~0).
    """
    k, c, tc = P.k, P.c, P.tc
    seg = P.segs[ph.seg]
    taut = ph.taut or not P.tension
    x, v, th, w = (abs(q) for q in y0[:4].tolist())
    p0, p10, _ = (abs(q) for q in seg.payout(float(y0[2])))
    # the scales only grow along a run: a surface crossed at −δ of one phase is not read as
    # crossed back by the next phase's δ
    g_scale = P.seen["g"] = max(P.seen["g"], k * (x + p0) + c * (v + p10 * w))
    items: list[tuple[Callable, str, int]] = []
    hy = _HYSTERESIS
    # each surface as f(Y, F, g, p′): the state columns Y, the input F(t), k s + c ṡ and
    # the lever arm at Y, the last three computed once per call
    if not ph.stuck:
        th_tie = 32.0 * math.ulp(max(abs(t0), 1.0)) * w
        if math.isfinite(seg.lo):
            kind = P.segs[ph.seg - 1].kind_hi
            items.append((lambda Y, F, g, p1, lo=seg.lo: Y[2] - lo + hy * (abs(lo) + th) + th_tie,
                          kind, -1))
        if math.isfinite(seg.hi):
            items.append((lambda Y, F, g, p1, hi=seg.hi: hi - Y[2] + hy * (abs(hi) + th) + th_tie,
                          seg.kind_hi, 1))
    if tc > 0.0:
        if ph.stuck and taut:                            # |p′ T| = τ_c
            for sign in (1.0, -1.0):
                items.append((lambda Y, F, g, p1, sign=sign: tc - sign * g * p1
                              + hy * (p10 * g_scale + tc), "breakaway", 0))
        elif not ph.stuck:
            items.append((lambda Y, F, g, p1: ph.sf * Y[3] + hy * w, "stop", 0))
    if P.switching:
        side = 1.0 if ph.taut else -1.0
        items.append((lambda Y, F, g, p1: side * g + hy * g_scale, "slack" if ph.taut else "taut", 0))
    # the stop: on while x < 0 and a_ref − a_unc > 0
    law = getattr(force_at, "of_state", None)
    F0 = force_at(0.0) if law is None else law(t0, float(y0[0]), float(y0[1]))
    m_scale = P.seen["m"] = max(P.seen["m"], P.bs * v + P.ks * x + (abs(F0) + g_scale) / P.m)
    bs, ks, inv_m = P.bs, P.ks, 1.0 / P.m

    def margin(Y, F, g):
        return -bs * Y[1] - ks * Y[0] - (F - (g if taut else 0.0)) * inv_m

    # contact: x falls to 0; push: a_ref − a_unc rises through 0 at x < 0; lift: x rises
    # to 0 (the stop on); ease: a_ref − a_unc falls to 0 (on); rise: x rises to 0 (off)
    if ph.stop:
        items.append((lambda Y, F, g, p1: _X_TIE - Y[0], "lift", 0))
        items.append((lambda Y, F, g, p1: margin(Y, F, g) + hy * m_scale, "ease", 0))
    elif y0[0] < -_X_TIE or (y0[0] <= _X_TIE and y0[1] < 0.0):
        items.append((lambda Y, F, g, p1: -margin(Y, F, g) + hy * m_scale, "push", 0))
        items.append((lambda Y, F, g, p1: _X_TIE - Y[0], "rise", 0))
    else:
        items.append((lambda Y, F, g, p1: Y[0] + _X_TIE, "contact", 0))
    fns = [f for f, _, _ in items]
    n_ev = len(fns)

    def fn(Y, t):
        p, p1, _ = seg.payout(Y[2])
        g = k * (Y[0] - p) + c * (Y[1] - p1 * Y[3])
        F = force_at(t) if law is None else np.array(
            [law(float(tj), float(xj), float(vj)) for tj, xj, vj in zip(t, Y[0], Y[1])])
        out = np.empty((n_ev, Y.shape[1]))
        for i, f in enumerate(fns):
            out[i] = f(Y, F, g, p1)
        return out

    def point(y, t):
        p, p1, _ = seg.payout(y[2])
        g = k * (y[0] - p) + c * (y[1] - p1 * y[3])
        F = float(force_at(t)) if law is None else law(t, y[0], y[1])
        return [f(y, F, g, p1) for f in fns]

    return fn, point, [(kd, mv) for _, kd, mv in items]


# Chebyshev interpolation of degree 7 on [t_old, t] of a step: the dense output of DOP853
# is a polynomial of degree 7 in t, so an event function linear in the state is one too,
# and its values at 8 Chebyshev nodes give it exactly (nonlinear ones: closely).
_CHEB_N = 8
_CHEB_X = np.cos(np.pi * (np.arange(_CHEB_N) + 0.5) / _CHEB_N)[::-1]     # increasing, (−1, 1)
_CHEB_U = 0.5 * (_CHEB_X + 1.0)
_CHEB_M = (2.0 / _CHEB_N) * np.cos(np.outer(np.arange(_CHEB_N), np.arccos(_CHEB_X)))
_CHEB_M[0] *= 0.5


def _first_exit(fn, dense, ta, tb):
    """Earliest time in [ta, tb] at which some event function falls below 0 along the step's
    dense output, as (t, index), or None. Every crossing of the interpolant is found (not
    only a sign change between the step's ends: a short slack interval inside one step
    is not missed); the time is then refined by brentq on the dense output itself."""
    h = tb - ta
    tt = ta + h * _CHEB_U
    E = fn(dense(tt), tt)
    ends = fn(dense(np.array([ta, tb])), np.array([ta, tb]))
    C = E @ _CHEB_M.T
    best = None
    cand = (C[:, 0] - np.abs(C[:, 1:]).sum(axis=1) <= 0.0) | (ends.min(axis=1) < 0.0)
    for j in np.flatnonzero(cand):   # may reach 0
        c = np.polynomial.chebyshev.chebtrim(C[j], tol=0.0)
        roots = np.polynomial.chebyshev.chebroots(c) if c.size > 1 else np.zeros(0)
        real = np.sort(roots.real[np.abs(roots.imag) <= 1e-7])
        real = np.clip(real[(real > -1.0 - 1e-9) & (real < 1.0 + 1e-9)], -1.0, 1.0)
        edges = np.concatenate(([-1.0], real, [1.0]))
        mids = 0.5 * (edges[:-1] + edges[1:])
        vals = np.polynomial.chebyshev.chebval(mids, c)

        def f1(t, j=j):
            return float(fn(dense(np.array([t])), np.array([t]))[j, 0])
        qs = [int(q) for q in np.flatnonzero(vals < 0.0)]
        if ends[j, 1] < 0.0 and not qs:
            qs = [len(mids) - 1]
        for q in qs:
            t_left = ta if q == 0 else ta + h * 0.5 * (mids[q - 1] + 1.0)
            t_right = tb if q == len(mids) - 1 else ta + h * 0.5 * (mids[q] + 1.0)
            if f1(t_right) >= 0.0:
                t_mid = ta + h * 0.5 * (mids[q] + 1.0)
                if f1(t_mid) >= 0.0:                       # an artefact of the fit
                    continue
                t_right = t_mid
            f_left = f1(t_left)
            t_hit = t_left if f_left <= 0.0 else brentq(f1, t_left, t_right, xtol=1e-300,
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
    s, sd, g, p1 = _kinematics(P, ph, y)
    if g != 0.0:
        return g > 0.0
    p2 = float(P.segs[ph.seg].payout(y[2])[2])
    wdot = 0.0 if ph.stuck else (-P.b * y[3] - P.tc * ph.sf) / P.I
    return P.k * sd + P.c * (F / P.m - p1 * wdot - p2 * y[3] * y[3]) > 0.0


def _initial_stop(P, ph, y, F):
    """The stop pushes: x < 0 (x = 0 moving in) and a_ref − a_unc > 0."""
    if y[0] > _X_TIE or (y[0] >= -_X_TIE and y[1] >= 0.0):
        return False
    T = _tension(P, ph, _kinematics(P, ph, y)[2])
    return _stop_margin(P, ph, y, F, T) > 0.0


def _friction_state(P, ph, y):
    """(stuck, sf) of a wheel at ω = y[3] from its strap torque."""
    w = y[3]
    if P.tc == 0.0:
        return False, 0.0
    if w != 0.0:
        return False, math.copysign(1.0, w)
    tau_s = _kinematics(P, ph, y)[3] * _tension(P, ph, _kinematics(P, ph, y)[2])
    if abs(tau_s) <= P.tc:
        return True, 0.0
    return False, math.copysign(1.0, tau_s)


def _initial_phase(P, y, F):
    """The phase at the initial state y (F: the force at t = 0, N)."""
    ph = _Phase(seg=P.seg_at(y[2], y[3]))
    if P.tc > 0.0:
        ph.stuck = y[3] == 0.0        # provisional, for the tie-break of slack/taut
    ph.taut = _initial_taut(P, ph, y, F)
    ph.stuck, ph.sf = _friction_state(P, ph, y)
    ph.stop = _initial_stop(P, ph, y, F)
    return ph


def _after_event(P, ph, event, y, F):
    """The phase that starts at an event (kind, move) (y may be adjusted in place);
    returns (phase, kind) with kind None when nothing physical changed."""
    kind, move = event
    ph = ph.copy()
    was_stop = ph.stop
    if kind in ("turnaround", "join"):
        ph.seg += move
        ph.taut = _initial_taut(P, ph, y, F)      # a kink: ṡ jumps, re-decide slack/taut
    elif kind in ("slack", "taut"):
        ph.taut = kind == "taut"
    elif kind == "stop":
        y[3] = 0.0
        ph.stuck, ph.sf = _friction_state(P, ph, y)
        if not ph.stuck:
            kind = "reverse"
    elif kind == "breakaway":
        tau_s = _kinematics(P, ph, y)[3] * _tension(P, ph, _kinematics(P, ph, y)[2])
        ph.stuck, ph.sf = False, math.copysign(1.0, tau_s)
    T = _tension(P, ph, _kinematics(P, ph, y)[2])
    if kind == "push":
        ph.stop = True
    elif kind in ("lift", "ease"):
        ph.stop = False
    elif kind in ("contact", "rise"):
        ph.stop = _stop_margin(P, ph, y, F, T) > 0.0 and kind == "contact"
    elif ph.stop:                                  # T may jump (a kink): the stop may let go
        ph.stop = _stop_margin(P, ph, y, F, T) > 0.0
    if kind in ("push", "lift", "ease", "contact", "rise"):
        kind = None if ph.stop == was_stop else ("end_stop" if ph.stop else "end_release")
    return ph, kind


def _continuous_segments(profile, t_end):
    """[(a, c, F(t) as a float function)] covering [0, t_end], cut at the breakpoints."""
    scales = getattr(profile, "scales", ())      # per-rep factors: forcing_pieces ignores them
    pieces = forcing_pieces(profile, t_end) if all(x == 1.0 for x in scales) else None
    if pieces is not None:                       # pulse trains: the formulas, fast
        segs: list[tuple[float, float, Callable]] = []
        for a, c, kw in pieces:
            tau, slope, amp, freq, origin = (kw[n] for n in ("tau", "slope", "amplitude", "freq", "origin"))
            fn: Callable[..., float]
            if amp:
                fn = (lambda t, a=a, tau=tau, slope=slope, amp=amp, freq=freq, origin=origin:
                      tau + slope * (t - a) + amp * np.sin(freq * (t - origin)))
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
        # a scalar t (the solver's stage times, Python or NumPy floats) without np.ndim first
        segs.append((a, c, lambda t, lo=lo, hi=hi: float(profile(min(max(t, lo), hi)))
                     if isinstance(t, float) or not np.ndim(t)
                     else np.asarray(profile(np.clip(t, lo, hi)), dtype=float)))
    return segs


class _Outputs:
    """The solution at the output times t_out (s, sorted), filled in time order."""

    def __init__(self, P, t_out):
        n = t_out.size
        self.P, self.t, self.i = P, t_out, 0
        self.Y = np.zeros((_NY, n))
        self.seg = np.zeros(n, dtype=int)
        self.taut, self.stuck = np.ones(n, dtype=bool), np.zeros(n, dtype=bool)
        self.stop = np.zeros(n, dtype=bool)

    def take(self, ph, t_end, values):
        """Outputs at t_out < t_end (all remaining if t_end is None) from values(times)."""
        i = self.i
        j = self.t.size if t_end is None else i + int(np.searchsorted(self.t[i:], t_end, side="left"))
        if j > i:
            self.Y[:, i:j] = values(self.t[i:j])
            self._flags(ph, i, j)

    def put(self, ph, t, y):
        """One output at exactly t (the next one), from y."""
        i = self.i
        if i < self.t.size and self.t[i] == t:
            self.Y[:, i] = y
            self._flags(ph, i, i + 1)

    def _flags(self, ph, i, j):
        self.seg[i:j], self.taut[i:j] = ph.seg, ph.taut or not self.P.tension
        self.stuck[i:j], self.stop[i:j] = ph.stuck, ph.stop
        self.i = j


def _run_phase(P, ph, force, t0, y0, t_bound, rtol, atol, out):
    """Integrate one phase from (t0, y0) until it is left or t_bound is reached.

    Returns (t_end, y_end, kind of the event ending it or None, nfev).
    """
    fn, point, kinds = _event_set(P, ph, y0, force, t0)
    y0_floats = y0.tolist()
    start = point(y0_floats, t0)
    if min(start) < 0.0:                             # not on the phase's side: leave now
        return t0, y0.copy(), kinds[start.index(min(start))], 0
    # first try the whole stretch as equal steps of at most max_step: a held input's step
    # is one phase, which one DOP853 step or a few cover. Where they reach t_bound with no
    # output inside and no event function near 0, they are taken alone (`_float_steps`:
    # the solver's own steps, in floats, without building the solver and its dense output)
    first = min(t_bound - t0, P.max_step)
    rhs, core = _make_rhs(P, ph, force)
    t_start, y_start, nfev = t0, y0, 0
    if first > 0.0 and not (out.i < out.t.size and t0 < out.t[out.i] < t_bound):
        t_reached, y_reached, nfev = _float_steps(P, core, point, t0, y0_floats, t_bound, rtol, atol)
        if t_reached == t_bound:
            out.put(ph, t0, y0)
            return t_bound, np.array(y_reached), None, nfev
        if t_reached > t0:            # the solver goes on from the last step kept
            out.put(ph, t0, y0)
            t_start, y_start = t_reached, np.array(y_reached)
            first = min(t_bound - t_start, P.max_step)
    solver = DOP853(rhs, t_start, y_start, t_bound, rtol=rtol, atol=atol,
                    max_step=P.max_step, first_step=first if first > 0.0 else None)
    f_old = solver.f.copy()
    while True:
        solver.step()
        if solver.status == "failed":
            raise ReferenceFailed(f"strap reference: the ODE solver failed at t = {solver.t:g} s")
        ta, tb = solver.t_old, solver.t
        f_new = solver.f.copy()
        near = _may_cross(point, solver.y_old.tolist(), solver.y.tolist(), f_old.tolist(),
                          f_new.tolist(), ta, tb)
        f_old = f_new
        if near:
            dense = solver.dense_output()
            hit = _first_exit(fn, dense, ta, tb)
            if hit is not None:
                t_hit = hit[0]
                out.take(ph, t_hit, dense)
                return t_hit, dense(t_hit), kinds[hit[1]], nfev + solver.nfev
            out.take(ph, tb, dense)
        elif out.i < out.t.size and out.t[out.i] < tb:
            out.take(ph, tb, solver.dense_output())
        if solver.status == "finished":
            return tb, solver.y.copy(), None, nfev + solver.nfev


def _may_cross(point, y0, y1, f0, f1, ta, tb):
    """Whether an event function (`_event_set`'s point) may reach 0 within the step [ta, tb]
    from the states y0, y1 with the rates f0, f1 at its ends (sequences of floats): its
    values e and slopes ė at the ends (ė by a difference along the rates) bound the cubic
    through them, whose lowest point lies above min(e0, e1) − 4/27·h·(|ė0| + |ė1|); twice
    that margin covers what the cubic misses (~(ω h)⁴/384 of a ringing of frequency ω,
    ω h ≤ 0.5 in these steps). False: no surface can be reached, the step's dense output
    need not be searched."""
    h = tb - ta
    if h <= 0.0:
        return True
    eps = 1e-6 * h
    E0, E1 = point(y0, ta), point(y1, tb)
    D0 = point([a + eps * b for a, b in zip(y0[:4], f0[:4])], ta + eps)
    D1 = point([a + eps * b for a, b in zip(y1[:4], f1[:4])], tb + eps)
    for e0, e1, d0, d1 in zip(E0, E1, D0, D1):
        if min(e0, e1) - 0.3 * h * (abs((d0 - e0) / eps) + abs((d1 - e1) / eps)) <= 0.0:
            return True
    return False


_MAX_PIECES = 64         # an output step in at most 64 steps on floats, else the solver
_GROW = 2.0 ** -8        # an error norm below which a step twice as long passes (order 8)


def _float_steps(P, core, point, t0, y0, t1, rtol, atol):
    """Integrate [t0, t1] by DOP853 steps on floats (`dop853_step`, the acceptance test of
    scipy's solver) in n equal steps, none longer than the solver's `_Strap.max_step`: n
    the run's last (`_Strap.pieces`), doubled while one is rejected (at most
    `_MAX_PIECES`), halved for the next output step after n steps whose error norms all
    lie below 2⁻⁸ (steps twice as long would pass). Returns (t, y, nfev): t = t1 with y
    the state there; else t the start of the step in which an event function
    (`_event_set`'s point) may reach 0, with the state there (t0 and y0 where more steps
    would be needed), from which the caller integrates with the solver and locates the
    event on its dense output."""
    nfev, least = 0, math.ceil((t1 - t0) / P.max_step)
    n = max(P.pieces, least)
    while n <= _MAX_PIECES:
        h = (t1 - t0) / n
        y, worst = y0, 0.0
        for j in range(n):
            ta = t0 + j * h
            tb = t1 if j == n - 1 else t0 + (j + 1) * h
            step = dop853_step(core, ta, y, tb, rtol, atol)
            nfev += 1 + _DOP_STAGES
            if step is None:
                break
            f0, y1, f1, norm = step
            if _may_cross(point, y, y1, f0, f1, ta, tb):
                return ta, y, nfev
            y, worst = y1, max(worst, norm)
        else:
            P.pieces = max(n // 2, least) if n > 1 and worst < _GROW else n
            return t1, y, nfev
        n *= 2
    P.pieces = _MAX_PIECES
    return t0, y0, nfev


class _Run:
    """The event-driven integration, shared by both inputs: phases, events, counters."""

    def __init__(self, P, out, y0, F0, rtol, atol):
        self.P, self.out, self.rtol, self.atol = P, out, rtol, atol
        self.y = np.array(y0, dtype=float)
        self.ph = _initial_phase(P, self.y, F0)
        self.events: list[tuple[float, str]] = []
        self.nfev = self.n_phases = self.zero_run = 0
        self.entered: str | None = None
        self.t_phase = 0.0

    def stretch(self, a, c, force, until_linear=False):
        """Integrate [a, c] with the force function `force` (no breakpoint inside); with
        `until_linear`, stop at an event that enters a linear piece. Returns the time reached."""
        P = self.P
        t = a
        while t < c:
            if until_linear and t > a and P.segs[self.ph.seg].linear:
                return t
            self.n_phases += 1
            if self.n_phases > _MAX_PHASES:
                raise ReferenceFailed(f"strap reference: more than {_MAX_PHASES} phases by t = "
                                      f"{t:.17g} s (Zeno-like switching?)")
            y = self.y
            t_new, y_new, kind, nf = _run_phase(P, self.ph, force, t, y, c, self.rtol, self.atol, self.out)
            self.nfev += nf
            if self.ph.stuck:                                 # exact: θ, ω, D_a do not move
                y_new[2], y_new[3], y_new[6] = y[2], 0.0, y[6]
            self.zero_run = self.zero_run + 1 if t_new <= t else 0
            if self.zero_run > _MAX_ZERO_PHASES:
                raise ReferenceFailed(f"strap reference: no progress at t = {t:.17g} s ({kind})")
            # a switch within 1 ns of the one before is a tie broken the wrong way (an input
            # that starts at 0 with a zero first derivative of k s + c ṡ leaves the initial
            # phase a hysteresis-dependent 1e-12 s in), not a physical phase
            instant = t_new - self.t_phase <= 1e-9 * max(1.0, abs(self.t_phase))
            t, self.y = t_new, y_new
            if kind is not None:
                law = getattr(force, "of_state", None)
                F = float(force(t)) if law is None else law(t, float(self.y[0]), float(self.y[1]))
                self.ph, kind = _after_event(P, self.ph, kind, self.y, F)
                if kind is None:
                    continue
                # a tie broken the wrong way (slack at once taut again, or the initial
                # phase left at once) is no physical switch: record neither
                if instant and kind in ("slack", "taut") and (
                        self.entered is None or self.entered in ("slack", "taut")):
                    if self.entered is not None:
                        self.events.pop()
                    self.entered = None if self.entered is None else (
                        self.events[-1][1] if self.events else None)
                else:
                    self.events.append((float(t), kind))
                    self.entered = kind
                self.t_phase = t
        return t


# -- the fast path: matrix exponentials on the linear pieces -----------------------------------

# z = (s, v, θ′, ω, q, S, C, 1, p0, θ0, U): the stretch s = x − p(θ) (not x: T = k s + c ṡ is
# then formed without the cancellation of k·x against k·p), θ′ = θ − θ0 from the step's start
# θ0, p0 = p(θ0); the input F = f_τ·1 + f_q·q + f_a·S from its own linear system: held,
# q = F (q′ = 0); a pulse piece τ + slope·(t − a) + amp·sin(ν(t − o)), q = t − a (q′ = 1),
# S = sin ν(t − o), C = cos ν(t − o) (S′ = νC, C′ = −νS); a cubic piece of a recorded force
# (`chain`), F = q with q′ = S, S′ = C, C′ = U, U′ = 0 (q, S, C, U: F and its first three
# derivatives at the step's start).
_S, _V, _TH, _W, _Q, _SN, _CS, _ONE, _P0, _TH0, _U = range(11)
_NZ = 11


def _sym(a, b):
    return 0.5 * (np.outer(a, b) + np.outer(b, a))


class _Linear:
    """One kind of phase on a linear piece with one input law, as ż = A z with the energy
    rates zᵀ M_q z, its event functions as rows e = a·z, and the propagators of a step h."""

    def __init__(self, P, ph, h, exo):
        f_tau, f_q, f_a, q_rate, nu, chain = exo
        seg = P.segs[ph.seg]
        c1 = seg.c1
        e = np.eye(_NZ)
        sd_row = e[_V] - c1 * e[_W]
        x_row = e[_S] + e[_P0] + c1 * e[_TH]
        taut = ph.taut or not P.tension
        g_row = P.k * e[_S] + P.c * sd_row
        t_row = g_row if taut else np.zeros(_NZ)
        f_row_in = f_tau * e[_ONE] + f_q * e[_Q] + f_a * e[_SN]
        a_unc = (f_row_in - t_row) / P.m
        a_ref = -P.bs * e[_V] - P.ks * x_row
        f_row = P.d * P.m * (a_ref - a_unc) if ph.stop else np.zeros(_NZ)
        A = np.zeros((_NZ, _NZ))
        A[_V] = a_unc + f_row / P.m
        if not ph.stuck:
            A[_TH] = e[_W]
            A[_W] = (c1 * t_row - P.b * e[_W] - P.tc * ph.sf * e[_ONE]) / P.I
        A[_S] = sd_row
        if chain:       # a cubic in time: F = q, q′ = S, S′ = C, C′ = U
            A[_Q], A[_SN], A[_CS] = e[_SN], e[_CS], e[_U]
        else:
            A[_Q] = q_rate * e[_ONE]
            A[_SN], A[_CS] = nu * e[_CS], -nu * e[_SN]
        zero = np.zeros((_NZ, _NZ))
        forms = [_sym(f_row_in, e[_V]),
                 P.c * _sym(sd_row, sd_row) if not P.tension else (_sym(t_row, sd_row) if taut else zero),
                 zero if ph.stuck else _sym(P.b * e[_W] + P.tc * ph.sf * e[_ONE], e[_W]),
                 -_sym(f_row, e[_V])]
        self.A, self.h, self.c1 = A, h, c1
        # slack off the stop with a constant input (held: q = F; a zero input): the handle's
        # flight in closed form, F = free·q
        const = not chain and (f_tau, f_a) == (0.0, 0.0) and (q_rate == 0.0 or f_q == 0.0)
        self.free = f_q if (not taut and not ph.stop and const) else None
        self.E, self.G = _propagators(A, forms, h)
        # events (the phase lies where every row is > 0)
        th_row = e[_TH] + e[_TH0]
        rows = []
        if not ph.stuck:
            if math.isfinite(seg.lo):
                rows.append(th_row - seg.lo * e[_ONE])
            if math.isfinite(seg.hi):
                rows.append(seg.hi * e[_ONE] - th_row)
        if P.tc > 0.0:
            if ph.stuck and taut:
                rows += [P.tc * e[_ONE] - c1 * t_row, P.tc * e[_ONE] + c1 * t_row]
            elif not ph.stuck:
                rows.append(ph.sf * e[_W])
        if P.switching:
            rows.append(g_row if ph.taut else -g_row)
        margin = a_ref - a_unc
        rows += [_X_TIE * e[_ONE] - x_row, margin] if ph.stop else [x_row + _X_TIE * e[_ONE]]
        R = np.array(rows)
        # sub-steps no longer than 0.5/|λ|max: a cubic Hermite interpolant between them is
        # within (0.5)⁴/384 ≈ 2e-4 of each event function's swing
        lam = float(np.max(np.abs(np.linalg.eigvals(A))))
        n_sub = max(2, math.ceil(lam * h / 0.5))
        taus = h * np.arange(1, n_sub) / n_sub
        subs = [expm(A * tau) for tau in taus] + [self.E]
        self.values = np.concatenate([R @ S for S in subs])              # (n_sub·n_ev, nz)
        self.slopes = np.concatenate([R @ A @ S for S in [np.eye(_NZ)] + subs])
        self.start = R
        self.n_ev, self.n_sub, self.hs = R.shape[0], n_sub, h / n_sub

    def may_leave(self, z):
        """True when some event function may reach 0 within the step from z."""
        vals = (self.values @ z).reshape(self.n_sub, self.n_ev)
        if (vals <= 0.0).any():
            return True
        e0 = np.concatenate([(self.start @ z)[None], vals])                 # (n_sub + 1, n_ev)
        d = (self.slopes @ z).reshape(self.n_sub + 1, self.n_ev) * self.hs
        lo = np.minimum(e0[:-1], e0[1:])
        # the Hermite cubic's lowest point lies above min(ends) − 4/27·(|D0| + |D1|)
        bound = lo - (4.0 / 27.0) * (np.abs(d[:-1]) + np.abs(d[1:]))
        return bool((bound <= 0.0).any() and _hermite_dips(e0, d))


_HS = np.linspace(0.0, 1.0, 17)[:, None, None]
_H00, _H10 = 2 * _HS**3 - 3 * _HS**2 + 1, _HS**3 - 2 * _HS**2 + _HS
_H01, _H11 = -2 * _HS**3 + 3 * _HS**2, _HS**3 - _HS**2


def _hermite_dips(e0, d):
    """Whether a cubic Hermite interpolant (values e0, scaled slopes d at the sub-step ends)
    comes within 1e-3 of the slopes' scale of 0 inside some sub-step."""
    y0, y1, d0, d1 = e0[:-1], e0[1:], d[:-1], d[1:]
    H = _H00 * y0 + _H10 * d0 + _H01 * y1 + _H11 * d1
    return bool((H.min(axis=0) <= 1e-3 * (np.abs(d0) + np.abs(d1))).any())


def _propagators(A, forms, h):
    """e^{Ah} and, for each quadratic form M, ∫₀ʰ e^{Aᵀs} M e^{As} ds (Van Loan's block:
    expm([[−Aᵀ, M], [0, A]]·h) = [[·, G], [0, e^{Ah}]], the integral is e^{Ahᵀ}·G)."""
    n = A.shape[0]
    E = expm(A * h)
    G = []
    for M in forms:
        if not M.any():
            G.append(np.zeros((n, n)))
            continue
        C = np.zeros((2 * n, 2 * n))
        C[:n, :n], C[:n, n:], C[n:, n:] = -A.T, M, A
        X = expm(C * h)
        G.append(E.T @ X[:n, n:])
    return E, np.concatenate(G)                         # (4·n, n)


class _Fast:
    """Steps of one run by the matrix exponential where they can be, else by `_Run.stretch`."""

    def __init__(self, run, P, out):
        self.run, self.P, self.out = run, P, out
        self.cache: dict = {}
        self.n_fast = 0

    def step(self, t0, t1, h, exo, w, force):
        """One step [t0, t1] of nominal length h (s) under the input law exo with its state
        w = (q, S, C) or (q, S, C, U) at t0; force: the input as a function of t for the
        integration."""
        run, P = self.run, self.P
        ph, y = run.ph, run.y
        seg = P.segs[ph.seg]
        if seg.linear and (ph.stop or y[0] > _X_TIE):
            key = (ph.key(), exo, h)
            lin = self.cache.get(key)
            if lin is None:
                lin = self.cache[key] = _Linear(P, ph, h, exo)
            p0 = seg.c0 + seg.c1 * (y[2] - seg.theta_a)
            z = np.array((y[0] - p0, y[1], 0.0, y[3], w[0], w[1], w[2], 1.0, p0, y[2],
                          w[3] if len(w) > 3 else 0.0))
            if not lin.may_leave(z):
                z1 = lin.E @ z
                q = (lin.G @ z).reshape(4, _NZ) @ z
                th1 = y[2] + z1[_TH]
                y_new = np.array((z1[_S] + p0 + seg.c1 * z1[_TH], z1[_V], th1, z1[_W],
                                  y[4] + q[0], y[5] + q[1], y[6] + q[2], y[7] + q[3]))
                if ph.stuck:
                    y_new[2], y_new[3], y_new[6] = y[2], 0.0, y[6]
                if lin.free is not None:                  # slack, off the stop: the handle
                    F = lin.free * w[0]                   # flies under F alone, in closed form
                    y_new[0] = y[0] + h * (y[1] + 0.5 * h * F / P.m)
                    y_new[1] = y[1] + h * F / P.m
                self.out.put(ph, t0, y)
                run.y = y_new
                self.n_fast += 1
                return
        run.stretch(t0, t1, force)


def _constant(F):
    # a scalar t (a Python or NumPy float: the solver's stage times) first, without np.ndim
    return lambda t: F if isinstance(t, float) or np.ndim(t) == 0 else np.full(np.shape(t), F)


def _held_fast(run, P, held, dt, n_steps, out):
    """Held input: step by step (see `_Fast`). Returns the steps taken by the exponential."""
    fast = _Fast(run, P, out)
    exo = (0.0, 1.0, 0.0, 0.0, 0.0, False)
    for kstep in range(n_steps):
        F = float(held[kstep])
        fast.step(kstep * dt, (kstep + 1) * dt, dt, exo, (F, 0.0, 0.0), _constant(F))
    return fast.n_fast


def _through_nonlinear(run, t_out, i, c, force) -> int:
    """From output i, integrate a nonlinear piece of the law (the arc, a build-up, a cone)
    output step by output step, as a held input's steps are (`_run_phase`: one DOP853 step
    in floats wherever its error estimate accepts it and no event is near, else the
    solver), while the piece is nonlinear and the step ends by c (s, the end of the input's
    piece); returns the index of the output reached (at least i + 1)."""
    n, h = t_out.size - 1, float(t_out[1] - t_out[0])
    while True:
        run.stretch(float(t_out[i]), float(t_out[i + 1]), force)
        i += 1
        if i >= n or run.P.segs[run.ph.seg].linear or t_out[i + 1] > c + 1e-12 * h:
            return i


def _continuous_fast(run, P, pieces, segments, t_out, out):
    """Continuous pulse-train input on a uniform output grid: each step between outputs
    inside one forcing piece by `_Fast`; a step holding a piece's edge, and a nonlinear
    piece of the law as one stretch up to its end, integrated."""
    fast = _Fast(run, P, out)
    h = float(t_out[1] - t_out[0])
    j, i, n = 0, 0, t_out.size - 1
    while i < n:
        t0, t1 = float(t_out[i]), float(t_out[i + 1])
        while j + 1 < len(pieces) and pieces[j][1] <= t0:
            j += 1
        a, c, kw = pieces[j]
        if c < t1 - 1e-12 * h:                      # an edge inside the step
            cuts = [t0] + [pc for _, pc, _ in pieces if t0 < pc < t1] + [t1]
            for u0, u1 in zip(cuts, cuts[1:]):
                k = next(m for m, (pa, pc, _) in enumerate(pieces) if pa <= u0 < pc)
                run.stretch(u0, u1, segments[k][2])
            i += 1
            continue
        if not P.segs[run.ph.seg].linear:           # the arc, a build-up, a cone: integrate
            i = _through_nonlinear(run, t_out, i, c, segments[j][2])
            continue
        nu = kw["freq"] if kw["amplitude"] else 0.0
        exo = (kw["tau"], kw["slope"], kw["amplitude"], 1.0, nu, False)
        ph0 = nu * (t0 - kw["origin"])
        fast.step(t0, t1, h, exo, (t0 - a, math.sin(ph0), math.cos(ph0)), segments[j][2])
        i += 1
    return fast.n_fast


def _cubic_fast(run, P, profile, force, t_out, out):
    """A recorded force, a C1 piecewise cubic with its pieces on the uniform output grid
    (``profile.taylor(i)``: F and its first three derivatives at t_out[i], N, N/s, N/s²,
    N/s³; `force` the profile as the integration calls it): each step by `_Fast` with the
    cubic as the input's own linear system; a nonlinear piece of the law (the arc, a
    build-up, a cone) as one stretch up to its end."""
    fast = _Fast(run, P, out)
    h = float(t_out[1] - t_out[0])
    exo = (0.0, 1.0, 0.0, 0.0, 0.0, True)
    i, n = 0, t_out.size - 1
    while i < n:
        t0, t1 = float(t_out[i]), float(t_out[i + 1])
        if not P.segs[run.ph.seg].linear:
            i = _through_nonlinear(run, t_out, i, float(t_out[n]), force)
            continue
        fast.step(t0, t1, h, exo, profile.taylor(i), force)
        i += 1
    return fast.n_fast


def solve_strap(device, profile, t_eval, *, input: str = "continuous", dt: float | None = None,
                x0: float = 0.0, v0: float = 0.0, theta0: float = 0.0, omega0: float = 0.0,
                rtol: float = 1e-11, atol: float = 1e-12, strap_length: float | None = None,
                fast: bool = True) -> StrapSolution:
    """Solve the strap-mode ODE (handle, strap, wheel with stick-slip, the housing's stop)
    from t = 0.

    device: a `Device` (inertia, damping, friction, pulley_radius, handle_mass,
    strap_stiffness, strap_damping, strap_length, strap_thickness, wound_radius,
    turnaround, strap_model; its `mode` is not looked at). profile: F_user(t) in N,
    callable on arrays; its ``breakpoints()`` (if any) are never stepped over. t_eval:
    output times, shape (n,), strictly increasing, ≥ 0 s.

    input = "continuous": F_user(t) as given. input = "held": F_user(k·dt) held over
    [k·dt, (k+1)·dt) (zero-order hold; dt in s required; t_eval on that grid). x0 (m),
    v0 (m/s), theta0 (rad), omega0 (rad/s): the state at t = 0; W, D_s, D_a, W_stop start
    at 0. rtol, atol: DOP853 tolerances on the augmented state. strap_length: overrides
    device.strap_length (m); math.inf: no turnaround (p = r0·θ). fast: the matrix
    exponential on the linear pieces, for held input, for a pulse train on a uniform
    t_eval, and for a recorded force whose cubic pieces lie on a uniform t_eval (its
    ``taylor(i)``, `flywheel_mj.fit.strap.RecordedForce`) (False: everything by DOP853, the
    plain path the fast one is tested against).

    Raises ParameterError on bad input (a strap so short that its events would follow
    each other without end is refused); ReferenceFailed if the solver fails or events
    accumulate without progress.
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
    check_span(P)
    y0 = (float(x0), float(v0), float(theta0), float(omega0), 0.0, 0.0, 0.0, 0.0)
    t_end = float(t_eval[-1])
    n_fast = 0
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
        out = _Outputs(P, t_out)
        run = _Run(P, out, y0, float(held[0]), rtol, atol)
        if fast:
            n_fast = _held_fast(run, P, held, dt, n_steps, out)
        else:
            for kstep in range(n_steps):
                F = float(held[kstep])
                run.stretch(kstep * dt, (kstep + 1) * dt,
                            lambda t, F=F: F if np.ndim(t) == 0 else np.full(np.shape(t), F))
        force = held[k_idx]
    else:
        t_out = t_eval
        segments = _continuous_segments(profile, t_end) if t_end > 0 else [
            (0.0, 0.0, lambda t: float(profile_values(profile, np.zeros(1))[0]))]
        out = _Outputs(P, t_out)
        run = _Run(P, out, y0, float(segments[0][2](0.0)), rtol, atol)
        pieces = forcing_pieces(profile, t_end) if fast and t_out.size > 2 and all(
            x == 1.0 for x in getattr(profile, "scales", ())) else None
        steps = np.diff(t_out)
        uniform = t_out.size > 2 and t_out[0] == 0.0 and np.ptp(steps) <= 1e-9 * steps[0]
        if pieces is not None and uniform and len(pieces) == len(segments):
            n_fast = _continuous_fast(run, P, pieces, segments, t_out, out)
        elif fast and uniform and hasattr(profile, "taylor") and len(segments) == 1 \
                and np.array_equal(np.asarray(getattr(profile, "t", ())), t_out):
            n_fast = _cubic_fast(run, P, profile, segments[0][2], t_out, out)
        else:
            for a, c, fn in segments:
                run.stretch(a, c, fn)
        force = profile_values(profile, t_eval)
    y_last = run.y
    out.take(run.ph, None, lambda times: np.repeat(y_last[:, None], times.size, axis=1))
    p0 = float(P.segs[P.seg_at(theta0, omega0)].payout(theta0)[0])
    u0 = 0.5 * P.k * (max(x0 - p0, 0.0) ** 2 if P.tension else (x0 - p0) ** 2)
    return _assemble(P, t_eval, out, np.asarray(force, dtype=float), run, u0, n_fast)


def check_span(P) -> None:
    """Refuse a strap shorter than `_MIN_SPAN` turn of its drum (ParameterError)."""
    if P.geometry is not None and P.geometry.theta_end < 2.0 * math.pi * _MIN_SPAN:
        raise ParameterError(
            f"strap_length must be at least {_MIN_SPAN:g} turn of the drum, "
            f"{2 * math.pi * _MIN_SPAN * P.r:.3g} m here (got {P.L:g} m): shorter, the strap "
            "reference's events (slack, taut, the stop, the joins) follow each other without end")


def check_device(device) -> None:
    """The checks `solve_strap` makes of a device before it integrates (ParameterError),
    for a caller to make before a run whose agreement it will compute."""
    check_span(_Strap(device, device.strap_length))


def _assemble(P, t_eval, out, force, run, u0, n_fast):
    """Derived quantities from the integrated state; u0: the strap's U at t = 0 (J)."""
    x, v, th, w, work, q, da, wstop = out.Y
    taut, stuck, stop = out.taut, out.stuck, out.stop
    p, p1 = np.zeros_like(th), np.zeros_like(th)
    for j, seg in enumerate(P.segs):
        sel = out.seg == j
        if sel.any():
            pj, p1j, _ = seg.payout(th[sel])
            p[sel], p1[sel] = pj, p1j
    s = x - p
    sd = v - p1 * w
    g = P.k * s + P.c * sd
    if P.tension:
        T = np.where(taut, np.maximum(g, 0.0), 0.0)
        slack = T == 0.0
        U = 0.5 * P.k * np.maximum(s, 0.0) ** 2
        ds = q - (U - u0)              # D_s = ∫T ṡ dt − ΔU
    else:
        T, slack, U = g, np.zeros(x.shape, dtype=bool), 0.5 * P.k * s * s
        ds = q
    margin = P.stop_accel(x, v) - (force - T) / P.m
    f_stop = np.where(stop, np.maximum(P.d * P.m * margin, 0.0), 0.0)
    events = run.events
    turn = np.array([te for te, kind in events if kind == "turnaround"])
    return StrapSolution(
        t=t_eval.copy(), x=x, v=v, theta=th, omega=w, stretch=s, stretch_rate=sd, tension=T,
        paid_out=p, lever_arm=p1, force=force, stop_force=f_stop, slack=slack, stuck=stuck,
        work=work, kinetic_handle=0.5 * P.m * v * v, kinetic_wheel=0.5 * P.I * w * w,
        potential=U, dissipated_strap=ds, dissipated_axle=da, work_stop=wstop,
        turnarounds=turn, events=tuple(events), n_events=len(events), nfev=run.nfev,
        n_phases=run.n_phases, n_fast=n_fast)
