"""Closed-form solutions of the one-DOF flywheel ODE  I ω' = τ(t) − b ω (− τ_c sign ω).

The solutions take times t (s, any shape; the state (θ0, ω0) is given at t = 0, or
at t0 for `forced_response`) and return ``(theta, omega)``, float arrays of the
shape of t, in rad and rad/s. Inertia I in kg m², damping b in N m s, torques in
N m. `forcing_pieces` cuts a pulse train into pieces these solve exactly, and
`zero_order_hold` is the exact step-by-step solution for a held (sampled) torque.

The formulas are written with the functions φ_n(z) = Σ_j z^j/(j + n)!
(φ1(z) = (e^z − 1)/z, ...) at z = −b t/I, evaluated by series where they would
cancel, so the results keep a relative accuracy of about 1e-15 wherever the value
is not itself the result of a cancellation (near a zero of ω), and stay exact in the
limit b → 0.
"""

from __future__ import annotations

import math

import numpy as np

from ..profiles import ConstantPulse, PulseTrain, SinePulse, TrapezoidPulse

_SERIES_RADIUS = 2.0   # |z| below which φ_n and the trigonometric remainders use series
_N_TERMS = 30          # 2^30/30! ≈ 4e-24: series truncation far below round-off
_FLOAT_HORNER = 4      # arrays up to this size evaluate the series on Python floats


def horner(z: np.ndarray, coeffs) -> np.ndarray:
    """Σ_j coeffs[j] z^j by Horner. A few values go through Python floats: the same
    IEEE operations (a product, then a sum, each rounded), so the same bits, at a tenth of
    the cost of NumPy's per-call overhead."""
    z = np.asarray(z, dtype=float)
    if z.size <= _FLOAT_HORNER:
        values = []
        for x in z.ravel().tolist():
            acc = coeffs[-1]
            for c in coeffs[-2::-1]:
                acc = acc * x + c
            values.append(acc)
        return np.array(values, dtype=float).reshape(z.shape)
    out = np.full_like(z, coeffs[-1])
    for c in coeffs[-2::-1]:
        out = out * z + c
    return out


_INV_FACT = np.array([1.0 / math.factorial(j) for j in range(2 * _N_TERMS + 8)])
_INV_FACT_LISTS = {n: _INV_FACT[n:n + _N_TERMS].tolist() for n in (1, 2, 3)}


def phi(n: int, z) -> np.ndarray:
    """φ_n(z) = Σ_j z^j/(j + n)!, n = 0..3 (φ0 = e^z, φ1 = (e^z − 1)/z, ...).

    Vectorized; z of any shape (dimensionless). Series for |z| < 2, else the
    recursion φ_n = (φ_{n−1} − 1/(n−1)!)/z, which loses at most a few bits there.
    """
    z = np.asarray(z, dtype=float)
    if n == 0:
        return np.exp(z)
    if n not in (1, 2, 3):
        raise ValueError("phi: n must be 0, 1, 2 or 3")
    small = np.abs(z) < _SERIES_RADIUS
    if not small.any():
        out = np.zeros_like(z)                  # every value comes from the recursion below
    else:
        out = horner(np.where(small, z, 0.0), _INV_FACT_LISTS[n])
    if not small.all():
        zl = np.where(small, 1.0, z)
        big = np.expm1(zl) / zl
        for m in range(2, n + 1):
            big = (big - _INV_FACT[m - 1]) / zl
        out = np.where(small, out, big)
    return out


