"""Estimating the strap's stiffness k and damping c (and I, b, τ_c, m) from a strap-mode trace.

Data. The user's force on the handle F_user(t) (required: it drives the model) and at
least one measured channel: the strap tension T (N), the handle position x (m), the
wheel's ω (rad/s) or θ (rad). What identifies what:

- T with F_user: the best. The handle's equation m ẍ = F − T and the wheel's turn the
  force into a tension whose transients (the pull's onset, the yo-yo turnaround, where
  ṡ jumps by 2rω, and the slack/taut bounces after it) ring at the strap's frequency
  and decay at its damping ratio: k and c both show, directly.
- x with F_user: almost as good (x = p(θ) + s carries the stretch s = T/k, and the
  ringing); x with T and ω/θ has, besides, a closed-form first guess.
- ω or θ only: the strap acts on the wheel through its tension, so k shows only
  through the ringing as the wheel sees it (reduced by about m r²/I) and through the
  stretch's tiny lag; a stiff strap, or one ringing above the samples' Nyquist
  frequency, is not identified: the refusal rule then says so instead of a number.

Model. `flywheel_mj.reference.solve_strap` (two degrees of freedom, slack, the yo-yo
turnaround, stick-slip of the wheel, every switch located as an event) from the
state at the first sample, driven by the recorded force through Akima's piecewise
cubic between its samples (`RecordedForce`: local, slope-continuous, so the whole
trace is one smooth stretch for the integrator), evaluated at the sample times
themselves (no interpolation of the output). On the seed pull sampled at 500 Hz the
solution is within 1.5e-7 rad/s (ω) and 3e-8 N (T) of the exact-force solution, where
straight lines between the samples (each interval its own integration stretch) gave
1e-5 rad/s and 1e-3 N at twice the cost. The first sample is taken as the start: by
default the device at rest at home (x = v = θ = ω = 0, as `simulate` starts); other
starts via `initial`.

Weights. Each channel's residuals are divided by its noise level σ_c: with more than
one channel, first a model-free estimate from the samples (`noise_level`: the MAD of
second differences), then the RMS of its residuals at that fit, and the fit is
repeated once from there (generalised least squares with estimated variances). With
one channel the weight does not change the estimate. The search stops when a step
lowers the cost by less than STEP_TOL²/dof of itself, i.e. moves the estimate by about
STEP_TOL = 0.02 standard errors (the first pass, which only sets the weights, at
WEIGHTS_STEP_TOL = 0.2); the Gauss-Newton step left at the end is reported
(`gauss_newton_step_in_stderr`). Cost: one `solve_strap` per residual evaluation and
p more per Jacobian: about 1 s per solve for 8001 samples; a full 8 s strap workout at
1 kHz (three channels, k and c) took 51 s on 2 cores. A direction the data do not fix (ω only, a
stiff strap) costs the most: the search creeps along its valley until max_nfev.

MuJoCo data. `simulate` (RK4, dt = 1 ms, the anchor's half turn, its events located)
matches this ODE's tension to ~1e-5 N (9.8e-6 N at most over the first pull). Fitted to
its noise-free trace (k = 3000 N/m, c = 15 N s/m) the estimate is k = 3000.004, c =
14.99969 over the full 8 s strap workout; over the first pull alone (2.4 s) k = 3000.002,
c = 14.99961 at dt = 1 ms, 3000.001, 14.9999 at 0.5 ms, 3000.000, 14.99998 at 0.25 ms;
the same fit on the ODE's own trace of that pull gives 3000.0024, 14.99961: what is left
at 1 ms is this fit's model error (it shrinks as the samples get denser), not the
simulator's. The intervals, computed as if the
residual were noise, do not describe it.

First guess. With T, x and θ (or ω, integrated from θ = 0), in closed form: T = k s + c ṡ
over the taut samples, s = x − p(θ), ṡ by central differences, is linear in (k, c).
Otherwise a scan of the stiffness over 1/30..30 times its base value in half-decade
steps, c scaled with √k (same damping ratio), keeping the best; inertia, damping,
friction and handle_mass start at their base values. Those are best measured first
(I, b, τ_c from a spin-down with `flywheel-mj fit`, m on a scale) and given as values:
with I 10-40% off its start, the scan picks a far-off strap (k ~ 1e4..1e7 N/m) and the
search creeps through stiff trial straps for minutes (measured); no test covers fitting
them together with k and c.

Intervals and refusals: as in the rigid fit (`flywheel_mj.fit.estimate`): linearised
covariance s²(JᵀJ)⁻¹ of the weighted residuals at the optimum, Student t, J by central
differences (step 1e-4 of each value: far above the solver's 1e-11 so that a weak
parameter's tiny derivative is not mistaken for the solver's noise); a parameter is
refused when the scaled Jacobian is rank deficient in its direction or its half-width
exceeds `max_rel_halfwidth` of the estimate. Noise in the recorded force is not modelled.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..params import Device, ParameterError, field_specs
from .data import Trace, check_points, check_strap_roles
from .estimate import Estimate, Linearised, cumtrapz, width_reason

if TYPE_CHECKING:                               # scipy is imported where a fit solves
    from ..reference.strap import StrapSolution

#: Parameters a strap fit can estimate, and their units.
STRAP_PARAMS = {"inertia": "kg m^2", "damping": "N m s", "friction": "N m", "handle_mass": "kg",
                "strap_stiffness": "N/m", "strap_damping": "N s/m"}
DEFAULT_STRAP_PARAMS = ("strap_stiffness", "strap_damping")
#: Measured channels of a strap fit: unit, and the trajectory.csv column it is read from.
CHANNELS = {"tension": ("N", "strap_tension"), "x": ("m", "x_handle"), "omega": ("rad/s", "omega"),
            "theta": ("rad", "theta")}
#: solve_strap's keywords for the state at the first sample.
INITIAL = ("x0", "v0", "theta0", "omega0")
JACOBIAN_STEP = 1e-4
#: The window scan's solver tolerances: it ranks trial straps whose costs differ by the
#: grid's steps (k by 10^¼, the damping ratio by 10^⅓), for which 1e-8 of the solution is
#: ample (the least squares that follow solve at the reference's own 1e-11); on the seed
#: pull's tension alone the fit took 8.3 s instead of 12.1 s (one after the other), from the
#: same first guess to the same estimates.
SCAN_RTOL, SCAN_ATOL = 1e-8, 1e-10
#: The least-squares search stays within this factor of the first guess, either way.
SEARCH_RANGE = 100.0
#: The least-squares search stops when a step moves the estimate by about this many of
#: its standard errors or less (see `fit_strap`).
STEP_TOL = 0.02
#: The same for the first pass, which only sets the channels' weights (their residual RMS:
#: on the seed pull with three channels the weights moved by 0.06% against STEP_TOL's, the
#: estimates by 7e-5 standard errors, for half the solves)
WEIGHTS_STEP_TOL = 0.2


@dataclass(frozen=True, eq=False)
class StrapFitResult:
    """The strap fit. t (s, as recorded), data and model: {channel: array (n,)} in SI."""

    estimates: dict
    fixed: dict                  #: parameters held at given values, SI
    device: Device               #: identifiable estimates, the base values otherwise; mode strap
    channels: tuple
    t: np.ndarray
    force: np.ndarray            #: the recorded F_user, N
    data: dict
    model: dict
    residual_rms: dict           #: per channel, in its unit
    sigma: dict                  #: the noise level each channel was weighted by, in its unit
    dof: int
    confidence: float
    condition: float             #: of the Jacobian scaled by the parameter values
    first_guess: dict
    nfev: int
    extra: dict = field(default_factory=dict)

    spin_down = False
    signal = property(lambda self: ",".join(self.channels))

    def as_dict(self) -> dict:
        return {"mode": "strap", "estimates": {k: asdict(v) for k, v in self.estimates.items()},
                "fixed": self.fixed, "channels": list(self.channels), "n_points": int(self.t.size),
                "residual_rms": self.residual_rms,
                "residual_unit": {c: CHANNELS[c][0] for c in self.channels},
                "noise_weights": self.sigma, "dof": self.dof, "confidence": self.confidence,
                "jacobian_condition": self.condition, "first_guess": self.first_guess,
                "nfev": self.nfev,
                "interval_method": "linearised covariance s^2 (J^T J)^-1 of the residuals weighted "
                                   "by 1/sigma per channel, at the optimum, Student t",
                **self.extra}


class RecordedForce:
    """F_user(t) from its samples (t relative to the first, s; f in N): Akima's piecewise
    cubic through them (scipy's `Akima1DInterpolator`), constant outside.

    Akima's interpolant is local (a kink or a noisy sample moves only the four intervals
    around it, without the overshoot of a global spline) and has a continuous slope, so
    `solve_strap` takes the whole trace as one smooth stretch (no breakpoints; its fast
    path steps each interval's cubic by the matrix exponential, `taylor`): on
    the seed pull sampled at 500 Hz it is ~100x closer to the exact-force solution in ω
    and ~1e4x in T than straight lines between the samples, and faster (measured: see the
    module docstring). The solver asks for one time at a time, thousands of times per
    sample interval over a fit: a scalar (a NumPy float too: the solver's stage times) is
    answered from the interval of the last call in Python floats (Horner), arrays through
    scipy."""

    def __init__(self, t, f):
        from scipy.interpolate import Akima1DInterpolator

        self.t, self.f = np.asarray(t, float), np.asarray(f, float)
        self._spline = Akima1DInterpolator(self.t, self.f)
        self._tl, self._fl = self.t.tolist(), self.f.tolist()
        self._c = self._spline.c.T.tolist()      # per interval: c3, c2, c1, c0 in (s - t_i)
        self._i = 0

    def __call__(self, s):
        if isinstance(s, float):
            s, tl, i = float(s), self._tl, self._i
            if not tl[i] <= s < tl[i + 1]:
                if not tl[0] < s < tl[-1]:
                    return self._fl[0] if s <= tl[0] else self._fl[-1]
                i = self._i = min(bisect.bisect_right(tl, s) - 1, len(tl) - 2)
            c3, c2, c1, c0 = self._c[i]
            d = s - tl[i]
            return ((c3 * d + c2) * d + c1) * d + c0
        s = np.asarray(s, float)
        return np.where(s <= self.t[0], self.f[0], np.where(s >= self.t[-1], self.f[-1],
                                                            self._spline(np.clip(s, self.t[0], self.t[-1]))))

    def breakpoints(self):
        return np.empty(0)

    def taylor(self, i: int) -> tuple[float, float, float, float]:
        """F and its first three time derivatives at the i-th sample (N, N/s, N/s², N/s³):
        the cubic of the interval that starts there (`solve_strap`'s fast path takes each
        interval as the input's own linear system)."""
        c3, c2, c1, c0 = self._c[i]
        return c0, c1, 2.0 * c2, 6.0 * c3


def stiffness_cap(trace: Trace, device: Device) -> float:
    """The stiffness (N/m) whose taut strap rings (undamped) at twice the trace's sampling
    rate: ω_n = √(k (1/m + r²/I)) = 2π·2·f_s."""
    fs = trace.sampling_rate
    m, r, inertia = device.handle_mass, device.pulley_radius, device.inertia
    return (2.0 * math.pi * 2.0 * fs) ** 2 / (1.0 / m + r * r / inertia)


def channels_of(trace: Trace, channels="auto") -> tuple:
    """The channels to fit: "auto" = those of tension, x, omega present (theta if none
    is); or a comma-separated string / sequence of channel names, each present."""
    if channels == "auto":
        found = tuple(c for c in ("tension", "x", "omega") if getattr(trace, c) is not None)
        return found or (("theta",) if trace.theta is not None else ())
    names = [s.strip() for s in channels.split(",")] if isinstance(channels, str) else list(channels)
    names = [n for n in names if n]
    bad = [n for n in names if n not in CHANNELS]
    if bad or not names or len(set(names)) != len(names):
        raise ParameterError(f"strap fit channels must be distinct names from {', '.join(CHANNELS)} "
                             f"(got {channels!r})")
    missing = [n for n in names if getattr(trace, n) is None]
    if missing:
        raise ParameterError(f"strap fit channel {missing[0]}: the trace {trace.source} has no "
                             f"{CHANNELS[missing[0]][1]} column")
    return tuple(names)


def closed_form_guess(trace: Trace, base: Device) -> tuple[float, float] | None:
    """(k, c) from T = k s + c ṡ over the taut samples, or None when the trace lacks
    T, x or θ/ω, or the regression gives no positive stiffness (module docstring)."""
    if trace.tension is None or trace.x is None or (trace.theta is None and trace.omega is None):
        return None
    t = trace.t - trace.t[0]
    theta = trace.theta if trace.theta is not None else cumtrapz(trace.omega, t)
    from .. import strap as kin
    s = kin.stretch(trace.x, theta, base)
    sigma = kin.side(theta, base)
    sdot = np.gradient(s, t)
    T = trace.tension
    taut = T > 0.05 * np.max(T)
    # away from the switches (slack/taut, turnaround), where ṡ by differences is wrong
    steady = taut & np.concatenate(([False], taut[:-2] & taut[2:] & (sigma[:-2] == sigma[2:]), [False]))
    if steady.sum() < 10:
        return None
    A = np.column_stack([s[steady], sdot[steady]])
    k, c = np.linalg.lstsq(A, T[steady], rcond=None)[0]
    if not (math.isfinite(k) and k > 0):
        return None
    return float(k), float(c) if math.isfinite(c) and c > 0 else float(base.strap_damping)


def noise_level(y) -> float:
    """A channel's white-noise level from its samples alone: the median absolute
    deviation of the second differences (each has variance 6 σ² for white noise; the
    median ignores the few samples at a jump), floored at 1e-6 of the channel's range
    (noise-free samples: then the residual RMS sets the weight, see `fit_strap`)."""
    d = np.diff(np.asarray(y, float), 2)
    mad = float(np.median(np.abs(d - np.median(d)))) if d.size else 0.0
    return max(1.4826 * mad / math.sqrt(6.0), 1e-6 * float(np.ptp(y)), 1e-300)


class _StrapModel:
    """Predicts the channels at the trace's times from the fitted values x."""

    def __init__(self, trace: Trace, channels, names, base: Device, initial: dict):
        self.channels, self.names, self.base, self.initial = tuple(channels), tuple(names), base, initial
        self.rel = trace.t - trace.t[0]
        self.profile = RecordedForce(self.rel, trace.force)
        self.n_solves = 0
        self._cache: dict[tuple[float, ...], StrapSolution] = {}  # the last few solutions, by parameter values

    def device(self, x) -> Device:
        return self.base.replace(**{n: float(v) for n, v in zip(self.names, x)})

    def solution(self, x):
        from ..reference import solve_strap
        key = tuple(float(v) for v in x)
        if key in self._cache:
            return self._cache[key]
        dev = self.device(x)
        try:
            sol = solve_strap(dev, self.profile, self.rel, **self.initial)
        except RuntimeError as err:
            values = ", ".join(f"{n} = {getattr(dev, n):.4g}" for n in self.names)
            raise ParameterError(f"strap fit: the strap reference failed at {values} ({err})") from None
        self.n_solves += 1
        if len(self._cache) >= 8:      # the optimum's survives the 2p solves of the Jacobian
            self._cache.pop(next(iter(self._cache)))
        self._cache[key] = sol
        return sol

    def __call__(self, x) -> dict:
        sol = self.solution(x)
        return {c: getattr(sol, c) for c in self.channels}


def window_scan(model: "_StrapModel", y: dict, sigma: dict, guess: dict) -> tuple[dict, str]:
    """First guess of k and c without the closed form: a grid over a short window.

    k and c show in transients, above all the first yo-yo turnaround (ṡ jumps by 2rω
    there, the strap is jerked taut and bounces), and there the least-squares surface
    has a narrow valley: a start off by more than about 1.5x in k or c can end in
    another minimum. So: solve once at `guess`; take the window from 20 ms before its
    first turnaround (or, without one, its first slack-to-taut switch) to 150 ms
    after; start each trial there from that solution's state, with the stretch scaled
    by k_guess/k (the same quasi-static tension); evaluate the weighted residual of a
    grid k × 10^(j/4), j = -4..4, and damping ratio × 10^(i/3), i = -3..3 (c ∝ √k at a
    fixed ratio), on the window alone (cheap: some 50 samples), extended by a decade of
    k (up to 10^±3) while the best is on the grid's edge; keep the best.
    Returns (guess, description)."""
    from ..reference import solve_strap
    from ..reference.strap_closed_form import critical_damping, damping_ratio
    names = model.names
    x_guess = np.array([guess[n] for n in names])
    sol = model.solution(x_guess)
    kinds = [e for e in sol.events if e[1] == "turnaround"] or [
        e for i, e in enumerate(sol.events) if e[1] == "taut" and i > 0 and sol.events[i - 1][1] == "slack"]
    if not kinds:
        return guess, "base values (no turnaround or slack-to-taut switch to scan k, c on)"
    t_u = kinds[0][0]
    rel = model.rel
    ia = int(np.searchsorted(rel, t_u - 0.02, side="right")) - 1
    ia = max(ia, 0)
    ib = int(np.searchsorted(rel, t_u + 0.15, side="right"))
    if ib - ia < 8:
        return guess, "base values (too few samples around the first turnaround to scan k, c)"
    rel_w = rel[ia:ib] - rel[ia]
    force = RecordedForce(rel_w, model.profile.f[ia:ib])
    state = {"v0": float(sol.v[ia]), "theta0": float(sol.theta[ia]), "omega0": float(sol.omega[ia])}
    base_dev = model.device(x_guess)
    k0 = base_dev.strap_stiffness if base_dev.strap_stiffness > 0 else Device().strap_stiffness
    base_dev = base_dev.replace(strap_stiffness=k0)
    zeta0 = damping_ratio(base_dev)
    fit_k = "strap_stiffness" in names
    if "strap_damping" in names:
        z0 = zeta0 if math.isfinite(zeta0) and zeta0 > 0 else 0.5
        zetas = [z0 * 10.0 ** (i / 3) for i in range(-3, 4)]
    else:
        zetas = [None]
    cost_of = {}

    def cost(j, z):
        key = (j, z)
        if key not in cost_of:
            k = k0 * 10.0 ** (j / 4)
            trial = dict(guess)
            if fit_k:
                trial["strap_stiffness"] = k
            if z is not None:              # ζ = c / c_crit(k)
                trial["strap_damping"] = z * critical_damping(base_dev.replace(strap_stiffness=k))
            dev = model.device([trial[n] for n in names])
            s_a = float(sol.stretch[ia]) * k0 / k
            try:
                w = solve_strap(dev, force, rel_w, x0=float(sol.paid_out[ia]) + s_a, rtol=SCAN_RTOL,
                                atol=SCAN_ATOL, **state)
                value = sum(float(np.sum(((getattr(w, c) - y[c][ia:ib]) / sigma[c]) ** 2))
                            for c in model.channels)
            except (RuntimeError, ParameterError):
                value = math.inf
            cost_of[key] = (value, trial)
        return cost_of[key]

    lo_j, hi_j = (-4, 4) if fit_k else (0, 0)
    while True:                            # extend by a decade while the best is on an edge
        js = range(lo_j, hi_j + 1)
        best_j, best_z = min(((j, z) for j in js for z in zetas), key=lambda jz: cost(*jz)[0])
        if best_j == lo_j and lo_j > -12:
            lo_j -= 4
        elif best_j == hi_j and hi_j < 12:
            hi_j += 4
        else:
            break
    value, trial = cost(best_j, best_z)
    if not math.isfinite(value):
        return guess, "base values (the window scan failed)"
    desc = (f"grid over k x 10^({lo_j / 4:g}..{hi_j / 4:g}), damping ratio x 10^(-1..1) on the window "
            f"{rel[ia]:.3g}..{rel[ib - 1]:.3g} s around the first {kinds[0][1]} at {t_u:.4g} s")
    return trial, desc


def strap_hint(dev: Device, sol, fs: float, channels, name: str) -> str:
    """Why the strap may not show in these channels (dev, sol: the device and model
    solution at the first guess; fs: the sampling rate, Hz): transients, ringing against
    the sampling, the wheel."""
    from ..reference.strap_closed_form import damped_frequency, damping_ratio
    kinds = [kind for _, kind in sol.events]
    jerks = kinds.count("turnaround") + sum(1 for a, b in zip(kinds, kinds[1:]) if (a, b) == ("slack", "taut"))
    parts = []
    if not jerks:
        part = ("the trace has no yo-yo turnaround or slack-to-taut jerk (none in the model at the "
                "first guess), the transients where the strap shows: in a smooth pull the tension "
                "follows F - m a and the wheel follows the handle whatever k and c are")
        if name == "strap_stiffness" and "x" not in channels:
            part += "; the handle position x_handle would show k through the stretch s = T/k"
        parts.append(part)
    fd = damped_frequency(dev) / (2 * math.pi)
    if fd > 0.5 * fs:
        parts.append(f"at the first guess the strap rings at {fd:.3g} Hz (damping ratio "
                     f"{damping_ratio(dev):.2g}), above the samples' Nyquist frequency {0.5 * fs:.3g} Hz")
    if "tension" not in channels and "x" not in channels:
        share = dev.handle_mass * dev.pulley_radius ** 2 / dev.inertia
        parts.append(f"{'/'.join(channels)} see the strap only through the wheel (its ringing reaches "
                     f"the wheel reduced by about m r^2/I = {share:.2g}): record the strap tension (or "
                     "the handle position) to identify it")
    return "; ".join(parts)


def fit_strap(trace: Trace, *, params=DEFAULT_STRAP_PARAMS, base: Device = Device(mode="strap"),
              channels="auto", confidence: float = 0.95, max_rel_halfwidth: float = 0.5,
              initial: dict | None = None, max_nfev: int = 60) -> StrapFitResult:
    """Fit `params` (subset of `STRAP_PARAMS`) of a strap-mode device to `trace`.

    trace: with force (F_user, N) and the channels (see `channels_of`). base: the
    device's other values (its mode is set to strap). initial: the state at the first
    sample, keys x0 (m), v0 (m/s), theta0 (rad), omega0 (rad/s), default all 0.

    Raises ParameterError for unknown parameters or channels, a trace without force,
    too few points; an unidentifiable parameter is reported in the result (value None,
    with a reason), not raised.
    """
    from scipy import optimize
    unknown = [p for p in params if p not in STRAP_PARAMS]
    if unknown:
        raise ParameterError(f"params: unknown {', '.join(unknown)} (valid in strap mode: "
                             f"{', '.join(STRAP_PARAMS)})")
    names = [p for p in STRAP_PARAMS if p in params]
    if not names:
        raise ParameterError(f"params: give at least one of {', '.join(STRAP_PARAMS)}")
    if not 0 < confidence < 1:
        raise ParameterError(f"confidence must be in (0, 1) (got {confidence!r})")
    check_strap_roles({r for r in ("force", *CHANNELS) if getattr(trace, r) is not None}, trace.source)
    chans = channels_of(trace, channels)
    init = {k: 0.0 for k in INITIAL}
    for k, v in (initial or {}).items():
        if k not in INITIAL:
            raise ParameterError(f"initial: unknown key {k!r} (valid: {', '.join(INITIAL)})")
        init[k] = float(v)
    check_points(trace, len(names), tuple(names))
    base = base.replace(mode="strap")
    specs = field_specs(Device)
    y = {c: np.asarray(getattr(trace, c), float) for c in chans}
    n = trace.n

    model = _StrapModel(trace, chans, names, base, init)
    sigma = {c: max(float(np.ptp(y[c])), 1e-12) for c in chans}

    def residual(x, sig):
        pred = model(x)
        return np.concatenate([(pred[c] - y[c]) / sig[c] for c in chans])

    guess = {n_: float(getattr(base, n_)) for n_ in names}
    method = "base values"
    cf = closed_form_guess(trace, base) if {"strap_stiffness", "strap_damping"} & set(names) else None
    if cf is not None:
        method = "closed form T = k s + c s' over the taut samples"
        for p_, v in zip(("strap_stiffness", "strap_damping"), cf):
            if p_ in names:
                guess[p_] = v
    elif {"strap_stiffness", "strap_damping"} & set(names):
        guess, method = window_scan(model, y, sigma, guess)
    for p_ in names:                       # a zero or tiny start has no scale to step by
        if not guess[p_] > 0:
            guess[p_] = max(float(getattr(base, p_)), 1e-3 * max(abs(v) for v in guess.values()) or 1.0)
    x0 = np.array([guess[p_] for p_ in names])
    scale = np.abs(x0)
    # the search range: SEARCH_RANGE either way of the first guess (within the valid range;
    # down to 0 where 0 is valid): a direction the data do not fix would otherwise drift to
    # extremes where the strap's fast mode makes each solve slow
    lo = np.array([max(specs[p_].low, v / SEARCH_RANGE) if specs[p_].low_open else 0.0
                   for p_, v in zip(names, x0)])
    hi = np.array([min(specs[p_].high, v * SEARCH_RANGE) for p_, v in zip(names, x0)])
    if "strap_stiffness" in names:
        # and no stiffer than a strap ringing at twice the sampling rate (four times the
        # Nyquist frequency): to such samples the strap is rigid, and each solve of a
        # stiffer one costs in proportion to its frequency
        j = names.index("strap_stiffness")
        hi[j] = max(min(hi[j], stiffness_cap(trace, base)), 4.0 * x0[j])
    x0 = np.clip(x0, lo, hi)
    nfev = 0

    # stop when a step lowers the cost by less than STEP_TOL² / dof of itself: with s² =
    # cost / dof, a step of STEP_TOL standard errors (each solve of a long trace costs
    # seconds: no further steps that move the estimate by less than that)
    dof_res = max(n * len(chans) - len(names), 1)

    def solve_ls(start, sig, step_tol=STEP_TOL):
        ftol = max(step_tol ** 2 / dof_res, 1e-15)
        return optimize.least_squares(residual, start, args=(sig,), jac="2-point", bounds=(lo, hi),
                                      x_scale=scale, method="trf", diff_step=1e-6, xtol=1e-12,
                                      ftol=ftol, gtol=1e-12, max_nfev=max_nfev)

    if len(chans) > 1:
        # first weights: each channel's noise from its own samples (no model needed), then
        # the residual RMS at that optimum, and the fit proper from there
        sigma = {c: noise_level(y[c]) for c in chans}
        res = solve_ls(x0, sigma, WEIGHTS_STEP_TOL)
        nfev += res.nfev
        pred = model(res.x)
        sigma = {c: max(float(np.sqrt(np.mean((pred[c] - y[c]) ** 2))), 1e-12 * max(np.ptp(y[c]), 1e-300))
                 for c in chans}
        start, passes = res.x, 2
    else:
        start, passes = x0, 1
    res = solve_ls(start, sigma)
    nfev += res.nfev
    x = res.x
    p = x.size
    m_res = n * len(chans)
    J = np.empty((m_res, p))
    for i in range(p):
        d = JACOBIAN_STEP * max(abs(x[i]), scale[i])
        xp, xm = x.copy(), x.copy()
        xp[i] = min(x[i] + d, hi[i])
        xm[i] = max(x[i] - d, lo[i])
        J[:, i] = (residual(xp, sigma) - residual(xm, sigma)) / (xp[i] - xm[i])
    pred = model(x)
    r = residual(x, sigma)
    lin = Linearised.at(J, r, x, scale, confidence)
    dof, D, U, sv, Vt = lin.dof, lin.D, lin.U, lin.sv, lin.Vt
    cond, weak, cov, tq = lin.cond, lin.weak, lin.cov, lin.tq
    # how far the optimum may still be from the least-squares minimum: the Gauss-Newton
    # step from x (pseudo-inverse of J over the identified directions), in standard errors
    step = -(Vt.T * np.where(weak, 0.0, 1.0 / np.where(sv > 0, sv, 1.0))) @ (U.T @ r) * D
    se_all = np.sqrt(np.maximum(np.diag(cov), 0.0))
    gn_ratio = float(np.max(np.abs(step) / np.where(se_all > 0, se_all, np.inf)))
    dev_fit = model.device(x)
    from ..reference.strap_closed_form import damped_frequency, damping_ratio
    ringing_hz = float(damped_frequency(dev_fit) / (2 * math.pi))
    estimates, values = {}, {}
    for i, n_ in enumerate(names):
        unit = STRAP_PARAMS[n_]
        se = math.sqrt(max(cov[i, i], 0.0))
        hw = tq * se
        reason = lin.refusal(names, i)
        if reason:
            pass
        elif (n_ in ("strap_stiffness", "strap_damping") and "x" not in chans
              and ringing_hz > 0.5 * trace.sampling_rate):
            # no statistics can make up for it: between such samples the tension is the
            # quasi-static F − m a, and the wheel sees the strap through it, whatever k and c
            # are; what is left of the ringing is aliased, and an interval computed from it
            # depends on the ODE solver's last digits (a first step changed: k = 9e3 ± 1e3
            # N/m for a true 2e4 at 25 Hz). The handle position x would carry k in the
            # stretch T/k instead.
            reason = (f"not identifiable from this trace ({', '.join(chans)}): the fitted strap rings "
                      f"at {ringing_hz:.3g} Hz, above the samples' Nyquist frequency "
                      f"{0.5 * trace.sampling_rate:.3g} Hz, so they see the quasi-static tension "
                      f"F - m a whatever k and c are ({x[i]:.3g} {unit} at the least-squares optimum)")
        elif not hw <= max_rel_halfwidth * abs(x[i]):
            why = width_reason(x[i], hw, scale[i], confidence)
            reason = (f"not identifiable from this trace ({', '.join(chans)}): {why} "
                      f"({x[i]:.3g} {unit} at the least-squares optimum)")
        elif x[i] >= hi[i] * (1 - 1e-6) or (lo[i] > 0 and x[i] <= lo[i] * (1 + 1e-6)):
            reason = (f"not identifiable from this trace ({', '.join(chans)}): the least-squares "
                      f"optimum is at the edge of the search range [{lo[i]:.3g}, {hi[i]:.3g}] {unit} "
                      f"({SEARCH_RANGE:g}x either way of the first guess {x0[i]:.3g})")
        if reason and n_ in ("strap_stiffness", "strap_damping"):
            hint = strap_hint(model.device(x0), model.solution(x0), trace.sampling_rate, chans, n_)
            reason += f" ({hint})" if hint else ""
        ok = not reason
        estimates[n_] = Estimate(n_, unit, float(x[i]) if ok else None, float(x[i] - hw) if ok else None,
                                 float(x[i] + hw) if ok else None, se if ok else None, ok, reason)
        if ok:
            values[n_] = float(x[i])
    # c shows only with k, in the strap's transients: with k refused, c's linearised
    # interval is taken at a stiffness the data do not fix, and is not to be trusted
    k_est, c_est = estimates.get("strap_stiffness"), estimates.get("strap_damping")
    if k_est is not None and c_est is not None and not k_est.identifiable and c_est.identifiable:
        estimates["strap_damping"] = Estimate(
            "strap_damping", c_est.unit, None, None, None, None, False,
            "not identifiable: the damping shows only with the stiffness, in the strap's "
            "transients, and the stiffness is not identified from this trace (its interval would "
            f"be linearised at an unfixed k; {c_est.value:.3g} N s/m at the least-squares optimum) "
            f"({strap_hint(model.device(x0), model.solution(x0), trace.sampling_rate, chans, 'strap_damping')})")
        values.pop("strap_damping", None)
    fixed = {n_: float(getattr(base, n_)) for n_ in STRAP_PARAMS if n_ not in names}
    fixed.update({n_: float(getattr(base, n_)) for n_ in ("pulley_radius", "strap_length")})
    rms = {c: float(np.sqrt(np.mean((pred[c] - y[c]) ** 2))) for c in chans}
    sol = model.solution(x)
    kinds = [kind for _, kind in sol.events]
    turns = [te for te, kind in sol.events if kind == "turnaround"]
    extra = {"optimizer": res.message, "weighting_passes": passes,
             "gauss_newton_step_in_stderr": gn_ratio, "first_guess_method": method,
             "n_solves": model.n_solves, "strap_model": base.strap_model,
             "initial_state": {k.rstrip("0"): v for k, v in init.items()},
             "sampling_rate_hz": trace.sampling_rate,
             "ringing_frequency_hz": ringing_hz,
             "damping_ratio": float(damping_ratio(dev_fit)),
             "events_in_fitted_model": {k: kinds.count(k) for k in dict.fromkeys(kinds)},
             "first_turnaround_s": float(turns[0]) if turns else None,
             "forward_model": "solve_strap, F_user by Akima interpolation between its samples"}
    return StrapFitResult(estimates, fixed, base.replace(**values), chans, trace.t.copy(),
                          np.asarray(trace.force, float).copy(), {c: y[c].copy() for c in chans},
                          {c: np.asarray(pred[c], float).copy() for c in chans}, rms, sigma, dof,
                          confidence, cond, guess, int(nfev), extra)
