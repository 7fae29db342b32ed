"""The pulley's geometry: how much strap is paid out at a wheel angle, written on its own.

This is the Python statement of the strap's winding; the engine plugin (``plugin/strap.c``)
holds the C statement of the same law, and the tests compare the two at random states.

Wheel angle θ (rad), 0 at the home pose where the strap is fully wound and the handle rests
against the housing (x = 0). The user's pull turns the wheel towards +θ and unwinds the strap.

The drum. With w the wound angle (rad), 0 at the strap's anchor on the shaft (radius
r0 = ``pulley_radius``), the strap leaves the drum at the radius R(w) = r0 + κ·w, and the
length wound on it is P(w) = r0·w + κ·w²/2. The strap is fully wound at w = θ_end, so
L = P(θ_end) = θ_end·(r0 + R_w)/2, with R_w = r0 + κ·θ_end the radius of the fully wound strap:

- a strap of thickness t winds on itself: κ = t/(2π), R_w = √(r0² + t·L/π) (by area,
  t·L = π(R_w² − r0²));
- a conical or grooved drum: R_w given (``wound_radius``), either side of r0, κ = (R_w − r0)/θ_end;
- a plain drum: κ = 0, θ_end = L/r0.

Past the fully wound strap (w > θ_end, the handle pulled into the housing's stop) the law
continues with the constant radius R_w.

The turnaround (``turnaround``), with u = θ − θ_end:

- ``"anchor"`` (a real strap): past the last wound turn the anchor itself turns round the
  shaft. For a handle far from the shaft, p = L + r0·sin u over 0 ≤ u ≤ π: the lever arm
  p′ = r0·cos u falls from +r0 through 0 (u = π/2, the handle at its farthest, L + r0) to −r0;
  then the strap rewinds on the other side with the same drum law, w = u − π. The
  far-handle form takes the strap's direction as fixed while the anchor turns; for a free
  length ℓ between the drum and the handle the exact paid-out length differs from it by a
  term of order r0²/ℓ (the chord's tilt, 1 − cos α ≈ α²/2 with α ≈ r0/ℓ), below 1e-3·r0
  for ℓ > 20·r0 and vanishing as the handle goes far. p and p′ are continuous at both joins
  (u = 0, π); p″ = −κ on the drum and −r0·sin u on the arc, so it is continuous too for a
  plain drum and jumps by κ at the joins otherwise.
- ``"kink"`` (the textbook yo-yo): the strap reverses at once, p = L − P(|u|), the lever arm
  jumps from +R(0) to −R(0) at u = 0.

The slack/taut switches of the strap and the stop are the strap model's business, not the
geometry's.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

#: How the strap turns round at the end of the pull (see the module docstring).
TURNAROUNDS = ("anchor", "kink")

#: The pieces of the law, for a caller that continues one of them past its join (a located
#: event): the first wound side (u ≤ 0), the anchor's half turn (0 ≤ u ≤ π), the second
#: wound side (u ≥ π for the anchor, u ≥ 0 for the kink).
FIRST, ARC, SECOND = -1, 0, 1


@dataclass(frozen=True)
class PulleyGeometry:
    """The strap's winding law. Lengths in m, angles in rad.

    r0: the radius at the anchor (m); length: the strap length L (m); kappa: dR/dw (m/rad);
    turnaround: "anchor" or "kink". Use `from_device` or `build` rather than the constructor.
    """

    r0: float
    length: float
    kappa: float
    turnaround: str = "anchor"

    @classmethod
    def build(cls, *, pulley_radius: float, strap_length: float, strap_thickness: float = 0.0,
              wound_radius: float | None = None, turnaround: str = "anchor") -> "PulleyGeometry":
        """The geometry from the device's keys (SI units); no validation (`params.Device` does it)."""
        r0, length = float(pulley_radius), float(strap_length)
        if strap_thickness > 0.0:
            kappa = strap_thickness / (2.0 * math.pi)
        elif wound_radius is not None and wound_radius != r0:
            theta_end = 2.0 * length / (r0 + wound_radius)
            kappa = (wound_radius - r0) / theta_end
        else:
            kappa = 0.0
        return cls(r0, length, kappa, turnaround)

    @classmethod
    def from_device(cls, device) -> "PulleyGeometry":
        """The geometry of a `flywheel_mj.params.Device`."""
        return cls.build(pulley_radius=device.pulley_radius, strap_length=device.strap_length,
                         strap_thickness=device.strap_thickness, wound_radius=device.wound_radius,
                         turnaround=device.turnaround)

    # -- the drum ---------------------------------------------------------------------------

    @property
    def theta_end(self) -> float:
        """The wound angle of the whole strap, θ_end (rad): the root of r0·w + κ·w²/2 = L."""
        if self.kappa == 0.0:
            return self.length / self.r0
        disc = self.r0 * self.r0 + 2.0 * self.kappa * self.length
        # the root that does not cancel: 2L / (r0 + √disc) = (√disc − r0)/κ
        return 2.0 * self.length / (self.r0 + math.sqrt(disc))

    @property
    def wound_radius(self) -> float:
        """R_w = r0 + κ·θ_end, the radius at which the fully wound strap leaves the drum (m)."""
        return self.r0 + self.kappa * self.theta_end

    @property
    def span(self) -> float:
        """The wheel angle from one fully wound pose to the other (rad): 2·θ_end, plus π for
        the anchor's half turn."""
        return 2.0 * self.theta_end + (math.pi if self.turnaround == "anchor" else 0.0)

    @property
    def farthest(self) -> float:
        """The largest paid-out length (m): L + r0 with the anchor's half turn, L with the kink."""
        return self.length + (self.r0 if self.turnaround == "anchor" else 0.0)

    def drum(self, w):
        """(P, R, R′): the wound length P(w) (m), the radius R(w) (m) and dR/dw (m/rad) at the
        wound angle w ≥ 0 (rad); past θ_end the constant radius R_w."""
        w = np.asarray(w, dtype=float)
        te, rw = self.theta_end, self.wound_radius
        inside = w <= te
        wi = np.minimum(w, te)
        wound = self.r0 * wi + 0.5 * self.kappa * wi * wi + np.where(inside, 0.0, rw * (w - te))
        radius = np.where(inside, self.r0 + self.kappa * wi, rw)
        slope = np.where(inside, self.kappa, 0.0)
        return wound, radius, slope

    # -- the whole law ----------------------------------------------------------------------

    def piece(self, theta):
        """Which piece of the law holds at θ: FIRST, ARC or SECOND (an int array)."""
        u = np.asarray(theta, dtype=float) - self.theta_end
        if self.turnaround == "kink":
            return np.where(u > 0.0, SECOND, FIRST)
        return np.where(u <= 0.0, FIRST, np.where(u < math.pi, ARC, SECOND))

    def payout(self, theta, piece=None):
        """(p, p′, p″) at the wheel angle θ (rad): the paid-out length (m), the lever arm dp/dθ
        (m/rad) and its derivative (m/rad²). `piece` (FIRST, ARC or SECOND, broadcast with θ)
        continues that piece's formula past its joins; None: the piece where θ lies."""
        theta = np.asarray(theta, dtype=float)
        u = theta - self.theta_end
        which = self.piece(theta) if piece is None else np.broadcast_to(piece, theta.shape)
        length = self.length
        if self.turnaround == "kink":
            w = np.where(which == SECOND, u, -u)
        else:
            w = np.where(which == SECOND, u - math.pi, -u)
        w_drum = np.maximum(w, 0.0) if piece is None else w
        wound, radius, dradius = self._drum_continued(w_drum, continued=piece is not None)
        sign = np.where(which == SECOND, -1.0, 1.0)
        p = length - wound
        slope = sign * radius
        curvature = -dradius
        if self.turnaround == "anchor":
            arc = which == ARC
            p = np.where(arc, length + self.r0 * np.sin(u), p)
            slope = np.where(arc, self.r0 * np.cos(u), slope)
            curvature = np.where(arc, -self.r0 * np.sin(u), curvature)
        return p, slope, curvature

    def _drum_continued(self, w, *, continued: bool):
        """`drum` at w; with `continued`, the polynomial r0·w + κw²/2 for any w (a located event
        continues the piece's smooth formula, not the stop's extension)."""
        if not continued:
            return self.drum(w)
        return (self.r0 * w + 0.5 * self.kappa * w * w, self.r0 + self.kappa * w,
                np.full_like(w, self.kappa))

    def radius(self, theta):
        """The radius at which the strap leaves the drum at θ (m): R(w) on the wound sides, r0
        over the anchor's half turn (where the lever arm is r0·cos u, see `payout`)."""
        theta = np.asarray(theta, dtype=float)
        which = self.piece(theta)
        u = theta - self.theta_end
        w = np.where(which == SECOND, u - (math.pi if self.turnaround == "anchor" else 0.0), -u)
        _, radius, _ = self.drum(np.maximum(w, 0.0))
        return np.where(which == ARC, self.r0, radius)

    def effective_mass(self, theta, inertia: float, handle_mass: float):
        """The mass felt at the handle, m + I/p′(θ)² (kg), for the wheel's inertia I (kg m²)
        and the handle's mass m (kg); infinite where the lever arm is 0 (the anchor's u = π/2)."""
        _, slope, _ = self.payout(theta)
        with np.errstate(divide="ignore"):
            return handle_mass + inertia / (slope * slope)

    def joins(self) -> tuple[float, ...]:
        """The wheel angles where the law changes formula (rad): θ_end for the kink (p′ jumps);
        θ_end and θ_end + π for the anchor (p″ jumps by κ; smooth to p″ on a plain drum)."""
        if self.turnaround == "kink":
            return (self.theta_end,)
        return (self.theta_end, self.theta_end + math.pi)

    def angle_paid_out(self, p: float) -> float:
        """The wheel angle θ ∈ [0, θ_end] at which the first wound side has paid out p (m),
        0 ≤ p ≤ L: the root w of r0·w + κ·w²/2 = L − p, θ = θ_end − w (p/r0 on a plain drum)."""
        p = float(p)
        if not 0.0 <= p <= self.length:
            raise ValueError(f"p = {p!r} m must lie in [0, {self.length!r}] m")
        if self.kappa == 0.0:
            return p / self.r0
        wound = self.length - p
        w = 2.0 * wound / (self.r0 + math.sqrt(self.r0 * self.r0 + 2.0 * self.kappa * wound))
        return self.theta_end - w

    def full_wind(self) -> tuple[float, float]:
        """The wheel angles at which the strap is fully wound (p = 0), rad: 0 and `span`."""
        return 0.0, self.span

    # -- the law as smooth pieces along θ, for an event-driven solver -------------------------

    def segments(self) -> tuple["Segment", ...]:
        """The law cut into the stretches of θ on which it is one smooth formula, in order,
        covering the whole line: the stop's extensions (p = R_w·θ below 0, p = −R_w·(θ − span)
        above span, the strap stretched past its full wind), the wound sides, and the anchor's
        half turn cut at its middle θ_end + π/2 (the handle's farthest point, the turnaround).
        Neighbours with one and the same formula are merged (a plain drum: the stop's
        extension is the drum's own line). Each boundary is named by `Segment.kind_hi`:
        "turnaround" (the kink's θ_end, the anchor's θ_end + π/2), "join" (elsewhere)."""
        r0, length, kappa, te, rw = self.r0, self.length, self.kappa, self.theta_end, self.wound_radius
        inf = math.inf
        if self.turnaround == "kink":
            pieces = [Segment(-inf, 0.0, "poly", 0.0, 0.0, rw, 0.0),
                      Segment(0.0, te, "poly", 0.0, 0.0, rw, -kappa, "turnaround"),
                      Segment(te, 2.0 * te, "poly", te, length, -r0, -kappa),
                      Segment(2.0 * te, inf, "poly", 2.0 * te, 0.0, -rw, 0.0)]
        else:
            mid, back = te + 0.5 * math.pi, te + math.pi
            pieces = [Segment(-inf, 0.0, "poly", 0.0, 0.0, rw, 0.0),
                      Segment(0.0, te, "poly", 0.0, 0.0, rw, -kappa),
                      Segment(te, mid, "arc", te, length, r0, 0.0, "turnaround"),
                      Segment(mid, back, "arc", te, length, r0, 0.0),
                      Segment(back, self.span, "poly", back, length, -r0, -kappa),
                      Segment(self.span, inf, "poly", self.span, 0.0, -rw, 0.0)]
        merged = [pieces[0]]
        for seg in pieces[1:]:
            last = merged[-1]
            if last.kind == seg.kind == "poly" and last.c2 == seg.c2 == 0.0 and last.c1 == seg.c1:
                merged[-1] = dataclasses.replace(last, hi=seg.hi, kind_hi=seg.kind_hi)
            else:
                merged.append(seg)
        return tuple(merged)


