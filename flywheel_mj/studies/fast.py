"""The vectorized rigid-device path over many users (NumPy), exact for held input.

A batch of users shares one device (I, b, τ_c) and one time grid t_k = k·h; each user has
its own input, built by `flywheel_mj.workout.build_profile` and evaluated here vectorized
across users (`InputBatch`), and optionally the force-velocity drive.

Integration, held input (the population's convention, as ``input = "held"`` in the
driver): over each step [t_k, t_k+1) the user torque τ_k is constant, τ_k = u(t_k) (with
the drive, τ_k = u_k·max(0, 1 − ω_k/ω_max) while u_k > 0, from the state at t_k), and the
step is `flywheel_mj.reference.held_step.HeldStep`, the exact stick-slip step (with drag
too) that the held reference (`flywheel_mj.reference.solve(input="held")`) takes for one
user: the same code, so the fast path is the reference's solution of the same input.
Metrics are `flywheel_mj.metrics.BatchMetrics` (power τ_user(t_k)·ω_k, work
Σ h·τ_k·(ω_k + ω_k+1)/2), the definitions `session_metrics` applies to a MuJoCo run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..effort import (FatigueState, ForceVelocity, Noisy, force_velocity, Tabulated, WithBraking, fatigue_level,
                      noise_value)
from ..params import USER_TORQUE_RANGE, ParameterError, check_input_range
from ..profiles import (ConstantPulse, PulseTrain, SinePulse, TrapezoidPulse, constant_value,
                        sine_value, trapezoid_value)
from ..reference.held_step import HeldStep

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
    """τ_user from u (N m) and ω (rad/s): u itself, or the force-velocity law
    (`effort.force_velocity`, per user ω_max)."""
    return u if omega_max is None else force_velocity(u, omega, omega_max)


def run_batch(batch: InputBatch, device, sim, metrics, *, keep_omega: bool = False):
    """Integrate every user of `batch` over sim's grid (held input), feeding `metrics`
    (a `flywheel_mj.metrics.BatchMetrics`) block by block. Returns ω (n_steps + 1, n) if keep_omega, else None."""
    n, h = sim.n_steps, sim.dt
    step = HeldStep.of(device, h)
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
            w = step(w, tau[j], angle=False).omega
            omega[j + 1] = w
        tau[-1] = drive_torque(u[-1], w, batch.omega_max)
        metrics.update(ka, tau, omega)
        if kept is not None:
            kept[ka:kb + 1] = omega
    return kept
