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
        return float(np.sum(self.residual * self.residual))

    @property
    def rms(self) -> float:
        return math.sqrt(self.rss / self.residual.size)

    def device_values(self) -> dict:
        """Every loss field: the law's fitted values, 0 for the terms it leaves out."""
        return {f: float(self.values.get(f, 0.0)) for f, _, _ in TERMS.values()}


def coast_angle(tau, seg, omega0, *, inertia: float, damping=0.0, drag=0.0, friction=0.0) -> np.ndarray:
    """Angle travelled (rad) at local times `tau` (s, one per row) by free wheels that
    start at omega0 (rad/s, one per segment, > 0), row i in segment seg[i], with the
    losses b, k, τ_c (SI; scalars or one per segment): every segment's closed-form
    coast-down (`reference.coastdown`) evaluated in one pass. The Riccati forms of
    `quadratic_drag` where k > 0, the linear ones of `closed_form` where k = 0; held
    at the stop."""
    from ..reference import closed_form, quadratic_drag
    w0 = np.asarray(omega0, float)
    S = w0.size
    b, k, tc = (np.broadcast_to(np.asarray(v, float), (S,)) for v in (damping, drag, friction))
    quad = k > 0.0
    stop = np.empty(S)
    if quad.any():
        stop[quad] = quadratic_drag.slip_stop(w0[quad], -tc[quad] / inertia, b[quad] / inertia, k[quad] / inertia)
    for s in np.flatnonzero(~quad):
        stop[s] = closed_form.stop_time(inertia=inertia, damping=float(b[s]), friction=float(tc[s]),
                                        omega0=float(w0[s]))
    tt = np.minimum(tau, stop[seg])
    if quad.all():
        return quadratic_drag.slip(tt, w0[seg], -tc[seg] / inertia, b[seg] / inertia, k[seg] / inertia)[0]
    if not quad.any():
        return closed_form.constant_torque(tt, inertia=inertia, damping=b[seg], tau=-tc[seg], omega0=w0[seg])[0]
    out = np.empty(tt.size)
    rq = quad[seg]
    sq, sl = seg[rq], seg[~rq]
    out[rq] = quadratic_drag.slip(tt[rq], w0[sq], -tc[sq] / inertia, b[sq] / inertia, k[sq] / inertia)[0]
    out[~rq] = closed_form.constant_torque(tt[~rq], inertia=inertia, damping=b[sl], tau=-tc[sl], omega0=w0[sl])[0]
    return out


