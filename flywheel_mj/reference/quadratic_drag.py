"""Closed forms for a slipping wheel with quadratic drag: I ω' = τ − b ω − k ω|ω| − τ_c sign ω.

While the wheel slips one way (sign s of ω fixed) and the torque τ is constant, the speed
y = s·ω ≥ 0 obeys the Riccati equation with constant coefficients

    y' = c − β y − α y²,   c = (s·τ − τ_c)/I,  β = b/I,  α = k/I > 0,

which is solved exactly here (`slip`, `slip_stop`), vectorized over any broadcastable
arrays. Two forms cover every case, chosen by the sign of D = β² + 4αc:

- D ≥ 0: a real root y1 = 2c/(β + λ), λ = √D, and the Bernoulli equation for z = y − y1,
  z' = −λz − αz², give y = (y0·e^{−λt} + (c + α·y1·y0)·P)/(1 + α(y0 − y1)·P) with
  P = t·φ1(−λt) = (1 − e^{−λt})/λ. With c ≤ 0 and β = 0 this is a coast-down on drag alone,
  y = y0/(1 + α y0 t); with τ_c = 0 the viscous + drag coast-down.
- D < 0 (drag and Coulomb friction outweigh the damping: 4α|c| > β²): with m = β/(2α) and
  q = √(−D)/(2α), u = y + m follows u = q·tan(atan(u0/q) − αq t), written as
  y = (y0 − (q² + m u0)·T)/(1 + u0·T) with T = tan(αqt)/q. With b = 0 this is the drag +
  Coulomb coast-down y = q·tan(atan(y0/q) − αq t), q = √(τ_c/k).

The angle Y(t) = ∫₀ᵗ y is exact too, arranged so that nothing large cancels (the terms are
of the size of y0·t and c·t²; `_log1p_over` and `_log1p_rest` are the series-safe pieces),
so both stay accurate to ~1e-15 relative in the limits k → 0 (they become the linear forms
of `closed_form`) and b → 0. Times t ≥ 0 in s, y in rad/s, Y in rad, c in rad/s², β in 1/s,
α in 1/rad. The forms hold up to the stop (`slip_stop`), where the caller takes over.
"""

from __future__ import annotations

import numpy as np

from .closed_form import horner, phi

_SMALL = 0.1   # |x| below which log1p(x)/x and (x − log1p x)/x² use their series
_TERMS = 24    # 0.1^24/24: far below round-off


_L_COEFFS = [(-1.0) ** j / (j + 1) for j in range(_TERMS)]      # log1p(x)/x
_M_COEFFS = [(-1.0) ** j / (j + 2) for j in range(_TERMS)]      # (x − log1p x)/x²


