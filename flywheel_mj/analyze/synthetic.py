"""Impulse streams made by the package: a wheel's motion θ(t) turned into the times a
sensor would record, with magnet-spacing error, timing jitter, missed and doubled impulses.

- `impulse_times`: the times at which θ(t) passes each magnet, θ(t) given as samples with
  ω(t) (a `simulate` trajectory, or closed forms), by cubic Hermite interpolation and
  Newton's method on that interpolant (exact to round-off for a piecewise-cubic θ; for a
  simulated θ the interpolation error is ~dt⁴·|θ''''|/384, far below a sensor's jitter).
- `rowing_session`: a rower-like session in closed form, for benchmarks of any length:
  drives of constant torque against the drag and recoveries without torque, each piece
  the exact Riccati solution of `reference.quadratic_drag.slip`.

Angles in rad, times in s, speeds in rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _hermite(t, ts, th, om):
    """θ and ω at t by cubic Hermite interpolation of samples (ts, th, om)."""
    j = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 2)
    h = ts[j + 1] - ts[j]
    u = (t - ts[j]) / h
    h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
    th_t = h00 * th[j] + h10 * h * om[j] + h01 * th[j + 1] + h11 * h * om[j + 1]
    d00, d10, d01, d11 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1, -6 * u**2 + 6 * u, 3 * u**2 - 2 * u
    om_t = (d00 * th[j] + d01 * th[j + 1]) / h + d10 * om[j] + d11 * om[j + 1]
    return th_t, om_t


def impulse_times(t, theta, omega, per_rev: int, *, magnets=None, jitter: float = 0.0, seed: int = 0,
                  missed=(), doubled=(), bounce: float = 1e-3) -> np.ndarray:
    """Times (s) at which a wheel turning forward by theta(t) (rad, samples at t with
    omega(t) rad/s) passes its per_rev magnets: magnet j of revolution n at θ = 2π(n + j/N)
    + magnets[j] (rad, the spacing error). Gaussian timing jitter of `jitter` s (1 σ);
    the impulses numbered in `missed` left out; a spurious impulse `bounce` s after each
    one numbered in `doubled`. Angles where the wheel goes backwards are not supported:
    θ must not decrease."""
    t, theta, omega = (np.asarray(v, float) for v in (t, theta, omega))
    N = int(per_rev)
    e = np.zeros(N) if magnets is None else np.asarray(magnets, float)
    first = math.ceil((theta[0] - e.max()) * N / (2 * math.pi)) + 1
    last = math.floor((theta[-1] - e.min()) * N / (2 * math.pi)) - 1
    n = np.arange(first, last + 1)
    target = 2 * math.pi * (n // N) + 2 * math.pi * (n % N) / N + e[n % N]
    run = np.maximum.accumulate(theta)
    tt = np.interp(target, run, t)
    for _ in range(6):
        th, om = _hermite(tt, t, theta, omega)
        tt = np.clip(tt - (th - target) / np.maximum(om, 1e-9), t[0], t[-1])
    rng = np.random.default_rng(seed)
    if jitter:
        tt = tt + rng.normal(0.0, jitter, tt.size)
    extra = tt[list(doubled)] + bounce if len(doubled) else np.zeros(0)
    tt = np.delete(tt, list(missed))
    return np.sort(np.concatenate([tt, extra]))


@dataclass(frozen=True)
class Session:
    """A closed-form rowing session: t, theta, omega sampled (s, rad, rad/s), the drives'
    (start, end) times in s, the drive torque (N m) and the losses used."""

    t: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    drives: tuple
    torque: float
    inertia: float
    drag: float
    friction: float


def rowing_session(strokes: int, *, inertia: float = 0.101545, drag: float = 1.0e-4, friction: float = 0.0,
                   torque: float = 6.0, drive: float = 0.8, recovery: float = 1.2, omega0: float = 120.0,
                   spread: float = 0.1, seed: int = 0, samples_per_s: float = 2000.0) -> Session:
    """`strokes` strokes of a rower: a drive of constant torque (N m, each stroke's scaled
    by 1 ± `spread`, seeded) for `drive` s, then a free recovery of `recovery` s (also
    varied by ± spread), from ω = omega0; losses k ω² + τ_c (N m s², N m). Exact piecewise
    closed forms sampled at `samples_per_s`; each piece starts on a sample."""
    from ..reference.quadratic_drag import slip
    rng = np.random.default_rng(seed)
    alpha = drag / inertia
    ts, ths, oms, drives = [], [], [], []
    t0, th0, w = 0.0, 0.0, float(omega0)
    for _ in range(strokes):
        for kind in ("drive", "recovery"):
            span = (drive if kind == "drive" else recovery) * (1 + spread * rng.uniform(-1, 1))
            m = max(int(round(span * samples_per_s)), 2)
            u = np.linspace(0.0, span, m + 1)
            tau = torque * (1 + spread * rng.uniform(-1, 1)) if kind == "drive" else 0.0
            Y, y = slip(u, w, (tau - friction) / inertia, 0.0, alpha)
            if kind == "drive":
                drives.append((t0, t0 + span))
            ts.append(t0 + u[:-1])
            ths.append(th0 + Y[:-1])
            oms.append(y[:-1])
            t0, th0, w = t0 + span, th0 + float(Y[-1]), float(y[-1])
    ts.append(np.array([t0]))
    ths.append(np.array([th0]))
    oms.append(np.array([w]))
    return Session(np.concatenate(ts), np.concatenate(ths), np.concatenate(oms), tuple(drives), torque,
                   inertia, drag, friction)
