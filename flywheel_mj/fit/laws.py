"""Loss laws of a free-running wheel, fitted jointly over its unpowered segments.

A law is a sum of the terms of I dω/dt = −b·ω − k·ω|ω| − τ_c·sign ω: linear (b,
`damping`, N m s), quadratic (k, `drag`, N m s²) and Coulomb (τ_c, `friction`, N m);
the six laws are linear, quadratic or linear+quadratic, each with or without Coulomb.
The terms a law leaves out are zero.

Joint fit (`fit_law`). The segments share the law's parameters; each has its own start
speed ω0 and angle θ0; the stream shares N − 1 magnet offsets e_j (rad, e_0 = 0: magnet
j passes the sensor when the wheel has turned 2πj/N + e_j). Impulse i of segment s is
modelled by the closed-form coast-down (`flywheel_mj.reference.coastdown`, I fixed):

    r_i = [θ0_s + Θ(t_i − t_s; law, ω0_s) − e_{j(i)} − 2π·count_i/N] / ω̄_i

a residual in seconds (the angle error divided by the per-revolution speed ω̄: to first
order the timing error of impulse i, which a sensor's jitter sets). A spin-down with no
torque fixes only the ratios b/I, k/I, τ_c/I: I is given (`inertia`), never fitted.

Intervals: `Linearised` on the law's parameters with the nuisance parameters (ω0, θ0,
e) projected out of the Jacobian (their Schur complement: the marginal covariance), the
degrees of freedom counting all of them. A parameter is refused like in `fit_trace`:
a rank-deficient direction, or a half-width above `max_rel_halfwidth` of the estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..params import ParameterError
from .estimate import Estimate, Linearised, cumtrapz, width_reason
from .impulses import Impulses

#: term → (device field, unit, symbol)
TERMS = {"linear": ("damping", "N m s", "b"), "quadratic": ("drag", "N m s^2", "k"),
         "coulomb": ("friction", "N m", "τ_c")}
LAWS = ("linear", "quadratic", "linear+quadratic", "linear+coulomb", "quadratic+coulomb",
        "linear+quadratic+coulomb")
LOSS_UNITS = {f: u for f, u, _ in TERMS.values()}
SYMBOL = {f: s for f, _, s in TERMS.values()}


def law_terms(law: str) -> tuple[str, ...]:
    """The terms of a law name, in TERMS order (ParameterError for an unknown law)."""
    if law not in LAWS:
        raise ParameterError(f"--drag-law must be one of {', '.join(LAWS)} or auto (got {law!r})")
    parts = law.split("+")
    return tuple(t for t in TERMS if t in parts)


def law_params(law: str) -> tuple[str, ...]:
    """The device fields a law fits: damping, drag, friction (in that order)."""
    return tuple(TERMS[t][0] for t in law_terms(law))


@dataclass(eq=False)
class LawFit:
    """One law fitted to the segments. Residuals in s, arrays over the fitted impulses."""

    law: str
    names: tuple
    inertia: float
    estimates: dict            #: name → Estimate (the law's parameters)
    values: dict               #: name → fitted value (also when refused), SI
    omega0: np.ndarray         #: per segment, rad/s
    theta0: np.ndarray         #: per segment, rad
    magnet_offsets: np.ndarray  #: (per_rev,) rad, the first 0
    t: np.ndarray              #: s, impulse times fitted
    segment: np.ndarray        #: segment number of each
    residual: np.ndarray       #: s
    n_params: int              #: all fitted parameters (law + nuisance)
    dof: int
    condition: float
    confidence: float
    lin: Linearised = field(repr=False)

    @property
    def rss(self) -> float:
        return float(self.residual @ self.residual)

    @property
    def rms(self) -> float:
        return math.sqrt(self.rss / self.residual.size)

    def device_values(self) -> dict:
        """Every loss field: the law's fitted values, 0 for the terms it leaves out."""
        return {f: float(self.values.get(f, 0.0)) for f, _, _ in TERMS.values()}


