"""The rigid device without engine plugins, for MJX (JAX) and MuJoCo Warp.

MJX runs no engine plugins (`mjx.put_model` of the device stops at its plugin sensors:
``NotImplementedError [<mjtSensor.mjSENS_PLUGIN: 47>] not supported``), and MuJoCo Warp
rejects body, actuator and sensor plugins. `mjx_spec` is `flywheel_mj.model.build_spec`
of a rigid-mode device with what they cannot run taken out or replaced:

- the strap plugin and its sensors are removed (rigid mode has no strap force anyway);
- `user_torque` and `user_force` are plain motors (held ctrl: no stage-time input, so RK4
  is first order against a continuous input, as the held-input rows of `validate` are);
- ``noslip_iterations`` = 0 (MJX skips the no-slip pass without a word; with it off, plain
  MuJoCo on this model is what MJX computes; it moves ω by about 1e-8 rad/s on the seed
  workout);
- autoreset is left enabled (Warp refuses ``mjDSBL_AUTORESET``).

Polynomial joint damping (a drag k·ω|ω|) is accepted by MJX 3.17 and then ignored, so a
device with drag is refused here rather than silently simulated without it.
`scripts/mjx_check.py` measures the variant under MJX against plain MuJoCo.
"""

from __future__ import annotations

import mujoco

from .model import USER_FORCE, USER_TORQUE, build_spec
from .params import Device, ParameterError


def mjx_spec(device: Device = Device()) -> mujoco.MjSpec:
    """The rigid device with no plugins, no no-slip pass and native motors, as an MjSpec."""
    if device.mode != "rigid":
        raise ParameterError("the MJX variant is rigid mode only: MJX runs no engine plugin, "
                             "and the strap with its yo-yo turnaround is one")
    if getattr(device, "drag", 0.0):
        raise ParameterError("the MJX variant has no drag: MJX ignores polynomial joint damping")
    spec = build_spec(device)
    for sensor in list(spec.sensors):
        if sensor.type == mujoco.mjtSensor.mjSENS_PLUGIN:
            spec.delete(sensor)
    for name in (USER_TORQUE, USER_FORCE):
        old = spec.actuator(name)
        joint, ctrlrange = old.target, list(old.ctrlrange)
        spec.delete(old)
        motor = spec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                                  ctrlrange=ctrlrange, ctrllimited=1)
        motor.gear[0] = 1.0
    for instance in list(spec.plugins):
        spec.delete(instance)
    spec.option.noslip_iterations = 0
    spec.option.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    spec.nuserdata = 0
    return spec


def mjx_model(device: Device = Device()) -> mujoco.MjModel:
    """`mjx_spec(device)` compiled (for ``mujoco.mjx.put_model``)."""
    return mjx_spec(device).compile()
