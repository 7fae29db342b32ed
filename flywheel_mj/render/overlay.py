"""Numbers and curves drawn on the frames: time, rep, ω, user torque and power.

Layout (fixed fractions of the frame, so it scales with the size):

- top-left panel: t (s), rep number ("rest" between reps), ω (rad/s and rpm),
  user torque τ (N m; in strap mode the strap's torque on the wheel), user power P (W),
  and in strap mode the user's handle force F (N);
- bottom-right panel: ω(t) and P(t) from 0 to the current time, each scaled to its own
  range over the whole clip, with a cursor at the current time.

Both panels stay clear of the wheel in the ``front`` view at any size with aspect ≥ 1
(the wheel spans about x 21..47 %, y 34..69 % of the frame), and no overlay colour is red, so
the video check can read the marker from a video written with the overlay. Cost: about
1.5 ms per 640×480 frame (the curves are precomputed as pixel polylines).
"""

from __future__ import annotations

import importlib.util
import math
import os
from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .frames import sample

TEXT = (245, 245, 245)
DIM = (190, 190, 190)
OMEGA_COLOUR = (90, 215, 255)   # cyan
POWER_COLOUR = (250, 225, 70)   # yellow (no red: the check looks for red pixels)
SHADE = 0.35                    # panel background: frame × SHADE


@lru_cache(maxsize=8)
def _font(size: int):
    """(font, unicode_ok): DejaVu Sans from matplotlib's data if found, else Pillow's."""
    spec = importlib.util.find_spec("matplotlib")
    if spec is not None and spec.submodule_search_locations:
        path = os.path.join(list(spec.submodule_search_locations)[0],
                            "mpl-data", "fonts", "ttf", "DejaVuSans.ttf")
        if os.path.exists(path):
            return ImageFont.truetype(path, size), True
    return ImageFont.load_default(size=size), False  # no Greek glyphs in it


def rep_labels(traj, times: np.ndarray) -> list[str]:
    """"rep i/n" while t is inside a window of `traj.windows` (s), else "rest"."""
    windows = tuple(traj.windows or ())
    if not windows:
        return [""] * len(times)
    out = []
    for t in times:
        label = "rest"
        for i, (start, end) in enumerate(windows):
            if start <= t <= end:
                label = f"rep {i + 1}/{len(windows)}"
                break
        out.append(label)
    return out