@dataclass(frozen=True)
class Segment:
    """One smooth stretch lo ≤ θ ≤ hi (rad) of the law. kind "poly": p = c0 + c1·u + c2·u²/2
    with u = θ − theta_a (m, m/rad, m/rad²); kind "arc": p = c0 + c1·sin(θ − theta_a) (the
    anchor's half turn: c0 = L, c1 = r0). kind_hi: what its upper boundary is ("turnaround"
    or "join")."""

    lo: float
    hi: float
    kind: str
    theta_a: float
    c0: float
    c1: float
    c2: float
    kind_hi: str = "join"

    @property
    def linear(self) -> bool:
        """p is linear in θ here (a plain drum's side or the stop's extension)."""
        return self.kind == "poly" and self.c2 == 0.0

    def payout(self, theta):
        """(p, p′, p″) of this stretch's formula at θ (rad; any shape, continued past its ends):
        arrays; for one θ given as a float (a NumPy float too), Python floats (the strap
        reference's per-step checks, where arrays of one would cost more)."""
        if isinstance(theta, float):
            u = theta - self.theta_a
            if self.kind == "arc":
                s, c = math.sin(u), math.cos(u)
                return self.c0 + self.c1 * s, self.c1 * c, -self.c1 * s
            return self.c0 + u * (self.c1 + 0.5 * self.c2 * u), self.c1 + self.c2 * u, self.c2
        u = np.asarray(theta, dtype=float) - self.theta_a
        if self.kind == "arc":
            s, c = np.sin(u), np.cos(u)
            return self.c0 + self.c1 * s, self.c1 * c, -self.c1 * s
        return (self.c0 + u * (self.c1 + 0.5 * self.c2 * u), self.c1 + self.c2 * u,
                np.full_like(u, self.c2))
