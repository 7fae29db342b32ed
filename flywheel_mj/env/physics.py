"""`FlywheelPhysics`: the flywheel scene as a dm_control `Physics` with physical accessors.

The model is the one `flywheel_mj.driver.simulate` runs, plugins included (the strap with
its yo-yo turnaround is the `flywheel.strap` engine plugin): no callback is installed, so
physics objects can be copied, pickled and stepped in threads like any dm_control physics.
`YoyoPhysics` is its strap-mode subclass, with the accessors of the yo-yo strap's phases.

Every accessor reads the model's elements by name (`flywheel_mj.model`'s constants), never
by index, and returns a float in SI units. After a dm_control step (``legacy_step=True``,
the `control.Environment` default) positions, velocities, tendon and actuator lengths and
velocities describe the current state; ``actuator_force`` is the force of MuJoCo's last force
evaluation, i.e. the held control of the step just taken.
"""

from __future__ import annotations

import mujoco
import numpy as np
from dm_control.mujoco import engine, wrapper

from ..driver import configure
from ..events import geometry_of
from ..model import (HANDLE_SLIDE, HINGE, STRAP_PAID_OUT, STRAP_STRETCH, STRAP_STRETCH_RATE,
                     STRAP_TENSION, STRAP_TORQUE, STRAP_LEVER_ARM, USER_FORCE, USER_TORQUE,
                     compile_model, strap_config)
from ..params import Device, ParameterError, Simulation
from ..reference.pulley import PulleyGeometry

#: The actuators through which the user does work: a torque on the axle (rigid mode) and a
#: force on the handle (strap mode).
USER_ACTUATORS = (USER_TORQUE, USER_FORCE)


class FlywheelPhysics(engine.Physics):
    """The flywheel scene (device, floor, lights, cameras ``front``, ``perspective``, ``top``).

    Build it with `from_device`; ``render(camera_id="front")`` works with an offscreen GL
    (set ``MUJOCO_GL=egl`` before importing mujoco or dm_control).
    """

    @classmethod
    def from_device(cls, device: Device = Device(), *,
                    sim: Simulation = Simulation()) -> "FlywheelPhysics":
        """The scene with `device`'s parameters (``device.mode`` included), configured by `sim`.

        `sim` sets the physics timestep, the integrator and the friction constraint's time
        constant exactly as `flywheel_mj.driver.configure` does for `simulate` (its t_end and
        input mode play no part here: the environment holds each action over a control step).
        """
        model = compile_model(device)
        configure(model, sim)
        physics = cls.from_model(wrapper.MjModel(model))
        physics.reset(physics.model.ptr.key("home").id)
        return physics

    # -- the wheel ---------------------------------------------------------------------
    def theta(self) -> float:
        """Wheel angle θ about the axle (+y), rad (unwrapped: grows with every turn)."""
        return float(self.named.data.qpos[HINGE][0])

    def omega(self) -> float:
        """Wheel angular velocity ω, rad/s."""
        return float(self.named.data.qvel[HINGE][0])

    def wheel_inertia(self) -> float:
        """Moment of inertia of the rotating assembly about the axle, kg m² (from the mass
        matrix, so it includes any joint armature)."""
        full = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model.ptr, self.data.ptr, full)
        dof = self.model.ptr.joint(HINGE).dofadr[0]
        return float(full[dof, dof])

    def kinetic_energy(self) -> float:
        """Kinetic energy of the device, ½ q̇ᵀ M q̇ (wheel + handle), J.

        In rigid mode the handle stays at rest and this is ½ I ω².
        """
        qvel = np.array(self.data.qvel, dtype=float)
        mq = np.zeros_like(qvel)
        mujoco.mj_mulM(self.model.ptr, self.data.ptr, mq, qvel)
        return float(0.5 * qvel @ mq)

    # -- the user ----------------------------------------------------------------------
    def user_torque(self) -> float:
        """User torque on the axle that MuJoCo applied (ctrl clipped to ctrlrange), N m."""
        return float(self.named.data.actuator_force[USER_TORQUE])

    def user_force(self) -> float:
        """User force on the handle that MuJoCo applied (strap mode), N."""
        return float(self.named.data.actuator_force[USER_FORCE])

    def power(self) -> float:
        """Instantaneous user power Σ F_a·v_a over the user actuators, W.

        F_a is the applied actuator force (N m or N), v_a its transmission's velocity
        (rad/s or m/s): τ_user·ω in rigid mode, F·ẋ on the handle in strap mode.
        """
        force = self.named.data.actuator_force
        velocity = self.named.data.actuator_velocity
        return float(sum(force[a] * velocity[a] for a in USER_ACTUATORS))

    def user_work_coordinates(self) -> np.ndarray:
        """Transmission lengths of the user actuators (θ in rad, x in m), shape (2,).

        The work of a held control u over a step is u·Δ(length) (exact for a constant
        force), which is how the tasks account the work delivered per rep.
        """
        return np.array([self.named.data.actuator_length[a] for a in USER_ACTUATORS])

    # -- the handle and the strap --------------------------------------------------------
    def handle_position(self) -> float:
        """Handle position x along +x from the home pose, m."""
        return float(self.named.data.qpos[HANDLE_SLIDE][0])

    def handle_velocity(self) -> float:
        """Handle velocity ẋ, m/s."""
        return float(self.named.data.qvel[HANDLE_SLIDE][0])

    def strap_stretch(self) -> float:
        """Strap stretch s = x − p(θ), m (negative: slack; the `strap_stretch` sensor)."""
        return self._sensor(STRAP_STRETCH)

    def strap_stretch_rate(self) -> float:
        """ṡ, m/s (the `strap_stretch_rate` sensor)."""
        return self._sensor(STRAP_STRETCH_RATE)

    def strap_tension(self) -> float:
        """Strap tension T in the current state, N (0 in rigid mode; the `strap_tension`
        sensor of the `flywheel.strap` plugin: max(0, k·s + c·ṡ), or the linear law).

        Sensors describe the state after a dm_control step (its `mj_step1` computes them)
        and after a reset alike.
        """
        return self._sensor(STRAP_TENSION)

    def strap_torque(self) -> float:
        """Torque of the strap on the wheel, p′(θ)·T, N m (the `strap_torque` sensor)."""
        return self._sensor(STRAP_TORQUE)

    def paid_out(self) -> float:
        """Paid-out strap length p(θ), m (negative: wound past its end; a sensor)."""
        return self._sensor(STRAP_PAID_OUT)

    def _sensor(self, name: str) -> float:
        return float(self.named.data.sensordata[name][0]) + 0.0  # + 0.0: no negative zero


