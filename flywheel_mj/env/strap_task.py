"""The strap-mode task: a yo-yo workout with concentric and eccentric phases.

The user pulls the handle (actuator `user_force`, N); the strap unwinds from the pulley and
spins the wheel up (concentric). At full strap length L the still-spinning wheel rewinds the
strap on the other side and pulls the handle back toward the pulley; the user resists it and
brakes the wheel (eccentric). When the wheel stops, the next pull unwinds the strap again
(the wheel now turning the other way), and so on: one rep is a concentric phase and the
eccentric phase after it. The physics is `YoyoPhysics` (the yo-yo strap of
the `flywheel.strap` engine plugin), i.e. what
`flywheel_mj.driver.simulate` runs in strap mode with held input.
"""

from __future__ import annotations

import numpy as np

from ..model import HANDLE_SLIDE, HINGE, USER_FORCE
from ..params import ParameterError
from .physics import YoyoPhysics
from ..params import check_integer, check_number
from .tasks import FlywheelTask, tol

#: Order of the one-hot ``phase`` observation of the strap task.
STRAP_PHASES = ("concentric", "eccentric")
#: ṗ below −PHASE_SPEED (m/s) is the eccentric phase; a wheel at rest is concentric (the
#: user is about to pull).
PHASE_SPEED = 1e-3


def strap_phase(physics: YoyoPhysics) -> str:
    """"eccentric" while the wheel rewinds the strap (ṗ < −`PHASE_SPEED`), else "concentric"."""
    return "eccentric" if physics.paid_out_rate() < -PHASE_SPEED else "concentric"


