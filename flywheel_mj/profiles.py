"""User input profiles τ_user(t) (N m in rigid mode; N of handle force in strap mode).

A profile is a callable evaluated vectorized at any times: ``profile(t)`` returns an
array of the shape of ``t``. Pulses describe one repetition on its own local time
u = t − start; a `PulseTrain` repeats one pulse at given starts (or as reps + rest).

Each profile also reports its ``breakpoints()`` (times where the value or its first
derivative jumps, which an accurate integrator must not step across) and its rep
``windows()`` (start, end) for the per-rep metrics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .params import ParameterError, check_integer, check_number


#: The seed workout's pulse amplitude, N m: the one home of the number 1.8.
SEED_TORQUE = 1.8
MAX_AMPLITUDE = 1e5  # |τ0| in N m (or N); far above any human, below float trouble


class Pulse:
    """One repetition: ``value(u)`` for local time u in s, zero outside [0, duration)."""

    amplitude: float

    @property
    def duration(self) -> float:
        """Length of the pulse, s (a field of the sine and constant pulses)."""
        raise NotImplementedError

    def value(self, u: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def local_breakpoints(self) -> tuple[float, ...]:
        """Local times where the value or its derivative is discontinuous."""
        return (0.0, self.duration)


@dataclass(frozen=True)
class SinePulse(Pulse):
    """τ = amplitude · sin(π u / duration) for 0 ≤ u ≤ duration (half a sine wave)."""

    amplitude: float = SEED_TORQUE
    duration: float = 2.0

    def __post_init__(self):
        object.__setattr__(self, "amplitude", check_number("amplitude", self.amplitude, -MAX_AMPLITUDE, MAX_AMPLITUDE))
        object.__setattr__(self, "duration", check_number("rep_duration", self.duration, 0.0, 1e4, low_open=True))

    def value(self, u):
        return sine_value(u, self.amplitude, self.duration)


@dataclass(frozen=True)
class ConstantPulse(Pulse):
    """τ = amplitude for 0 ≤ u < duration (a step on, a step off)."""

    amplitude: float = SEED_TORQUE
    duration: float = 2.0

    def __post_init__(self):
        object.__setattr__(self, "amplitude", check_number("amplitude", self.amplitude, -MAX_AMPLITUDE, MAX_AMPLITUDE))
        object.__setattr__(self, "duration", check_number("rep_duration", self.duration, 0.0, 1e5, low_open=True))

    def value(self, u):
        return constant_value(u, self.amplitude, self.duration)


@dataclass(frozen=True)
class TrapezoidPulse(Pulse):
    """Linear rise over `rise` s, `hold` s at amplitude, linear fall over `fall` s."""

    amplitude: float = SEED_TORQUE
    rise: float = 0.4
    hold: float = 1.2
    fall: float = 0.4

    def __post_init__(self):
        object.__setattr__(self, "amplitude", check_number("amplitude", self.amplitude, -MAX_AMPLITUDE, MAX_AMPLITUDE))
        for name in ("rise", "hold", "fall"):
            object.__setattr__(self, name, check_number(name, getattr(self, name), 0.0, 1e4))
        if self.duration <= 0.0:
            raise ParameterError("rise + hold + fall must be > 0 s (got 0)")

    @property
    def duration(self) -> float:
        return self.rise + self.hold + self.fall

    def value(self, u):
        return trapezoid_value(u, self.amplitude, self.rise, self.hold, self.fall)

    def local_breakpoints(self):
        return tuple(sorted({0.0, self.rise, self.rise + self.hold, self.duration}))


PULSES = {"sine": SinePulse, "constant": ConstantPulse, "trapezoid": TrapezoidPulse}


# The pulses' shapes, written once: scalars for one user (the classes above) or arrays that
# broadcast against u for many (`flywheel_mj.studies.fast.InputBatch`). u: local time, s.

def sine_value(u, amplitude, duration) -> np.ndarray:
    """amplitude·sin(π u/duration) on 0 ≤ u ≤ duration, else 0."""
    u = np.asarray(u, dtype=float)
    inside = (u >= 0.0) & (u <= duration)
    return np.where(inside, amplitude * np.sin(np.pi * np.clip(u, 0.0, duration) / duration), 0.0)


def constant_value(u, amplitude, duration) -> np.ndarray:
    """amplitude on 0 ≤ u < duration, else 0."""
    u = np.asarray(u, dtype=float)
    return np.where((u >= 0.0) & (u < duration), amplitude, 0.0)


def trapezoid_value(u, amplitude, rise, hold, fall) -> np.ndarray:
    """A linear rise over `rise` s, `hold` s at amplitude, a linear fall over `fall` s (a
    zero rise or fall is a step)."""
    u = np.asarray(u, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(np.asarray(rise) > 0, np.clip(u / rise, 0.0, 1.0), (u >= 0.0).astype(float))
        down = np.where(np.asarray(fall) > 0, np.clip((rise + hold + fall - u) / fall, 0.0, 1.0),
                        (u < rise + hold).astype(float))
    inside = (u >= 0.0) & (u < rise + hold + fall)
    return np.where(inside, amplitude * np.minimum(up, down), 0.0)


@dataclass(frozen=True)
class PulseTrain:
    """A pulse repeated at the given start times (s); zero between reps.

    Reps may not overlap: starts must be ≥ 0, increasing, and each at least one
    pulse duration after the one before.
    """

    pulse: Pulse
    starts: tuple[float, ...] = (0.0, 2.5, 5.0)
    #: Amplitude factor of each rep (per-rep fatigue); empty: all 1.
    scales: tuple[float, ...] = ()

    def __post_init__(self):
        starts = tuple(check_number("rep_starts", s, 0.0, 1e7) for s in self.starts)
        if self.scales and len(self.scales) != len(starts):
            raise ParameterError(f"scales must give one factor per rep ({len(starts)}), got {len(self.scales)}")
        object.__setattr__(self, "scales", tuple(check_number("scales", x, 0.0, 1e3) for x in self.scales))
        for a, b in zip(starts, starts[1:]):
            if b < a + self.pulse.duration - 1e-12:
                raise ParameterError(
                    f"rep_starts must be increasing and at least rep_duration = "
                    f"{self.pulse.duration:g} s apart (got {a:g} then {b:g})")
        object.__setattr__(self, "starts", starts)

    def fatigued(self, per_rep: float) -> "PulseTrain":
        """The same train with rep i's amplitude times (1 − per_rep)^i (i from 0)."""
        per_rep = check_number("fatigue_per_rep", per_rep, 0.0, 1.0)
        base = self.scales or (1.0,) * len(self.starts)
        return PulseTrain(self.pulse, self.starts,
                          tuple(b * (1.0 - per_rep) ** i for i, b in enumerate(base)))

    @classmethod
    def from_reps(cls, pulse: Pulse, reps: int, rest: float, first: float = 0.0) -> "PulseTrain":
        """`reps` pulses, each followed by `rest` seconds, the first at `first` s."""
        reps = check_integer("reps", reps, 0, 100_000)
        rest = check_number("rest", rest, 0.0, 1e6)
        period = pulse.duration + rest
        return cls(pulse, tuple(first + i * period for i in range(int(reps))))

    def __call__(self, t) -> np.ndarray:
        """τ_user at times t (s), any shape; returns float array of that shape."""
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        if t.size == 0:
            return out
        # a pulse is 0 outside [s, s + duration]: the reps that no t reaches add nothing
        lo, hi, length = float(np.min(t)), float(np.max(t)), self.pulse.duration
        scales = self.scales or (1.0,) * len(self.starts)
        for s, scale in zip(self.starts, scales):
            if hi < s or lo > s + length:
                continue
            out = out + scale * self.pulse.value(t - s)
        return out

    def breakpoints(self) -> tuple[float, ...]:
        """Sorted times (s) where τ_user or dτ/dt is discontinuous."""
        return tuple(sorted({s + u for s in self.starts for u in self.pulse.local_breakpoints()}))

    def windows(self) -> tuple[tuple[float, float], ...]:
        """(start, end) of each rep, s."""
        return tuple((s, s + self.pulse.duration) for s in self.starts)


