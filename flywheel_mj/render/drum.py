"""The strap on the drum as the clip draws it: the wound strap and where it leaves the drum.

The strap leaves the drum at the radius of its last wound turn, R(w) = r0 + κ·w for the
wound angle w (rad; `flywheel_mj.reference.pulley.PulleyGeometry`), and the clip draws it so:

- a strap that winds on itself (``strap_thickness`` > 0): the wound strap as a roll round the
  shaft, of radius R(w), growing as the strap winds and shrinking as it pays out;
- a conical drum (``wound_radius`` ≠ ``pulley_radius``): the cone itself (a stack of short
  cylinders from r0 at the strap's anchor to R_w), the strap's part of it wound from the
  anchor's end up to the axial fraction w/θ_end (the radius is linear in the wound angle, and
  on a cone linear along the axle), and the strap leaving there;
- a plain drum: the model's drum as it is.

The exit point, in the plane of the wheel (x along the strap, z up, from the axle): (0, +R(w))
while the strap pays out from the home side; over the anchor's half turn the anchor itself,
(r0·sin u, r0·cos u) with u = θ − θ_end (the far-handle picture of `PulleyGeometry`: the
strap's direction held along +x); (0, −R(w)) once it rewinds on the other side (also at once
past θ_end with the kink turnaround). These geoms are drawn only (a render model's
decoration, ``mjv_initGeom`` into the scene); the dynamics never see them.
"""

from __future__ import annotations

import math

import numpy as np

from ..reference.pulley import ARC, SECOND

#: Short cylinders a cone is drawn with.
CONE_SLICES = 16
#: The wound strap on a cone is drawn this far outside the cone's surface (m).
STRAP_LAYER = 1.5e-3
STEEL = (0.55, 0.57, 0.60, 1.0)
WEBBING = (0.95, 0.65, 0.10, 1.0)   # the strap's material (models/flywheel.xml)
#: A geom's frame whose z axis is the axle (world y): rows of the rotation matrix.
AXLE_FRAME = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0])


def exit_point(geometry, theta: float) -> tuple[float, float, float]:
    """(x, z, w): where the strap leaves the drum at the wheel angle θ (rad), in m from the
    axle in the wheel's plane (module docstring), and the wound angle w (rad, 0 over the
    anchor's half turn)."""
    piece = int(geometry.piece(theta))
    u = float(theta) - geometry.theta_end
    if piece == ARC:
        return geometry.r0 * math.sin(u), geometry.r0 * math.cos(u), 0.0
    if piece == SECOND:
        w = u - (math.pi if geometry.turnaround == "anchor" else 0.0)
        sign = -1.0
    else:
        w, sign = -u, 1.0
    w = max(w, 0.0)
    _, radius, _ = geometry.drum(w)
    return 0.0, sign * float(radius), w


class DrumDrawing:
    """Draws the strap's winding of `device` on `model` (a model copy that only renders).

    `exit_site(theta)` gives the drawn strap's start (the model's ``strap_exit`` site,
    in its body's frame, m); `decorate(scene, theta)` adds the wound strap (and a cone) to a
    ``MjvScene`` after ``update_scene``. `kind`: "plain", "roll" or "cone"."""

    def __init__(self, model, device, data):
        import mujoco
        self._mujoco = mujoco
        self.geometry = device.geometry
        g = self.geometry
        self.kind = ("roll" if device.strap_thickness > 0 and g.kappa > 0 else
                     "cone" if g.kappa != 0.0 else "plain")
        self.drum = self.site = None
        try:
            self.drum = int(model.geom("pulley_drum").id)
            self.site = int(model.site("strap_exit").id)
        except KeyError:
            self.kind = "plain"
        if self.drum is None or self.site is None:
            return
        mujoco.mj_kinematics(model, data)
        self.half = float(model.geom_size[self.drum][1])
        self.center_world = np.array(data.geom_xpos[self.drum])
        # the exit site sits at the top of the drum at home: its centre is r0 below it
        self.site_center = np.array(model.site_pos[self.site]) - np.array([0.0, 0.0, g.r0])
        if self.kind == "cone":    # the model's drum becomes the shaft inside the cone
            model.geom_size[self.drum][0] = 0.5 * min(g.r0, g.wound_radius)

    def axial(self, w: float) -> float:
        """The exit's offset along the axle (m): on a cone, from the anchor's end (−half) to
        the fully wound end (+half) as the fraction w/θ_end; 0 otherwise."""
        if self.kind != "cone":
            return 0.0
        return self.half * (2.0 * min(w / self.geometry.theta_end, 1.0) - 1.0)

    def exit_site(self, theta: float) -> np.ndarray:
        """The drawn strap's start at θ, in the ``strap_exit`` site's body frame (m)."""
        x, z, w = exit_point(self.geometry, theta)
        return self.site_center + np.array([x, self.axial(w), z])

    def decorate(self, scene, theta: float) -> None:
        """Append the wound strap (a roll, or the cone and the strap on it) to `scene`."""
        if self.kind == "plain":
            return
        _, _, w = exit_point(self.geometry, theta)
        g = self.geometry
        if self.kind == "roll":
            _, radius, _ = g.drum(w)
            if w > 0.0:      # nothing wound over the anchor's half turn: the bare shaft
                self._cylinder(scene, float(radius), 0.9 * self.half, 0.0, WEBBING)
            return
        slice_half = self.half / CONE_SLICES
        for i in range(CONE_SLICES):
            frac = (i + 0.5) / CONE_SLICES          # along the axle, from the anchor's end
            radius = g.r0 + (g.wound_radius - g.r0) * frac
            offset = -self.half + (2 * i + 1) * slice_half
            wound = frac * g.theta_end <= w
            self._cylinder(scene, radius + (STRAP_LAYER if wound else 0.0), slice_half, offset,
                           WEBBING if wound else STEEL)

    def _cylinder(self, scene, radius: float, half: float, offset: float, rgba) -> None:
        if scene.ngeom >= scene.maxgeom:
            return
        pos = self.center_world + np.array([0.0, offset, 0.0])
        self._mujoco.mjv_initGeom(scene.geoms[scene.ngeom], int(self._mujoco.mjtGeom.mjGEOM_CYLINDER),
                                  np.array([radius, half, 0.0]), pos, AXLE_FRAME,
                                  np.array(rgba, dtype=np.float32))
        scene.ngeom += 1
