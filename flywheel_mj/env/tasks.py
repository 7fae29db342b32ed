"""Tasks on the flywheel: hold a speed, deliver a power per rep, a workout with phases.

Timing, for every task: the physics timestep h is 1 ms (RK4) by default; the control
timestep Δ is 10 ms (`CONTROL_TIMESTEP`), so each action is held for Δ/h = 10 physics
steps (a zero-order hold: `Simulation`'s "held" input). The phase of a control step is that
of its start; its reward and the next observation are taken from the state at its end.

The tasks here are rigid-mode (`MODE`): the action is the user torque on the axle (actuator
`user_torque`, `ACTUATOR`), spec ``BoundedArray((1,), [−τ_max], [τ_max])`` N m with τ_max the
``max_torque`` option, clipped to the actuator's ctrlrange. The strap-mode task
(`flywheel_mj.env.strap_task.YoyoWorkout`) subclasses `FlywheelTask` with ``MODE = "strap"``,
``ACTUATOR = USER_FORCE``, ``PHYSICS = YoyoPhysics`` and its own bound ``max_force``: the
work accounting (u·Δlength of the actuator's transmission) carries over unchanged.

Observations are float64 arrays in SI units, named; each task's docstring lists them.
Rewards use `dm_control.utils.rewards.tolerance` with the Gaussian sigmoid:
tol(x; δ, M) = 1 if |x| ≤ δ, else 0.1^((d/M)²) with d = |x| − δ.
"""

from __future__ import annotations

import collections

import numpy as np
from dm_control.suite import base
from dm_control.utils import rewards
from dm_env import specs

from ..model import HINGE, USER_TORQUE
from ..params import ParameterError, check_integer, check_number
from .physics import USER_ACTUATORS, FlywheelPhysics

CONTROL_TIMESTEP = 0.01  #: s, default control timestep Δ
PHASES = ("concentric", "eccentric", "rest")  #: order of the one-hot ``phase`` observation
_EPS = 1e-6  # s: physics time accumulates round-off; phase boundaries are read at t + _EPS


def tol(x: float, tolerance: float, margin: float) -> float:
    """1 if |x| ≤ tolerance, else 0.1^((d/margin)²), d = |x| − tolerance (rewards.tolerance)."""
    return rewards.tolerance(float(x), bounds=(-tolerance, tolerance), margin=margin,
                             sigmoid="gaussian", value_at_margin=0.1)


