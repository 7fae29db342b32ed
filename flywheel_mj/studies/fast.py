"""The vectorized rigid-device path over many users (NumPy), exact for held input.

A batch of users shares one device (I, b, τ_c) and one time grid t_k = k·h; each user has
its own input, built by `flywheel_mj.workout.build_profile` and evaluated here vectorized
across users (`InputBatch`), and optionally the force-velocity drive.

Integration, held input (the population's convention, as ``input = "held"`` in the
driver): over each step [t_k, t_k+1) the user torque τ_k is constant, τ_k = u(t_k) (with
the drive, τ_k = u_k·max(0, 1 − ω_k/ω_max) while u_k > 0, from the state at t_k). With the
friction sign s fixed the ODE I ω' = τ_k − bω − τ_c s is linear, and solved exactly:
ω(t_k + r) = e^{−cr}·ω_k + r·φ1(−cr)·(τ_k − τ_c s)/I, c = b/I. The stick rule is applied
inside each step: a slipping wheel whose solution changes sign within the step stops at
the closed-form stop time t* = (I/b)·ln(1 + b|ω_k|/|τ_k − τ_c s|); it then sticks for the
rest of the step if |τ_k| ≤ τ_c, else slips the other way for the rest (exactly); a stuck
wheel (ω_k = 0) stays stuck while |τ_k| ≤ τ_c and slips in the direction of τ_k otherwise.
So the result is the exact solution of the held-input stick-slip ODE (as
`flywheel_mj.reference.solve(input="held")`) to round-off: ~1e-15 relative per step, the
stop times to a few ulp. With a quadratic drag k > 0 each slip stretch is the
Riccati equation of `flywheel_mj.reference.quadratic_drag`, solved exactly too. Metrics use the definitions of `flywheel_mj.metrics` (power
τ_user(t_k)·ω_k, work Σ h·τ_k·(ω_k + ω_k+1)/2), so they equal `session_metrics` of a
MuJoCo run of the same input to the integrators' agreement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..effort import (FatigueState, ForceVelocity, Noisy, Tabulated, WithBraking, fatigue_level,
                      noise_value)
from ..params import USER_TORQUE_RANGE, ParameterError, check_input_range
from ..profiles import (ConstantPulse, PulseTrain, SinePulse, TrapezoidPulse, constant_value,
                        sine_value, trapezoid_value)
from ..reference.closed_form import phi
from ..reference.quadratic_drag import slip, slip_stop

#: Metric columns (`BatchMetrics.columns`): per session, then per rep as rep{r}_{name}.
SESSION_METRICS = ("work", "peak_power", "mean_power", "peak_omega", "final_omega", "peak_energy")
REP_METRICS = ("peak_power", "mean_power", "energy", "peak_omega")
UNITS = {"work": "J", "peak_power": "W", "mean_power": "W", "peak_omega": "rad/s",
         "final_omega": "rad/s", "peak_energy": "J", "energy": "J"}
#: Time samples evaluated and stepped per block: bounds memory at ~users × BLOCK × 8 B per array.
BLOCK = 256


def _column(values) -> np.ndarray:
    return np.asarray(values, dtype=float)[None, :]


@dataclass
class InputBatch:
    """The open-loop inputs u_i(t) of n users, N m, evaluated as (len(t), n) arrays.

    Built by `from_profiles` from the objects `build_profile` returns (pulse trains with
    per-rep fatigue, or a measured table; fatigue state; braking; noise; the drive); a
    layer a user lacks is given neutral parameters, which leave u unchanged exactly.
    """

    n: int
    pulse: str                 #: sine | constant | trapezoid | table
    params: dict               #: per-user pulse parameters, each (1, n)
    starts: np.ndarray         #: (R, n) rep starts, s
    scales: np.ndarray         #: (R, n) per-rep amplitude factors
    table: Tabulated | None
    ends: np.ndarray           #: (R, n) ends of the pulses, s
    fatigue: tuple | None      #: (rate, recovery), each (1, n), 1/s
    brake: tuple | None        #: (amplitude N m, duration s, window extension s), each (1, n)
    noise: tuple | None        #: (white (1, n), low (1, n), draws (m, n), rate, freqs, phases)
    omega_max: np.ndarray | None  #: (n,) rad/s for the force-velocity drive

    @classmethod
    def from_profiles(cls, profiles, t_end: float) -> "InputBatch":
        """`profiles`: one `build_profile` result per user, all of the same pulse kind and
        rep count; t_end (s): the last time the batch will be evaluated at."""
        layers = [_unwrap(p) for p in profiles]
        n = len(layers)
        bases = [lay["base"] for lay in layers]
        kinds = {type(b.pulse).__name__ if isinstance(b, PulseTrain) else "table" for b in bases}
        if len(kinds) != 1:
            raise ParameterError("population: all users need the same kind of profile")
        drives = {"drive" in lay for lay in layers}
        if len(drives) != 1:
            raise ParameterError("population: all users need the same drive")
        table = bases[0] if isinstance(bases[0], Tabulated) else None
        if table is not None:
            if any(b != table for b in bases):
                raise ParameterError("population: all users must share one profile_file")
            wins = np.asarray(table.windows(), float).reshape(-1, 2)
            starts, ends = (np.repeat(wins[:, j:j + 1], n, axis=1) for j in (0, 1))
            scales, pulse, params = np.ones_like(starts), "table", {}
        else:
            counts = {len(b.starts) for b in bases}
            if len(counts) != 1:
                raise ParameterError("population: all users need the same number of reps")
            starts = np.array([b.starts for b in bases], float).T.reshape(-1, n)
            scales = np.array([b.scales or (1.0,) * len(b.starts) for b in bases], float).T.reshape(-1, n)
            pulses = [b.pulse for b in bases]
            pulse = {SinePulse: "sine", ConstantPulse: "constant", TrapezoidPulse: "trapezoid"}[type(pulses[0])]
            names = ("amplitude", "rise", "hold", "fall") if pulse == "trapezoid" else ("amplitude", "duration")
            params = {k: _column([getattr(p, k) for p in pulses]) for k in names}
            ends = starts + _column([p.duration for p in pulses])
        fatigue = brake = noise = omega_max = None
        if any("fatigue" in lay for lay in layers):
            fatigue = tuple(_column([getattr(lay.get("fatigue"), k, 0.0) for lay in layers])
                            for k in ("rate", "recovery"))
        if any("brake" in lay for lay in layers):
            amp, dur = (_column([getattr(lay.get("brake"), k, 0.0) for lay in layers])
                        for k in ("amplitude", "duration"))
            brake = (amp, np.where(dur > 0, dur, 1.0), dur)  # no braking: amplitude 0, no extension
        if any("noise" in lay for lay in layers):
            noise = _noise_draws([lay.get("noise") for lay in layers], t_end)
        if "drive" in layers[0]:
            omega_max = np.array([lay["drive"] for lay in layers], float)
        return cls(n, pulse, params, starts, scales, table, ends, fatigue, brake, noise, omega_max)

    def windows(self) -> np.ndarray:
        """(R, n, 2) rep windows (start, end) s, as the profiles' ``windows()``."""
        ends = self.ends if self.brake is None else self.ends + self.brake[2]
        return np.stack([self.starts, ends], axis=-1)

    def _pulses(self, t: np.ndarray) -> np.ndarray:
        if self.table is not None:
            return np.repeat(self.table(t)[:, None], self.n, axis=1)
        out = np.zeros((t.size, self.n))
        for start, end, scale in zip(self.starts, self.ends, self.scales):
            rows = _rows(t, start, end)
            u = t[rows, None] - start[None, :]
            value = _pulse_value(self.pulse, self.params, u)
            np.multiply(scale[None, :], value, out=value)
            np.add(out[rows], value, out=out[rows])
        return out

    def __call__(self, t) -> np.ndarray:
        """u at times t (s, 1-D), shape (len(t), n), N m."""
        t = np.asarray(t, dtype=float)
        out = self._pulses(t)
        if self.fatigue is not None:
            out = out * (1.0 - self._fatigue(t))
        if self.brake is not None:
            amp, dur, _ = self.brake
            brakes = np.zeros_like(out)
            for end in self.ends:
                rows = _rows(t, end, end + dur[0])
                brakes[rows] = brakes[rows] + 1.0 * _pulse_value(
                    "sine", {"amplitude": -amp, "duration": dur}, t[rows, None] - end[None, :])
            out = out + brakes
        if self.noise is not None:
            noise = self._noise(t)
            outside = np.ones(out.shape, dtype=bool)
            wins = self.windows()
            for a, b in zip(wins[..., 0], wins[..., 1]):
                rows = _rows(t, a, b)
                tt = t[rows, None]
                outside[rows] &= (tt < a[None, :]) | (tt >= b[None, :])
            noise[outside] = 0.0
            out += noise
        return out

    def _fatigue(self, t: np.ndarray) -> np.ndarray:
        """f(t) of `FatigueState`, per user: (len(t), n) (`effort.fatigue_level`)."""
        assert self.fatigue is not None
        rate, rec = self.fatigue
        windows = [(a[None, :], b[None, :]) for a, b in zip(self.starts, self.ends)]
        return np.broadcast_to(fatigue_level(t[:, None], windows, rate, rec), (t.size, self.n))

    def _noise(self, t: np.ndarray) -> np.ndarray:
        """`Noisy.noise` per user: (len(t), n) (`effort.noise_value`)."""
        assert self.noise is not None
        white, low, draws, rate, freqs, phases = self.noise
        return noise_value(t, white, low, draws, rate, freqs, phases)


