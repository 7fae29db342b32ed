"""Estimating I, b and τ_c from a trace: least squares over the stick-slip reference ODE.

Model. ω(t) (or θ(t)) from `flywheel_mj.reference.solve` with the recorded torque:
without torque (a spin-down) the closed-form coast-down at the sample times; with
torque, the exact held-input solution on a uniform grid of h ≤ `max_step` with the
torque, linearly interpolated between its samples, taken at each step's midpoint
(second order in h), then interpolated to the samples (ω linearly, θ by cubic Hermite
with ω). The initial speed ω₀ (and θ₀ when fitting θ) are fitted as nuisance parameters.

First guess, in closed form: the ODE integrated once, I(ω − ω₀) = ∫τ − b∫ω − τ_c∫sign ω,
is linear in (I, Iω₀, b, τ_c): solved by linear least squares. In a spin-down (no torque)
it is ω = ω₀ − k∫ω − c·t with k = b/I, c = τ_c/I: the exponential decay ω₀e^{−kt} when
c = 0 and the linear one ω₀ − ct when k = 0 (`exponential_fit`, `linear_fit` fit those
two directly); only the ratios are defined, so I comes from the fixed values.

Intervals: linearised (Gauss-Newton) covariance at the optimum, C = s²(JᵀJ)⁻¹ with
s² = Σr²/(n − p) and J a central-difference Jacobian, half-width t_{(1+conf)/2, n−p}·√C_ii;
this assumes independent errors of equal variance in the fitted signal (quantization
counts as noise; noise in the torque samples is not modelled). To I, b and τ_c the
estimated error of interpolating the sampled torque is added (`torque_interpolation_error`):
it scales all three together, so no residual can reveal it.
A parameter is refused (no estimate, a reason instead) when the Jacobian scaled by the
parameter values is rank deficient in its direction or when its half-width exceeds
`max_rel_halfwidth` of the estimate (0.5 by default), e.g. τ_c from a trace with no
low-speed part. Rank deficient: the directions whose scaled singular value is below
`RANK_TOL` of the largest span the null space (the data fix only a combination there);
a parameter is part of it when its unit vector's projection on the null space is longer
than `NULL_TOL` (`Linearised.null_share`). This comes from the Jacobian alone, never
from the residual: an exact fit (s² = 0) of an unidentifiable combination is refused
all the same, instead of getting a ±0 interval.

An angle trace that ends at rest repeats one encoder reading: its errors are then one
and the same, not independent, so the trailing run is kept once (its first sample).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, cast

import numpy as np

from ..params import Device, ParameterError
from .data import Trace, check_points, make_trace

PARAMS = {"inertia": "kg m^2", "damping": "N m s", "friction": "N m"}
NUISANCE = {"omega0": "rad/s", "theta0": "rad"}
RANK_TOL = 1e-6
#: A parameter whose unit vector projects on the null space longer than this is not
#: identifiable. Derivation: the central-difference Jacobian is good to about 1e-10 of its
#: largest singular value (round-off eps/step with step 1e-6), so a computed null space
#: is off by at most 1e-10 / RANK_TOL = 1e-4 rad; 1e-3 is ten times that. Meaning: along
#: a null direction such a parameter moves by less than 0.1% of its value while the
#: combination's other members move by 100%.
NULL_TOL = 1e-3
#: Evaluations of the model in a fit, for its time estimate and progress bar (measured
#: 19 to 49 on synthetic traces of 1e4 to 8e5 samples, with and without torque).
TYPICAL_EVALUATIONS = 50


@dataclass(frozen=True)
class Estimate:
    """One parameter: estimate with interval (SI), or None and the reason it is refused."""

    name: str
    unit: str
    value: float | None
    low: float | None
    high: float | None
    stderr: float | None
    identifiable: bool
    reason: str = ""


@dataclass(frozen=True, eq=False)
class FitResult:
    """The fit. Arrays (n,): t (s, as recorded), data and model (rad/s or rad), residual."""

    estimates: dict
    fixed: dict                  #: parameters held at given values, SI
    device: Device               #: identifiable estimates, the fixed/base values otherwise
    signal: str
    t: np.ndarray
    data: np.ndarray
    model: np.ndarray
    residual_rms: float
    dof: int
    confidence: float
    condition: float             #: of the Jacobian scaled by the parameter values
    spin_down: bool
    first_guess: dict
    nfev: int
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        unit = NUISANCE["omega0"] if self.signal == "omega" else NUISANCE["theta0"]
        return {"estimates": {k: asdict(v) for k, v in self.estimates.items()},
                "fixed": self.fixed, "signal": self.signal, "n_points": int(self.t.size),
                "residual_rms": self.residual_rms, "residual_unit": unit, "dof": self.dof,
                "confidence": self.confidence, "jacobian_condition": self.condition,
                "spin_down": self.spin_down, "first_guess": self.first_guess, "nfev": self.nfev,
                "interval_method": "linearised covariance s^2 (J^T J)^-1 at the optimum, Student t",
                **self.extra}


def cumtrapz(y, t):
    """∫ y dt from t[0] at every sample, by the trapezoid rule (starts at 0)."""
    return np.concatenate(([0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))))


def _enough(keep) -> None:
    if keep.sum() < 3:
        raise ParameterError("spin-down: fewer than 3 samples above 5% of the initial speed")


def exponential_fit(t, omega) -> tuple[float, float]:
    """Viscous spin-down ω = ω₀e^{−kt}: (k in 1/s, ω₀ in rad/s) from ln|ω| by linear least
    squares over the samples above 5% of |ω₀| (before any stop)."""
    t, w = np.asarray(t, float) - t[0], np.abs(np.asarray(omega, float))
    keep = np.cumprod(w > 0.05 * w[0]).astype(bool)
    _enough(keep)
    slope, icpt = np.polyfit(t[keep], np.log(w[keep]), 1)
    return -float(slope), float(math.copysign(math.exp(icpt), omega[0]))


def linear_fit(t, omega) -> tuple[float, float]:
    """Coulomb spin-down ω = ω₀ − c·t: (c in rad/s², ω₀ in rad/s), linear least squares
    over the samples above 5% of |ω₀| (before the stop)."""
    t, w = np.asarray(t, float) - t[0], np.asarray(omega, float)
    s = math.copysign(1.0, w[0])
    keep = np.cumprod(s * w > 0.05 * abs(w[0])).astype(bool)
    _enough(keep)
    slope, icpt = np.polyfit(t[keep], s * w[keep], 1)
    return -float(slope), s * float(icpt)


def initial_guess(trace: Trace, names, base: Device) -> dict:
    """Closed-form first guess (module docstring): {name: value} for names and omega0."""
    t = trace.t - trace.t[0]
    w = trace.omega if trace.omega is not None else np.gradient(cast(np.ndarray, trace.theta), t)
    noise = np.median(np.abs(np.diff(w))) / (0.6745 * math.sqrt(2.0))   # robust σ of ω
    sgn = np.where(np.abs(w) > 3.0 * noise, np.sign(w), 0.0)
    cols = {"inertia": w, "L0": -np.ones_like(t), "damping": cumtrapz(w, t),
            "friction": cumtrapz(sgn, t)}
    rhs = cumtrapz(trace.tau, t) if trace.has_torque else np.zeros_like(t)
    free = [n for n in names if trace.has_torque or n != "inertia"]
    for n in PARAMS:
        if n not in free:
            rhs = rhs - getattr(base, n) * cols[n]
    rows = sgn != 0                         # at rest the trapezoid's stop error would repeat
    A = np.column_stack([cols[n] for n in free + ["L0"]])
    sol = np.linalg.lstsq(A[rows], rhs[rows], rcond=None)[0]
    guess = {n: float(v) for n, v in zip(free, sol)}
    inertia = guess.get("inertia", base.inertia)
    if not (math.isfinite(inertia) and inertia > 0):
        inertia = guess["inertia"] = base.inertia
    guess["omega0"] = float(sol[-1] / inertia)
    for n in names:
        v = guess.get(n, getattr(base, n))
        guess[n] = v if math.isfinite(v) and v > 0 else max(getattr(base, n), 1e-3 * inertia)
    return guess


@dataclass(frozen=True, eq=False)
class Linearised:
    """The least-squares problem linearised at its optimum x: residuals r (m,), Jacobian
    J (m, p), the columns scaled by D = max(|x|, scale) (a value near 0 is not "weak").

    cov = s²·(JᵀJ)⁻¹ over the directions whose scaled singular value is at least RANK_TOL
    of the largest (`weak` marks the others), s² = rᵀr/dof; tq: Student's t quantile.
    `eliminated`: parameters already projected out of J (J then holds the other columns
    minus their projection on those; its cov is the marginal, Schur-complement one) that
    still count against the degrees of freedom."""

    dof: int
    s2: float
    D: np.ndarray
    U: np.ndarray
    sv: np.ndarray
    Vt: np.ndarray
    cond: float
    weak: np.ndarray
    cov: np.ndarray
    tq: float

    @classmethod
    def at(cls, J, r, x, scale, confidence: float, eliminated: int = 0) -> "Linearised":
        from scipy import special   # its t quantile; scipy.stats takes ~1 s to import

        dof = r.size - x.size - eliminated
        s2 = float(r @ r) / dof
        D = np.maximum(np.abs(x), scale)
        U, sv, Vt = np.linalg.svd(J * D, full_matrices=False)
        cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
        weak = sv < RANK_TOL * sv[0]
        inv = np.where(weak, 0.0, 1.0 / np.where(sv > 0, sv, 1.0)) ** 2
        cov = s2 * (Vt.T * inv) @ Vt * np.outer(D, D)
        return cls(dof, s2, D, U, sv, Vt, cond, weak, cov, float(special.stdtrit(dof, 0.5 + confidence / 2)))

    def null_share(self) -> np.ndarray:
        """(p,): per parameter the length of its unit vector's projection on the null space
        (the `weak` directions), 0 when the data fix it alone, 1 when they do not depend
        on it. Independent of how the SVD picks a basis of that space."""
        return np.sqrt(np.sum(self.Vt[self.weak] ** 2, axis=0))

    def refusal(self, names, i: int, what: str = "the trace") -> str:
        """"" when parameter i is outside the null space (`NULL_TOL`), else the reason:
        the data do not depend on it, or fix only a combination of it and the parameters
        it shares null directions with."""
        share = self.null_share()
        if share[i] <= NULL_TOL:
            return ""
        proj = self.Vt[self.weak].T @ self.Vt[self.weak]       # projector on the null space
        combo = [names[j] for j in range(len(names))
                 if j == i or (share[j] > NULL_TOL and abs(proj[i, j]) > NULL_TOL)]
        head = (f"not identifiable: {what} fixes only a combination of {', '.join(combo)}"
                if len(combo) > 1 else f"not identifiable: {what} does not depend on {names[i]}")
        return head + f" (scaled Jacobian condition number {self.cond:.1e})"


def width_reason(value: float, halfwidth: float, scale: float, confidence: float) -> str:
    """Why an interval of `halfwidth` about `value` is too wide to report (the fits'
    one wording): its size relative to the estimate, or the estimate at its bound 0."""
    rel = halfwidth / abs(value) if value > 1e-9 * scale else math.inf
    return (f"the {confidence:.0%} interval is ±{rel:.0%} of the estimate" if rel < 10 else
            "the estimate is at its bound 0" if rel == math.inf else
            f"the {confidence:.0%} interval is over 10 times the estimate")


def torque_interpolation_error(t, tau) -> float:
    """Relative error of the torque's impulse from interpolating it linearly between samples.

    Per interval of length Δ the chord misses Δ³|τ''|/12 ≈ Δ·|Δ²τ|/12 (Δ²τ the second
    difference of the samples); summed over the trace and divided by ∫|τ|dt. A kink on
    a sample (a pulse starting) counts as curvature too, so for smooth pulses this is
    about twice the actual error; noise in the torque samples inflates it further.
    Since I, b and τ_c all scale with the torque, each may be off by this fraction: it is
    added to their interval half-widths.
    """
    t, tau = np.asarray(t, float), np.asarray(tau, float)
    if t.size < 3:
        return 0.0
    dt = np.diff(t)
    miss = np.sum(np.abs(np.diff(tau, 2)) * dt[1:]) / 12.0
    impulse = np.sum(0.5 * (np.abs(tau[1:]) + np.abs(tau[:-1])) * dt)
    return float(miss / impulse) if impulse > 0 else 0.0


class _Model:
    """Predicts the signal at the trace's times from x = (names..., omega0[, theta0])."""

    def __init__(self, trace: Trace, signal: str, names, base: Device, max_step: float):
        from ..profiles import zero_profile
        self.trace, self.signal, self.names, self.base = trace, signal, tuple(names), base
        self.rel = trace.t - trace.t[0]
        self.profile: Callable[[Any], np.ndarray] = zero_profile()
        self.grid: np.ndarray | None = None
        self.torque_error = 0.0
        self.calls, self.progress = 0, None
        if trace.tau is not None and trace.has_torque:
            self.torque_error = torque_interpolation_error(trace.t, trace.tau)
            span = float(self.rel[-1])
            n = max(1, int(math.ceil(span / max_step)))
            self.h = span / n
            self.grid = np.arange(n + 1) * self.h
            rel, tau, half = self.rel, trace.tau, 0.5 * self.h
            self.profile = lambda s: np.interp(np.asarray(s, float) + half, rel, tau)

    def device(self, x) -> Device:
        return self.base.replace(**{n: float(v) for n, v in zip(self.names, x)})

    def __call__(self, x) -> np.ndarray:
        from ..reference import solve
        self.calls += 1
        if self.progress is not None:         # held short of the end until the fit is done
            self.progress(min(self.calls, TYPICAL_EVALUATIONS - 1), TYPICAL_EVALUATIONS)
        k = len(self.names)
        dev, w0 = self.device(x), float(x[k])
        th0 = float(x[k + 1]) if self.signal == "theta" else 0.0
        if self.grid is None:
            sol = solve(dev, self.profile, self.rel, omega0=w0)
            return th0 + sol.theta if self.signal == "theta" else sol.omega
        sol = solve(dev, self.profile, self.grid, input="held", dt=self.h, omega0=w0)
        if self.signal == "omega":
            return np.interp(self.rel, self.grid, sol.omega)
        j = np.clip((self.rel / self.h).astype(int), 0, self.grid.size - 2)
        u, h = self.rel / self.h - j, self.h
        th, w = sol.theta, sol.omega
        h00, h10, h01, h11 = (2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2)
        return th0 + h00 * th[j] + h10 * h * w[j] + h01 * th[j + 1] + h11 * h * w[j + 1]