class Schedule:
    """`reps` repetitions of the same phases, back to back: ((kind, duration s), ...)."""

    def __init__(self, phases: tuple[tuple[str, float], ...], reps: int):
        self.reps = check_integer("reps", reps, 1, 10_000)
        self.phases = tuple((k, d) for k, d in phases if d > 0)
        self.period = sum(d for _, d in self.phases)  #: length of one rep, s
        self.duration = self.reps * self.period        #: length of the protocol, s

    def at(self, t: float) -> tuple[str, int, float, float]:
        """(kind, rep index from 0, phase start s, phase end s) at time t; kind "done" after."""
        t = t + _EPS
        rep = int(t // self.period)
        if rep >= self.reps:
            return "done", self.reps, self.duration, float("inf")
        start = rep * self.period
        for kind, d in self.phases:
            if t < start + d:
                return kind, rep, start, start + d
            start += d
        return self.phases[-1][0], rep, start - self.phases[-1][1], start  # round-off guard


class FlywheelTask(base.Task):
    """Common machinery: action spec and clipping, work per control step, observation specs."""

    MODE = "rigid"
    ACTUATOR = USER_TORQUE
    #: The `FlywheelPhysics` class `flywheel_mj.env.load` builds for the task.
    PHYSICS = FlywheelPhysics
    #: Observation name → shape; the order of the observation dict.
    OBSERVATIONS: dict[str, tuple[int, ...]] = {}
    #: Phases in which the action acts; in the others (rest, done) the torque is 0.
    ACTIVE_PHASES: tuple[str, ...] = ("hold", "concentric", "eccentric")

    def __init__(self, *, max_torque: float = 10.0, random=None, flat_observation=False):
        self._setup(check_number("max_torque", max_torque, 0.0, 1e3, unit="N m", low_open=True), random, flat_observation)

    def _setup(self, max_action: float, random, flat_observation) -> None:
        """Common initialisation; `max_action` bounds the action spec (N m or N)."""
        base.Task.__init__(self, random=random)
        self._max_action = max_action
        self._flat = bool(flat_observation)
        self._applied = 0.0       # action held over the current control step (N m or N)
        self._step_work = 0.0     # user work over the last control step, J
        self._step_time = 0.0     # length of the last control step, s

    def default_time_limit(self) -> float:
        """Episode length when ``environment_kwargs`` gives no ``time_limit``, s."""
        return 10.0

    def check_device(self, device) -> None:
        """Raise `ParameterError` if an option does not fit `device` (called by `load`)."""

    def phase(self, physics) -> tuple[str, int, float, float]:
        """(kind, rep, start s, end s) of the phase at the current time (`Schedule.at`)."""
        return "hold", 0, 0.0, float("inf")

    # -- dm_control Task interface ------------------------------------------------------
    def action_spec(self, physics):
        low, high = physics.named.model.actuator_ctrlrange[self.ACTUATOR]
        return specs.BoundedArray((1,), np.float64, [max(low, -self._max_action)],
                                  [min(high, self._max_action)], name=self.ACTUATOR)

    def observation_spec(self, physics):
        if self._flat:
            n = sum(int(np.prod(s)) for s in self.OBSERVATIONS.values())
            return collections.OrderedDict(observations=specs.Array((n,), np.float64, "observations"))
        return collections.OrderedDict(
            (name, specs.Array(shape, np.float64, name)) for name, shape in self.OBSERVATIONS.items())

    def initialize_episode(self, physics):
        # base.Task.initialize_episode only recolours suite materials, which this scene lacks.
        physics.named.data.qpos[HINGE] = self.random.uniform(-np.pi, np.pi)
        physics.named.data.qvel[HINGE] = self.initial_speed()
        self._applied = self._step_work = self._step_time = 0.0
        self._phase_before = self.phase(physics)
        self.start_episode()

    def before_step(self, action, physics):
        spec = self.action_spec(physics)
        u = float(np.asarray(action, dtype=float).reshape(-1)[0])
        if not np.isfinite(u):
            raise ParameterError(f"the action must be finite (got {u!r} {self.ACTUATOR})")
        u = min(max(u, spec.minimum[0]), spec.maximum[0])  # outside the spec: clipped
        self._phase_before = self.phase(physics)
        if self._phase_before[0] not in self.ACTIVE_PHASES:
            u = 0.0
        physics.named.data.ctrl[self.ACTUATOR] = u
        self._applied = u
        self._coord = self._user_coordinate(physics)
        self._t0 = physics.data.time

    def after_step(self, physics):
        self._step_work = self._applied * (self._user_coordinate(physics) - self._coord)
        self._step_time = physics.data.time - self._t0
        self.end_control_step(physics)

    def _user_coordinate(self, physics) -> float:
        return physics.user_work_coordinates()[USER_ACTUATORS.index(self.ACTUATOR)]

    # -- hooks for the tasks -------------------------------------------------------------
    def initial_speed(self) -> float:
        """ω at the start of an episode, rad/s: U(0, 1), a small nudge."""
        return self.random.uniform(0.0, 1.0)

    def start_episode(self) -> None:
        """Reset the task's per-episode accumulators."""

    def end_control_step(self, physics) -> None:
        """Update accumulators after a control step (self._step_work, _step_time are set)."""

    def _observation(self, **values):
        return collections.OrderedDict(
            (name, np.asarray(values[name], dtype=np.float64).reshape(shape))
            for name, shape in self.OBSERVATIONS.items())


class HoldSpeed(FlywheelTask):
    """Reach and hold the target wheel speed ω* (``target_speed``, rad/s).

    Observations: ``wheel_velocity`` ω (rad/s, joint ``hinge``), ``speed_error`` ω − ω*
    (rad/s), ``user_torque`` the torque held over the last control step (N m); each (1,).
    Reward per control step: r = tol(ω − ω*; δ, M) with δ = ``speed_tolerance`` (default 1%
    of ω*) and M = ``speed_margin`` (default ω*/2), both rad/s.
    Start: θ ~ U(−π, π), ω ~ U(0, ω*/2). Time limit 10 s.
    """

    OBSERVATIONS = {"wheel_velocity": (1,), "speed_error": (1,), "user_torque": (1,)}

    def __init__(self, *, target_speed: float = 20.0, speed_tolerance: float | None = None,
                 speed_margin: float | None = None, **common):
        super().__init__(**common)
        self.target_speed = check_number("target_speed", target_speed, 0.0, 1e4, unit="rad/s", low_open=True)
        self._tolerance = 0.01 * self.target_speed if speed_tolerance is None else \
            check_number("speed_tolerance", speed_tolerance, 0.0, 1e4, unit="rad/s", low_open=False)
        self._margin = 0.5 * self.target_speed if speed_margin is None else \
            check_number("speed_margin", speed_margin, 0.0, 1e4, unit="rad/s", low_open=True)

    def initial_speed(self) -> float:
        return self.random.uniform(0.0, 0.5 * self.target_speed)

    def get_observation(self, physics):
        omega = physics.omega()
        return self._observation(wheel_velocity=omega, speed_error=omega - self.target_speed,
                                 user_torque=self._applied)

    def get_reward(self, physics):
        return tol(physics.omega() - self.target_speed, self._tolerance, self._margin)


class _Reps(FlywheelTask):
    """A task on a `Schedule`; the torque is zero in rest phases (the user rests)."""

    schedule: Schedule

    def default_time_limit(self) -> float:
        return self.schedule.duration

    def phase(self, physics):
        return self.schedule.at(physics.data.time)

    def _phase_obs(self, physics) -> tuple[np.ndarray, float]:
        kind, _, _, end = self.phase(physics)
        onehot = np.array([kind == k for k in PHASES], dtype=np.float64)
        return onehot, (end - physics.data.time if kind != "done" else 0.0)


class TargetPower(_Reps):
    """Deliver a target mean power P* (``target_power``, W) in each rep.

    Protocol: ``reps`` (5) reps of ``rep_duration`` (2 s) each followed by ``rest`` (1 s);
    in rest the user torque is 0. P̄ = W_rep / T_rep, the user's work over the rep
    (Σ u_k·Δθ_k, exact for the held torque) over its duration.
    Observations: ``wheel_velocity`` (rad/s), ``power`` τ·ω now (W), ``rep_mean_power`` W so
    far / time so far in the current or last rep (W), ``phase`` one-hot over `PHASES`,
    ``phase_time_left`` (s).
    Reward: r = tol(P̄ − P*; δ, P*/2) on the control step that ends a rep, 0 on all others,
    δ = ``power_tolerance`` (default 5% of P*). An episode's return is at most ``reps``.
    Start: θ ~ U(−π, π), ω ~ U(0, 1) rad/s. Time limit: the protocol's length (15 s).
    """

    OBSERVATIONS = {"wheel_velocity": (1,), "power": (1,), "rep_mean_power": (1,),
                    "phase": (len(PHASES),), "phase_time_left": (1,)}

    def __init__(self, *, target_power: float = 30.0, power_tolerance: float | None = None,
                 reps: int = 5, rep_duration: float = 2.0, rest: float = 1.0, **common):
        super().__init__(**common)
        self.target_power = check_number("target_power", target_power, 0.0, 1e6, unit="W", low_open=True)
        self._tolerance = 0.05 * self.target_power if power_tolerance is None else \
            check_number("power_tolerance", power_tolerance, 0.0, 1e6, unit="W", low_open=False)
        self.schedule = Schedule((("concentric", check_number("rep_duration", rep_duration, 0, 1e4, unit="s", low_open=True)),
                                  ("rest", check_number("rest", rest, 0, 1e4, unit="s", low_open=False))), reps)

    def start_episode(self):
        self._rep_work = self._rep_time = 0.0
        self._rep_index = -1
        self._finished = None  # mean power of the rep that ended on the last step, W

    def end_control_step(self, physics):
        kind, rep, _, _ = self._phase_before
        self._finished = None
        if kind != "concentric":
            return
        if rep != self._rep_index:
            self._rep_index, self._rep_work, self._rep_time = rep, 0.0, 0.0
        self._rep_work += self._step_work
        self._rep_time += self._step_time
        if self.phase(physics)[:2] != ("concentric", rep):
            self._finished = self._rep_work / self._rep_time

    def get_observation(self, physics):
        onehot, left = self._phase_obs(physics)
        mean = self._rep_work / self._rep_time if self._rep_time > 0 else 0.0
        return self._observation(wheel_velocity=physics.omega(), power=physics.power(),
                                 rep_mean_power=mean, phase=onehot, phase_time_left=left)

    def get_reward(self, physics):
        if self._finished is None:
            return 0.0
        return tol(self._finished - self.target_power, self._tolerance, 0.5 * self.target_power)


class Workout(_Reps):
    """A workout: each rep a concentric phase, an eccentric (braking) phase, then rest.

    Protocol: ``reps`` (3) × [concentric ``concentric_duration`` (2 s), eccentric
    ``eccentric_duration`` (2 s), rest ``rest`` (1 s)]. Rigid mode: in the eccentric phase the
    user brakes the wheel with a negative torque; in rest the torque is 0.
    Reward per control step of length Δ, by the phase it started in:
      concentric: r = tol(P̄ − P*; δ_P, P*/2), P̄ = W_step/Δ the user's mean power over the
        step (W), P* = ``concentric_power`` (30 W), δ_P = ``power_tolerance`` (10% of P*);
      eccentric: r = tol(ω − ω_ref; δ_ω, M_ω), ω_ref(t) = ω_e·max(0, 1 − (t − t_e)/T_e), a
        linear stop from ω_e (ω at the phase start t_e) to 0 at its end; δ_ω =
        ``speed_tolerance`` (0.5 rad/s), M_ω = ``speed_margin`` (5 rad/s);
      rest: r = 0.
    Observations: ``wheel_velocity`` (rad/s), ``power`` τ·ω now (W), ``phase`` one-hot over
    `PHASES`, ``phase_time_left`` (s), ``reference_velocity`` ω_ref (rad/s; 0 outside the
    eccentric phase). Start: θ ~ U(−π, π), ω ~ U(0, 1) rad/s. Time limit 15 s.
    """

    OBSERVATIONS = {"wheel_velocity": (1,), "power": (1,), "phase": (len(PHASES),),
                    "phase_time_left": (1,), "reference_velocity": (1,)}

    def __init__(self, *, concentric_power: float = 30.0, power_tolerance: float | None = None,
                 speed_tolerance: float = 0.5, speed_margin: float = 5.0, reps: int = 3,
                 concentric_duration: float = 2.0, eccentric_duration: float = 2.0,
                 rest: float = 1.0, **common):
        super().__init__(**common)
        self.concentric_power = check_number("concentric_power", concentric_power, 0.0, 1e6, unit="W", low_open=True)
        self._power_tolerance = 0.1 * self.concentric_power if power_tolerance is None else \
            check_number("power_tolerance", power_tolerance, 0.0, 1e6, unit="W", low_open=False)
        self._speed_tolerance = check_number("speed_tolerance", speed_tolerance, 0, 1e4, unit="rad/s", low_open=False)
        self._speed_margin = check_number("speed_margin", speed_margin, 0.0, 1e4, unit="rad/s", low_open=True)
        self.schedule = Schedule((
            ("concentric", check_number("concentric_duration", concentric_duration, 0, 1e4, unit="s", low_open=True)),
            ("eccentric", check_number("eccentric_duration", eccentric_duration, 0, 1e4, unit="s", low_open=False)),
            ("rest", check_number("rest", rest, 0, 1e4, unit="s", low_open=False))), reps)

    def start_episode(self):
        self._brake_from = None  # (rep, ω_e, t_e, T_e) of the current eccentric phase

    def end_control_step(self, physics):
        kind, rep, start, end = self.phase(physics)
        if kind == "eccentric" and (self._brake_from is None or self._brake_from[0] != rep):
            self._brake_from = (rep, physics.omega(), start, end - start)  # ω_e at t_e

    def _reference(self, rep: int, t: float) -> float | None:
        if self._brake_from is None or self._brake_from[0] != rep:
            return None
        _, omega_e, t_e, span = self._brake_from
        return omega_e * max(0.0, 1.0 - (t - t_e) / span)

    def reference_velocity(self, physics) -> float:
        """ω_ref at the current time, rad/s (0 outside an eccentric phase)."""
        kind, rep, _, _ = self.phase(physics)
        ref = self._reference(rep, physics.data.time) if kind == "eccentric" else None
        return 0.0 if ref is None else ref

    def get_observation(self, physics):
        onehot, left = self._phase_obs(physics)
        return self._observation(wheel_velocity=physics.omega(), power=physics.power(), phase=onehot,
                                 phase_time_left=left, reference_velocity=self.reference_velocity(physics))

    def get_reward(self, physics):
        kind, rep, _, _ = self._phase_before
        if kind == "concentric":
            mean_power = self._step_work / self._step_time
            return tol(mean_power - self.concentric_power, self._power_tolerance,
                       0.5 * self.concentric_power)
        ref = self._reference(rep, physics.data.time) if kind == "eccentric" else None
        if ref is not None:
            return tol(physics.omega() - ref, self._speed_tolerance, self._speed_margin)
        return 0.0
