"""Realistic users: fatigue, braking, noise, measured profiles and a force-velocity drive.

Everything here wraps or combines profiles (callables u(t) with ``breakpoints()`` and
``windows()``, see `flywheel_mj.profiles`); the force-velocity drive is the one closed-loop
input: its torque depends on the wheel's speed, ``torque_at(t, ω)``.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .params import ParameterError, check_integer, check_number
from .profiles import PulseTrain, SinePulse


def _delegate_windows(base):
    return base.windows() if hasattr(base, "windows") else ()


def _delegate_breakpoints(base):
    return tuple(base.breakpoints()) if hasattr(base, "breakpoints") else ()


def fatigue_level(t, windows, rate, recovery) -> np.ndarray:
    """The fatigue state f(t) of `FatigueState`: df/dt = rate·(1 − f) inside the windows
    (start, end), −recovery·f outside, f(0) = 0; exact, piecewise exponential. Written once
    for one user (scalars, t of any shape) and for many (t as a column (L, 1), each start,
    end, rate and recovery a row (1, n): f is then (L, n))."""
    t = np.asarray(t, dtype=float)
    f = np.zeros_like(t)
    level, clock = 0.0, 0.0  # f at time `clock` (per user)
    for start, end in windows:
        rest = (t >= clock) & (t < start)
        f = np.where(rest, level * np.exp(-recovery * (t - clock)), f)
        level = level * np.exp(-recovery * (start - clock))
        work = (t >= start) & (t < end)
        f = np.where(work, 1.0 - (1.0 - level) * np.exp(-rate * (t - start)), f)
        level = 1.0 - (1.0 - level) * np.exp(-rate * (end - start))
        clock = end
    return np.where(t >= clock, level * np.exp(-recovery * (t - clock)), f)


def noise_value(t, white_std, low_std, draws, rate, freqs, phases) -> np.ndarray:
    """The noise of `Noisy` before its rep-window mask, N m: `white_std` times the white
    draws (on the grid k/rate Hz) interpolated linearly, plus `low_std`·√(2/16) times 16
    cosines. Written once for one user (draws (m,), freqs and phases (16,), t any shape)
    and for many (draws (m, n), freqs and phases (n, 16), the stds (1, n), t 1-D: (L, n))."""
    t = np.asarray(t, dtype=float)
    draws = np.asarray(draws, dtype=float)
    grid = np.arange(draws.shape[0]) / rate
    j = np.clip(np.searchsorted(grid, t, side="right") - 1, 0, grid.size - 2)
    lo, hi = draws[j], draws[j + 1]
    step, offset = grid[j + 1] - grid[j], t - grid[j]
    if draws.ndim == 2:
        step, offset, on = step[:, None], offset[:, None], (t == grid[j])[:, None]
    else:
        on = t == grid[j]
    out = white_std * np.where(on, lo, (hi - lo) / step * offset + lo)
    if np.any(np.asarray(low_std) > 0):
        phase = (2 * math.pi * freqs * t[..., None] + phases if draws.ndim == 1 else
                 2 * math.pi * np.asarray(freqs)[None] * t[:, None, None] + np.asarray(phases)[None])
        out = out + low_std * math.sqrt(2.0 / 16) * np.cos(phase).sum(axis=-1)
    return out


@dataclass(frozen=True)
class FatigueState:
    """u_eff(t) = u(t)·(1 − f(t)) with a first-order fatigue state f ∈ [0, 1).

    df/dt = rate·(1 − f) during reps (work) and −recovery·f between them (rest), f(0) = 0:
    exponential approach to 1 while working, decay to 0 while resting (1/s rates). The
    schedule is known, so f is exact and piecewise exponential.
    """

    base: PulseTrain
    rate: float = 0.1       #: 1/s
    recovery: float = 0.05  #: 1/s

    def __post_init__(self):
        object.__setattr__(self, "rate", check_number("fatigue_rate", self.rate, 0.0, 1e3))
        object.__setattr__(self, "recovery", check_number("recovery_rate", self.recovery, 0.0, 1e3))

    def fatigue(self, t) -> np.ndarray:
        """f(t), dimensionless, any shape of t (s)."""
        return fatigue_level(t, self.base.windows(), self.rate, self.recovery)

    def __call__(self, t) -> np.ndarray:
        return np.asarray(self.base(t)) * (1.0 - self.fatigue(t))

    def breakpoints(self):
        return _delegate_breakpoints(self.base)

    def windows(self):
        return _delegate_windows(self.base)


@dataclass(frozen=True)
class WithBraking:
    """A pull followed by a braking phase: after each rep of `base`, a negative half-sine
    of magnitude `amplitude` (N m, ≥ 0) lasting `duration` s. Open loop: a brake that
    outlasts the wheel's motion turns it backwards, as a real user pushing would."""

    base: PulseTrain
    amplitude: float = 0.5
    duration: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "amplitude", check_number("brake_amplitude", self.amplitude, 0.0, 1e5))
        object.__setattr__(self, "duration", check_number("brake_duration", self.duration, 0.0, 1e4, low_open=True))
        ends = [e for _, e in self.base.windows()]
        starts = [s for s, _ in self.base.windows()][1:]
        for end, nxt in zip(ends, starts):
            if end + self.duration > nxt + 1e-12:
                raise ParameterError(f"brake_duration must end before the next rep (≤ {nxt - end:g} s, "
                                     f"got {self.duration:g})")

    @property
    def brakes(self) -> PulseTrain:
        return PulseTrain(SinePulse(-self.amplitude, self.duration), tuple(e for _, e in self.base.windows()))

    def __call__(self, t) -> np.ndarray:
        return np.asarray(self.base(t)) + self.brakes(t)

    def breakpoints(self):
        return tuple(sorted(set(_delegate_breakpoints(self.base)) | set(self.brakes.breakpoints())))

    def windows(self):
        """Each rep spans its pull and its braking phase."""
        return tuple((s, e + self.duration) for s, e in self.base.windows())


