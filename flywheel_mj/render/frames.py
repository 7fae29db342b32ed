"""Frames of a simulated workout, rendered from the trajectory's own samples (no re-simulation).

Frame k shows the device at t_k = k/fps, k = 0..floor(t_end·fps): the wheel angle θ(t_k)
interpolated linearly between the trajectory's samples (dt = 1 ms: the interpolation
error is below α·dt²/8, about 1e-6 rad for the seed workout), the hinge set to θ and the
handle's slide joint to the trajectory's handle position ``x`` (strap mode) or, in rigid
mode, where a yo-yo strap of the device's `strap_length` would hold it
(`flywheel_mj.strap.display_handle`: the rigid model has no handle dynamics, and the
r·θ of a never-ending strap, 13.4 m by the end of the seed workout, would leave every view).
"""

from __future__ import annotations

import math
from typing import Callable, Generator

import numpy as np

from ..params import ParameterError, check_integer, check_number

#: Names accepted for MuJoCo's free camera (besides None).
FREE = "free"
#: The free camera's view: azimuth and elevation (deg), distance (in units of the model's
#: extent, m), looking at the model's center.
FREE_AZIMUTH, FREE_ELEVATION, FREE_DISTANCE = 65.0, -20.0, 1.9

Progress = Callable[[int, int], None]


def camera_names(model) -> list[str]:
    """Names of the model's cameras, in model order."""
    return [model.camera(i).name for i in range(model.ncam)]


def free_camera(model):
    """A free ``MjvCamera`` with a three-quarter view of the whole device."""
    import mujoco
    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, cam)
    cam.lookat[:] = model.stat.center
    cam.azimuth, cam.elevation = FREE_AZIMUTH, FREE_ELEVATION
    cam.distance = FREE_DISTANCE * model.stat.extent
    return cam


def camera_argument(model, camera):
    """What ``Renderer.update_scene(camera=…)`` takes for `camera` (name, None or "free").

    Raises:
      ParameterError: unknown camera name (the message lists the valid ones).
    """
    if camera is None or camera == FREE:
        return free_camera(model)
    names = camera_names(model)
    if not isinstance(camera, str) or camera not in names:
        valid = ", ".join(names + [FREE])
        raise ParameterError(f"camera must be one of {valid} (got {camera!r})")
    return camera


def check_size(model, width, height) -> tuple[int, int]:
    """Validate a frame size (px) against the model's offscreen buffer; return (w, h).

    Raises:
      ParameterError: not a positive integer, or above ``<visual><global offwidth offheight>``.
    """
    limits = {"width": int(model.vis.global_.offwidth), "height": int(model.vis.global_.offheight)}
    out = []
    for name, value in (("width", width), ("height", height)):
        value = check_integer(f"{name} (pixels)", value, 1)
        if value > limits[name]:
            raise ParameterError(
                f"{name} must be at most {limits[name]} px, the model's offscreen buffer "
                f"(visual/global off{name}; got {value})")
        out.append(int(value))
    return out[0], out[1]


def check_fps(fps) -> float:
    """Validate a frame rate, frames/s.

    Raises:
      ParameterError: not a finite number > 0 (or above 1000).
    """
    return check_number("fps", fps, 0.0, 1000.0, low_open=True, unit="frames/s")


def frame_times(traj, fps: float) -> np.ndarray:
    """Times of the frames, s: k/fps for k = 0..floor(t_end·fps) (frame 0 at t = 0)."""
    fps = check_fps(fps)
    t_end = float(traj.t[-1])
    n = int(math.floor(t_end * fps + 1e-9)) + 1
    return np.arange(n) / fps