def _by_size(x, coeffs, large):
    """The series where |x| < _SMALL, large(x) elsewhere; each part only where needed."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < _SMALL
    if small.all():
        return horner(x, coeffs)
    xl = np.where(small, 1.0, x)
    if not small.any():
        return large(xl)
    return np.where(small, horner(np.where(small, x, 0.0), coeffs), large(xl))


def _log1p_over(x):
    """log1p(x)/x, 1 at x = 0 (x > −1)."""
    return _by_size(x, _L_COEFFS, lambda xl: np.log1p(xl) / xl)


def _log1p_rest(x):
    """(x − log1p x)/x², ½ at x = 0 (x > −1)."""
    return _by_size(x, _M_COEFFS, lambda xl: (xl - np.log1p(xl)) / (xl * xl))


def riccati_parts(y0, c, beta, alpha) -> tuple:
    """The coefficients both `slip` and `slip_stop` start from (pass them as ``parts`` to
    either to skip this work when both are needed for the same stretch)."""
    y0, c, beta, alpha = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (y0, c, beta, alpha)))
    D = beta * beta + 4.0 * alpha * c
    real = D >= 0.0
    lam = np.sqrt(np.where(real, D, 0.0))
    denom = beta + lam
    y1 = np.where(denom > 0.0, 2.0 * c / np.where(denom > 0.0, denom, 1.0), 0.0)
    q = np.sqrt(np.where(real, 1.0, -D)) / (2.0 * alpha)
    m = beta / (2.0 * alpha)
    return y0, c, beta, alpha, real, lam, y1, q, m


def slip(t, y0, c, beta, alpha, *, parts=None):
    """(Y, y): angle travelled ∫₀ᵗ y (rad) and speed y(t) (rad/s) of y' = c − βy − αy².

    t ≥ 0 (s), y0 ≥ 0 (rad/s), c (rad/s²), beta ≥ 0 (1/s), alpha > 0 (1/rad); arrays that
    broadcast together. Valid up to the stop time `slip_stop` (where y reaches 0).
    """
    t = np.asarray(t, dtype=float)
    y0, c, beta, alpha, real, lam, y1, q, m = parts or riccati_parts(y0, c, beta, alpha)
    shape = np.broadcast_shapes(t.shape, real.shape)
    Y, y = np.zeros(shape), np.zeros(shape)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        if real.any():
            # D ≥ 0: the Bernoulli form about the real root y1
            P = t * phi(1, -lam * t)
            x = alpha * (y0 - y1) * P
            y_real = (y0 * np.exp(-lam * t) + (c + alpha * y1 * y0) * P) / (1.0 + x)
            Y_real = (y0 * P * _log1p_over(x) + y1 * lam * t * t * phi(2, -lam * t)
                      + (alpha * y1 * y0 - c + beta * y1) * P * P * _log1p_rest(x))
            Y, y = np.where(real, Y_real, Y), np.where(real, y_real, y)
        if not real.all():
            # D < 0: the tangent form
            a = alpha * q * t
            T = np.tan(a) / q
            u0 = y0 + m
            y_tan = (y0 - (q * q + m * u0) * T) / (1.0 + u0 * T)
            Y_tan = (np.log1p(-2.0 * np.sin(0.5 * a) ** 2) + np.log1p(u0 * T)) / alpha - m * t
            Y, y = np.where(real, Y, Y_tan), np.where(real, y, y_tan)
    return Y, y


def slip_stop(y0, c, beta, alpha, *, parts=None):
    """Time (s) at which y' = c − βy − αy² brings y from y0 ≥ 0 to 0: inf when it never
    does (c > 0, or c = 0 with y0 > 0: drag and damping alone only approach 0), 0 when
    y0 = 0 and c ≤ 0."""
    y0, c, beta, alpha, real, lam, y1, q, m = parts or riccati_parts(y0, c, beta, alpha)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        # D ≥ 0, c < 0 (so y1 < 0): e^{−λt*} = |y1|(λ + αz0)/(λ y0 + |y1|(λ + αz0))
        xr = y0 / (-y1 * (lam + alpha * (y0 - y1)))
        t_real = xr * _log1p_over(lam * xr)
        # D < 0: T* = y0/(q² + m u0), t* = atan(q T*)/(α q)
        t_tan = np.arctan(q * y0 / (q * q + m * (y0 + m))) / (alpha * q)
    out = np.where(real, t_real, t_tan)
    out = np.where(c < 0.0, out, np.inf)
    return np.where(y0 == 0.0, np.where(c <= 0.0, 0.0, np.inf), out)


def coastdown(t, *, inertia: float, damping: float, friction: float, drag: float,
              omega0: float, theta0: float = 0.0):
    """A free wheel slowing under damping b, drag k ω|ω| and Coulomb friction τ_c (k > 0).

    t: times in s (≥ 0, any shape); inertia kg m², damping N m s, friction N m, drag
    N m s², omega0 rad/s. Returns (theta, omega) in rad and rad/s, shape of t: the
    closed forms of `slip` with c = −τ_c/I until the stop `stop_time`, then at rest.
    """
    t = np.asarray(t, dtype=float)
    sign = 1.0 if omega0 >= 0.0 else -1.0
    args = (abs(float(omega0)), -friction / inertia, damping / inertia, drag / inertia)
    ts = float(slip_stop(*args))
    Y, y = slip(np.minimum(t, ts), *args)
    y = np.where(t >= ts, 0.0, y)
    return theta0 + sign * Y, sign * y


def stop_time(*, inertia: float, damping: float, friction: float, drag: float,
              omega0: float, tau: float = 0.0) -> float:
    """Time (s) for a wheel slipping at omega0 (rad/s) under a constant torque tau (N m) to
    stop, with drag k > 0 (N m s²): inf when the net torque does not oppose the motion."""
    w = abs(float(omega0))
    if w == 0.0:
        return 0.0
    s = 1.0 if omega0 > 0.0 else -1.0
    c = (s * tau - friction) / inertia
    return float(slip_stop(w, c, damping / inertia, drag / inertia))
