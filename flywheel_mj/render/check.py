"""Reading the wheel angle back from a written video's pixels and comparing it with θ(t).

Method (geometry from the model, angle from the pixels):

1. The marker plane: the camera-facing face of the red bar ``marker_bar``, a plane
   normal to the hinge axis. Its origin is the point of the axle in that plane; e1 is
   the bar's direction at θ = 0, e2 = axis × e1, so that the bar points along
   cos θ·e1 + sin θ·e2 at angle θ (rotation about the axis by the right-hand rule; for
   the ``front`` camera, which looks along +y, positive θ turns clockwise on screen).
2. Every pixel is mapped to that plane by intersecting its ray with it: camera position,
   orientation and frustum from ``mjv_updateScene`` + ``mjv_averageCamera`` (exactly what
   ``mjr_render`` draws with), pixel centres at (u + ½, v + ½). This is exact for any
   camera and needs no GL; it also removes the parallax of the 0.25 m off-axis
   ``front`` camera (projecting the wheel's own centre, 17 mm behind the marker face,
   instead would shift the centre by about 1.2 px: 1.7° at the bar's 42 px radius).
3. Red pixels (R ≥ 90, G and B ≤ 0.45·R) mapped inside the disk (ρ ≤ 0.95·R_wheel) are
   the bar; the angle of their centroid, each pixel weighted by the plane area it
   covers (|∂c/∂u × ∂c/∂v|, uniform when the image plane is parallel to the wheel), is
   the measured θ modulo 2π. The orange strap (G/R ≈ 0.7) and every overlay colour fail
   the test. Less red than 20 % of the bar's face area counts as "marker not found".
4. The measured angles are unwrapped over the frames and aligned to θ(0) by a whole
   number of turns, then compared with θ(k/fps) of the trajectory (linear between its
   samples). Where |Δθ| between two frames exceeds π (from the trajectory) the
   unwrap cannot tell the direction: ``ambiguous`` is set, only the phase modulo one
   turn is compared, and the summary says so.

Why 2° (at 640×480, ``front``): the bar's face is 0.16 × 0.036 m, 1.58 m from the camera
at 417 px/m: about 67 × 15 px (≈ 1000 px), its centroid 42 px from the axle, so 2° is
1.5 px of tangential centroid shift. A rendered frame has no motion blur (it is one
instant), so only two things move the centroid: (a) pixel quantization and the 4×
multisampled, antialiased edges, which the colour threshold cuts slightly unevenly,
plus the hub covering the bar's root (random edge decisions alone would move a
1000-pixel centroid by thousandths of a pixel; what remains is systematic); (b) H.264:
yuv420p halves the chroma resolution and the encoder smears the bar's edges over 2×2
chroma blocks and 4×4 / 8×8 transforms, moving the red/not-red boundary by up to about
a pixel, mostly symmetrically about the bar. Measured on the seed workout (241 frames
at 30 fps, max / RMS): raw frames 0.35° / 0.13° (0.26 px); the MP4 as written (x264
veryfast, qp 20, with the overlay) 0.75° / 0.19°; x264 medium 0.64° / 0.18°; 320×240
1.50° / 0.37°; 1280×720 0.52° / 0.16°; 60 fps 0.79° / 0.23°; a 15 fps GIF 0.35° /
0.13°. So 2° is 2.7× the worst error seen at 640×480 and still holds at 320×240, while
a frame off by one (up to 0.75 rad = 43° at 30 fps), a sign error or a different
workout fails by far. Oblique cameras read less well (``perspective``: 2.2° max, the
bar's 4 mm thick sides are seen): the check is meant for ``front``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..params import ParameterError, check_number
from .frames import Poser, camera_argument, sample

MARKER = "marker_bar"
DISK = "wheel_disk"


@dataclass(frozen=True)
class VideoCheck:
    """Result of `check_video`. Angles in degrees, frames counted from 0 (t = k/fps)."""

    max_error_deg: float
    rms_error_deg: float
    worst_frame: int
    n_frames: int
    passed: bool
    ambiguous: bool
    tolerance_deg: float = 2.0
    n_expected: int = 0          #: floor(t_end·fps) + 1
    n_missing: int = 0           #: frames where no marker was found
    fps: float = float("nan")    #: frame rate read from the video, frames/s
    errors_deg: np.ndarray | None = field(default=None, repr=False)  #: per frame, measured − θ
    measured_rad: np.ndarray | None = field(default=None, repr=False)  #: unwrapped measured θ

    def summary(self) -> str:
        """One line: verdict, max / RMS error, worst frame, and any caveat."""
        verdict = "PASS" if self.passed else "FAIL"
        when = f", t = {self.worst_frame / self.fps:.3f} s" if self.fps > 0 else ""
        line = (f"video check {verdict}: max {self.max_error_deg:.2f} deg, RMS "
                f"{self.rms_error_deg:.2f} deg over {self.n_frames} frames (tolerance "
                f"{self.tolerance_deg:g} deg; worst frame {self.worst_frame}{when})")
        if self.n_frames != self.n_expected:
            line += f"; {self.n_frames} frames in the video, {self.n_expected} expected"
        if self.n_missing:
            line += f"; marker not found in {self.n_missing} frames"
        if self.ambiguous:
            line += ("; AMBIGUOUS: the wheel turns more than half a revolution between "
                     "frames, so only the angle modulo 360 deg was compared")
        return line


def _gl_camera(model, data, camera):
    """The camera mjr_render would use, as an mjvGLCamera (mono average)."""
    import mujoco
    cam = camera_argument(model, camera)
    if isinstance(cam, str):
        name = cam
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = model.camera(name).id
    scene = mujoco.MjvScene(model, maxgeom=max(100, 2 * model.ngeom))
    mujoco.mjv_updateScene(model, data, mujoco.MjvOption(), mujoco.MjvPerturb(), cam,
                           mujoco.mjtCatBit.mjCAT_ALL, scene)
    return mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])


class MarkerPlane:
    """Maps the pixels of a `width` × `height` frame to the marker plane (see module doc)."""

    def __init__(self, model, traj, *, camera="front", width: int, height: int):
        from ..model import HINGE
        poser = Poser(model, traj)
        data = poser.set(0.0)
        try:
            bar, disk = model.geom(MARKER), model.geom(DISK)
        except KeyError:
            raise ParameterError(f"the model has no geoms {MARKER!r} and {DISK!r}") from None
        jid = model.joint(HINGE).id
        axis = np.array(data.xaxis[jid])
        anchor = np.array(data.xanchor[jid])
        bar_pos, bar_mat = np.array(data.geom_xpos[bar.id]), data.geom_xmat[bar.id].reshape(3, 3)
        glcam = _gl_camera(model, data, camera)
        o = np.array(glcam.pos, dtype=float)
        fwd, up = np.array(glcam.forward, dtype=float), np.array(glcam.up, dtype=float)
        if np.dot(o - bar_pos, axis) < 0:  # the face toward the camera
            axis = -axis
        half = float(np.sum(np.abs(bar_mat.T @ axis) * model.geom_size[bar.id]))
        face = bar_pos + half * axis
        self.origin = anchor + np.dot(face - anchor, axis) * axis
        radial = bar_pos - self.origin
        radial -= np.dot(radial, axis) * axis
        self.e1 = radial / np.linalg.norm(radial)
        self.e2 = np.cross(np.array(data.xaxis[jid]), self.e1)  # θ-increasing direction
        self.radius = 0.95 * float(model.geom_size[disk.id][0])
        # pixel rays through the frustum (mjr_render's glFrustum)
        bottom, top, near = glcam.frustum_bottom, glcam.frustum_top, glcam.frustum_near
        halfw = glcam.frustum_width or 0.5 * (width / height) * (top - bottom)
        xs = glcam.frustum_center + (2.0 * (np.arange(width) + 0.5) / width - 1.0) * halfw
        ys = bottom + (1.0 - (np.arange(height) + 0.5) / height) * (top - bottom)
        right = np.cross(fwd, up)
        d = (fwd * near)[None, None, :] + xs[None, :, None] * right + ys[:, None, None] * up
        dn = d @ axis
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.dot(self.origin - o, axis) / dn
            q = o + s[..., None] * d - self.origin
            c1, c2 = q @ self.e1, q @ self.e2
            inside = (s > 0) & (np.hypot(c1, c2) <= self.radius)
        rows, cols = np.flatnonzero(inside.any(1)), np.flatnonzero(inside.any(0))
        if rows.size < 3 or cols.size < 3:
            raise ParameterError(f"camera {camera!r} does not see the wheel's marked face")
        self.window = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
        self.c1, self.c2 = c1[self.window], c2[self.window]
        # each pixel's area on the plane, m²: |∂c/∂u × ∂c/∂v| (uniform for a parallel plane)
        c1v, c1u = np.gradient(self.c1)
        c2v, c2u = np.gradient(self.c2)
        self.area = np.where(inside[self.window], np.abs(c1u * c2v - c2u * c1v), 0.0)
        size = model.geom_size[bar.id]
        #: less red area than this (m², 20 % of the bar's face) means "marker not found"
        self.min_area = 0.2 * 4.0 * float(size[0] * size[2])

    def angle(self, frame: np.ndarray) -> float:
        """Measured θ (rad, in (−π, π]) of one RGB frame, or nan if no marker is seen."""
        crop = frame[self.window].astype(np.int16)
        r, g, b = crop[..., 0], crop[..., 1], crop[..., 2]
        red = (r >= 90) & (g * 20 <= r * 9) & (b * 20 <= r * 9)
        w = np.where(red, self.area, 0.0)
        if w.sum() < self.min_area:
            return float("nan")
        return math.atan2(float((w * self.c2).sum()), float((w * self.c1).sum()))


def measure_angles(frames, plane: MarkerPlane) -> np.ndarray:
    """θ modulo 2π (rad, nan where not found) of each frame."""
    return np.array([plane.angle(f) for f in frames])


def compare(measured: np.ndarray, reference: np.ndarray, *, tolerance_deg: float = 2.0,
            n_expected: int | None = None, fps: float = float("nan")) -> VideoCheck:
    """Unwrap `measured` (rad mod 2π, nan = missing) and compare with `reference` θ (rad)."""
    n = min(len(measured), len(reference))
    measured, reference = np.asarray(measured[:n], float), np.asarray(reference[:n], float)
    ok = np.isfinite(measured)
    idx = np.flatnonzero(ok)
    errors = np.full(n, np.nan)
    unwrapped = np.full(n, np.nan)
    ambiguous = bool(idx.size > 1 and np.any(np.abs(np.diff(reference[idx])) > math.pi))
    if idx.size:
        phase = np.unwrap(measured[idx])
        phase += 2 * math.pi * round((reference[idx[0]] - phase[0]) / (2 * math.pi))
        unwrapped[idx] = phase
        diff = phase - reference[idx]
        if ambiguous:
            diff = (diff + math.pi) % (2 * math.pi) - math.pi
        errors[idx] = np.degrees(diff)
    abs_err = np.abs(errors[idx]) if idx.size else np.array([np.inf])
    worst = int(idx[np.argmax(abs_err)]) if idx.size else 0
    max_err = float(abs_err.max())
    rms = float(np.sqrt(np.mean(abs_err ** 2)))
    n_expected = len(reference) if n_expected is None else n_expected
    missing = int(n - idx.size)
    passed = bool(max_err <= tolerance_deg and missing == 0 and len(measured) == n_expected)
    return VideoCheck(max_err, rms, worst, int(len(measured)), passed, ambiguous,
                      float(tolerance_deg), int(n_expected), missing, float(fps),
                      errors, unwrapped)


def check_video(path, traj, *, tolerance_deg: float = 2.0, camera: str | None = "front",
                model=None) -> VideoCheck:
    """Read the video at `path` back and check the wheel angle in it against `traj`.

    Frame k of the video is compared with θ(k/fps) (fps read from the video). The video
    must have been rendered with the same `camera` (any camera seeing the marked face
    works; ``front`` is the one meant for it). Returns a `VideoCheck`; `passed` needs
    every frame within `tolerance_deg` (deg), the marker found in every frame and
    floor(t_end·fps) + 1 frames.

    Raises:
      ParameterError: unreadable video, unknown camera, or a camera not seeing the wheel.
    """
    from .frames import model_for
    from .video import frame_rate, iter_video, probe_video
    tolerance_deg = check_number("tolerance_deg", tolerance_deg, 0.0, 180.0, low_open=True, unit="deg")
    model = model_for(traj, model)
    info = probe_video(path)
    plane = MarkerPlane(model, traj, camera=camera, width=info.width, height=info.height)
    measured = np.array([plane.angle(frame) for frame in iter_video(path, info)])
    fps = frame_rate(info, len(measured))
    if not (math.isfinite(fps) and fps > 0):
        raise ParameterError(f"cannot read the frame rate of {str(path)!r}")
    reference = sample(traj, traj.theta, np.arange(len(measured)) / fps)
    n_expected = int(math.floor(float(traj.t[-1]) * fps + 1e-9)) + 1
    return compare(measured, reference, tolerance_deg=tolerance_deg, n_expected=n_expected,
                   fps=fps)