class _Problem:
    """Residuals and derivatives of the joint fit for x = (law params, ω0_s, θ0_s, e_1..e_{N−1}).

    The rows are the segments' impulses, segment after segment (`slices` their bounds)."""

    def __init__(self, imp: Impulses, segments, names, inertia: float, magnets=None):
        self.imp, self.segments, self.names, self.inertia = imp, list(segments), tuple(names), inertia
        self.S, self.N, self.p = len(self.segments), imp.per_rev, len(self.names)
        self.fixed_magnets = magnets
        self.rows = [np.arange(s.start, s.stop) for s in self.segments]
        idx = np.concatenate(self.rows)
        self.t = imp.t[idx]
        self.seg = np.concatenate([np.full(r.size, k) for k, r in enumerate(self.rows)])
        self.slices = np.cumsum([0] + [r.size for r in self.rows])
        self.tau = self.t - self.t[self.slices[:-1]][self.seg]
        self.angle = imp.angle[idx]
        self.magnet = imp.magnet[idx]
        tm, w, _ = imp.revolution_speed()
        self.weight = 1.0 / np.interp(self.t, tm, w)     # held at the ends
        self.n_mag = 0 if magnets is not None or self.N == 1 else self.N - 1
        self.size = self.p + 2 * self.S + self.n_mag

    def split(self, x):
        p, S = self.p, self.S
        e = np.zeros(self.N)
        if self.fixed_magnets is not None:
            e = np.asarray(self.fixed_magnets, float)
        elif self.n_mag:
            e[1:] = x[p + 2 * S:]
        return x[:p], x[p:p + S], x[p + S:p + 2 * S], e

    def theta(self, law, w0s):
        """Angle travelled at every row; law: (p,) values, or (p, S) one set per segment."""
        kw = dict(zip(self.names, law))
        return coast_angle(self.tau, self.seg, w0s, inertia=self.inertia, **kw)

    def residual_of(self, law, w0, th0, e):
        return (th0[self.seg] + self.theta(law, w0) - e[self.magnet] - self.angle) * self.weight

    def residual(self, x):
        return self.residual_of(*self.split(x))

    def law_columns(self, law, w0, scale, base=None):
        """(n, p): ∂r/∂(law parameter) by central differences (one-sided at the bound 0), or
        forward differences from `base` (the angles at law, w0) when given, at half the cost:
        good to ~1e-5 relative, enough for a Gauss-Newton step; law and scale (p,) or (p, S)
        as in `theta`."""
        law = np.asarray(law, float)
        scale = np.asarray(scale, float)
        if scale.ndim < law.ndim:
            scale = scale.reshape(law.shape[:1] + (1,) * (law.ndim - 1))
        scale = np.broadcast_to(scale, law.shape)
        cols = np.empty((self.t.size, self.p))
        for i in range(self.p):
            h = 1e-5 * np.maximum(np.abs(law[i]), scale[i])
            up, dn = law.copy(), law.copy()
            up[i] = law[i] + h
            dn[i] = np.maximum(law[i] - h, 0.0) if base is None else law[i]
            step = np.broadcast_to(up[i] - dn[i], (self.S,)) if law.ndim > 1 else np.full(self.S, up[i] - dn[i])
            low = self.theta(dn, w0) if base is None else base
            cols[:, i] = (self.theta(up, w0) - low) * self.weight / step[self.seg]
        return cols

    def speed_column(self, law, w0, base=None):
        """(n,): ∂r/∂ω0 of each row's own segment, central differences (forward from `base`
        when given, as in `law_columns`)."""
        if base is None:
            h = 1e-6 * np.abs(w0)
            return (self.theta(law, w0 + h) - self.theta(law, w0 - h)) * self.weight / (2 * h[self.seg])
        h = 1e-5 * np.abs(w0)
        return (self.theta(law, w0 + h) - base) * self.weight / h[self.seg]

    def segment_sums(self, v):
        """Per-segment sums of the rows of v (n, ...) → (S, ...)."""
        return np.add.reduceat(v, self.slices[:-1], axis=0)

    def gram(self, a, G, B):
        """Blocks of the normal equations of the columns [a | G | magnets]: a (n, q) local
        to each row's segment, G (n, g0) global, the magnet columns (−weight in the column of
        the row's magnet, none for magnet 0; none when the magnets are held). With B (n, m):
        HLL (S, q, q), HLG (S, q, g), HGG (g, g), bL (S, q, m), bG (g, m), g = g0 + n_mag."""
        S, N, q, g0 = self.S, self.N, a.shape[1], G.shape[1]
        m = B.shape[1]
        HLL = self.segment_sums((a[:, :, None] * a[:, None, :]).reshape(-1, q * q)).reshape(S, q, q)
        bL = self.segment_sums((a[:, :, None] * B[:, None, :]).reshape(-1, q * m)).reshape(S, q, m)
        HLG = self.segment_sums((a[:, :, None] * G[:, None, :]).reshape(-1, q * g0)).reshape(S, q, g0) \
            if g0 else np.zeros((S, q, 0))
        HGG, bG = G.T @ G, G.T @ B
        if self.n_mag:
            mw, mag = -self.weight, self.magnet
            key = self.seg * N + mag

            def by_magnet(v):
                return np.bincount(mag, weights=v, minlength=N)[1:]

            def by_segment_magnet(v):
                return np.bincount(key, weights=v, minlength=S * N).reshape(S, N)[:, 1:]
            HLm = np.stack([by_segment_magnet(a[:, j] * mw) for j in range(q)], axis=1)
            Hgm = np.array([by_magnet(G[:, j] * mw) for j in range(g0)]).reshape(g0, N - 1)
            Hmm = np.diag(by_magnet(mw * mw))
            bm = np.array([by_magnet(B[:, j] * mw) for j in range(m)]).T.reshape(N - 1, m)
            HLG = np.concatenate([HLG, HLm], axis=2)
            HGG = np.block([[HGG, Hgm], [Hgm.T, Hmm]])
            bG = np.concatenate([bG, bm], axis=0)
        return HLL, HLG, HGG, bL, bG

    def apply(self, a, G, cL, cG):
        """Rows of [a | G | magnets] times the coefficients (cL (S, q, m), cG (g, m)) → (n, m)."""
        out = np.einsum("nq,nqm->nm", a, cL[self.seg]) + G @ cG[:G.shape[1]]
        if self.n_mag:
            cm = np.vstack([np.zeros((1, cG.shape[1])), cG[G.shape[1]:]])
            out += -self.weight[:, None] * cm[self.magnet]
        return out

    def first_guess(self) -> np.ndarray:
        """Law parameters by linear least squares on ω̄ of the integrated law, per segment
        ω(t) − ω0_s = −(b/I)∫ω − (k/I)∫ω² − (τ_c/I)(t − t_s); ω0_s, θ0_s from it."""
        tm, w, _ = self.imp.revolution_speed()
        cols, rhs, w0 = [], [], []
        blocks = []
        for k, s in enumerate(self.segments):
            sel = np.arange(np.searchsorted(tm, s.t_start, side="left"), np.searchsorted(tm, s.t_end, side="right"))
            if sel.size < 2:
                sel = np.sort(np.argsort(np.abs(tm - 0.5 * (s.t_start + s.t_end)))[:2])
            tt, ww = tm[sel], w[sel]
            base = {"damping": cumtrapz(ww, tt), "drag": cumtrapz(ww * ww, tt), "friction": tt - tt[0]}
            blocks.append((k, tt, ww))
            cols.append(np.column_stack([-base[n] / self.inertia for n in self.names]))
            rhs.append(ww - ww[0])
            w0.append(ww[0])
        # least squares with one intercept per segment: the law's columns and the data with
        # each segment's mean taken out (Frisch-Waugh), then the intercepts from the means
        X = np.vstack([c - c.mean(axis=0) for c in cols])
        y = np.concatenate([v - v.mean() for v in rhs])
        beta = np.linalg.lstsq(X, y, rcond=None)[0]
        sol = np.concatenate([beta, [v.mean() - c.mean(axis=0) @ beta for c, v in zip(cols, rhs)]])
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
        th0 = self.imp.angle[[s.start for s in self.segments]]
        return np.concatenate([law, w0s, th0, np.zeros(self.n_mag)])