def _rows(t: np.ndarray, start: np.ndarray, end: np.ndarray) -> slice:
    """The rows of t (sorted, s) where any user's pulse [start, end] may be non-zero."""
    return slice(int(np.searchsorted(t, start.min(), side="left")),
                 int(np.searchsorted(t, end.max(), side="right")))


def _pulse_value(kind: str, p: dict, u: np.ndarray) -> np.ndarray:
    """The pulses' shapes (`flywheel_mj.profiles`) with per-user parameters (each (1, n));
    u: (L, n) local time, s."""
    if kind == "sine":
        return sine_value(u, p["amplitude"], p["duration"])
    if kind == "constant":
        return constant_value(u, p["amplitude"], p["duration"])
    return trapezoid_value(u, p["amplitude"], p["rise"], p["hold"], p["fall"])


def _unwrap(profile) -> dict:
    """The layers of one `build_profile` result, outermost first."""
    layers: dict = {}
    if isinstance(profile, ForceVelocity):
        layers["drive"] = profile.omega_max
        profile = profile.base
    for key, cls in (("noise", Noisy), ("brake", WithBraking), ("fatigue", FatigueState)):
        if isinstance(profile, cls):
            layers[key] = profile
            profile = profile.base
    if not isinstance(profile, (PulseTrain, Tabulated)):
        raise ParameterError(f"population: unsupported profile {type(profile).__name__}")
    layers["base"] = profile
    return layers


