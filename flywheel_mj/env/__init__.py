"""A dm_control environment on the flywheel scene.

    from flywheel_mj import env
    environment = env.load("hold_speed", random=0, target_speed=15.0)
    step = environment.reset()
    while not step.last():
        step = environment.step([2.0])          # user torque, N m

`load` returns a `dm_control.rl.control.Environment` (a `dm_env.Environment`) whose physics
is a `FlywheelPhysics` (accessors ``omega()``, ``theta()``, ``power()``, ``strap_tension()``…)
and whose task is one of `TASKS` (see each task class for observations and reward).

The rigid-mode tasks act on the axle (user torque, N m); ``yoyo_workout`` is strap mode: the
action is the handle force (N) and its physics, `YoyoPhysics`, has the yo-yo strap as the
device's `flywheel.strap` engine plugin (no callback is installed):

    environment = env.load("yoyo_workout", random=0)   # device defaults to Device(mode="strap")
    step = environment.reset()
    while not step.last():
        step = environment.step([40.0])          # handle force, N
"""

from __future__ import annotations

import inspect
import math

from dm_control.rl import control

from ..params import Device, ParameterError, Simulation, check_number
from .physics import FlywheelPhysics, YoyoPhysics
from .strap_task import STRAP_PHASES, YoyoWorkout
from .tasks import CONTROL_TIMESTEP, PHASES, FlywheelTask, HoldSpeed, Schedule, TargetPower, Workout

#: Task name → task class.
TASKS: dict[str, type[FlywheelTask]] = {
    "hold_speed": HoldSpeed,
    "target_power": TargetPower,
    "workout": Workout,
    "yoyo_workout": YoyoWorkout,
}

#: Options of every task, read by `load` itself (the rest go to the task's constructor).
PHYSICS_OPTIONS = ("device", "physics_timestep", "integrator")
#: Keys `load` accepts in ``environment_kwargs``.
ENVIRONMENT_KWARGS = ("time_limit", "control_timestep", "flat_observation")
_INTERNAL = ("random", "flat_observation")


def task_options(task: str) -> tuple[str, ...]:
    """Every keyword option `load` accepts for `task`, sorted.

    The keyword-only parameters of the task class's ``__init__`` and, as long as an
    ``__init__`` forwards ``**kwargs`` to its parent, of the parents' (so a strap task that
    defines its own bound ``max_force`` does not offer the rigid tasks' ``max_torque``).
    """
    cls = _task_class(task)
    names = set(PHYSICS_OPTIONS)
    for klass in cls.__mro__:
        if not (isinstance(klass, type) and issubclass(klass, FlywheelTask)) or "__init__" not in vars(klass):
            continue
        params = inspect.signature(klass.__init__).parameters.values()
        names.update(p.name for p in params if p.kind is p.KEYWORD_ONLY and p.name not in _INTERNAL)
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            break
    return tuple(sorted(names))


def _task_class(task: str) -> type[FlywheelTask]:
    if task not in TASKS:
        raise ParameterError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
    return TASKS[task]


def load(task: str = "hold_speed", *, random=None, environment_kwargs: dict | None = None,
         **options) -> control.Environment:
    """The flywheel environment for `task`.

    Args:
      task: a key of `TASKS`.
      random: seed (int), `numpy.random.RandomState` or None; the task's initial-state
        randomness. Same seed, same actions → identical episodes.
      environment_kwargs: ``time_limit`` (s; default the task's), ``control_timestep`` (s,
        a multiple of the physics timestep; default 0.01), ``flat_observation`` (bool).
      **options: ``device`` (`Device`; default ``Device(mode=<the task's MODE>)``),
        ``physics_timestep`` (s, default 0.001), ``integrator`` (default "rk4"), and the
        task's own (`task_options(task)`).

    Raises:
      ParameterError: unknown task, option or environment kwarg (the message lists the
        valid ones), or an option out of its range.
    """
    cls = _task_class(task)
    valid = task_options(task)
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise ParameterError(f"unknown option(s) {', '.join(unknown)} for task {task!r}; "
                             f"valid options: {', '.join(valid)}")
    env_kwargs = dict(environment_kwargs or {})
    bad = sorted(set(env_kwargs) - set(ENVIRONMENT_KWARGS))
    if bad:
        raise ParameterError(f"unknown environment_kwargs {', '.join(bad)}; "
                             f"valid: {', '.join(ENVIRONMENT_KWARGS)}")

    device = options.pop("device", Device(mode=cls.MODE))
    if not isinstance(device, Device):
        raise ParameterError(f"device must be a flywheel_mj.params.Device (got {device!r})")
    if getattr(device, "mode", cls.MODE) != cls.MODE:
        raise ParameterError(f"task {task!r} needs a {cls.MODE}-mode device "
                             f"(got device.mode = {device.mode!r})")
    sim = Simulation(dt=options.pop("physics_timestep", 1e-3),
                     integrator=options.pop("integrator", "rk4"))
    flat = env_kwargs.get("flat_observation", False)
    if not isinstance(flat, bool):
        raise ParameterError(f"flat_observation must be True or False (got {flat!r})")
    task_obj = cls(random=random, flat_observation=flat, **options)
    task_obj.check_device(device)

    step = env_kwargs.get("control_timestep", CONTROL_TIMESTEP)
    step = check_number("control_timestep", step, 0.0, math.inf, low_open=True, unit="s")
    n_sub = round(step / sim.dt)
    if n_sub < 1 or abs(n_sub * sim.dt - step) > 1e-9 * step:
        raise ParameterError(f"control_timestep = {step:g} s must be a multiple of the physics "
                             f"timestep {sim.dt:g} s")
    limit = env_kwargs.get("time_limit", task_obj.default_time_limit())
    if limit != math.inf:  # inf: no limit
        limit = check_number("time_limit", limit, 0.0, math.inf, low_open=True, unit="s (or inf)")

    physics = cls.PHYSICS.from_device(device, sim=sim)
    return control.Environment(physics, task_obj, time_limit=limit, n_sub_steps=n_sub,
                               flat_observation=flat)


__all__ = ["load", "TASKS", "task_options", "FlywheelPhysics", "YoyoPhysics", "FlywheelTask",
           "HoldSpeed", "TargetPower", "Workout", "YoyoWorkout", "Schedule", "PHASES",
           "STRAP_PHASES", "CONTROL_TIMESTEP", "ParameterError"]