class Overlay:
    """Draws the panels on frame k of a clip with frames at `times` (s)."""

    def __init__(self, traj, times: np.ndarray, width: int, height: int, *, curves: bool = True):
        self.width, self.height = int(width), int(height)
        self.times = np.asarray(times, dtype=float)
        self.omega = sample(traj, traj.omega, self.times)
        self.tau = sample(traj, traj.tau_user, self.times)
        self.power = sample(traj, traj.P, self.times)
        self.reps = rep_labels(traj, self.times)
        force = getattr(traj, "force_user", None)  # strap mode: the user's handle force, N
        self.force = None if force is None else sample(traj, np.asarray(force, float), self.times)
        size = max(9, round(self.height / 30))
        self.font, uni = _font(size)
        self.small, _ = _font(max(8, round(size * 0.8)))
        self.sym = ("ω", "τ", " ") if uni else ("w", "tau", " ")
        self.line = round(size * 1.3)
        pad = max(4, size // 2)
        widest = max(self.font.getlength(s) for s in self._lines(0, probe=True))
        inset = self.line // 3
        n_lines = len(self._lines(0, probe=True))
        self.text_box = (pad, pad, int(pad + 2 * inset + widest),
                         int(pad + 2 * inset + n_lines * self.line))
        self.plot_box: tuple[int, int, int, int] | None = None
        if curves and self.width >= 160 and self.height >= 120:
            self._prepare_curves(traj, pad)

    def _lines(self, k: int, probe: bool = False) -> list[str]:
        w, tau, _ = self.sym
        if probe:  # the widest each line can get
            return ["t = 0000.00 s   rep 00/00", f"{w} = -000.00 rad/s (-0000.0 rpm)",
                    f"{tau} = -000.00 N m", "P = -0000.0 W"] + (
                        [] if self.force is None else ["F = -00000.0 N"])
        omega = self.omega[k]
        rpm = omega * 60.0 / (2.0 * math.pi)
        head = f"t = {self.times[k]:.2f} s"
        if self.reps[k]:
            head += f"   {self.reps[k]}"
        lines = [head, f"{w} = {omega:.2f} rad/s ({rpm:.1f} rpm)",
                 f"{tau} = {self.tau[k]:.2f} N m", f"P = {self.power[k]:.1f} W"]
        if self.force is not None:
            lines.append(f"F = {self.force[k]:.1f} N")
        return lines

    def _prepare_curves(self, traj, pad: int) -> None:
        w, h = self.width, self.height
        x0, y0, x1, y1 = int(w * 0.56), int(h * 0.70), w - pad, h - pad
        self.plot_box = (x0, y0, x1, y1)
        label_h = self.small.size + 4
        ix0, iy0, ix1, iy1 = x0 + 4, y0 + label_h + 2, x1 - 4, y1 - 4
        t_end = float(traj.t[-1]) or 1.0
        n = max(2, ix1 - ix0 + 1)  # one vertex per pixel column
        ct = np.linspace(0.0, t_end, n)
        self.curve_t = ct
        self.curve_x = ix0 + (ix1 - ix0) * ct / t_end
        self.curves = []
        for values, colour in ((traj.omega, OMEGA_COLOUR), (traj.P, POWER_COLOUR)):
            v = sample(traj, values, ct)
            lo, hi = min(0.0, float(v.min())), max(0.0, float(v.max()))
            span = (hi - lo) or 1.0
            y = iy1 - (iy1 - iy0) * (v - lo) / span
            # vertices in the panel's own coordinates (its crop is drawn alone)
            self.curves.append((list(zip((self.curve_x - x0).tolist(), (y - y0).tolist())),
                                colour, hi))
        self.inner = (ix0 - x0, iy0 - y0, ix1 - x0, iy1 - y0)

    def boxes(self) -> list[tuple[int, int, int, int]]:
        """The panels' pixel boxes (x0, y0, x1, y1), exclusive ends."""
        return [self.text_box] + ([self.plot_box] if self.plot_box else [])

    def apply(self, frame: np.ndarray, k: int) -> np.ndarray:
        """A copy of `frame` (H, W, 3) uint8 with the panels for frame `k` drawn on it."""
        return self.draw_into(np.array(frame, dtype=np.uint8, copy=True), k)

    def draw_into(self, frame: np.ndarray, k: int) -> np.ndarray:
        """Draw the panels for frame `k` into `frame` (H, W, 3) uint8, in place; return it.

        Only the panels' crops go through Pillow (about 1 ms at 640×480).
        """
        for box, draw_panel in ((self.text_box, self._draw_text), (self.plot_box, self._draw_curves)):
            if box is None:
                continue
            x0, y0, x1, y1 = box
            region = frame[y0:y1, x0:x1]
            image = Image.fromarray((region * SHADE).astype(np.uint8))
            draw_panel(ImageDraw.Draw(image), k, x0, y0)
            region[...] = np.asarray(image)
        return frame

    def _draw_text(self, draw, k: int, ox: int, oy: int) -> None:
        inset = self.line // 3
        for i, text in enumerate(self._lines(k)):
            draw.text((inset, inset + i * self.line), text, font=self.font, fill=TEXT if i else DIM)

    def _draw_curves(self, draw, k: int, ox: int, oy: int) -> None:
        """The ω(t), P(t) panel, drawn on its own crop (origin ox, oy in the frame)."""
        assert self.plot_box is not None, "drawn only where there is a plot panel"
        t = float(self.times[k])
        x0, y0, x1 = 0, 0, self.plot_box[2] - ox
        w, _, _ = self.sym
        left = f"{w} (max {self.curves[0][2]:.1f} rad/s)"
        right = f"P (max {self.curves[1][2]:.0f} W)"
        if self.small.getlength(left + "  " + right) > x1 - x0 - 8:
            left, right = f"{w} (rad/s)", "P (W)"
        draw.text((x0 + 4, y0 + 2), left, font=self.small, fill=OMEGA_COLOUR)
        draw.text((x1 - 4 - self.small.getlength(right), y0 + 2), right, font=self.small,
                  fill=POWER_COLOUR)
        j = int(np.searchsorted(self.curve_t, t, side="right"))
        for points, colour, _ in self.curves:
            if j >= 2:
                draw.line(points[:j], fill=colour, width=1)
        ix0, iy0, ix1, iy1 = self.inner
        cx = ix0 + (ix1 - ix0) * min(1.0, t / (self.curve_t[-1] or 1.0))
        draw.line([(cx, iy0), (cx, iy1)], fill=DIM, width=1)