class YoyoWorkout(FlywheelTask):
    """A yo-yo workout on the strap device: ``reps`` reps of a pull and its braking.

    Action: the force F on the handle (N, actuator ``user_force``; positive pulls away from
    the pulley), spec ``BoundedArray((1,), [−F_max], [F_max])`` with F_max = ``max_force``
    (60 N); an action outside it is clipped. Each action is held over the control step Δ
    (10 ms, 10 physics steps of 1 ms RK4).

    Phases, from the state (paid-out strap length p(θ) by the device's `PulleyGeometry`,
    ṗ = p′(θ)·ω with the lever arm p′ of the plugin's sensor): eccentric while ṗ < −1 mm/s (the wheel rewinds the
    strap and pulls the handle back), concentric otherwise (the strap pays out, or the wheel
    is at rest). A rep ends when an eccentric phase does (the wheel stops or reverses). A
    control step belongs to the phase of its start.

    Reward per control step, with W = F·Δx the user's work over it (exact for the held
    force; x the handle position) and P̄ = W/Δ its mean user power (W):
      concentric: r = tol(P̄ − P*; δ, P*/2), P* = ``concentric_power`` (30 W);
      eccentric:  r = tol(−P̄ − ρ·P̄_c; δ, P*/2): the user's braking power −P̄ tracks ρ
        (``eccentric_ratio``, 1.0) times P̄_c, the mean user power of the rep's concentric
        phase (Σ W / Σ Δ over its concentric steps; 0 before any);
      δ = ``power_tolerance`` (10% of P*), tol as in `flywheel_mj.env.tasks`; r ∈ [0, 1].
    The strap may not overrun: if the wheel is still rewinding when the strap is fully
    wound (p < 0 at the end of a step: the handle would hit the device) the step's reward
    is 0 and the episode terminates with discount 0. So the eccentric phase must also bring
    the wheel to rest before the strap is back in. The episode terminates with discount 1
    when ``reps`` (3) reps are done; the time limit is 10 s by default.

    Observations (float64, SI): ``wheel_velocity`` ω (rad/s), ``handle_position`` x (m, 0 at
    home), ``handle_velocity`` v (m/s), ``strap_tension`` T = max(0, k·s + c·ṡ) (N),
    ``paid_out`` p (m), each (1,); ``phase`` one-hot over `STRAP_PHASES` (2,);
    ``power`` F·v, the held force times the handle velocity now (W), ``rep_concentric_power``
    P̄_c of the current rep (W), ``reps_left`` reps still to do; each (1,).

    Start: at rest, the strap taut (no stretch) with p₀ ~ U(0, ``start_payout``) paid out
    (0.03 m): θ₀ the angle at which the first side has paid out p₀ (p₀/r0 on a plain
    drum), x₀ = p₀. The device defaults to ``Device(mode="strap")``.
    """

    MODE = "strap"
    ACTUATOR = USER_FORCE
    PHYSICS = YoyoPhysics
    ACTIVE_PHASES = STRAP_PHASES
    OBSERVATIONS = {"wheel_velocity": (1,), "handle_position": (1,), "handle_velocity": (1,),
                    "strap_tension": (1,), "paid_out": (1,), "phase": (len(STRAP_PHASES),),
                    "power": (1,), "rep_concentric_power": (1,), "reps_left": (1,)}

    def __init__(self, *, max_force: float = 60.0, concentric_power: float = 30.0,
                 eccentric_ratio: float = 1.0, power_tolerance: float | None = None,
                 reps: int = 3, start_payout: float = 0.03, random=None, flat_observation=False):
        self._setup(check_number("max_force", max_force, 0.0, 1e4, low_open=True, unit="N"), random,
                    flat_observation)
        self.concentric_power = check_number("concentric_power", concentric_power, 0.0, 1e6,
                                             low_open=True, unit="W")
        self.eccentric_ratio = check_number("eccentric_ratio", eccentric_ratio, 0.0, 100.0)
        self._tolerance = 0.1 * self.concentric_power if power_tolerance is None else \
            check_number("power_tolerance", power_tolerance, 0.0, 1e6, low_open=False, unit="W")
        self._margin = 0.5 * self.concentric_power
        self.reps = check_integer("reps", reps, 1, 10_000)
        self.start_payout = check_number("start_payout", start_payout, 0.0, 1e3, low_open=False, unit="m")

    def check_device(self, device) -> None:
        if not self.start_payout < device.strap_length:
            raise ParameterError(f"start_payout = {self.start_payout:g} m must be below the "
                                 f"device's strap_length = {device.strap_length:g} m")

    # -- episode ------------------------------------------------------------------------
    def initialize_episode(self, physics):
        p0 = self.random.uniform(0.0, self.start_payout)
        physics.named.data.qpos[HINGE] = physics.geometry().angle_paid_out(p0)
        physics.named.data.qpos[HANDLE_SLIDE] = p0
        physics.named.data.qvel[HINGE] = physics.named.data.qvel[HANDLE_SLIDE] = 0.0
        self._applied = self._step_work = self._step_time = 0.0
        self._kind, self._rep, self._phase_start = strap_phase(physics), 0, 0.0
        self._phase_before = self.phase(physics)
        self._con_work = self._con_time = 0.0   # concentric work (J) and time (s) of the rep
        self._ecc_work = self._ecc_time = 0.0   # braking work −ΣW (J) and time (s) of the rep
        self._reward = 0.0
        self._overrun = False
        #: (P̄_c, P̄_e) of each completed rep, W: mean concentric power and mean braking power.
        self.completed_reps: list[tuple[float, float]] = []

    def phase(self, physics) -> tuple[str, int, float, float]:
        """(kind, rep from 0, phase start s, inf): the phase of the current state."""
        return self._kind, self._rep, self._phase_start, float("inf")

    def rep_concentric_power(self) -> float:
        """P̄_c of the current rep so far, W (0 before its first concentric step)."""
        return self._con_work / self._con_time if self._con_time > 0 else 0.0

    def end_control_step(self, physics):
        kind = self._phase_before[0]
        power = self._step_work / self._step_time
        if kind == "concentric":
            self._con_work += self._step_work
            self._con_time += self._step_time
            reward = tol(power - self.concentric_power, self._tolerance, self._margin)
        else:
            self._ecc_work -= self._step_work
            self._ecc_time += self._step_time
            target = self.eccentric_ratio * self.rep_concentric_power()
            reward = tol(-power - target, self._tolerance, self._margin)
        self._overrun = physics.paid_out() < 0.0
        self._reward = 0.0 if self._overrun else reward
        now = strap_phase(physics)
        if now != self._kind:
            if self._kind == "eccentric":  # the wheel stopped or reversed: the rep is done
                braking = self._ecc_work / self._ecc_time if self._ecc_time > 0 else 0.0
                self.completed_reps.append((float(self.rep_concentric_power()), float(braking)))
                self._rep += 1
                self._con_work = self._con_time = self._ecc_work = self._ecc_time = 0.0
            self._kind, self._phase_start = now, float(physics.data.time)

    # -- dm_control Task interface --------------------------------------------------------
    def get_reward(self, physics):
        return self._reward

    def get_termination(self, physics):
        if self._overrun:
            return 0.0
        if len(self.completed_reps) >= self.reps:
            return 1.0
        return None

    def get_observation(self, physics):
        onehot = np.array([self._kind == k for k in STRAP_PHASES], dtype=np.float64)
        return self._observation(
            wheel_velocity=physics.omega(), handle_position=physics.handle_position(),
            handle_velocity=physics.handle_velocity(), strap_tension=physics.strap_tension(),
            paid_out=physics.paid_out(), phase=onehot, power=physics.power(),
            rep_concentric_power=self.rep_concentric_power(),
            reps_left=self.reps - len(self.completed_reps))