#: Peak memory of a fit beyond the process's base, bytes per recorded sample: a spin-down
#: (the closed-form coast-down with its 8-point quadrature at every sample; measured 1.1 kB
#: at 2e5 samples) and with torque (350 B at 8e5 samples), and per step of the torque's
#: grid (400 B at 5e5 steps); rounded up by about 1.4.
BYTES_PER_SAMPLE = {"spin-down": 1500, "torque": 500}
BYTES_PER_GRID_STEP = 600
#: Seconds per model evaluation, per sample (spin-down: measured 1.1 µs; with torque the
#: interpolation to the samples) and per step of the torque's grid (measured 2.7 µs).
SECONDS_PER_SAMPLE = {"spin-down": 1.5e-6, "torque": 2e-7}
SECONDS_PER_GRID_STEP = 3e-6


def fit_needs(samples: int, span_s: float, *, torque: bool, max_step: float = 2e-3) -> dict:
    """{memory (bytes, beyond the process's base), seconds, grid_steps}: what `fit_trace`
    of a trace of `samples` samples over `span_s` s will need (the constants above, with
    `TYPICAL_EVALUATIONS` evaluations of the model)."""
    kind = "torque" if torque else "spin-down"
    grid = math.ceil(span_s / max_step) + 1 if torque else 0
    memory = BYTES_PER_SAMPLE[kind] * samples + BYTES_PER_GRID_STEP * grid
    seconds = TYPICAL_EVALUATIONS * (SECONDS_PER_SAMPLE[kind] * samples + SECONDS_PER_GRID_STEP * grid)
    return {"memory": float(memory), "seconds": float(seconds), "grid_steps": int(grid)}