def schur_solve(HLL, HLG, HGG, bL, bG):
    """Solve the block-arrow system [[diag(HLL_s), HLG], [HLGᵀ, HGG]]·[xL; xG] = [bL; bG]
    (HLL (S, q, q), HLG (S, q, g), HGG (g, g), bL (S, q, m), bG (g, m)) by eliminating
    each segment's own unknowns first: (xL (S, q, m), xG (g, m)). Its cost is linear in S."""
    try:
        Ainv = np.linalg.inv(HLL)
    except np.linalg.LinAlgError:
        Ainv = np.linalg.pinv(HLL)
    AB, Ab = Ainv @ HLG, Ainv @ bL
    if HGG.shape[0]:
        M = HGG - np.einsum("sqi,sqj->ij", HLG, AB)
        rhs = bG - np.einsum("sqi,sqm->im", HLG, Ab)
        try:
            xG = np.linalg.solve(M, rhs)
        except np.linalg.LinAlgError:
            xG = np.linalg.lstsq(M, rhs, rcond=None)[0]
    else:
        xG = np.zeros((0, bL.shape[2]))
    return Ab - AB @ xG, xG


#: Gauss-Newton / Levenberg-Marquardt stops when a step lowers the sum of squares by less
#: than this fraction, or moves the scaled parameters by less than this (as `least_squares`'
#: ftol and xtol in the fit this replaced); and after MAX_ITERATIONS Jacobians.
TOLERANCE, MAX_ITERATIONS = 1e-10, 60
#: a step damped by at most this λ counts as a Gauss-Newton step: only such a step may end
#: the iteration (a heavily damped step is short because of λ, not because x has converged)
GAUSS_NEWTON = 1e-2


def _damped(H, lam):
    """H + λ·diag(H) over the last two axes (Marquardt's scaling: invariant to units)."""
    d = np.diagonal(H, axis1=-2, axis2=-1)
    return H + lam * (d[..., :, None] * np.eye(H.shape[-1]))