def _noise_draws(noises, t_end: float):
    rates = {p.rate for p in noises if p is not None}
    if len(rates) > 1:
        raise ParameterError("population: all users need the same noise rate")
    rate = rates.pop()
    n = len(noises)
    length = int(math.ceil(t_end * rate)) + 2
    draws, freqs, phases = np.zeros((length, n)), np.zeros((n, 16)), np.zeros((n, 16))
    for i, p in enumerate(noises):
        if p is not None and (p.white > 0 or p.low > 0):
            # Noisy's own draws (same seed, same numbers): the noise is the profile's.
            draws[:, i], freqs[i], phases[i] = p.draws(t_end)
    white = _column([0.0 if p is None else p.white for p in noises])
    low = _column([0.0 if p is None else p.low for p in noises])
    return white, low, draws, rate, freqs, phases


def drive_torque(u: np.ndarray, omega: np.ndarray, omega_max: np.ndarray | None) -> np.ndarray:
    """τ_user from u (N m) and ω (rad/s): u itself, or `ForceVelocity`'s law (per user ω_max)."""
    if omega_max is None:
        return u
    factor = np.maximum(0.0, 1.0 - omega / omega_max)
    return np.where(u > 0.0, u * factor, u)


class HeldStepper:
    """One exact held-input step for a vector of users (device: I kg m², b N m s, τ_c N m,
    drag k N m s²)."""

    def __init__(self, device, dt: float):
        self.inertia, self.damping, self.friction, self.dt = (
            device.inertia, device.damping, device.friction, float(dt))
        self.drag = device.drag
        self.c = device.damping / device.inertia
        self.decay = math.exp(-self.c * dt)
        self.gain = dt * float(phi(1, -self.c * dt))

    def __call__(self, w: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """ω_k+1 from ω_k (rad/s) and the held τ_k (N m), both (n,)."""
        if self.drag:
            return self._drag_step(w, tau)
        I, tc = self.inertia, self.friction
        if tc == 0.0:
            return self.decay * w + self.gain * (tau / I)
        moving = w != 0.0
        s = np.where(moving, np.sign(w), np.sign(tau))
        a = (tau - tc * s) / I
        w1 = self.decay * w + self.gain * a
        w1[~moving & (np.abs(tau) <= tc)] = 0.0          # stuck, stays stuck
        cross = np.flatnonzero(moving & (s * w1 <= 0.0))
        if cross.size:
            w1[cross] = self._stop_inside(w[cross], tau[cross], s[cross])
        return w1

    def _stop_inside(self, w, tau, s):
        """Users whose slip would reverse within the step: stop at t*, then stick or slip back."""
        I, b, tc, h = self.inertia, self.damping, self.friction, self.dt
        x = np.abs(w) / np.abs(tau - tc * s)
        stop = I * x if b == 0.0 else I / b * np.log1p(b * x)
        rest = np.clip(h - stop, 0.0, h)
        back = np.sign(tau)
        w_after = rest * phi(1, -self.c * rest) * (tau - tc * back) / I
        return np.where((np.abs(tau) <= tc) | (stop >= h), 0.0, w_after)


    def _drag_step(self, w, tau):
        """With drag k > 0: the Riccati forms of `quadratic_drag.slip` per slip stretch, the
        same stop-then-stick-or-slip-back rule as the linear step."""
        I, tc, h = self.inertia, self.friction, self.dt
        beta, alpha = self.damping / I, self.drag / I
        s = np.where(w != 0.0, np.sign(w), np.sign(tau))
        y0, c = np.abs(w), (s * tau - tc) / I
        stop = slip_stop(y0, c, beta, alpha)
        w1 = s * slip(h, y0, c, beta, alpha)[1]
        w1[(w == 0.0) & (np.abs(tau) <= tc)] = 0.0      # at rest, stays at rest
        inside = np.flatnonzero((w != 0.0) & (stop < h))
        if inside.size:
            t_i, back = tau[inside], np.sign(tau[inside])
            rest = h - stop[inside]
            again = slip(rest, 0.0, (np.abs(t_i) - tc) / I, beta, alpha)[1]
            w1[inside] = np.where(np.abs(t_i) <= tc, 0.0, back * again)
        return w1


def run_batch(batch: InputBatch, device, sim, metrics, *, keep_omega: bool = False):
    """Integrate every user of `batch` over sim's grid (held input), feeding `metrics`
    (a `BatchMetrics`) block by block. Returns ω (n_steps + 1, n) if keep_omega, else None."""
    n, h = sim.n_steps, sim.dt
    step = HeldStepper(device, h)
    w = np.zeros(batch.n)
    kept = np.empty((n + 1, batch.n)) if keep_omega else None
    for ka in range(0, n, BLOCK):
        kb = min(ka + BLOCK, n)
        u = batch(np.arange(ka, kb + 1) * h)
        check_input_range(u, *USER_TORQUE_RANGE, "N m")
        omega = np.empty_like(u)
        tau = np.empty_like(u)
        omega[0] = w
        for j in range(kb - ka):
            tau[j] = drive_torque(u[j], w, batch.omega_max)
            w = step(w, tau[j])
            omega[j + 1] = w
        tau[-1] = drive_torque(u[-1], w, batch.omega_max)
        metrics.update(ka, tau, omega)
        if kept is not None:
            kept[ka:kb + 1] = omega
    return kept


class BatchMetrics:
    """Per-user metrics accumulated block by block, as `flywheel_mj.metrics` defines them.

    windows: (R, n, 2) rep windows (s); arrays fed by `update` are time-major (L + 1, n)
    samples k = ka .. ka + L of τ_user (N m) and ω (rad/s), consecutive blocks sharing a sample.
    """

    def __init__(self, windows: np.ndarray, sim, inertia: float):
        self.h, self.inertia = sim.dt, inertia
        self.t = sim.times
        start, end = windows[..., 0], np.minimum(windows[..., 1], self.t[-1])
        last = self.t.size - 1
        self.k0 = np.minimum(np.searchsorted(self.t, start - 1e-12, side="left"), last)
        self.k1 = np.maximum(np.searchsorted(self.t, end + 1e-12, side="right") - 1, self.k0)
        self.valid = start < self.t[-1]
        reps, n = start.shape
        self.rep_power = np.full((reps, n), -np.inf)
        self.rep_omega = np.zeros((reps, n))
        self.w0, self.w1 = np.zeros((reps, n)), np.zeros((reps, n))
        self.power, self.omega_peak = np.full(n, -np.inf), np.zeros(n)
        self.work, self.final = np.zeros(n), np.zeros(n)

    def update(self, ka: int, tau: np.ndarray, omega: np.ndarray) -> None:
        power = tau * omega
        work = np.cumsum(np.concatenate((self.work[None, :], self.h * tau[:-1]
                                         * (0.5 * (omega[1:] + omega[:-1])))), axis=0)
        speed = np.abs(omega)
        kk = np.arange(ka, ka + len(tau))[:, None]
        for r in range(len(self.k0)):
            if self.k0[r].min() >= ka + len(tau) or self.k1[r].max() < ka:
                continue
            inside = (kk >= self.k0[r]) & (kk <= self.k1[r])
            self.rep_power[r] = np.maximum(self.rep_power[r], np.where(inside, power, -np.inf).max(axis=0))
            self.rep_omega[r] = np.maximum(self.rep_omega[r], np.where(inside, speed, 0.0).max(axis=0))
            for k, store in ((self.k0[r], self.w0[r]), (self.k1[r], self.w1[r])):
                sel = np.flatnonzero((k >= ka) & (k < ka + len(tau)))
                store[sel] = work[k[sel] - ka, sel]
        self.power = np.maximum(self.power, power.max(axis=0))
        self.omega_peak = np.maximum(self.omega_peak, speed.max(axis=0))
        self.work, self.final = work[-1], omega[-1]

    @staticmethod
    def columns(reps: int) -> tuple:
        return SESSION_METRICS + tuple(f"rep{r + 1}_{m}" for r in range(reps) for m in REP_METRICS)

    def result(self) -> np.ndarray:
        """(n, len(columns)) metrics; reps that start after the run are NaN."""
        duration = self.t[-1] - self.t[0]
        energy = self.w1 - self.w0
        span = self.t[self.k1] - self.t[self.k0]
        with np.errstate(divide="ignore", invalid="ignore"):
            mean = np.where(span > 0, energy / span, 0.0)
        session = [self.work, self.power, self.work / duration, self.omega_peak, self.final,
                   0.5 * self.inertia * self.omega_peak**2]
        reps = []
        for r in range(len(self.k0)):
            for col in (self.rep_power[r], mean[r], energy[r], self.rep_omega[r]):
                reps.append(np.where(self.valid[r], col, np.nan))
        return np.column_stack(session + reps)


def metric_row(session, inertia: float, reps: int) -> np.ndarray:
    """`BatchMetrics.columns(reps)` from a `flywheel_mj.metrics.SessionMetrics` (NaN for
    missing reps): the same numbers a MuJoCo trajectory gives, for comparison."""
    row = [session.work, session.peak_power, session.mean_power, session.peak_omega,
           session.final_omega, 0.5 * inertia * session.peak_omega**2]
    for r in range(reps):
        rep = session.reps[r] if r < len(session.reps) else None
        row += [np.nan] * 4 if rep is None else [rep.peak_power, rep.mean_power, rep.energy, rep.peak_omega]
    return np.array(row, dtype=float)