def _x_minus_sin(x: np.ndarray) -> np.ndarray:
    """x − sin x without cancellation for small x."""
    small = np.abs(x) < _SERIES_RADIUS
    xs = np.where(small, x, 0.0)
    coeffs = np.array([(-1.0) ** j * _INV_FACT[2 * j + 3] for j in range(_N_TERMS // 2)])
    return np.where(small, xs ** 3 * horner(xs * xs, coeffs), x - np.sin(x))


def _cos_remainder(x: np.ndarray) -> np.ndarray:
    """1 − cos x − x²/2 without cancellation for small x."""
    small = np.abs(x) < _SERIES_RADIUS
    xs = np.where(small, x, 0.0)
    coeffs = np.array([(-1.0) ** (j + 1) * _INV_FACT[2 * j + 4] for j in range(_N_TERMS // 2)])
    return np.where(small, xs ** 4 * horner(xs * xs, coeffs), 1.0 - np.cos(x) - 0.5 * x * x)


def _times(t) -> np.ndarray:
    return np.asarray(t, dtype=float)


def polynomial_torque(t, *, inertia: float, damping: float, tau: float, slope: float = 0.0,
                      omega0: float = 0.0, theta0: float = 0.0):
    """Exact solution of I ω' = tau + slope·t − b ω (a constant or linear-ramp torque).

    tau in N m, slope in N m/s; returns (theta, omega) at t (s), shapes of t.
    ω = ω0 φ0 + (tau/I) t φ1 + (slope/I) t² φ2,  θ = θ0 + ω0 t φ1 + (tau/I) t² φ2
    + (slope/I) t³ φ3, all φ at z = −b t/I.
    """
    t = _times(t)
    z = -(damping / inertia) * t
    p1, p2 = phi(1, z), phi(2, z)
    a0, a1 = tau / inertia, slope / inertia
    omega = omega0 * np.exp(z) + a0 * t * p1
    theta = theta0 + omega0 * t * p1 + a0 * t * t * p2
    if slope != 0.0:
        p3 = phi(3, z)
        omega = omega + a1 * t * t * p2
        theta = theta + a1 * t ** 3 * p3
    return theta, omega


def constant_torque(t, *, inertia: float, damping: float, tau: float,
                    omega0: float = 0.0, theta0: float = 0.0):
    """Exact solution of I ω' = tau − b ω from (θ0, ω0) at t = 0.

    t: times in s (any shape); returns (theta, omega) in rad, rad/s, shape of t.
    b = 0 is allowed (ω linear, θ quadratic). A slipping wheel with Coulomb
    friction is this ODE with tau = τ_user − τ_c·sign(ω).
    """
    return polynomial_torque(t, inertia=inertia, damping=damping, tau=tau,
                             omega0=omega0, theta0=theta0)


def stop_time(*, inertia: float, damping: float, friction: float, omega0: float,
              tau: float = 0.0, drag: float = 0.0) -> float:
    """Time (s) for a wheel slipping at omega0 (rad/s) under a constant torque tau to stop.

    With net = tau − τ_c sign(ω0) opposing the motion: t* = (I/b)·ln(1 + b|ω0|/|net|),
    I|ω0|/|net| when b = 0; inf when it never stops (net does not oppose ω0, e.g.
    τ_c = 0 and tau = 0: viscous decay never reaches zero); 0 when ω0 = 0. With a
    quadratic drag k = `drag` > 0 (N m s²), `quadratic_drag.stop_time`.
    """
    if drag:
        from . import quadratic_drag
        return quadratic_drag.stop_time(inertia=inertia, damping=damping, friction=friction,
                                        drag=drag, omega0=omega0, tau=tau)
    w = abs(float(omega0))
    if w == 0.0:
        return 0.0
    s = math.copysign(1.0, omega0)
    net = tau - friction * s
    if s * net >= 0.0:
        return math.inf
    x = w / abs(net)
    return inertia * x if damping == 0.0 else inertia / damping * math.log1p(damping * x)


def coastdown(t, *, inertia: float, damping: float, friction: float, omega0: float,
              theta0: float = 0.0, drag: float = 0.0):
    """A free wheel slowing under viscous damping and Coulomb friction, no input.

    ω(t) = (ω0 + τ_c/b)·e^{−bt/I} − τ_c/b until it stops at t* = `stop_time`, then
    ω = 0 and θ stays at θ(t*). Negative ω0 by symmetry. Evaluated as
    ω = (τ_c/I)·(t* − t)·φ1(b(t* − t)/I), which stays accurate right up to the stop.
    t: times in s (≥ 0, any shape); returns (theta, omega), rad and rad/s. With a
    quadratic drag k = `drag` > 0 (N m s²): the Riccati forms of `quadratic_drag.coastdown`
    (k alone ω0/(1 + kω0t/I); with τ_c a tangent; with b a Bernoulli form).
    """
    if drag:
        from . import quadratic_drag
        return quadratic_drag.coastdown(t, inertia=inertia, damping=damping, friction=friction,
                                        drag=drag, omega0=omega0, theta0=theta0)
    t = _times(t)
    sign = 1.0 if omega0 >= 0.0 else -1.0
    w0 = abs(float(omega0))
    if friction == 0.0 or w0 == 0.0:
        theta, omega = constant_torque(t, inertia=inertia, damping=damping, tau=0.0, omega0=w0)
        return theta0 + sign * theta, sign * omega
    ts = stop_time(inertia=inertia, damping=damping, friction=friction, omega0=w0)
    k = damping / inertia
    tc = np.minimum(t, ts)
    theta, _ = constant_torque(tc, inertia=inertia, damping=damping, tau=-friction, omega0=w0)
    r = ts - tc
    omega = friction / inertia * r * phi(1, k * r)
    return theta0 + sign * theta, sign * omega


def sine_response(u, *, k: float, omega_f: float, a: float):
    """Zero-state response to ω' + k ω = a·sin(omega_f·u) from u = 0.

    k = b/I in 1/s, omega_f the forcing frequency in rad/s, a = amplitude/I in
    rad/s². Returns (theta, omega) at local times u (s), shape of u. Written without
    cancellation for k·u ≤ 1 (series forms); the direct forms are used beyond.
    """
    u = _times(u)
    x = omega_f * u
    ku = k * u
    z = -ku
    scale = a / (k * k + omega_f * omega_f)
    small = ku <= 1.0
    # small k·u: every term positive at leading order (t², t³), no cancellation
    w_small = (-k * _x_minus_sin(x) + omega_f * ku * ku * phi(2, z)
               + 2.0 * omega_f * np.sin(0.5 * x) ** 2)
    th_small = (_x_minus_sin(x) + omega_f * k * k * u ** 3 * phi(3, z)
                + (k / omega_f) * _cos_remainder(x))
    if small.all():
        return scale * th_small, scale * w_small
    w_big = k * np.sin(x) - omega_f * np.cos(x) + omega_f * np.exp(z)
    th_big = (k / omega_f) * (2.0 * np.sin(0.5 * x) ** 2) - np.sin(x) + x * phi(1, z)
    return (scale * np.where(small, th_small, th_big),
            scale * np.where(small, w_small, w_big))


def sine_pulse(t, *, inertia: float, damping: float, amplitude: float, duration: float,
               bias: float = 0.0, omega0: float = 0.0, theta0: float = 0.0):
    """Exact solution of I ω' + b ω = amplitude·sin(π t/duration) + bias, 0 ≤ t ≤ duration.

    t local to the pulse start (s, any shape); amplitude and bias in N m, duration in
    s. The formula continues the sine beyond `duration`; a pulse is only that for
    t ≤ duration. b = 0 is allowed. A slipping wheel with Coulomb friction is this
    ODE with bias = −τ_c·sign(ω). Returns (theta, omega), rad and rad/s.
    """
    t = _times(t)
    th_s, w_s = sine_response(t, k=damping / inertia, omega_f=math.pi / duration,
                              a=amplitude / inertia)
    theta, omega = constant_torque(t, inertia=inertia, damping=damping, tau=bias,
                                   omega0=omega0, theta0=theta0)
    return theta + th_s, omega + w_s


def forced_response(t, *, t0: float, theta0: float, omega0: float, inertia: float,
                    damping: float, tau: float, slope: float = 0.0, amplitude: float = 0.0,
                    freq: float = 0.0, origin: float = 0.0):
    """Solution of I ω' + b ω = tau + slope·(t − t0) + amplitude·sin(freq·(t − origin)).

    From (theta0, omega0) at time t0 (s); t in s (any shape, ≥ t0); torques in N m,
    slope N m/s, freq rad/s. The sine enters through the zero-state response from
    its origin, F(u): F(t − origin) − F(t0 − origin)·e^{−b(t−t0)/I} (and the like
    for θ), exact when t0 = origin. Returns (theta, omega), rad and rad/s.
    """
    t = _times(t)
    v = t - t0
    theta, omega = polynomial_torque(v, inertia=inertia, damping=damping, tau=tau, slope=slope,
                                     omega0=omega0, theta0=theta0)
    if amplitude:
        k, kw = damping / inertia, dict(k=damping / inertia, omega_f=freq, a=amplitude / inertia)
        f_th0, f_w0 = (float(x) for x in sine_response(t0 - origin, **kw))
        f_th, f_w = sine_response(t - origin, **kw)
        theta = theta + (f_th - f_th0) - f_w0 * v * phi(1, -k * v)
        omega = omega + f_w - f_w0 * np.exp(-k * v)
    return theta, omega


def forcing_pieces(profile, t_end: float):
    """A pulse train of sine, constant or trapezoid pulses as closed-form pieces.

    Returns a list of (a, c, terms) covering [0, t_end] in order, with τ_user(t) =
    tau + slope·(t − a) + amplitude·sin(freq·(t − origin)) on [a, c] (terms: the
    keywords of `forced_response`), or None for any other profile.
    """
    if type(profile) is not PulseTrain or type(profile.pulse) not in (
            SinePulse, ConstantPulse, TrapezoidPulse):
        return None
    p = profile.pulse
    raw: list[tuple[float, float, dict[str, float]] | None] = []
    scales = profile.scales or (1.0,) * len(profile.starts)  # per-rep fatigue factors
    for s, scale in zip(profile.starts, scales):
        if type(p) is SinePulse:
            raw.append((s, s + p.duration, dict(amplitude=scale * p.amplitude,
                                                freq=math.pi / p.duration, origin=s)))
        elif type(p) is ConstantPulse:
            raw.append((s, s + p.duration, dict(tau=scale * p.amplitude)))
        elif type(p) is TrapezoidPulse:
            a, r, h, f = scale * p.amplitude, p.rise, p.hold, p.fall
            raw += [(s, s + r, dict(slope=a / r)) if r > 0 else None,
                    (s + r, s + r + h, dict(tau=a)) if h > 0 else None,
                    (s + r + h, s + r + h + f, dict(tau=a, slope=-a / f)) if f > 0 else None]
    zero = dict(tau=0.0, slope=0.0, amplitude=0.0, freq=0.0, origin=0.0)
    pieces, t = [], 0.0
    for a, c, kw in filter(None, raw):
        a, c = max(a, t), min(c, t_end)        # reps may overlap by 1e-12 s: cut
        if a >= t_end:
            break
        if a > t:
            pieces.append((t, a, zero))
        if c > a:
            pieces.append((a, c, {**zero, **kw}))
            t = c
    if t < t_end:
        pieces.append((t, t_end, zero))
    return pieces


def zero_order_hold(tau, *, dt: float, inertia: float, damping: float, friction: float,
                    omega0: float = 0.0, drag: float = 0.0):
    """Exact stick-slip solution for a torque held constant over each step.

    tau: held torques τ_k (N m), shape (n,), τ_k acting on [k dt, (k+1) dt); dt in s.
    Each step is `held_step.HeldStep` for one user: the slip stretches in closed form,
    the wheel stopping inside a step (at the stop time), then sticking (|τ_k| ≤ τ_c) or
    slipping back; with a quadratic drag k = `drag` > 0 (N m s²) each stretch is the
    Riccati form of `quadratic_drag.slip`. Returns (theta, omega, work, dissipated,
    n_events): four arrays of shape (n + 1,) at t_k = k dt (rad, rad/s, J, J) and the
    number of stick/slip switches. work = Σ τ_k Δθ_k exactly; dissipated = work − ΔK step
    by step (exact, as the ODE holds exactly within each stretch). No torque on any step
    is no input at all: the coast-down's closed form (`coastdown`) at the steps' ends, the
    same solution as the steps' chain to round-off, without stepping (with drag the chain
    takes one step at a time).
    """
    from .held_step import HeldStep
    taus = np.asarray(tau, dtype=float)
    if taus.size and not taus.any():
        theta, omega = coastdown(np.arange(taus.size + 1) * dt, inertia=inertia, damping=damping,
                                 friction=friction, omega0=omega0, drag=drag)
        stops = friction > 0.0 and omega0 != 0.0 and omega[-1] == 0.0
        return (theta, omega, np.zeros(omega.size), -0.5 * inertia * (omega**2 - float(omega0) ** 2),
                int(stops))
    step = HeldStep(dt=dt, inertia=inertia, damping=damping, friction=friction, drag=drag)
    return held_columns(inertia, friction, taus, *step.run(omega0, taus))


def held_columns(inertia: float, friction: float, taus, dth, omega, first, last):
    """(theta, omega, work, dissipated, n_events) of held steps: the torques τ_k (N m),
    each step's Δθ_k (rad), ω at the steps' ends (n + 1,) and the slip directions each
    step starts and ends in (`held_step.Step`); work = Σ τ_k Δθ_k, dissipated = work − ΔK."""
    n_events = 0
    if friction > 0.0 and len(taus):
        # a switch between steps (the mode a step starts in against the one before ends in)
        # and one inside a step (a stop, then stick or slip back)
        n_events = int(np.count_nonzero(first[1:] != last[:-1]) + np.count_nonzero(last != first))
    TH = np.concatenate(([0.0], np.cumsum(dth)))
    WK = np.concatenate(([0.0], np.cumsum(taus * dth)))
    DS = np.concatenate(([0.0], np.cumsum(taus * dth - 0.5 * inertia * (omega[1:] ** 2 - omega[:-1] ** 2))))
    return TH, omega, WK, DS, n_events