def _solve_joint(prob: _Problem, x0, scale, lo):
    """Least squares of the joint fit by Levenberg-Marquardt on the block-arrow normal
    equations (`gram`, `schur_solve`), in the variables x/scale; the law's parameters
    kept ≥ 0 (a parameter at 0 whose gradient pushes it below stays there). Returns (x, r,
    evaluations)."""
    p, S = prob.p, prob.S
    x = np.maximum(x0, lo)
    r = prob.residual(x)
    cost, lam, nfev = float(r @ r), 1e-3, 1
    for _ in range(MAX_ITERATIONS):
        law, w0, th0, e = prob.split(x)
        base = prob.theta(law, w0)
        G = prob.law_columns(law, w0, scale[:p], base) * scale[:p]
        a = np.column_stack([prob.speed_column(law, w0, base) * scale[p:p + S][prob.seg],
                             prob.weight * scale[p + S:p + 2 * S][prob.seg]])
        nfev += p + 2
        HLL, HLG, HGG, gL, gG = prob.gram(a, G, r[:, None])
        held = np.zeros(HGG.shape[0], bool)
        held[:p] = (x[:p] <= lo[:p]) & (gG[:p, 0] > 0)
        HLG[:, :, held] = 0.0
        HGG[held, :], HGG[:, held], gG[held] = 0.0, 0.0, 0.0
        HGG[held, held] = 1.0
        accepted, used = False, lam
        for _ in range(20):
            used = lam
            dL, dG = schur_solve(_damped(HLL, lam), HLG, _damped(HGG, lam), -gL, -gG)
            step = np.concatenate([dG[:p, 0], dL[:, 0, 0], dL[:, 1, 0], dG[p:, 0]])
            trial = np.maximum(x + step * scale, lo)
            r_new = prob.residual(trial)
            nfev += 1
            c_new = float(r_new @ r_new)
            if c_new < cost:
                accepted, lam = True, max(lam / 3.0, 1e-12)
                break
            lam *= 5.0
        if not accepted:
            break
        moved = np.linalg.norm((trial - x) / scale)
        drop = (cost - c_new) / max(cost, 1e-300)
        x, r, cost = trial, r_new, c_new
        if used <= GAUSS_NEWTON and (drop < TOLERANCE or
                                     moved < TOLERANCE * (np.linalg.norm(x / scale) + TOLERANCE)):
            break
    return x, r, nfev


def project_nuisance(prob: _Problem, cols, a):
    """cols (n, m) minus their least-squares projection on the nuisance columns: a (n, 2)
    (∂r/∂ω0, ∂r/∂θ0, local to each segment) and the magnet offsets'. Two passes (the
    second removes what round-off left of the projection). Gives the marginal
    (Schur-complement) Jacobian of the law's parameters."""
    none = np.zeros((cols.shape[0], 0))
    for _ in range(2):
        HLL, HLG, HGG, bL, bG = prob.gram(a, none, cols)
        cL, cG = schur_solve(HLL, HLG, HGG, bL, bG)
        cols = cols - prob.apply(a, none, cL, cG)
    return cols


def fit_law(imp: Impulses, segments, law: str, *, inertia: float, confidence: float = 0.95,
            max_rel_halfwidth: float = 0.5, magnets=None, x0=None) -> LawFit:
    """Fit `law` jointly over `segments` of `imp` (module docstring). `magnets`: hold the
    magnet offsets (rad, per_rev values) fixed instead of fitting them."""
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
    x, r, _ = _solve_joint(prob, x0, scale, lo)
    law_x, w0, th0, e = prob.split(x)
    Js = prob.law_columns(law_x, w0, scale[:p])
    a = np.column_stack([prob.speed_column(law_x, w0), prob.weight])
    lin = Linearised.at(project_nuisance(prob, Js, a), r, x[:p], scale[:p], confidence,
                        eliminated=prob.size - p)
    estimates = law_estimates(lin, names, x[:p], scale[:p], confidence, max_rel_halfwidth)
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


