"""The reference solver: the flywheel ODE with true Coulomb stick-slip.

    I ω' = τ_user(t) − b ω − k ω|ω| − τ_c sign(ω),   θ' = ω,

where sign(ω) is replaced by the stick law: once ω reaches 0 with |τ_user| ≤ τ_c the
wheel sticks (ω = 0 exactly, friction torque −τ_user) until |τ_user| > τ_c, when it
slips in the direction of τ_user. Time is cut at the profile's breakpoints, then into
stick and slip phases; a slip phase has a fixed friction sign, so the ODE is linear
there and is solved in closed form (pulse trains of sine, constant and trapezoid
pulses) or by DOP853 with a terminal event at ω = 0 (any other profile). With a
quadratic drag k > 0 a slip phase is a Riccati equation: a coast-down (no input) is
solved in closed form (`quadratic_drag`), held input exactly step by step, and any other
continuous input by DOP853.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import TypeGuard

import numpy as np

from ..errors import ParameterError, ReferenceFailed
from .closed_form import forced_response, forcing_pieces, held_columns, stop_time, zero_order_hold

INPUTS = ("continuous", "held")
METHODS = ("auto", "closed_form", "numeric")
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


@dataclass(frozen=True)
class ReferenceSolution:
    """The reference trajectory at the times t_eval, all arrays of shape (n,).

    t (s), theta (rad), omega (rad/s); work = ∫ τ_user ω dt from 0 (J); dissipated
    = ∫ (b ω² + τ_c |ω|) dt (J); tau: τ_user (N m; the held value for input =
    held); friction: the Coulomb torque on the wheel (−τ_c sign ω slipping,
    −τ_user stuck; N m); stuck: True where the wheel is in a stick phase (values
    at a switch are those of the phase that starts there). n_events: number of
    switches (stop, release, reversal through ω = 0); nfev: ODE right-hand-side
    evaluations (0 on the closed-form and held paths); method: the path used.
    """

    t: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    work: np.ndarray
    dissipated: np.ndarray
    stuck: np.ndarray
    tau: np.ndarray
    friction: np.ndarray
    n_events: int
    nfev: int
    method: str


def _gauss_cumulative(edges, hmax, integrands):
    """∫ from edges[0] to each edge of the functions returned by integrands(x).

    8-point Gauss-Legendre on every interval, cut into panels of at most hmax;
    exact to round-off for the smooth closed forms here. Returns arrays (len(edges),).
    """
    lens = np.diff(edges)
    m = np.maximum(1, np.ceil(lens / hmax)).astype(int)
    first = np.cumsum(m) - m
    idx = np.repeat(np.arange(lens.size), m)
    width = lens[idx] / m[idx]
    left = edges[idx] + width * (np.arange(m.sum()) - first[idx])
    nodes = left[:, None] + 0.5 * width[:, None] * (_GL_X + 1.0)
    out = []
    for f in integrands(nodes):
        parts = np.add.reduceat((f @ _GL_W) * 0.5 * width, first) if lens.size else np.zeros(0)
        out.append(np.concatenate(([0.0], np.cumsum(parts))))
    return out


class _SpeedZero:
    """solve_ivp's event for ω falling through zero while slipping in direction s (it reads
    `terminal` and `direction` off the event): the integration stops there."""

    terminal, direction = True, -1.0

    def __init__(self, s: float):
        self.s = s

    def __call__(self, t, y):
        return self.s * y[1]


def _bisect(f, lo: float, hi: float) -> float:
    """Smallest float found with f true, given f(lo) false and f(hi) true."""
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        if f(mid):
            hi = mid
        else:
            lo = mid
    return hi


class _Segment:
    """One smooth stretch [a, c] of the input: finds releases, solves slip phases.

    release(t0) -> first (t, sign τ) in [t0, c) with |τ| > τ_c, or None.
    slip(t0, y0, s, t_out) -> (t_end, y_end, outputs at t_out < t_end, nfev)
    for y = (θ, ω, work, dissipated), friction sign s, until ω = 0 or c.
    """

    def __init__(self, a, c, dev):
        self.a, self.c = a, c
        self.I, self.b, self.tc, self.k = dev.inertia, dev.damping, dev.friction, dev.drag


class _ClosedSegment(_Segment):
    """τ = c0 + c1 (t − a) + amp sin(freq (t − origin)) on [a, c]: closed forms."""

    def __init__(self, a, c, dev, *, tau, slope, amplitude, freq, origin):
        super().__init__(a, c, dev)
        self.c0, self.c1, self.amp, self.freq, self.origin = tau, slope, amplitude, freq, origin

    def tau(self, t):
        t = np.asarray(t, dtype=float)
        out = self.c0 + self.c1 * (t - self.a)
        if self.amp:
            out = out + self.amp * np.sin(self.freq * (t - self.origin))
        return out

    def release(self, t0):
        tc = self.tc
        if self.amp:
            if abs(self.amp) <= tc:
                return None
            u1 = math.asin(tc / abs(self.amp)) / self.freq
            u0 = t0 - self.origin
            if u0 < u1:
                t_x = self.origin + u1
            elif u0 < math.pi / self.freq - u1:
                t_x = t0
            else:
                return None
            return (t_x, math.copysign(1.0, self.amp)) if t_x < self.c else None
        tau0 = self.c0 + self.c1 * (t0 - self.a)
        if abs(tau0) > tc:
            return t0, math.copysign(1.0, tau0)
        if self.c1 == 0.0:
            return None
        t_x = self.a + (math.copysign(tc, self.c1) - self.c0) / self.c1
        return (max(t_x, t0), math.copysign(1.0, self.c1)) if t_x < self.c else None

    def _response(self, t0, th0, w0, s):
        kw = dict(t0=t0, theta0=th0, omega0=w0, inertia=self.I, damping=self.b,
                  tau=self.c0 + self.c1 * (t0 - self.a) - self.tc * s, slope=self.c1,
                  amplitude=self.amp, freq=self.freq, origin=self.origin)
        return lambda t: forced_response(t, **kw)

    def _stop(self, t0, w0, s, resp):
        """Time in (t0, c] where s·ω first reaches 0, or None."""
        if s == 0.0:
            return None
        if self.c1 == 0.0 and not self.amp:            # constant torque: t* in closed form
            if w0 == 0.0:                                  # just released: speeds up
                return None
            v = stop_time(inertia=self.I, damping=self.b, friction=self.tc, omega0=w0, tau=self.c0)
            return t0 + v if t0 + v <= self.c else None
        span = self.c - t0
        rate = max(self.b / self.I, self.freq, 1.0 / span)
        n = int(min(max(64, math.ceil(40.0 * rate * span)), 100_000))
        grid = t0 + span * np.arange(1, n + 1) / n
        grid[-1] = self.c
        hit = s * resp(grid)[1] <= 0.0
        if not hit.any():
            return None
        j = int(np.argmax(hit))
        lo = t0 if j == 0 else grid[j - 1]
        return _bisect(lambda x: s * float(resp(x)[1]) <= 0.0, lo, grid[j])

    def slip(self, t0, y0, s, t_out):
        th0, w0, work0, diss0 = y0
        resp = self._response(t0, th0, w0, s)
        t_stop = self._stop(t0, w0, s, resp)
        t_end = self.c if t_stop is None else t_stop
        outs = t_out[t_out < t_end]
        edges = np.unique(np.concatenate(([t0], outs, [t_end])))
        hmax = 1.0 / max(self.b / self.I, self.freq, 1e-300)

        def powers(x):                                  # τ ω and b ω² at the nodes x
            w = resp(x)[1]
            return self.tau(x) * w, self.b * w * w
        cw, cd = _gauss_cumulative(edges, hmax, powers)
        th_o, w_o = resp(outs)
        pos = np.searchsorted(edges, outs)
        coul = self.tc * s
        out = (th_o, w_o, work0 + cw[pos], diss0 + cd[pos] + coul * (th_o - th0))
        th_e = float(resp(t_end)[0])
        w_e = 0.0 if t_stop is not None else float(resp(t_end)[1])
        y_end = (th_e, w_e, work0 + cw[-1], diss0 + cd[-1] + coul * (th_e - th0))
        return t_end, y_end, out, 0


class _NumericSegment(_Segment):
    """Any profile on [a, c]: τ read just inside the segment, DOP853 with an ω = 0 event."""

    def __init__(self, a, c, dev, profile, rtol, atol):
        super().__init__(a, c, dev)
        self.profile, self.rtol, self.atol = profile, rtol, atol
        eps = 8.0 * np.spacing(max(abs(a), abs(c), 1.0))
        self.lo, self.hi = (a + eps, c - eps) if c - a > 4 * eps else ((a + c) / 2,) * 2

    def tau(self, t):
        """τ_user at rest (ω = 0): the profile, or a closed-loop drive at zero speed."""
        t = np.clip(t, self.lo, self.hi)
        if hasattr(self.profile, "torque_at"):
            return np.asarray(self.profile.torque_at(t, 0.0), dtype=float)
        return np.asarray(self.profile(t), dtype=float)

    def release(self, t0):
        grid = np.linspace(t0, self.c, 513)[:-1]       # sampled, then bisected
        over = np.abs(self.tau(grid)) > self.tc
        if not over.any():
            return None
        j = int(np.argmax(over))
        if j > 0:
            grid[j] = _bisect(lambda x: abs(float(self.tau(x))) > self.tc, grid[j - 1], grid[j])
        return grid[j], float(np.sign(self.tau(grid[j])))

    def slip(self, t0, y0, s, t_out):
        I, b, k, fs = self.I, self.b, self.k, self.tc * s
        lo, hi, prof = self.lo, self.hi, self.profile
        closed = getattr(prof, "torque_at", None)  # a drive that depends on ω

        def rhs(t, y):
            w = y[1]
            tc = min(max(t, lo), hi)
            tau = float(closed(tc, w)) if closed is not None else float(prof(tc))
            loss = b * w + k * w * abs(w) + fs
            return np.array([w, (tau - loss) / I, tau * w, loss * w])

        events = _SpeedZero(s) if s != 0.0 else None
        from scipy.integrate import solve_ivp  # only here: the closed-form paths need no scipy
        sol = solve_ivp(rhs, (t0, self.c), np.array(y0, dtype=float), method="DOP853",
                        rtol=self.rtol, atol=self.atol, dense_output=True, events=events)
        if not sol.success:
            raise ReferenceFailed(f"reference solver failed at t = {sol.t[-1]:g} s: {sol.message}")
        if sol.status == 1:                             # stopped: ω = 0 event
            t_end, y_end = float(sol.t_events[0][0]), sol.y_events[0][0].copy()
            y_end[1] = 0.0
        else:
            t_end, y_end = self.c, sol.y[:, -1]
        outs = t_out[t_out < t_end]
        ys = sol.sol(outs) if outs.size else np.empty((4, 0))
        return t_end, tuple(float(v) for v in y_end), tuple(ys), sol.nfev


def _numeric_segments(profile, t_end, dev, rtol, atol):
    bps = getattr(profile, "breakpoints", None)
    inner = [x for x in (bps() if callable(bps) else ()) if 0.0 < x < t_end]
    cuts = [0.0] + sorted(set(inner)) + [t_end]
    return [_NumericSegment(a, c, dev, profile, rtol, atol) for a, c in zip(cuts, cuts[1:])]


def is_number(x: object) -> TypeGuard[float]:
    return isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)


def check_t_eval(t_eval):
    t = np.asarray(t_eval, dtype=float)
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)) or t[0] < 0 or np.any(np.diff(t) <= 0):
        raise ParameterError("t_eval must be a non-empty 1-D array of finite, strictly increasing "
                             "times >= 0 s")
    return t


def solve(device, profile, t_eval, *, input: str = "continuous", dt: float | None = None,
          omega0: float = 0.0, method: str = "auto", rtol: float = 1e-12,
          atol: float = 1e-12) -> ReferenceSolution:
    """Solve the stick-slip flywheel ODE from θ(0) = 0, ω(0) = omega0 (rad/s).

    device: a `Device` (inertia kg m², damping N m s, friction N m). profile: τ_user(t)
    in N m, callable on arrays; its ``breakpoints()`` (if any) are never stepped
    over. t_eval: output times, shape (n,), strictly increasing, ≥ 0 s.
    input = "continuous": τ_user(t) as given; method = "auto" uses closed forms for
    pulse trains of sine/constant/trapezoid pulses and DOP853 (rtol, atol) otherwise;
    "closed_form" or "numeric" forces one. input = "held": τ_user(k·dt) held over each
    step [k·dt, (k+1)·dt), solved exactly step by step (t_eval on that grid; dt in s).
    With friction τ_c = 0 there is no stick phase (stuck all False).
    """
    if input not in INPUTS:
        raise ParameterError(f"input must be one of {', '.join(INPUTS)} (got {input!r})")
    if method not in METHODS:
        raise ParameterError(f"method must be one of {', '.join(METHODS)} (got {method!r})")
    for name, val in (("rtol", rtol), ("atol", atol)):
        if not is_number(val) or val <= 0:
            raise ParameterError(f"{name} must be a finite number > 0 (got {val!r})")
    if not is_number(omega0):
        raise ParameterError(f"omega0 must be a finite number in rad/s (got {omega0!r})")
    if not (callable(profile) or hasattr(profile, "torque_at")):
        raise ParameterError(f"profile must be callable as profile(t) -> N m, or a drive with "
                             f"torque_at(t, omega) (got {profile!r})")
    t_eval = check_t_eval(t_eval)
    if input == "held":
        if not is_number(dt) or dt <= 0:
            raise ParameterError(f"dt must be a number > 0 s for input = held (got {dt!r})")
        return _solve_held(device, profile, t_eval, float(dt), float(omega0))
    return _solve_continuous(device, profile, t_eval, float(omega0), method, rtol, atol)


def profile_values(profile, t, omega=None):
    if hasattr(profile, "torque_at"):
        return np.array(np.broadcast_to(np.asarray(profile.torque_at(t, omega), dtype=float), t.shape))
    return np.array(np.broadcast_to(np.asarray(profile(t), dtype=float), t.shape))


def _solve_continuous(dev, profile, t_eval, w0, method, rtol, atol):
    t_end, tc = float(t_eval[-1]), dev.friction
    pieces = None if method == "numeric" else forcing_pieces(profile, t_end)
    if dev.drag and pieces is not None:            # the closed forms with drag: coast-downs
        if all(not (kw["tau"] or kw["slope"] or kw["amplitude"]) for _, _, kw in pieces):
            return _coastdown_solution(dev, t_eval, w0)
        if method == "closed_form":
            raise ParameterError("method = closed_form with drag > 0 covers coast-downs only "
                                 "(no input); use method = auto or numeric")
        pieces = None
    segs = None if pieces is None else [_ClosedSegment(a, c, dev, **kw) for a, c, kw in pieces]
    if segs is None and method == "closed_form":
        raise ParameterError("method = closed_form needs a PulseTrain of SinePulse, ConstantPulse "
                             f"or TrapezoidPulse (got {type(profile).__name__})")
    used = "numeric" if segs is None else "closed_form"
    if segs is None:
        segs = _numeric_segments(profile, t_end, dev, rtol, atol)
    n = t_eval.size
    cols = [np.zeros(n) for _ in range(4)]            # theta, omega, work, dissipated
    stuck, fric = np.zeros(n, dtype=bool), np.zeros(n)
    y, i, mode, n_events, nfev = (0.0, w0, 0.0, 0.0), 0, None, 0, 0
    for seg in segs:
        t = seg.a
        while t < seg.c:
            if tc > 0.0 and y[1] == 0.0:
                rel = seg.release(t)
                t_next = seg.c if rel is None else rel[0]
                j = i + int(np.searchsorted(t_eval[i:], t_next, side="left"))
                for col, val in zip(cols, (y[0], 0.0, y[2], y[3])):
                    col[i:j] = val
                stuck[i:j] = True
                i = j
                if rel is None or t_next > t:
                    n_events += mode not in (None, 0.0)
                    mode = 0.0
                if rel is None:
                    break
                t, s = t_next, rel[1]
            else:
                s = math.copysign(1.0, y[1]) if tc > 0.0 else 0.0
            n_events += mode is not None and mode != s
            mode = s
            t_start = t
            t, y, out, nf = seg.slip(t, y, s, t_eval[i:])
            if t <= t_start:
                raise ReferenceFailed(f"reference solver made no progress at t = {t:.17g} s")
            m = len(out[0])
            for col, val in zip(cols, out):
                col[i:i + m] = val
            fric[i:i + m] = -tc * s
            i, nfev = i + m, nfev + nf
    if i < n:
        for col, val in zip(cols, y):
            col[i:] = val
        last_tau = float(segs[-1].tau(t_end)) if segs else float(profile_values(profile, t_eval[-1:], y[1])[0])
        if tc > 0.0 and y[1] == 0.0 and abs(last_tau) <= tc:
            stuck[i:] = True
        else:
            fric[i:] = -tc * (mode or 0.0)
    tau = profile_values(profile, t_eval, cols[1])
    fric[stuck] = -tau[stuck]
    theta, omega, work, dissipated = cols
    return ReferenceSolution(t_eval.copy(), theta, omega, work, dissipated, stuck, tau, fric, n_events, nfev, used)


def _coastdown_solution(dev, t_eval, w0):
    """No input, drag k > 0: the closed-form coast-down of `quadratic_drag`."""
    from .quadratic_drag import coastdown, stop_time
    I, tc = dev.inertia, dev.friction
    theta, omega = coastdown(t_eval, inertia=I, damping=dev.damping, friction=tc, drag=dev.drag,
                             omega0=w0)
    t_stop = stop_time(inertia=I, damping=dev.damping, friction=tc, drag=dev.drag, omega0=w0)
    stuck = (t_eval >= t_stop) if tc > 0.0 else np.zeros(t_eval.shape, dtype=bool)
    fric = np.where(stuck, 0.0, -tc * math.copysign(1.0, w0) if w0 else 0.0)
    zeros = np.zeros(t_eval.shape)
    n_events = int(tc > 0.0 and w0 != 0.0 and t_stop <= t_eval[-1])
    return ReferenceSolution(t_eval.copy(), theta, omega, zeros, 0.5 * I * (w0 * w0 - omega * omega),
                             stuck, zeros.copy(), fric, n_events, 0, "closed_form")


def _solve_held(dev, profile, t_eval, dt, w0):
    """Exact solution for τ_k = τ_user(k dt) held over [k dt, (k+1) dt)."""
    k_idx = np.rint(t_eval / dt)
    if np.any(np.abs(t_eval - k_idx * dt) > 1e-9 * dt + 4e-16 * t_eval):
        raise ParameterError(f"t_eval must lie on the grid k*dt for input = held (dt = {dt:g} s)")
    k_idx = k_idx.astype(np.int64)
    if hasattr(profile, "torque_at"):
        (*cols, n_events), taus = _held_closed_loop(dev, profile, int(k_idx[-1]), dt, w0)
    else:
        taus = profile_values(profile, np.arange(int(k_idx[-1]) + 1) * dt)
        *cols, n_events = zero_order_hold(taus[:-1], dt=dt, inertia=dev.inertia, damping=dev.damping,
                                          friction=dev.friction, omega0=w0, drag=dev.drag)
    th, w, work, diss = (c[k_idx] for c in cols)
    tau, tc = taus[k_idx], dev.friction
    stuck = (w == 0.0) & (np.abs(tau) <= tc) if tc > 0.0 else np.zeros(w.shape, dtype=bool)
    fric = np.where(stuck, -tau, -tc * np.where(w != 0.0, np.sign(w), np.sign(tau)))
    return ReferenceSolution(t_eval.copy(), th, w, work, diss, stuck, tau, fric, n_events, 0, "held")


def _held_closed_loop(dev, drive, n, dt, w0):
    """Held input for a drive that depends on ω: τ_k = drive.torque_at(t_k, ω_k), each step
    the exact `HeldStep` (stick-slip included) from the state the previous step left."""
    from .held_step import HeldStep
    step = HeldStep.of(dev, dt)
    omega, dth, first, last = np.zeros(n + 1), np.zeros(n), np.zeros(n), np.zeros(n)
    omega[0] = w0
    taus = np.zeros(n + 1)
    w = np.array([float(w0)])
    for k in range(n):
        taus[k] = float(drive.torque_at(k * dt, omega[k]))
        st = step(w, taus[k:k + 1])
        w = st.omega
        omega[k + 1], dth[k], first[k], last[k] = w[0], st.angle[0], st.first[0], st.last[0]
    taus[n] = float(drive.torque_at(n * dt, omega[n]))
    return held_columns(dev.inertia, dev.friction, taus[:-1], dth, omega, first, last), taus
