"""Reading and cleaning a flywheel's impulse stream (a magnet, Hall or encoder tick per
fraction of a turn): times, angles, missed and doubled impulses, pauses.

Input, either of:

- a file of intervals, one per line in seconds, no header: the time between two
  consecutive impulses (the format open-source rowing monitors record); the first
  impulse is at t = 0;
- a CSV file with a header row and an impulse-time column ``t_impulse`` (s, or a unit
  in the header: ``t_impulse [ms]``), one impulse per row.

With N impulses per revolution (``--impulses-per-rev``, or ``--counts-per-rev`` for an
encoder) impulse n is at the wheel angle θ = 2πn/N plus the offset of its magnet
(n mod N), which a real wheel has (magnets are not placed exactly). Over one
revolution the offsets cancel: the per-revolution speed ω̄ = 2π/(t_{n+N} − t_n)
(`Impulses.revolution_speed`) has no magnet-spacing error; the fit estimates the N − 1
offsets themselves (`flywheel_mj.fit.segments`).

Cleaning (`clean`), against the median interval of the 2N + 1 around each one
(at least 5):

- a doubled impulse (a bounce of the sensor: an interval under half the median whose
  merger with the next interval, or else the previous one, makes one median interval
  within 25%) is dropped: the later impulse of the close pair, since a bounce follows
  the true edge;
- a missed impulse (an interval k = 2 or 3 times both of its neighbours, within 25%)
  leaves a gap of k − 1 in the impulse count: the angle stays right, no time is made up;
- any other interval over 3.5 medians is a pause: no segment spans it.

Bad input raises ParameterError with one line: an empty file, a line that is not a
number, a zero or negative interval, times that do not increase, a single impulse,
or an N that the impulse spacing does not fit (`check_pattern`: the spacing repeats
every P impulses and P does not divide N, or, for magnets, P < N: hand-placed magnets
repeat their spacing error once per revolution). With no pattern the count cannot be
checked, and `count_check` says so.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..params import ParameterError, check_number
from .data import HEADER, unit_factor

#: Cleaning thresholds, in units of the local median interval (module docstring).
DOUBLED_BELOW, MISSED_TOLERANCE, PAUSE_ABOVE = 0.5, 0.25, 3.5


@dataclass(frozen=True, eq=False)
class Impulses:
    """A cleaned impulse stream. Arrays (n,): t (s, from the first impulse), count
    (impulse number: the angle is 2π·count/per_rev, gaps are missed impulses) and run
    (0, 1, ... counting the pauses before each impulse)."""

    t: np.ndarray
    count: np.ndarray
    run: np.ndarray
    per_rev: int
    source: str = "<arrays>"
    option: str = "--impulses-per-rev"
    missed: tuple = ()            #: impulse counts with no time (missed impulses)
    doubled: tuple = ()           #: times of the dropped spurious impulses, s
    pauses: tuple = ()            #: (start, end) of each pause, s
    pattern_period: int | None = None   #: the impulse spacing repeats every this many impulses
    notes: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.t.size)

    @property
    def angle(self) -> np.ndarray:
        """Wheel angle of each impulse without the magnet offsets, rad."""
        return self.count * (2.0 * math.pi / self.per_rev)

    @property
    def magnet(self) -> np.ndarray:
        """Which of the per_rev magnets (or encoder slots) made each impulse: count mod per_rev."""
        return self.count % self.per_rev

    def revolution_speed(self):
        """Per-revolution speed: (t_mid s, omega rad/s, i) for each impulse i whose impulse
        one revolution later (count + per_rev, same run) was recorded: ω̄ = 2π/(t_j − t_i)
        at t_mid = (t_i + t_j)/2, free of magnet-spacing error. Computed once per stream."""
        cached = self.__dict__.get("_revolution_speed")
        if cached is None:
            cached = self._revolution_speed()
            object.__setattr__(self, "_revolution_speed", cached)
        return cached

    def _revolution_speed(self):
        j = np.searchsorted(self.count, self.count + self.per_rev)
        ok = j < self.n
        j = np.where(ok, j, 0)
        ok &= (self.count[j] == self.count + self.per_rev) & (self.run[j] == self.run)
        i = np.flatnonzero(ok)
        j = j[i]
        return 0.5 * (self.t[i] + self.t[j]), 2.0 * math.pi / (self.t[j] - self.t[i]), i

    def summary(self) -> dict:
        return {"file": self.source, "impulses": self.n, "per_rev": self.per_rev,
                "missed": len(self.missed), "doubled": len(self.doubled), "pauses": len(self.pauses),
                "pattern_period": self.pattern_period, "count_check": count_check(self),
                "duration_s": float(self.t[-1] - self.t[0]),
                **self.notes}


def check_per_rev(value, option: str = "--impulses-per-rev") -> int:
    """The impulses (or encoder counts) per revolution: an integer ≥ 1."""
    number = check_number(option, value, 1.0, 1e6)
    if number != int(number):
        raise ParameterError(f"{option} must be a whole number of impulses per revolution (got {value!r})")
    return int(number)


def read_impulse_times(path: str | Path) -> tuple[np.ndarray, str]:
    """Impulse times (s, the first at 0) from an interval file or a t_impulse CSV, checked."""
    path = Path(path)
    try:
        with open(path, newline="") as f:
            lines = [(k + 1, s.strip()) for k, s in enumerate(f.read().splitlines())]
    except FileNotFoundError:
        raise ParameterError(f"impulses: file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ParameterError(f"impulses: cannot read {path}: {err}") from None
    lines = [(k, s) for k, s in lines if s and not s.startswith("#")]
    if not lines:
        raise ParameterError(f"impulses {path}: empty file (expected one interval per line, in s, "
                             "or a CSV with a t_impulse column)")
    first = lines[0][1]
    if _is_number(first):
        values = []
        for k, s in lines:
            try:
                v = float(s)
            except ValueError:
                raise ParameterError(f"impulses {path}: line {k} is not a number ({s!r}); an interval "
                                     "file has one interval per line, in s") from None
            if not math.isfinite(v) or v <= 0:
                raise ParameterError(f"impulses {path}: line {k}: interval {s} s; intervals must be "
                                     "finite and > 0 s")
            values.append(v)
        t = np.concatenate(([0.0], np.cumsum(values)))
        kind = "intervals"
    else:
        t = _read_impulse_csv(path, lines)
        kind = "t_impulse"
    if t.size < 2:
        raise ParameterError(f"impulses {path}: a single impulse; need at least two to time an interval")
    return t, kind


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _name_and_unit(h: str) -> tuple[str, str | None]:
    """(name in lower case, unit or None) of a header cell such as ``t_impulse [s]``."""
    m = HEADER.match(h)
    return (m.group(1).lower(), m.group(2)) if m else (h.strip().lower(), None)


def _read_impulse_csv(path: Path, lines) -> np.ndarray:
    rows = list(csv.reader([s for _, s in lines]))
    header = rows[0]
    names = [_name_and_unit(h) for h in header]
    col = [i for i, (n, _) in enumerate(names) if n == "t_impulse"]
    if not col:
        raise ParameterError(f"impulses {path}: line {lines[0][0]} is not a number ({lines[0][1]!r}) nor a "
                             "header with a t_impulse column")
    i = col[0]
    factor = unit_factor("t", header[i], names[i][1])
    values: list[float] = []
    for (k, _), row in zip(lines[1:], rows[1:]):
        cell = row[i].strip() if i < len(row) else ""
        try:
            v = float(cell) * factor
        except ValueError:
            raise ParameterError(f"impulses {path}: line {k}, column t_impulse: not a number ({cell!r})") from None
        if not math.isfinite(v):
            raise ParameterError(f"impulses {path}: line {k}, column t_impulse: {cell} is not finite")
        if values and v <= values[-1]:
            raise ParameterError(f"impulses {path}: line {k}: t_impulse = {cell} s does not follow "
                                 f"{values[-1]:g} s; impulse times must increase strictly")
        values.append(v)
    if not values:
        raise ParameterError(f"impulses {path}: no impulse rows after the header")
    return np.asarray(values) - values[0]


def local_median(x: np.ndarray, half: int) -> np.ndarray:
    """Median of x over the centered window of 2·half + 1 samples (shorter at the ends)."""
    from numpy.lib.stride_tricks import sliding_window_view
    pad = np.pad(x.astype(float), half, mode="constant", constant_values=np.nan)
    return np.nanmedian(sliding_window_view(pad, 2 * half + 1), axis=1)


def clean(t: np.ndarray, per_rev: int):
    """Drop doubled impulses, count missed ones, find pauses (module docstring).

    Returns (t, count, run, missed counts, doubled times, pauses)."""
    t = np.asarray(t, float)
    half = max(per_rev, 2)
    doubled = []
    keep = np.ones(t.size, bool)
    dt = np.diff(t)
    ref = local_median(dt, half)
    for i in np.flatnonzero(dt < DOUBLED_BELOW * ref):
        if not (keep[i] and keep[i + 1]):
            continue
        # a bounce follows the true edge: drop the later impulse of the close pair when
        # that merger gives one median interval, else the earlier one
        for j, s in ((i + 1, dt[i] + (dt[i + 1] if i + 1 < dt.size else np.inf)),
                     (i, dt[i] + (dt[i - 1] if i > 0 else np.inf))):
            if abs(s / ref[i] - 1.0) < MISSED_TOLERANCE:
                keep[j] = False
                doubled.append(float(t[j]))
                break
    t = t[keep]
    dt = np.diff(t)
    ref = local_median(dt, half)
    steps = np.ones(dt.size, int)
    pauses, run = [], np.zeros(t.size, int)
    prev = np.concatenate(([np.nan], dt[:-1]))
    nxt = np.concatenate((dt[1:], [np.nan]))
    for i in np.flatnonzero(dt > 1.5 * ref):
        k = int(round(dt[i] / ref[i]))
        if k in (2, 3) and all(abs(dt[i] / (k * d) - 1.0) < MISSED_TOLERANCE for d in (prev[i], nxt[i])):
            steps[i] = k
        elif dt[i] > PAUSE_ABOVE * ref[i]:
            pauses.append((float(t[i]), float(t[i + 1])))
            run[i + 1:] += 1
    count = np.concatenate(([0], np.cumsum(steps)))
    missed = tuple(int(c) for i in np.flatnonzero(steps > 1) for c in range(count[i] + 1, count[i + 1]))
    return t, count, run, missed, tuple(doubled), tuple(pauses)


def check_pattern(t, count, run, per_rev: int, option: str, source: str) -> int | None:
    """The period P of the impulse spacing, checked against per_rev (ParameterError unless
    P divides per_rev); None when the spacing shows no significant pattern.

    The second difference of log(interval) between consecutive impulses removes the smooth
    change of speed to second order and keeps the magnets' pattern: for each candidate
    period p = 2..12 the share R(p) of its variance explained by the mean of each phase
    (count mod p). P is the smallest p with R(p) ≥ 0.8·max R, if that is significant
    (F-test p-value < 1e-9) and R(P) > 0.05."""
    from scipy import special   # the F distribution's tail; scipy.stats takes ~1 s to import
    dt = np.diff(t)
    ok = (np.diff(count) == 1) & (np.diff(run) == 0)
    x = np.log(dt)
    y = x[2:] - 2 * x[1:-1] + x[:-2]
    good = ok[2:] & ok[1:-1] & ok[:-2]
    y, phase0 = y[good], count[1:-2][good]
    if y.size < 50:
        return None
    y = y - y.mean()
    total = float(y @ y)
    if total <= 0:
        return None
    def explained(p):
        ph = phase0 % p
        sums = np.bincount(ph, weights=y, minlength=p)
        nums = np.bincount(ph, minlength=p)
        return float(np.sum(sums ** 2 / np.maximum(nums, 1)) / total)
    share = {p: explained(p) for p in range(2, 13)}
    top = max(share.values())
    P = min(p for p, r in share.items() if r >= 0.8 * top)
    r = share[P]
    F = (r / (P - 1)) / max((1 - r) / (y.size - P), 1e-300)
    if r <= 0.05 or special.fdtrc(P - 1, y.size - P, F) > 1e-9:
        return None
    if per_rev % P:
        raise ParameterError(f"{option} {per_rev} does not fit {source}: the impulse spacing repeats every "
                             f"{P} impulses ({r:.0%} of its variation), so the impulses per revolution "
                             f"must be a multiple of {P}")
    if option == "--impulses-per-rev":
        # hand-placed magnets repeat their spacing error once per revolution: the N-periodic
        # means must explain significantly more than those of any divisor of N (else the
        # wheel has fewer magnets), and no multiple of N significantly more than N's (else
        # more); nested F-tests at the same threshold
        def better(q, d):
            rq, rd = explained(q), explained(d)
            F = ((rq - rd) / (q - d)) / max((1 - rq) / (y.size - q), 1e-300)
            return rq > rd and special.fdtrc(q - d, y.size - q, F) < 1e-9
        # (fewer: N's means add no significant share to d's, and under 1% of the variation: a
        # short stream may lack the power to show a small N-periodic part)
        fewer = [d for d in range(P, per_rev) if per_rev % d == 0 and d % P == 0 and not better(per_rev, d)
                 and explained(per_rev) - explained(d) < 0.01]
        if fewer:
            raise ParameterError(f"{option} {per_rev} does not fit {source}: the impulse spacing repeats every "
                                 f"{fewer[0]} impulses ({explained(fewer[0]):.0%} of its variation), so the wheel "
                                 f"has {fewer[0]} magnets, not {per_rev} (use --counts-per-rev for an encoder of "
                                 "regular slots)")
        more = [m for m in range(2 * per_rev, 13, per_rev) if better(m, per_rev)]
        if more:
            raise ParameterError(f"{option} {per_rev} does not fit {source}: the impulse spacing repeats every "
                                 f"{more[0]} impulses ({explained(more[0]):.0%} of its variation against "
                                 f"{explained(per_rev):.0%} for {per_rev}), so the wheel has {more[0]} magnets, "
                                 f"not {per_rev}")
        return per_rev
    return P


def count_check(imp: "Impulses") -> str:
    """In words, whether the stream's own spacing pattern confirms its impulses per revolution."""
    if imp.pattern_period is None and imp.per_rev == 1:
        return (f"{imp.option} 1 could not be checked: with one impulse per revolution there is no spacing "
                "pattern to check it by (a second magnet would show as a pattern of 2); a wrong count scales "
                "every speed")
    if imp.pattern_period is None:
        return (f"{imp.option} {imp.per_rev} could not be checked: the impulse spacing shows no pattern "
                "(evenly placed magnets, or too much timing noise); a wrong count scales every speed")
    return (f"{imp.option} {imp.per_rev} agrees with the stream: its spacing repeats every "
            f"{imp.pattern_period} impulses")


def load_impulses(path: str | Path, per_rev, *, option: str = "--impulses-per-rev") -> Impulses:
    """Read, clean and check an impulse file (module docstring)."""
    n = check_per_rev(per_rev, option)
    t, kind = read_impulse_times(path)
    return make_impulses(t, n, option=option, source=str(path), notes={"format": kind})


def make_impulses(t, per_rev, *, option: str = "--impulses-per-rev", source: str = "<arrays>",
                  notes: dict | None = None) -> Impulses:
    """A cleaned, checked `Impulses` from impulse times (s, strictly increasing)."""
    n = check_per_rev(per_rev, option)
    t = np.asarray(t, float)
    if t.size < 2:
        raise ParameterError(f"impulses {source}: a single impulse; need at least two to time an interval")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ParameterError(f"impulses {source}: impulse times must be finite and increase strictly")
    t, count, run, missed, doubled, pauses = clean(t - t[0], n)
    period = check_pattern(t, count, run, n, option, source)
    return Impulses(t, count, run, n, source, option, missed, doubled, pauses, period, dict(notes or {}))