class YoyoPhysics(FlywheelPhysics):
    """Strap mode with the yo-yo strap: the physics `flywheel_mj.driver.simulate` runs.

    The same model as `FlywheelPhysics` (the strap is the `flywheel.strap` plugin, winding
    by the device's `PulleyGeometry`: by default the anchor's half turn at full strap length,
    p = L + r0·sin(θ − θ_end) over it), built from a strap-mode device; these accessors add
    the phases of the yo-yo.
    """

    @classmethod
    def from_device(cls, device: Device = Device(mode="strap"), *,
                    sim: Simulation = Simulation()) -> "YoyoPhysics":
        """The strap-mode scene with `device`'s parameters, configured by `sim` as for
        `simulate` (timestep, integrator, friction time constant)."""
        if device.mode != "strap":
            raise ParameterError(f"YoyoPhysics is strap mode only (got device.mode = {device.mode!r})")
        return super().from_device(device, sim=sim)

    def pulley_radius(self) -> float:
        """Radius r of the drum the strap winds on, m (the strap plugin's config)."""
        return float(strap_config(self.model.ptr)["radius"])

    def geometry(self) -> PulleyGeometry:
        """The winding law the plugin runs, from its config (radius, length, thickness,
        wound_radius, turnaround)."""
        return geometry_of(strap_config(self.model.ptr))

    def strap_lever_arm(self) -> float:
        """p′(θ) = dp/dθ, m: the radius R(θ) at which the strap leaves the drum while it pays
        out, r0·cos(θ − θ_end) over the anchor's half turn, −R(θ) once it rewinds (a sensor)."""
        return self._sensor(STRAP_LEVER_ARM)

    def strap_side(self) -> float:
        """σ = −sign(p′): −1 while the strap pays out, +1 once the wheel rewinds it (past
        θ_end + π/2 with the anchor's half turn, past θ_end with the kink)."""
        return -1.0 if self.strap_lever_arm() > 0.0 else 1.0

    def paid_out_rate(self) -> float:
        """ṗ = p′(θ)·ω, m/s: positive while the strap pays out (concentric), negative while
        the spinning wheel rewinds it (eccentric)."""
        return self.strap_lever_arm() * self.omega() + 0.0
