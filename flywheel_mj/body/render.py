"""The render-only scene with a body: the device's scene, the humanoid attached with
`MjSpec.attach` (prefix ``body-``), the platform or seat and footplate, the harness strap
(squat) and a camera ``body`` that frames the whole body and the device.

This model copy only renders: nothing here is simulated, and the body does not change the
device's dynamics (the person's dynamics are the handle mass; `flywheel_mj.body`).
"""

from __future__ import annotations

import numpy as np

from .humanoid import HARNESS_SITE, Body, human_spec
from .pose import Exercise, Poser, check_exercise

PREFIX = "body-"
CAMERA = "body"


def body_spec(exercise: Exercise):
    """The device's scene (`flywheel_mj.model.build_spec`) with the body and its props."""
    from ..model import build_spec
    spec = build_spec(exercise.device)
    frame = spec.worldbody.add_frame()
    spec.attach(human_spec(exercise.body), prefix=PREFIX, frame=frame)
    world = spec.worldbody
    c, h0 = exercise.centre, exercise.handle0
    wood = [0.55, 0.42, 0.30, 1.0]
    rubber = [0.12, 0.12, 0.13, 1.0]
    k = exercise.scale
    if exercise.name == "squat":
        zp = exercise.platform_z
        # the platform on four legs, over the idler; the strap rises through it
        world.add_geom(name="body_platform", type=_box(), pos=[c[0] + 0.05, c[1], zp - 0.015],
                       size=[0.32 * k, 0.32 * k, 0.015], rgba=rubber, contype=0, conaffinity=0)
        for sx in (-1, 1):
            for sy in (-1, 1):
                world.add_geom(type=_box(), pos=[c[0] + 0.05 + sx * 0.28 * k, c[1] + sy * 0.28 * k,
                                                 (zp - 0.03) / 2], size=[0.02, 0.02, (zp - 0.03) / 2],
                               rgba=[0.2, 0.35, 0.55, 1], contype=0, conaffinity=0)
        world.add_geom(name="body_idler", type=_cylinder(), pos=[c[0] - 0.02, c[1], h0[2] + 0.02],
                       zaxis=[0, 1, 0], size=[0.02, 0.02, 0], rgba=[0.55, 0.57, 0.6, 1],
                       contype=0, conaffinity=0)
        world.add_site(name="body_idler", pos=[c[0], c[1], h0[2]], size=[0.006, 0, 0], group=4)
        tendon = spec.add_tendon(name="body_strap", rgba=[0.95, 0.65, 0.10, 1], width=0.008)
        tendon.wrap_site("strap_end")
        tendon.wrap_site("body_idler")
        tendon.wrap_site(PREFIX + HARNESS_SITE)
        # the harness belt around the hips
        spec.body(PREFIX + "root").add_geom(type=_cylinder(), pos=[0, -0.05 * k, 0], zaxis=[0, 1, 0],
                                            size=[0.105 * k, 0.03 * k, 0], rgba=[0.1, 0.1, 0.1, 1],
                                            contype=0, conaffinity=0, group=1)
        look, dist = [c[0] - 0.3, c[1], zp + 0.5 * exercise.body.height], 3.6
    else:
        zp = exercise.platform_z
        world.add_geom(name="body_seat", type=_box(), pos=[c[0] + 0.1, c[1], zp / 2],
                       size=[0.25 * k, 0.22 * k, zp / 2], rgba=rubber, contype=0, conaffinity=0)
        foot_x = _toes_x(exercise) - 0.02 * k  # the plate just ahead of the toes
        world.add_geom(name="body_footplate", type=_box(), pos=[foot_x, c[1], 0.14 * k],
                       size=[0.015, 0.2 * k, 0.14 * k], euler=[0, -0.25, 0], rgba=wood,
                       contype=0, conaffinity=0)
        look, dist = [0.5 * (c[0] + h0[0]), c[1], 0.45], 2.9
    # the whole body and the device, from the side the front camera looks from
    eye = np.array(look) + np.array([0.0, -dist, 0.35])
    world.add_camera(name=CAMERA, pos=eye, xyaxes=[1, 0, 0, 0, 0.12, 1], fovy=45)
    return spec


def _toes_x(exercise: Exercise) -> float:
    """The x (m) of the toes nearest the wheel in the exercise's starting pose (the feet
    stay there: the IK holds them)."""
    import mujoco
    model = exercise.model
    data = mujoco.MjData(model)
    data.qpos[:] = exercise.neutral
    mujoco.mj_kinematics(model, data)
    return float(min(data.xpos[model.body(name).id][0] for name in ("ltoes", "rtoes")))


def _box():
    import mujoco
    return mujoco.mjtGeom.mjGEOM_BOX


def _cylinder():
    import mujoco
    return mujoco.mjtGeom.mjGEOM_CYLINDER


def body_model(exercise: Exercise):
    """The compiled render-only model of `body_spec`."""
    return body_spec(exercise).compile()


def exercise_for(traj, name: str, body: Body = Body()) -> Exercise:
    """The exercise `name` placed for `traj`'s device and range (x_top = the largest x)."""
    check_exercise(name)
    x = getattr(traj, "x", None)
    if x is None:
        from ..params import ParameterError
        raise ParameterError("body needs mode = strap (the body follows the handle)")
    return Exercise(name, traj.device, body, float(np.max(x)))


def qpos_indices(model) -> np.ndarray:
    """The render model's qpos addresses of the body's joints, in the body's own order."""
    out: list[int] = []
    for j in range(model.njnt):
        if model.joint(j).name.startswith(PREFIX):
            n = {0: 7, 1: 4}.get(int(model.jnt_type[j]), 1)
            a = int(model.jnt_qposadr[j])
            out.extend(range(a, a + n))
    return np.array(out, dtype=int)


def make_poser(model, traj, exercise: Exercise):
    """A frame poser (`flywheel_mj.render.frames.Poser`) that also poses the body by IK at
    each frame's handle position, warm-started from the previous frame."""
    from ..render.frames import Poser as DevicePoser

    class BodyPoser(DevicePoser):
        def __init__(self):
            super().__init__(model, traj)
            self.ik = Poser(exercise)
            self.index = qpos_indices(model)

        def set(self, theta: float, x: float | None = None):
            q = self.ik.pose(0.0 if x is None else float(x))
            self.data.qpos[self.index] = q
            return super().set(theta, x)

    return BodyPoser()
