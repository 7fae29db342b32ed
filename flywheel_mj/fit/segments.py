"""Finding the unpowered segments of an impulse stream: where the wheel runs free.

With no torque recorded, the stretches where the wheel slows down by itself are the
recoveries between strokes and the spin-downs. On the per-revolution speed ω̄
(`Impulses.revolution_speed`, free of magnet-spacing error) the turning points are
found with a hysteresis: a maximum counts once ω̄ has fallen from it by more than
`drop` (by default 8 times the robust noise of ω̄, and at least 1% of the maximum),
and likewise a minimum. A segment runs from a maximum to the next minimum (or to the
end of the run, a spin-down) and is trimmed at both ends:

- at the start, the drive's end: the user's force fades out after the peak of ω̄; the
  impulses within `trim_rev` revolutions after the peak's window (default 1) are left out;
- at the end, the next drive: the impulses whose revolution window reaches past the
  minimum's window start are left out.

Segments shorter than `min_rev` revolutions (default 3) and `min_impulses` (default 8)
are dropped. Nothing crosses a pause.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import ParameterError
from .impulses import Impulses


@dataclass(frozen=True)
class Segment:
    """A free-running stretch: impulses [start, stop) of the stream (indices), times in s,
    per-revolution speeds at its ends in rad/s."""

    start: int
    stop: int
    t_start: float
    t_end: float
    omega_start: float
    omega_end: float
    kind: str          #: "recovery" (ends in a drive) or "spin-down" (ends the run)

    @property
    def n(self) -> int:
        return self.stop - self.start

    def as_dict(self) -> dict:
        return {"t_start_s": self.t_start, "t_end_s": self.t_end, "impulses": self.n,
                "omega_start_rad_s": self.omega_start, "omega_end_rad_s": self.omega_end, "kind": self.kind}


def turning_points(w: np.ndarray, drop) -> list[tuple[int, str]]:
    """Indices of the maxima and minima of w confirmed by a move of more than drop (array
    or scalar) away from them: [(i, "max" | "min"), ...], alternating."""
    drop = np.broadcast_to(np.asarray(drop, float), w.shape)
    out, state = [], None
    hi = lo = 0
    for i in range(1, w.size):
        if w[i] > w[hi]:
            hi = i
        if w[i] < w[lo]:
            lo = i
        if state != "falling" and w[hi] - w[i] > drop[hi]:
            out.append((hi, "max"))
            state, lo = "falling", i
        elif state != "rising" and w[i] - w[lo] > drop[lo]:
            if state is not None:
                out.append((lo, "min"))
            state, hi = "rising", i
    if state == "falling":
        out.append((w.size - 1, "end"))
    return out


def find_segments(imp: Impulses, *, trim_rev: float = 1.0, min_rev: float = 3.0, min_impulses: int = 8,
                  drop: float | None = None) -> list[Segment]:
    """The free-running segments of `imp` (module docstring)."""
    tm, w, idx = imp.revolution_speed()
    N = imp.per_rev
    if w.size < 3:
        raise ParameterError(f"impulses {imp.source}: {imp.n} impulses are less than one revolution "
                             f"({imp.option} {N}) after the pauses: no speed to fit")
    segments = []
    runs = imp.run[idx]
    for r in np.unique(runs):
        sel = np.flatnonzero(runs == r)
        ws, ii = w[sel], idx[sel]
        noise = 1.4826 * np.median(np.abs(np.diff(ws, 2))) / math.sqrt(6.0) if ws.size > 3 else 0.0
        thresh = np.maximum(8.0 * noise, 0.01 * np.abs(ws)) if drop is None else drop
        pts = turning_points(ws, thresh)
        for (a, ka), (b, kb) in zip(pts[:-1], pts[1:]):
            if ka != "max":
                continue
            first = ii[a] + N + int(math.ceil(trim_rev * N))     # a revolution past the peak window
            last = ii[b] + (N if kb == "end" else 0)              # the minimum window's start
            if kb == "end":
                last = int(np.flatnonzero(imp.run == r)[-1])
            if first > last:
                continue
            span = imp.count[last] - imp.count[first]
            if last - first + 1 < min_impulses or span < min_rev * N:
                continue
            w_first, w_last = np.interp(imp.t[[first, last]], tm[sel], ws)
            segments.append(Segment(int(first), int(last) + 1, float(imp.t[first]), float(imp.t[last]),
                                    float(w_first), float(w_last), "spin-down" if kb == "end" else "recovery"))
    return segments