def _solve_segments(prob: _Problem, law, w0, th0, scale):
    """Each segment's own least squares (its law's parameters, ω0, θ0; the magnet offsets
    held), all at once: Levenberg-Marquardt on the (S, p + 2, p + 2) normal equations, one
    damping and one acceptance per segment. law (p, S), scale (p + 2, S). Returns (law, w0,
    th0, r)."""
    p, S = prob.p, prob.S
    e = prob.split(np.zeros(prob.size))[3]

    def unpack(z):
        return z[:p], z[p], z[p + 1]

    z = np.vstack([law, w0[None], th0[None]])
    r = prob.residual_of(z[:p], z[p], z[p + 1], e)
    cost = prob.segment_sums(r * r)
    lam = np.full(S, 1e-3)
    live = np.ones(S, bool)
    lo = np.concatenate([np.zeros(p), [1e-6], [-np.inf]])[:, None]
    for _ in range(MAX_ITERATIONS):
        lw, ww, _ = unpack(z)
        base = prob.theta(lw, ww)
        cols = np.column_stack([prob.law_columns(lw, ww, scale[:p], base), prob.speed_column(lw, ww, base),
                                prob.weight]) * scale.T[prob.seg]
        H = prob.segment_sums((cols[:, :, None] * cols[:, None, :]).reshape(-1, (p + 2) ** 2)).reshape(S, p + 2, p + 2)
        g = prob.segment_sums(cols * r[:, None])
        held = np.zeros((S, p + 2), bool)
        held[:, :p] = (z[:p].T <= 0.0) & (g[:, :p] > 0)
        keep = ~held
        H = H * (keep[:, :, None] & keep[:, None, :]) + held[:, :, None] * np.eye(p + 2)
        g = np.where(held, 0.0, g)
        tried = np.zeros(S, bool)
        for _ in range(20):
            todo = live & ~tried
            if not todo.any():
                break
            step = np.linalg.solve(_damped(H, lam[:, None, None])[todo], -g[todo][:, :, None])[:, :, 0]
            trial = z.copy()
            trial[:, todo] = np.maximum(z[:, todo] + step.T * scale[:, todo], lo)
            r_new = prob.residual_of(trial[:p], trial[p], trial[p + 1], e)
            c_new = prob.segment_sums(r_new * r_new)
            better = todo & (c_new < cost)
            rows = better[prob.seg]
            moved = np.linalg.norm((trial - z) / scale, axis=0)
            done = better & (((cost - c_new) < TOLERANCE * cost)
                             | (moved < TOLERANCE * (np.linalg.norm(trial / scale, axis=0) + TOLERANCE)))
            z[:, better], r[rows], cost[better] = trial[:, better], r_new[rows], c_new[better]
            lam[better] = np.maximum(lam[better] / 3.0, 1e-12)
            lam[todo & ~better] *= 5.0
            tried |= better
            live &= ~done
        live &= tried          # a segment no step improves has converged
        if not live.any():
            break
    return (*unpack(z), r)


def segment_scatter(imp: Impulses, segments, fit: LawFit, *, max_rel_halfwidth: float = 0.5) -> dict:
    """Each segment fitted alone (the law's parameters, its ω0 and θ0; the magnet offsets
    held at the joint fit's): per parameter the values of the segments that identify it,
    their mean, standard deviation, relative scatter and correlation with the segment's
    mean speed (a constant law shows none; b growing with speed is a quadratic law's mark).
    A segment with no more impulses than parameters + 1 is left out."""
    per: dict[str, list[float]] = {n: [] for n in fit.names}
    speeds: list[float] = []
    p = len(fit.names)
    kept = [k for k, s in enumerate(segments) if s.n > p + 3]
    if kept:
        prob = _Problem(imp, [segments[k] for k in kept], fit.names, fit.inertia, magnets=fit.magnet_offsets)
        S = prob.S
        law0 = np.array([[fit.values[n]] * S for n in fit.names]).reshape(p, S)
        w0, th0 = fit.omega0[kept], fit.theta0[kept]
        scale = np.vstack([np.maximum(np.abs(law0), 1e-12), np.maximum(np.abs(w0), 1e-3)[None], np.ones((1, S))])
        law, w0, th0, r = _solve_segments(prob, law0, w0, th0, scale)
        cols = prob.law_columns(law, w0, scale[:p])
        a = np.column_stack([prob.speed_column(law, w0), prob.weight])
        # each segment's law columns with its ω0 and θ0 projected out (2 × 2 per segment)
        for _ in range(2):
            HLL, _, _, bL, _ = prob.gram(a, np.zeros((a.shape[0], 0)), cols)
            cL = np.linalg.solve(HLL, bL)
            cols = cols - np.einsum("nq,nqm->nm", a, cL[prob.seg])
        for j, k in enumerate(kept):
            sl = slice(prob.slices[j], prob.slices[j + 1])
            lin = Linearised.at(cols[sl], r[sl], law[:, j], scale[:p, j], fit.confidence, eliminated=2)
            est = law_estimates(lin, fit.names, law[:, j], scale[:p, j], fit.confidence, max_rel_halfwidth)
            s = segments[k]
            speeds.append(0.5 * (s.omega_start + s.omega_end))
            for n in fit.names:
                per[n].append(est[n].value if est[n].identifiable else np.nan)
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