@dataclass(frozen=True)
class Noisy:
    """u(t) + noise during the reps: white Gaussian (std `white`, N m, drawn at `rate` Hz
    and interpolated linearly) plus a low-frequency part (std `low`, N m): a sum of 16
    cosines of random phase with frequencies uniform in (0, `bandwidth`] Hz. The same
    `seed` gives the same noise. The white part's samples are kinks: `breakpoints`
    lists them, so an accurate integrator never steps over one."""

    base: Callable[..., Any]
    white: float = 0.0
    low: float = 0.0
    bandwidth: float = 0.5
    seed: int = 0
    rate: float = 100.0

    def __post_init__(self):
        object.__setattr__(self, "white", check_number("noise_std", self.white, 0.0, 1e4))
        object.__setattr__(self, "low", check_number("noise_lf_std", self.low, 0.0, 1e4))
        object.__setattr__(self, "bandwidth", check_number("noise_bandwidth", self.bandwidth, 0.0, 1e3, low_open=True))
        object.__setattr__(self, "rate", check_number("noise_rate", self.rate, 0.0, 1e5, low_open=True))
        check_integer("noise_seed", self.seed, 0)

    def draws(self, t_end: float):
        """White samples on the grid k/rate up to t_end, and the cosines' frequencies and
        phases; a prefix of the same sequence whatever t_end (so u(t) does not depend on
        how far it is evaluated)."""
        white = np.random.default_rng([self.seed, 1]).standard_normal(int(math.ceil(t_end * self.rate)) + 2)
        rng = np.random.default_rng([self.seed, 2])
        freqs = self.bandwidth * (1.0 - rng.random(16))  # uniform in (0, bandwidth]
        return white, freqs, rng.uniform(0.0, 2 * math.pi, 16)

    def noise(self, t) -> np.ndarray:
        """The noise alone at t (s), before the rep-window mask, N m."""
        t = np.asarray(t, dtype=float)
        white, freqs, phases = self.draws(float(np.max(t)) if t.size else 0.0)
        return noise_value(t, self.white, self.low, white, self.rate, freqs, phases)

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        inside = np.zeros(t.shape, dtype=bool)
        for a, b in _delegate_windows(self.base):
            inside |= (t >= a) & (t < b)
        return np.asarray(self.base(t)) + np.where(inside, self.noise(t), 0.0)

    def breakpoints(self):
        wins = _delegate_windows(self.base)
        kinks = set(_delegate_breakpoints(self.base))
        if self.white > 0:
            for a, b in wins:
                kinks.update(np.arange(math.ceil(a * self.rate), math.floor(b * self.rate) + 1) / self.rate)
        return tuple(sorted(kinks))

    def windows(self):
        return _delegate_windows(self.base)


_UNIT = re.compile(r"^\s*([A-Za-z_][A-Za-z_0-9]*)\s*(?:[\[(]\s*([^\])]*)\s*[\])])?\s*$")


@dataclass(frozen=True)
class Tabulated:
    """A measured profile: u(t) interpolated linearly between samples, zero outside.

    `windows` are the spans where |u| > 0 (each a rep)."""

    times: tuple
    values: tuple
    unit: str = "N m"

    def __post_init__(self):
        t, v = np.asarray(self.times, float), np.asarray(self.values, float)
        if t.ndim != 1 or t.size < 2 or t.shape != v.shape:
            raise ParameterError("profile_file: needs at least 2 rows of (time, value)")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ParameterError("profile_file: non-finite time or value")
        if np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0)) + 1
            raise ParameterError(f"profile_file: time must increase strictly (row {k + 1}: {t[k]:g} s)")
        if t[0] < 0:
            raise ParameterError(f"profile_file: time must be ≥ 0 s (got {t[0]:g})")

    def __call__(self, t) -> np.ndarray:
        return np.interp(np.asarray(t, float), self.times, self.values, left=0.0, right=0.0)

    def breakpoints(self):
        return tuple(float(x) for x in self.times)

    def windows(self):
        v = np.abs(np.asarray(self.values)) > 0
        t = np.asarray(self.times)
        edges = np.flatnonzero(np.diff(np.concatenate(([0], v.astype(int), [0]))))
        return tuple((float(t[max(a - 1, 0)]), float(t[min(b, len(t) - 1)])) for a, b in zip(edges[::2], edges[1::2]))