def zero_profile() -> PulseTrain:
    """No input at all."""
    return PulseTrain(ConstantPulse(0.0, 1.0), ())


def seed_workout() -> PulseTrain:
    """The seed workout: three 2 s sine pulses of 1.8 N m starting at 0, 2.5 and 5 s."""
    return PulseTrain(SinePulse(SEED_TORQUE, 2.0), (0.0, 2.5, 5.0))


def make_profile(kind: str = "sine", *, amplitude: float = SEED_TORQUE, rep_duration: float = 2.0,
                 rep_starts: Sequence[float] | None = None, reps: int | None = None,
                 rest: float | None = None, rise: float | None = None,
                 fall: float | None = None) -> PulseTrain:
    """Build a pulse train from the workout keys of the config/CLI.

    Either `rep_starts` (s) or `reps` + `rest` (s); default the seed's starts.
    For `trapezoid`, `rise` and `fall` default to 20% of `rep_duration` each and
    the hold is what remains.
    """
    if kind not in PULSES:
        raise ParameterError(f"profile must be one of {', '.join(PULSES)}, csv (with profile_file) (got {kind!r})")
    if kind == "trapezoid":
        d = check_number("rep_duration", rep_duration, 0.0, 1e4, low_open=True)
        rise = 0.2 * d if rise is None else check_number("rise", rise, 0.0, d)
        fall = 0.2 * d if fall is None else check_number("fall", fall, 0.0, d)
        if rise + fall > d:
            raise ParameterError(f"rise + fall must be ≤ rep_duration = {d:g} s (got {rise + fall:g})")
        pulse: Pulse = TrapezoidPulse(amplitude, rise, d - rise - fall, fall)
    else:
        if rise is not None or fall is not None:
            raise ParameterError(f"rise and fall apply only to profile = trapezoid (got profile = {kind})")
        pulse = PULSES[kind](amplitude, rep_duration)
    if rep_starts is not None and (reps is not None or rest is not None):
        raise ParameterError("give either rep_starts or reps + rest, not both")
    if reps is not None or rest is not None:
        return PulseTrain.from_reps(pulse, 3 if reps is None else reps, 0.5 if rest is None else rest)
    if rep_starts is None:
        rep_starts = (0.0, 2.5, 5.0)
    if isinstance(rep_starts, (str, bytes)) or not hasattr(rep_starts, "__iter__"):
        raise ParameterError(f"rep_starts must be a list of times in s (got {rep_starts!r})")
    return PulseTrain(pulse, tuple(rep_starts))