def sample(traj, values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """`values` (one per trajectory sample) interpolated linearly at `times` (s)."""
    return np.interp(times, traj.t, values)


class Poser:
    """Writes a wheel angle θ (rad) into an ``MjData`` and updates the kinematics."""

    def __init__(self, model, traj):
        import mujoco
        from ..model import HANDLE_SLIDE, HINGE, STRAP_VISUAL
        self._mujoco = mujoco
        self.model = model
        self.data = mujoco.MjData(model)
        try:
            self.hinge = int(model.joint(HINGE).qposadr[0])
        except KeyError:
            raise ParameterError(f"the model has no hinge joint named {HINGE!r}") from None
        self.slide: int | None
        try:
            self.slide = int(model.joint(HANDLE_SLIDE).qposadr[0])
        except KeyError:
            self.slide = None
        self.radius = float(traj.device.pulley_radius)
        self.device = traj.device
        self.strap_mode = hasattr(traj, "x")
        if model.nkey and "home" in [model.key(i).name for i in range(model.nkey)]:
            mujoco.mj_resetDataKeyframe(model, self.data, model.key("home").id)
        # The drawn strap (a visual-only spatial tendon from the pulley to the handle):
        # MuJoCo draws a spatial tendon shorter than the upper end of its spring deadband
        # as a sagging catenary. A negligible stiffness switches that drawing on; the
        # deadband's upper end is set per frame to the strap's paid-out length, so a slack
        # strap sags and a taut one is straight. (This model copy only renders.)
        self.visual = None
        try:
            self.visual = int(model.tendon(STRAP_VISUAL).id)
        except KeyError:
            pass
        if self.visual is not None:
            mujoco.mj_kinematics(model, self.data)
            mujoco.mj_tendon(model, self.data)
            self.home_length = float(self.data.ten_length[self.visual])
            model.tendon_stiffness[self.visual] = 1e-9
        # The strap leaves the drum at the radius of its last wound turn (render/drum.py).
        self.drum = None
        if self.strap_mode:
            from .drum import DrumDrawing
            self.drum = DrumDrawing(model, self.device, self.data)
        self.theta = 0.0

    def set(self, theta: float, x: float | None = None):
        """Pose the device at wheel angle `theta` (rad) and handle position `x` (m; default
        r·θ, the strap paid out by a rigid strap); returns the ``MjData``."""
        self.theta = float(theta)
        self.data.qpos[self.hinge] = theta
        if self.slide is not None:
            x = self.radius * theta if x is None else x
            self.data.qpos[self.slide] = x
        if self.drum is not None and self.drum.site is not None:
            self.model.site_pos[self.drum.site] = self.drum.exit_site(theta)
        self._mujoco.mj_forward(self.model, self.data)
        if self.visual is not None:
            if self.strap_mode:
                # the drawn length is the straight line from the exit to the handle; it sags
                # by what the strap is paid out beyond the handle, p(θ) − x (slack), and is
                # straight (the deadband's end just below the length) when taut
                from ..strap import paid_out
                slack = float(paid_out(theta, self.device)) - (x or 0.0)
                rest = float(self.data.ten_length[self.visual]) + (slack if slack > 0 else -1e-6)
            else:  # rigid mode: the drawn strap is always taut
                rest = self.home_length + (x or 0.0) - 1e-6
            self.model.tendon_lengthspring[self.visual] = [0.0, rest]
        return self.data

    def decorate(self, scene) -> None:
        """Add what the model does not hold to `scene` after ``update_scene``: the wound strap
        as a roll or on a cone (`flywheel_mj.render.drum`)."""
        if self.drum is not None:
            self.drum.decorate(scene, self.theta)


def model_for(traj, model):
    if model is not None:
        return model
    from ..model import compile_model
    return compile_model(traj.device)


def iter_frames(traj, *, camera: str | None = "front", width: int = 640, height: int = 480,
                fps: float = 30, model=None, progress: Progress | None = None,
                body: str | None = None) -> Generator[np.ndarray, None, None]:
    """Frames of `traj` one at a time: (height, width, 3) uint8 arrays, RGB.

    All arguments are validated before this returns (not at the first frame).
    `progress(done, total)` is called after each frame; an exception it raises stops
    the rendering (and propagates).

    Raises:
      ParameterError: unknown camera, size beyond the offscreen buffer, fps ≤ 0.
      RenderUnavailable: no OpenGL backend works.
    """
    exercise = None
    if body not in (None, "none"):  # a person on the device (flywheel_mj.body; render only)
        from ..body.render import body_model, exercise_for
        exercise = exercise_for(traj, str(body))
        model = body_model(exercise) if model is None else model
    model = model_for(traj, model)
    cam = camera_argument(model, camera)
    width, height = check_size(model, width, height)
    times = frame_times(traj, fps)
    thetas = sample(traj, traj.theta, times)
    xs = handle_positions(traj, times)
    from .gl import require_backend
    require_backend()
    if exercise is not None:
        from ..body.render import make_poser
        poser = make_poser(model, traj, exercise)
    else:
        poser = Poser(model, traj)
    return _generate(poser, cam, width, height, thetas, xs, progress)


def handle_positions(traj, times: np.ndarray) -> np.ndarray:
    """Handle positions (m) at `times`: a strap trajectory's ``x``, or in rigid mode the
    display convention `flywheel_mj.strap.display_handle` of the sampled θ."""
    x = getattr(traj, "x", None)
    if x is None:
        from ..strap import display_handle
        return display_handle(sample(traj, traj.theta, times), traj.device)
    return sample(traj, np.asarray(x, dtype=float), times)


def _generate(poser, cam, width, height, thetas, xs, progress):
    from .gl import make_renderer
    total = len(thetas)
    with make_renderer(poser.model, width=width, height=height) as renderer:
        for k, theta in enumerate(thetas):
            x = None if xs is None else float(xs[k])
            renderer.update_scene(poser.set(float(theta), x), camera=cam)
            poser.decorate(renderer.scene)
            frame = renderer.render()
            if progress is not None:
                progress(k + 1, total)
            yield frame


def render_frames(traj, *, camera: str | None = "front", width: int = 640, height: int = 480,
                  fps: float = 30, model=None, progress: Progress | None = None,
                  body: str | None = None) -> np.ndarray:
    """All frames of `traj` as one (n_frames, height, width, 3) uint8 array, RGB.

    n_frames = floor(t_end·fps) + 1; frame k shows t = k/fps s. `camera` is one of the
    model's cameras (``front``, ``perspective``, ``top``) or None / ``"free"`` for a
    three-quarter free view. Memory: n_frames·width·height·3 bytes (222 MB for the
    8 s seed clip at 640×480, 30 fps): use `iter_frames` to stream.
    """
    frames = iter_frames(traj, camera=camera, width=width, height=height, fps=fps,
                         model=model, progress=progress, body=body)
    n = len(frame_times(traj, fps))
    out = np.empty((n, height, width, 3), dtype=np.uint8)
    for k, frame in enumerate(frames):
        out[k] = frame
    return out