class _Problem:
    """Residuals and Jacobian of the joint fit for x = (law params, ω0_s, θ0_s, e_1..e_{N−1})."""

    def __init__(self, imp: Impulses, segments, names, inertia: float, magnets=None):
        from scipy.interpolate import interp1d
        self.imp, self.segments, self.names, self.inertia = imp, list(segments), tuple(names), inertia
        self.S, self.N, self.p = len(self.segments), imp.per_rev, len(self.names)
        self.fixed_magnets = magnets
        self.rows = [np.arange(s.start, s.stop) for s in self.segments]
        idx = np.concatenate(self.rows)
        self.t = imp.t[idx]
        self.seg = np.concatenate([np.full(r.size, k) for k, r in enumerate(self.rows)])
        self.tau = [imp.t[r] - imp.t[r[0]] for r in self.rows]
        self.angle = imp.angle[idx]
        self.magnet = imp.magnet[idx]
        tm, w, _ = imp.revolution_speed()
        self.weight = 1.0 / interp1d(tm, w, bounds_error=False, fill_value=(w[0], w[-1]))(self.t)
        self.n_mag = 0 if magnets is not None or self.N == 1 else self.N - 1
        self.size = self.p + 2 * self.S + self.n_mag
        self.slices = np.cumsum([0] + [r.size for r in self.rows])

    def split(self, x):
        p, S = self.p, self.S
        e = np.zeros(self.N)
        if self.fixed_magnets is not None:
            e = np.asarray(self.fixed_magnets, float)
        elif self.n_mag:
            e[1:] = x[p + 2 * S:]
        return x[:p], x[p:p + S], x[p + S:p + 2 * S], e

    def theta(self, law, w0s):
        from ..reference import coastdown
        kw = dict(zip(self.names, law))
        out = []
        for tau, w0 in zip(self.tau, w0s):
            th, _ = coastdown(tau, inertia=self.inertia, damping=kw.get("damping", 0.0),
                              friction=kw.get("friction", 0.0), drag=kw.get("drag", 0.0), omega0=w0)
            out.append(th)
        return np.concatenate(out)

    def residual(self, x):
        law, w0, th0, e = self.split(x)
        return (th0[self.seg] + self.theta(law, w0) - e[self.magnet] - self.angle) * self.weight

    def jacobian(self, x, scale):
        J = np.zeros((self.t.size, self.size))
        law, w0, th0, e = self.split(x)
        for i in range(self.p):
            h = 1e-5 * max(abs(law[i]), scale[i])
            up, dn = law.copy(), law.copy()
            up[i] += h
            dn[i] = max(law[i] - h, 0.0)
            J[:, i] = (self.theta(up, w0) - self.theta(dn, w0)) * self.weight / (up[i] - dn[i])
        h = 1e-6 * np.abs(w0)
        dw = (self.theta(law, w0 + h) - self.theta(law, w0 - h)) * self.weight / (2 * h[self.seg])
        rows = np.arange(self.t.size)
        J[rows, self.p + self.seg] = dw
        J[rows, self.p + self.S + self.seg] = self.weight
        if self.n_mag:
            m = self.magnet > 0
            J[rows[m], self.p + 2 * self.S + self.magnet[m] - 1] = -self.weight[m]
        return J

    def first_guess(self) -> np.ndarray:
        """Law parameters by linear least squares on ω̄ of the integrated law, per segment
        ω(t) − ω0_s = −(b/I)∫ω − (k/I)∫ω² − (τ_c/I)(t − t_s); ω0_s, θ0_s from it."""
        tm, w, _ = self.imp.revolution_speed()
        cols, rhs, w0 = [], [], []
        blocks = []
        for k, s in enumerate(self.segments):
            sel = (tm >= s.t_start) & (tm <= s.t_end)
            if sel.sum() < 2:
                sel = np.argsort(np.abs(tm - 0.5 * (s.t_start + s.t_end)))[:2]
            tt, ww = tm[sel], w[sel]
            base = {"damping": cumtrapz(ww, tt), "drag": cumtrapz(ww * ww, tt), "friction": tt - tt[0]}
            blocks.append((k, tt, ww))
            cols.append(np.column_stack([-base[n] / self.inertia for n in self.names]))
            rhs.append(ww - ww[0])
            w0.append(ww[0])
        A = np.zeros((sum(c.shape[0] for c in cols), self.p + self.S))
        r0 = 0
        for k, c in enumerate(cols):
            A[r0:r0 + c.shape[0], :self.p] = c
            A[r0:r0 + c.shape[0], self.p + k] = 1.0
            r0 += c.shape[0]
        sol = np.linalg.lstsq(A, np.concatenate(rhs), rcond=None)[0]
        decel = np.median([abs(ww[-1] - ww[0]) / max(tt[-1] - tt[0], 1e-9) for _, tt, ww in blocks])
        wt = float(np.median(w))
        torque = self.inertia * decel
        floor = {"damping": torque / wt, "drag": torque / wt ** 2, "friction": torque}
        law = np.array([v if math.isfinite(v) and v > 1e-3 * floor[n] else 1e-3 * floor[n]
                        for n, v in zip(self.names, sol[:self.p])])
        starts = np.array([ww[0] for _, _, ww in blocks]) + sol[self.p:]
        # extrapolate ω0 back from the first window's mid time to the segment's start
        w0s = np.array([max(float(np.interp(s.t_start, tt, ww, left=np.nan)) if tt[0] <= s.t_start else
                            ww[0] + (ww[1] - ww[0]) / (tt[1] - tt[0]) * (s.t_start - tt[0]), 1e-3)
                        for s, (_, tt, ww) in zip(self.segments, blocks)])
        w0s = np.where(np.isfinite(w0s), w0s, np.abs(starts))
        th0 = np.array([self.imp.angle[s.start] for s in self.segments])
        return np.concatenate([law, w0s, th0, np.zeros(self.n_mag)])