#: Header names of a profile CSV's columns (case-insensitive): the time, and the value
#: by the unit it is in (torque N m, or the strap's force N).
PROFILE_TIME_NAMES = ("t", "time")
PROFILE_VALUE_NAMES = {"N m": ("tau", "tau_user", "torque", "u"), "N": ("f", "f_user", "force", "u")}


def read_profile_csv(path: str | Path, *, unit: str = "N m") -> Tabulated:
    """Read a profile CSV (UTF-8, a byte-order mark allowed; ``#`` lines are comments).

    Columns by header name, in any order: the time ``t`` or ``time`` (s) and the value
    (in `unit`): the one other column, or with more columns the one named ``tau``,
    ``tau_user``, ``torque`` (N m) or ``F``, ``F_user``, ``force`` (N). A unit may
    follow a name in brackets or parentheses, ``t [s], tau [N m]``: it must then be s
    and `unit`. Missing or non-numeric cells, unsorted time: ParameterError."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ParameterError(f"profile_file: file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ParameterError(f"profile_file: cannot read {path}: {err}") from None
    rows = [r for r in csv.reader(text.splitlines()) if r and not r[0].lstrip().startswith("#")]
    if len(rows) < 3 or len(rows[0]) < 2:
        raise ParameterError(f"profile_file: {path} needs a header and at least 2 rows of time, value")
    matches = [_UNIT.match(h) for h in rows[0]]
    head = [m for m in matches if m is not None]
    if len(head) < len(matches):
        raise ParameterError(f"profile_file: bad header {rows[0]} (expected e.g. 't [s], tau [N m]')")
    names = [m.group(1).lower() for m in head]
    it = _profile_column(names, PROFILE_TIME_NAMES, path, "time")
    others = [i for i in range(len(names)) if i != it]
    iv = others[0] if len(others) == 1 else _profile_column(
        names, PROFILE_VALUE_NAMES.get(unit, ()), path, f"value ({unit})")
    t_unit, v_unit = head[it].group(2), head[iv].group(2)
    if t_unit not in (None, "s"):
        raise ParameterError(f"profile_file: time must be in s (header says {t_unit!r})")
    if v_unit not in (None, unit):
        raise ParameterError(f"profile_file: values must be in {unit} (header says {v_unit!r})")
    times, values = [], []
    for i, row in enumerate(rows[1:], start=2):
        if max(it, iv) >= len(row) or not row[it].strip() or not row[iv].strip():
            raise ParameterError(f"profile_file: missing cell in row {i} of {path}")
        try:
            times.append(float(row[it]))
            values.append(float(row[iv]))
        except ValueError:
            raise ParameterError(f"profile_file: non-numeric cell in row {i} of {path}: "
                                 f"{[row[it], row[iv]]}") from None
    return Tabulated(tuple(times), tuple(values), unit)


def _profile_column(names, accepted, path, what: str) -> int:
    hits = [i for i, n in enumerate(names) if n in accepted]
    if len(hits) != 1:
        got = "none" if not hits else "several"
        raise ParameterError(f"profile_file: {path} needs one {what} column named one of "
                             f"{', '.join(accepted)} (found {got} in {names})")
    return hits[0]


def force_velocity(u, omega, omega_max) -> np.ndarray:
    """The force-velocity law (in Python; the `flywheel.input` plugin evaluates it in the
    engine): τ = u·max(0, 1 − ω/ω_max) while pulling (u > 0), u itself while braking; u in
    N m, ω and ω_max in rad/s, broadcast (ω_max per user in the vectorized population)."""
    u = np.asarray(u, dtype=float)
    factor = np.maximum(0.0, 1.0 - np.asarray(omega, dtype=float) / omega_max)
    return np.where(u > 0.0, u * factor, u)


@dataclass(frozen=True)
class ForceVelocity:
    """A user whose torque falls with the wheel's speed (Hill's linear force-velocity
    relation in its simplest form): τ(t, ω) = u(t)·max(0, 1 − ω/ω_max) while pulling
    (u > 0), with u(t) the torque the user would give at ω = 0 and `omega_max` (rad/s)
    the speed at which the user can no longer push; braking (u ≤ 0) is left as u(t).
    Closed loop: the simulation must evaluate it from the state, at every stage."""

    base: Callable[..., Any]
    omega_max: float = 30.0

    def __post_init__(self):
        object.__setattr__(self, "omega_max", check_number("omega_max", self.omega_max, 0.0, 1e5, low_open=True))

    def torque_at(self, t, omega) -> np.ndarray:
        """τ_user (N m) at times t (s) and wheel speeds omega (rad/s), broadcast."""
        return force_velocity(self.base(t), omega, self.omega_max)

    def breakpoints(self):
        return _delegate_breakpoints(self.base)

    def windows(self):
        return _delegate_windows(self.base)