def fit_trace(trace: Trace, *, params=("inertia", "damping", "friction"), base: Device = Device(),
              signal: str = "auto", confidence: float = 0.95, max_rel_halfwidth: float = 0.5,
              max_step: float = 2e-3, progress=None) -> FitResult:
    """Fit `params` (subset of inertia, damping, friction) to `trace`; the others stay at `base`.

    progress: a ``progress(done, total)`` callable told of the model evaluations (about
    `TYPICAL_EVALUATIONS` of them), or None.

    Raises ParameterError for unknown parameters or too few points; an unidentifiable
    parameter is reported in the result (value None, with a reason), not raised.
    """
    from scipy import optimize
    names = [p for p in PARAMS if p in params]
    unknown = [p for p in params if p not in PARAMS]
    if unknown:
        raise ParameterError(f"params: unknown {', '.join(unknown)} (valid: {', '.join(PARAMS)}; "
                             "the strap's stiffness and damping need the strap mode)")
    if not names:
        raise ParameterError("params: give at least one of inertia, damping, friction")
    if not 0 < confidence < 1:
        raise ParameterError(f"confidence must be in (0, 1) (got {confidence!r})")
    sig = trace.signal(signal)
    nuis = ["omega0"] + (["theta0"] if sig == "theta" else [])
    check_points(trace, len(names) + len(nuis), tuple(names + nuis))
    y, dropped = getattr(trace, sig), 0
    if sig == "theta":            # a wheel at rest repeats one encoder reading: keep it once
        moving = np.flatnonzero(y != y[-1])
        keep = int(moving[-1]) + 2 if moving.size else y.size
        if keep < y.size:
            dropped = y.size - keep
            trace = make_trace(trace.t[:keep], omega=None if trace.omega is None else trace.omega[:keep],
                               theta=y[:keep], tau=None if trace.tau is None else trace.tau[:keep],
                               source=trace.source, columns=trace.columns)
            check_points(trace, len(names) + len(nuis), tuple(names + nuis))
            y = trace.theta
    guess = initial_guess(trace, names, base)
    x0 = np.array([guess[n] for n in names] + [guess["omega0"]] + ([y[0]] if sig == "theta" else []))
    scale = np.array([max(abs(v), 1e-9) for v in x0[:len(names)]]
                     + [max(np.max(np.abs(trace.omega if trace.omega is not None else np.gradient(y, trace.t))), 1e-3)]
                     + ([max(np.ptp(y), 1e-3)] if sig == "theta" else []))
    lo = np.array([1e-9 * scale[0] if n == "inertia" else 0.0 for n in names] + [-np.inf] * len(nuis))
    hi = np.array([1e3] * len(names) + [np.inf] * len(nuis))
    model = _Model(trace, sig, names, base, max_step)
    model.progress = progress
    res = optimize.least_squares(lambda x: model(x) - y, np.clip(x0, lo + 1e-12 * scale, hi), jac="2-point",
                                 bounds=(lo, hi), x_scale=scale, method="trf", xtol=1e-12, ftol=1e-12,
                                 gtol=1e-12, max_nfev=200)
    x = res.x
    J = np.empty((y.size, x.size))
    for i in range(x.size):
        d = 1e-6 * max(abs(x[i]), scale[i])
        xp, xm = x.copy(), x.copy()
        xp[i] += d
        xm[i] = max(x[i] - d, lo[i]) if i < len(names) else x[i] - d
        J[:, i] = (model(xp) - model(xm)) / (xp[i] - xm[i])
    fitted = model(x)
    r = fitted - y
    if progress is not None:
        progress(TYPICAL_EVALUATIONS, TYPICAL_EVALUATIONS)
    lin = Linearised.at(J, r, x, scale, confidence)
    dof, cond, cov, tq = lin.dof, lin.cond, lin.cov, lin.tq
    all_names = names + nuis
    estimates, device_values = {}, {}
    for i, n in enumerate(all_names):
        unit = PARAMS.get(n) or NUISANCE[n]
        se = math.sqrt(max(cov[i, i], 0.0))
        hw = tq * se + (model.torque_error * abs(x[i]) if i < len(names) else 0.0)
        reason = lin.refusal(all_names, i)
        if reason:
            if not trace.has_torque and "inertia" in reason.split(" (")[0]:
                reason += ("; a spin-down without applied torque gives only damping/inertia and "
                           "friction/inertia: fix the inertia (--inertia) and fit damping,friction")
        elif i < len(names) and not hw <= max_rel_halfwidth * abs(x[i]):
            top, why = x[i] + hw, width_reason(x[i], hw, scale[i], confidence)
            reason = (f"not identifiable from this trace: {why}; the data bound it only to "
                      f"<= {top:.3g} {unit}")
            if n == "friction":
                b = model.device(x).damping
                w_star = top / b if b > 0 else math.inf
                speed = np.abs(fitted if sig == "omega" else np.gradient(fitted, trace.t))
                reason += (f" (Coulomb friction shows at low speed: even at that bound it exceeds "
                           f"the viscous torque only below |omega| = tau_c/b = {w_star:.3g} rad/s, "
                           f"where {np.mean(speed < w_star):.0%} of the samples are)")
        ok = not reason
        estimates[n] = Estimate(n, unit, float(x[i]) if ok else None, float(x[i] - hw) if ok else None,
                                float(x[i] + hw) if ok else None, se if ok else None, ok, reason)
        if ok and n in PARAMS:
            device_values[n] = float(x[i])
    fixed = {n: float(getattr(base, n)) for n in PARAMS if n not in names}
    if not trace.has_torque and trace.omega is not None and trace.omega[0] != 0:
        try:                     # the two one-loss closed forms, for the record
            guess["spin_down_exponential_rate_1_s"] = exponential_fit(trace.t, trace.omega)[0]
            guess["spin_down_linear_deceleration_rad_s2"] = linear_fit(trace.t, trace.omega)[0]
        except ParameterError:
            pass
    return FitResult(estimates, fixed, base.replace(**device_values), sig, trace.t.copy(), y.copy(),
                     fitted, float(math.sqrt(np.mean(r * r))), dof, confidence, cond,
                     not trace.has_torque, guess, int(res.nfev),
                     {"grid_step_s": getattr(model, "h", None), "optimizer": res.message,
                      "torque_interpolation_error_rel": model.torque_error,
                      "dropped_trailing_samples": dropped, "model_evaluations": model.calls})