def fit_law(imp: Impulses, segments, law: str, *, inertia: float, confidence: float = 0.95,
            max_rel_halfwidth: float = 0.5, magnets=None, x0=None) -> LawFit:
    """Fit `law` jointly over `segments` of `imp` (module docstring). `magnets`: hold the
    magnet offsets (rad, per_rev values) fixed instead of fitting them."""
    from scipy import optimize
    names = law_params(law)
    if not segments:
        raise ParameterError(f"impulses {imp.source}: no unpowered segment found (no stretch of at least "
                             "3 revolutions where the wheel slows down by itself)")
    prob = _Problem(imp, segments, names, inertia, magnets)
    if prob.t.size <= prob.size + 1:
        raise ParameterError(f"impulses {imp.source}: {prob.t.size} impulses in the segments are too few to "
                             f"fit {prob.size} parameters")
    x0 = prob.first_guess() if x0 is None else np.asarray(x0, float)
    p, S = prob.p, prob.S
    scale = np.concatenate([np.maximum(np.abs(x0[:p]), 1e-12), np.maximum(np.abs(x0[p:p + S]), 1e-3),
                            np.full(S + prob.n_mag, 1.0)])
    lo = np.concatenate([np.zeros(p), np.full(S, 1e-6), np.full(S + prob.n_mag, -np.inf)])
    hi = np.concatenate([np.full(p, 1e3), np.full(S + S + prob.n_mag, np.inf)])
    res = optimize.least_squares(prob.residual, np.clip(x0, lo + 1e-12 * scale, hi),
                                 jac=lambda x: prob.jacobian(x, scale), bounds=(lo, hi), x_scale=scale,
                                 method="trf", xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=60)
    x = res.x
    r = prob.residual(x)
    J = prob.jacobian(x, scale)
    Js, Jn = J[:, :p], J[:, p:]
    q, _ = np.linalg.qr(Jn)
    lin = Linearised.at(Js - q @ (q.T @ Js), r, x[:p], scale[:p], confidence, eliminated=Jn.shape[1])
    estimates = law_estimates(lin, names, x[:p], scale[:p], confidence, max_rel_halfwidth)
    law_x, w0, th0, e = prob.split(x)
    return LawFit(law, names, inertia, estimates, dict(zip(names, map(float, law_x))), w0, th0, e,
                  prob.t, prob.seg, r, prob.size, lin.dof, lin.cond, confidence, lin)


def law_estimates(lin: Linearised, names, x, scale, confidence: float, max_rel_halfwidth: float,
                  widen: float = 1.0) -> dict:
    """Estimates with intervals (half-width t·σ·widen), or a refusal with its reason."""
    out = {}
    for i, n in enumerate(names):
        se = math.sqrt(max(lin.cov[i, i], 0.0))
        hw = lin.tq * se * widen
        unit = LOSS_UNITS[n]
        reason = lin.refusal(names, i, "the segments")
        if reason:
            pass
        elif not hw <= max_rel_halfwidth * abs(x[i]):
            why = width_reason(x[i], hw, scale[i], confidence)
            reason = f"not identifiable from these segments: {why}; the data bound it only to <= {x[i] + hw:.3g} {unit}"
        ok = not reason
        v = float(x[i])
        out[n] = Estimate(n, unit, v if ok else None, v - hw if ok else None, v + hw if ok else None,
                          se * widen if ok else None, ok, reason)
    return out


def segment_scatter(imp: Impulses, segments, fit: LawFit, *, max_rel_halfwidth: float = 0.5) -> dict:
    """Each segment fitted alone (the law's parameters, its ω0 and θ0; the magnet offsets
    held at the joint fit's): per parameter the values of the segments that identify it,
    their mean, standard deviation, relative scatter and correlation with the segment's
    mean speed (a constant law shows none; b growing with speed is a quadratic law's mark)."""
    per: dict[str, list[float]] = {n: [] for n in fit.names}
    speeds: list[float] = []
    for k, s in enumerate(segments):
        x0 = np.concatenate([[fit.values[n] for n in fit.names], [fit.omega0[k]], [fit.theta0[k]]])
        try:
            one = fit_law(imp, [s], fit.law, inertia=fit.inertia, confidence=fit.confidence,
                          max_rel_halfwidth=max_rel_halfwidth, magnets=fit.magnet_offsets, x0=x0)
        except ParameterError:
            continue
        speeds.append(0.5 * (s.omega_start + s.omega_end))
        for n in fit.names:
            e = one.estimates[n]
            per[n].append(e.value if e.identifiable else np.nan)
    out = {}
    speed = np.asarray(speeds)
    for n, vals in per.items():
        v = np.asarray(vals, float)
        ok = np.isfinite(v)
        entry = {"segments_fitted": int(v.size), "segments_identified": int(ok.sum()),
                 "values": [None if not math.isfinite(a) else float(a) for a in v],
                 "mean_speed_rad_s": [float(a) for a in speed]}
        if ok.sum() >= 2:
            mean, sd = float(v[ok].mean()), float(v[ok].std(ddof=1))
            entry.update(mean=mean, std=sd, relative_scatter=sd / abs(mean) if mean else math.inf)
            if ok.sum() >= 3 and np.ptp(speed[ok]) > 0 and sd > 0:
                entry["speed_correlation"] = float(np.corrcoef(speed[ok], v[ok])[0, 1])
        out[n] = entry
    return out
