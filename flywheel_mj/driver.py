"""Run a device + workout in MuJoCo and return a `Trajectory`.

The model is the device as its MJCF states it: no global callback is installed. The
strap (with the yo-yo turnaround) is the `flywheel.strap` engine plugin, the user inputs
are `flywheel.input` actuator plugins (`flywheel_mj.plugin`). Per step the driver sets
each user actuator's ctrl and, in ``data.userdata``, how its input varies over the step:

- held input, and every one-stage integrator (Euler, implicitfast, discrete evaluate
  forces once per step, at t_k): ctrl = u(t_k), nothing else;
- RK4 with continuous input: ctrl = u(t_k) plus the coefficients a, b of the quadratic
  u(t_k + s) = ctrl + a·s + b·s² through u(t_k), u(t_k + h/2) and u(t_{k+1}⁻), so that
  RK4's stages see the input at their own times (fourth order);
- a force-velocity drive: its ω_max, evaluated by the plugin at each stage (continuous)
  or at the step's start and held (held input).

Every control of every step is thus known before the run, and `mujoco.rollout` serves
every run (``fast=True``, optionally multithreaded); the plain `mj_step` loop
(``fast=False``) gives the same numbers bit for bit. The plugins record in their state
what the integrator applied over each step (the stage-weighted input, tension and strap
torque), which the energy accounting uses.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import re
import sys
import threading
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from mujoco import rollout

from .model import (HANDLE_SLIDE, HINGE, STRAP, STRAP_LEVER_ARM, STRAP_PAID_OUT,
                    STRAP_STRETCH, STRAP_STRETCH_RATE, STRAP_TENSION, STRAP_TORQUE, USER_FORCE,
                    USER_TORQUE, compile_model, input_slot)
from .params import Device, ParameterError, Simulation, check_input_range
from . import plugin
from .errors import SimulationDiverged
from .profiles import seed_workout
from .trajectory import StrapTrajectory, Trajectory

INTEGRATOR_ENUM = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "discrete": mujoco.mjtIntegrator.mjINT_DISCRETE,
}

#: Time constant of the axle's friction constraint, in time steps: 2 is the smallest
#: MuJoCo accepts (its `refsafe` clamps anything shorter), i.e. the hardest friction.
FRICTION_TIMECONST_STEPS = 2.0

#: What a rollout's control vector holds: ctrl, then userdata (the input shapes).
CONTROL_SPEC = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_USERDATA
STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS

#: Offsets in a plugin instance's state (plugin/stage.h): the last step's stage-weighted
#: quantities start at 2 + n for an instance accumulating n of them.
LAST_INPUT = plugin.state_index(plugin.INPUT_PLUGIN, "last")  # flywheel.input: the applied force
#: flywheel.strap: the tension, the torque on the wheel, k·s + c·ṡ, the end stop's force
LAST_STRAP = plugin.state_index(plugin.STRAP_PLUGIN, "last")


def state_offsets(model: mujoco.MjModel, spec) -> dict[int, tuple[int, int]]:
    """{component bit: (offset, size)} of each component of a state of `spec` (an
    mjtState mask): MuJoCo lays a state out by its components in bit order."""
    out, offset, bit = {}, 0, 1
    while bit <= int(spec):
        if int(spec) & bit:
            size = mujoco.mj_stateSize(model, bit)
            out[bit] = (offset, size)
            offset += size
        bit <<= 1
    return out


@dataclass(frozen=True)
class Layout:
    """Addresses of the model's named elements (read by name, never hard-coded)."""

    hinge_qpos: int
    hinge_dof: int
    handle_qpos: int
    handle_dof: int
    user_torque: int   #: actuator id (= its ctrl address)
    user_force: int
    nstate: int        #: size of the full physics state
    state_qpos: int    #: offset of qpos in the full physics state
    state_qvel: int
    state_plugin: int  #: offset of the plugin state
    strap_state: int   #: offset of the strap instance in the plugin state
    input_state: dict  #: actuator id → offset of its input instance in the plugin state
    sensors: dict      #: sensor name → address in sensordata

    @classmethod
    def of(cls, model: mujoco.MjModel) -> "Layout":
        hinge, handle = model.joint(HINGE), model.joint(HANDLE_SLIDE)
        offsets = state_offsets(model, STATE_SPEC)
        actuators = {name: int(model.actuator(name).id) for name in (USER_TORQUE, USER_FORCE)}
        return cls(
            hinge_qpos=int(hinge.qposadr[0]), hinge_dof=int(hinge.dofadr[0]),
            handle_qpos=int(handle.qposadr[0]), handle_dof=int(handle.dofadr[0]),
            user_torque=actuators[USER_TORQUE], user_force=actuators[USER_FORCE],
            nstate=mujoco.mj_stateSize(model, STATE_SPEC),
            state_qpos=offsets[int(mujoco.mjtState.mjSTATE_QPOS)][0],
            state_qvel=offsets[int(mujoco.mjtState.mjSTATE_QVEL)][0],
            state_plugin=offsets[int(mujoco.mjtState.mjSTATE_PLUGIN)][0],
            strap_state=int(model.plugin_stateadr[_instance(model, STRAP)]),
            input_state={i: int(model.plugin_stateadr[model.actuator_plugin[i]])
                         for i in actuators.values()},
            sensors={name: int(model.sensor(name).adr[0]) for name in
                     (STRAP_TENSION, STRAP_STRETCH, STRAP_STRETCH_RATE, STRAP_PAID_OUT,
                      STRAP_LEVER_ARM, STRAP_TORQUE, USER_FORCE)})

    def actuator_name(self, actuator: int) -> str:
        return USER_TORQUE if actuator == self.user_torque else USER_FORCE

    def input_record(self, actuator: int) -> int:
        """Index, in a full physics state, of the force `actuator` applied over the last
        step (stage-weighted: N m or N)."""
        return self.state_plugin + self.input_state[actuator] + LAST_INPUT

    @property
    def strap_record(self) -> int:
        """Index, in a full physics state, of the strap's stage-weighted tension over the
        last step (N); its torque on the wheel (N m), k·s + c·ṡ (N) and the end stop's
        force on the handle (N) follow."""
        return self.state_plugin + self.strap_state + LAST_STRAP


def _instance(model: mujoco.MjModel, name: str) -> int:
    return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_PLUGIN, name))


def configure(model: mujoco.MjModel, sim: Simulation) -> None:
    """Set timestep, integrator and the friction time constant from `sim` (no recompile),
    the latter on every DOF with friction (the device's hinge; every hinge of a bank)."""
    model.opt.timestep = sim.dt
    model.opt.integrator = INTEGRATOR_ENUM[sim.integrator]
    model.dof_solref[model.dof_frictionloss > 0, 0] = FRICTION_TIMECONST_STEPS * sim.dt


def needs_stage_input(sim: Simulation) -> bool:
    """True when the integrator must see the input at its own stage times (RK4, continuous)."""
    return sim.integrator == "rk4" and sim.input == "continuous"


def step_inputs(profile, sim: Simulation) -> tuple[np.ndarray, np.ndarray | None]:
    """Inputs for the run: (value at the N steps' starts, RK4 stage values or None).

    The second array, made only for RK4 with continuous input, has shape (N, 3): the
    input at each step's start t_k, its middle t_k + h/2 and its end t_{k+1}. At the end
    of a step that falls on a profile breakpoint (a jump, e.g. a constant pulse switching
    off) the end value is the left limit u(t_{k+1}⁻), so the step never sees the next
    segment's value; the next step's start takes the right limit.
    """
    n, h = sim.n_steps, sim.dt
    starts = np.asarray(profile(np.arange(n) * h), dtype=float)
    if not needs_stage_input(sim):
        return starts, None
    mids = np.asarray(profile((np.arange(n) + 0.5) * h), dtype=float)
    end_times = (np.arange(n) + 1.0) * h
    ends = np.asarray(profile(end_times), dtype=float)
    breakpoints = np.asarray(getattr(profile, "breakpoints", lambda: ())(), dtype=float)
    if breakpoints.size:
        k = np.rint(breakpoints / h).astype(np.int64) - 1
        on_grid = (k >= 0) & (k < n) & (np.abs(breakpoints - end_times[np.clip(k, 0, n - 1)]) <= 1e-9 * h)
        k = k[on_grid]
        ends[k] = profile(end_times[k] - 1e-9 * h)
    return starts, np.column_stack([starts, mids, ends])


def quadratic_coefficients(stages: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(a, b), each (N,): u(s) = u0 + a·s + b·s² passes through the stage values
    (u0, u_mid, u1) of `stages` ((N, 3)) at s = 0, h/2, h; units of u per s and per s²."""
    u0, um, u1 = stages[:, 0], stages[:, 1], stages[:, 2]
    return (4.0 * um - 3.0 * u0 - u1) / h, 2.0 * (u0 - 2.0 * um + u1) / (h * h)


def control_matrix(model: mujoco.MjModel, actuator: int, starts: np.ndarray,
                   stages: np.ndarray | None, sim: Simulation, *, omega_max: float = 0.0,
                   layout: "Layout | None" = None) -> np.ndarray:
    """The per-step control vectors of a run, (N, nu + nuserdata) for `CONTROL_SPEC`:
    ctrl[actuator] = u(t_k), and the actuator's userdata slots (a, b, v_max, hold)."""
    lay = Layout.of(model) if layout is None else layout
    n = len(starts)
    controls = np.zeros((n, model.nu + model.nuserdata))
    controls[:, actuator] = starts
    slot = model.nu + input_slot(model, lay.actuator_name(actuator))
    if stages is not None:
        controls[:, slot], controls[:, slot + 1] = quadratic_coefficients(stages, sim.dt)
    if omega_max:
        controls[:, slot + 2] = omega_max
        controls[:, slot + 3] = 0.0 if needs_stage_input(sim) else 1.0
    return controls


def initial_state(model: mujoco.MjModel, *, omega0: float = 0.0, theta0: float = 0.0,
                  x0: float = 0.0, v0: float = 0.0) -> np.ndarray:
    """The full physics state at the `home` keyframe with the given wheel and handle state."""
    data = mujoco.MjData(model)
    lay = Layout.of(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.qpos[lay.hinge_qpos], data.qvel[lay.hinge_dof] = theta0, omega0
    data.qpos[lay.handle_qpos], data.qvel[lay.handle_dof] = x0, v0
    state = np.empty(lay.nstate)
    mujoco.mj_getState(model, data, state, STATE_SPEC)
    return state


class _WarningRoute:
    """MuJoCo's warning handler is one per process: while any run captures warnings, one
    router is installed, which hands each warning to the innermost capture of the thread
    that raised it (MuJoCo calls the handler on the thread that steps), or, from a thread
    with no capture, to the handler that was there before (or stderr, for MuJoCo's own).
    The previous handler is back once the last capture ends."""

    def __init__(self):
        self.lock = threading.Lock()
        self.local = threading.local()
        self.users = 0
        self.previous = None

    def __call__(self, message: str) -> None:
        stack = getattr(self.local, "stack", None)
        if stack:
            stack[-1].append(message)
        elif self.previous is not None:
            self.previous(message)
        else:
            print(f"MuJoCo warning: {message}", file=sys.stderr)

    @contextlib.contextmanager
    def capture(self):
        messages: list[str] = []
        with self.lock:
            if self.users == 0:
                self.previous = mujoco.get_mju_user_warning()
                mujoco.set_mju_user_warning(self)
            self.users += 1
        stack = self.local.__dict__.setdefault("stack", [])
        stack.append(messages)
        try:
            yield messages
        finally:
            stack.pop()
            with self.lock:
                self.users -= 1
                if self.users == 0:
                    mujoco.set_mju_user_warning(self.previous)
                    self.previous = None


_warnings = _WarningRoute()


def captured_warnings():
    """Collect the MuJoCo warnings of this thread's run in a list for its duration, instead
    of MuJoCo printing them and appending them to MUJOCO_LOG.TXT in the current directory
    (`_WarningRoute`: runs in other threads keep their own). The run reports a warning as
    `SimulationDiverged`."""
    return _warnings.capture()


#: Largest ω·h at which each integrator keeps an undamped oscillation bounded (RK4's
#: stability interval on the imaginary axis is 2√2; semi-implicit Euler's 2).
STABLE_OMEGA_H = {"rk4": 2.0 * math.sqrt(2.0), "euler": 2.0, "implicitfast": 2.0, "discrete": 2.0}


def stiffest_mode(device: Device) -> tuple[float, str]:
    """(ω rad/s, what it is) of the device's fastest dynamics: the strap's ringing in strap
    mode, the axle's decay rate b/I in rigid mode."""
    if device.mode == "strap":
        from .reference import natural_frequency
        return natural_frequency(device), (
            f"the strap ringing (k = {device.strap_stiffness:g} N/m between the handle's "
            f"{device.handle_mass:g} kg and the wheel)")
    return device.damping / device.inertia, (
        f"the axle's decay rate b/I ({device.damping:g} N m s on {device.inertia:g} kg m²)")


def diverged_message(device: Device, sim: Simulation, what: str, t_bad: float) -> str:
    """One line: where the run went bad, and the stiffest mode's period against dt."""
    omega, mode = stiffest_mode(device)
    line = f"{what} at t = {t_bad:.6g} s: the simulation diverged"
    limit = STABLE_OMEGA_H[sim.integrator]
    if omega > 0 and omega * sim.dt > 0.5 * limit:
        scale = (f"period {2 * math.pi / omega:.3g} s" if device.mode == "strap"
                 else f"time constant I/b = {1 / omega:.3g} s")
        line += (f"; the stiffest mode, {mode}, has {scale} against dt = {sim.dt:g} s (ω·dt = "
                 f"{omega * sim.dt:.3g}; {sim.integrator} needs below {limit:.3g}): lower dt "
                 f"below {limit / omega:.2g} s or make that mode slower")
    else:
        line += f" (dt = {sim.dt:g} s, integrator {sim.integrator}; try a smaller dt)"
    return line


class _Warned(SimulationDiverged):
    """MuJoCo raised a numerical warning in a run; `simulate` words it for the device."""

    def __init__(self, name: str, time: float):
        super().__init__(f"MuJoCo reported {name} at t = {time:g} s: the simulation diverged")
        self.name, self.time = name, time


def check_warnings(data: mujoco.MjData) -> None:
    """Raise `SimulationDiverged` (naming MuJoCo's warning and the time) if a step of `data`
    raised one of MuJoCo's numerical warnings (bad qacc, qvel, qpos or ctrl)."""
    bad = [w for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                       mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADCTRL)
           if data.warning[w].number > 0]
    if bad:
        raise _Warned(bad[0].name, float(data.time))


def _warned_message(err: _Warned, messages: list[str], device: Device, sim: Simulation) -> str:
    """The first warning MuJoCo gave (its text and time, e.g. "Nan, Inf or huge value in
    QVEL at DOF 1 ... Time = 0.0010.") worded for `diverged_message`."""
    text = messages[0] if messages else err.name
    found = re.search(r"Time = ([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)", text)
    t_bad = float(found.group(1)) if found else err.time
    what = re.sub(r"\s*The simulation is unstable\.?|\s*Time = [-+0-9.eE]+\.?", "", text).rstrip(". ")
    return diverged_message(device, sim, f"MuJoCo: {what}", t_bad)


def _final_sensors(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray,
                   control: np.ndarray | None = None) -> np.ndarray:
    """The sensors at `state`, with the per-step `control` vector (`CONTROL_SPEC`) applied."""
    mujoco.mj_setState(model, data, state, STATE_SPEC)
    if control is not None:
        mujoco.mj_setState(model, data, control, CONTROL_SPEC)
    mujoco.mj_forward(model, data)
    return data.sensordata.copy()


#: Steps between progress reports of a long run (and per `mujoco.rollout` call then).
PROGRESS_STEPS = 20_000


def run_plain(model: mujoco.MjModel, sim: Simulation, init: np.ndarray,
              controls: np.ndarray, stepper=None, progress=None) -> tuple[np.ndarray, np.ndarray]:
    """The plain `mj_step` loop over `controls` ((N, nu + nuserdata), `CONTROL_SPEC`).

    With an `flywheel_mj.events.EventStepper`, a step whose end state shows an event inside
    it is taken again by the stepper, which locates the event. Returns the full physics
    states (N + 1, nstate) and the sensor values at those states (N + 1, nsensordata).
    """
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, init, STATE_SPEC)
    n = len(controls)
    states = np.empty((n + 1, len(init)))
    sensors = np.empty((n + 1, model.nsensordata))
    states[0] = init
    nu = model.nu
    ctrl, userdata, step, get = data.ctrl, data.userdata, mujoco.mj_step, mujoco.mj_getState
    for k in range(n):
        if progress is not None and k % PROGRESS_STEPS == 0:
            progress(k, n)
        ctrl[:] = controls[k, :nu]
        userdata[:] = controls[k, nu:]
        step(model, data)
        sensors[k] = data.sensordata  # computed at the step's start: state k
        get(model, data, states[k + 1], STATE_SPEC)
        if stepper is None:
            continue
        # the sensors of state k + 1 as the next step computes them (the state is unchanged)
        ctrl[:] = controls[min(k + 1, n - 1), :nu]
        userdata[:] = controls[min(k + 1, n - 1), nu:]
        mujoco.mj_forward(model, data)
        if stepper.straddles(states[k:k + 2], np.stack([sensors[k], data.sensordata])):
            mujoco.mj_setState(model, data, states[k], STATE_SPEC)
            stepper.step(data, k)
            get(model, data, states[k + 1], STATE_SPEC)
    check_warnings(data)
    sensors[n] = _final_sensors(model, data, states[n], controls[n - 1])
    if progress is not None:
        progress(n, n)
    return states, sensors


#: Steps per `mujoco.rollout` call when events are located: the first chunk and the one
#: after an event, and the longest. Between, each chunk ends with the step that the
#: stepper's look-ahead (`EventStepper.scan`) predicts an event in, so a chunk rarely runs
#: far past one (the steps past an event are taken again).
CHUNK_STEPS = (16, 512)


def _rollout_chunk(model, data, states, sensors, controls, k: int, c: int, warm) -> None:
    """Steps k .. k + c − 1 by `mujoco.rollout` from states[k] (warm start `warm`), into
    states[k + 1 .. k + c] and the sensors of states k .. k + c − 1."""
    state = np.empty((1, c, states.shape[1]))
    sensordata = np.empty((1, c, model.nsensordata))
    rollout.rollout([model], [data], states[k][None, :], controls[None, k:k + c],
                    control_spec=CONTROL_SPEC, nstep=c, initial_warmstart=warm,
                    skip_checks=True, state=state, sensordata=sensordata)
    check_warnings(data)
    states[k + 1:k + c + 1], sensors[k:k + c] = state[0], sensordata[0]


def run_fast(model: mujoco.MjModel, sim: Simulation, init: np.ndarray, controls: np.ndarray,
             stepper=None, progress=None) -> tuple[np.ndarray, np.ndarray]:
    """`mujoco.rollout` over `controls`; the same returns as `run_plain`, bit for bit.

    With an event stepper the run goes in chunks: each chunk's first step that straddles an
    event is taken again by the stepper, and the next chunk starts after it. With
    `progress` (a ``progress(done, total)`` callable) a long run without events goes in
    chunks of `PROGRESS_STEPS`, each started with the previous one's warm start (which
    keeps it bit for bit).
    """
    data = mujoco.MjData(model)
    n = len(controls)
    if stepper is None:
        states = np.empty((n + 1, len(init)))
        sensors = np.empty((n + 1, model.nsensordata))
        states[0] = init
        chunk = PROGRESS_STEPS if progress is not None else n
        warm = np.zeros((1, model.nv))
        for k in range(0, n, chunk):
            c = min(chunk, n - k)
            _rollout_chunk(model, data, states, sensors, controls, k, c, warm)
            warm = data.qacc_warmstart[None, :].copy()
            if progress is not None:
                progress(k + c, n)
        sensors[n] = _final_sensors(model, data, states[-1])
        return states, sensors
    states = np.empty((n + 1, len(init)))
    sensors = np.empty((n + 1, model.nsensordata))
    states[0] = init
    probe, handler = mujoco.MjData(model), mujoco.MjData(model)
    k, chunk, warm = 0, CHUNK_STEPS[0], np.zeros((1, model.nv))
    while k < n:
        c = min(chunk, n - k)
        _rollout_chunk(model, data, states, sensors, controls, k, c, warm)
        sensors[k + c] = _final_sensors(model, probe, states[k + c], controls[min(k + c, n - 1)])
        if progress is not None and (k + c) // PROGRESS_STEPS > k // PROGRESS_STEPS:
            progress(k + c, n)
        # the chunk's rows and the two before it, for the next chunk's look-ahead
        lo = max(k - 2, 0)
        j, ahead = stepper.scan(states[lo:k + c + 1], sensors[lo:k + c + 1], k - lo, CHUNK_STEPS[1])
        if j is None:
            warm = data.qacc_warmstart[None, :].copy()
            k, chunk = k + c, ahead or min(2 * chunk, CHUNK_STEPS[1])
            continue
        mujoco.mj_setState(model, handler, states[k + j], STATE_SPEC)
        located = len(stepper.log)
        stepper.step(handler, k + j)
        mujoco.mj_getState(model, handler, states[k + j + 1], STATE_SPEC)
        warm = handler.qacc_warmstart[None, :].copy()
        # a step that located nothing (a slipping wheel in the stop's band) is most often
        # followed by another: one step next, then as the look-ahead says
        k, chunk = k + j + 1, CHUNK_STEPS[0] if len(stepper.log) > located else 1
    sensors[n] = _final_sensors(model, probe, states[n], controls[n - 1])
    if progress is not None:
        progress(n, n)
    return states, sensors


def constraint_torque(model: mujoco.MjModel, sim: Simulation, states: np.ndarray,
                      controls: np.ndarray, dof: int) -> np.ndarray:
    """(N + 1,) MuJoCo's constraint torque on `dof` (``qfrc_constraint``, N m: the joint's
    Coulomb friction) at each of the run's states, with the input of the step it starts
    (the last state: the last step's), as `mj_forward` computes it there (the model set
    for `sim` again, as the run had it; the solver started cold, no warm start): a
    measurement of the friction the engine applies, independent of the energy accounting.
    All states at once, in one `mujoco.batch.Batch` on one thread (bit for bit the loop
    of `mj_forward` over one MjData per state)."""
    from mujoco.batch import Batch
    configure(model, sim)
    n = len(states)
    batch = Batch(model, nsim=n, nthread=1)
    rows = batch.state
    rows[:] = 0.0
    in_rows = state_offsets(model, mujoco.mjtState.mjSTATE_INTEGRATION)
    inputs = controls[np.minimum(np.arange(n), len(controls) - 1)]
    for spec, values in ((STATE_SPEC, states), (CONTROL_SPEC, inputs)):
        for bit, (a, size) in state_offsets(model, spec).items():
            b = in_rows[bit][0]
            rows[:, b:b + size] = values[:, a:a + size]
    torque = batch.bind("qfrc_constraint")      # bound before the call that fills it
    batch.forward()
    return np.array(torque[:, dof])


def _check_finite(states: np.ndarray, sim: Simulation, device: Device) -> None:
    ok = np.all(np.isfinite(states), axis=1)
    if not np.all(ok):
        k = int(np.argmin(ok))
        raise SimulationDiverged(diverged_message(device, sim, "the state became non-finite",
                                                  k * sim.dt))


def simulate(device: Device = Device(), profile: Any = None,
             sim: Simulation = Simulation(), *, fast: bool = True,
             model: mujoco.MjModel | None = None, progress=None) -> Trajectory:
    """Simulate `profile` (default: the seed workout) on `device` in MuJoCo.

    Args:
      device: the device's parameters (SI); ``device.mode`` selects rigid or strap.
      profile: the user input u(t), callable on arrays: torque on the axle in N m (rigid
        mode) or force on the handle in N (strap mode); or a force-velocity drive
        (`flywheel_mj.effort.ForceVelocity`, rigid mode); or a person
        (`flywheel_mj.person.Person`, strap mode).
      sim: dt, duration, integrator, input mode and the wheel's initial state
        (``sim.omega0`` rad/s, ``sim.theta0`` rad).
      fast: run `mujoco.rollout` (default) rather than the plain `mj_step` loop; both
        give the same numbers bit for bit.
      model: a compiled model of `device` to reuse (its timestep and integrator are
        overwritten); by default a cached compile.
      progress: a ``progress(steps_done, n_steps)`` callable, called every
        `PROGRESS_STEPS` steps (e.g. `flywheel_mj.progress.bar`).

    Returns a `Trajectory` (rigid mode) or a `StrapTrajectory` (strap mode).

    Raises:
      ParameterError: the profile leaves the actuator's range or is not finite.
      SimulationDiverged: MuJoCo's state blew up (e.g. dt too large).
    """
    profile = seed_workout() if profile is None else profile
    strap_mode = device.mode == "strap"
    if strap_mode and sim.theta0 != 0.0:
        raise ParameterError("theta0 must be 0 in the strap mode (the strap starts wound at its "
                             f"home pose; got {sim.theta0:g} rad)")
    from .person import PERSON_USERDATA, Person
    person = profile if isinstance(profile, Person) else None
    if person is not None:
        block = person.userdata(device)  # refuses the rigid mode
        device = person.loaded(device)   # the body's moving mass rides on the handle
    model = compile_model(device) if model is None else model
    configure(model, sim)
    lay = Layout.of(model)
    handle_kg = float(model.body_mass[model.jnt_bodyid[model.joint(HANDLE_SLIDE).id]])
    if person is not None and handle_kg != device.handle_mass:
        raise ParameterError(
            f"the model's handle has {handle_kg:g} kg, not the "
            f"{device.handle_mass:g} kg of the handle and the person's moving body: compile "
            "it from person.loaded(device)")
    if person is not None:
        from .model import strap_config
        strap_k = float(strap_config(model)["stiffness"])
        if strap_k != device.strap_stiffness:
            raise ParameterError(
                f"the model's strap has k = {strap_k:.17g} N/m, not the "
                f"{device.strap_stiffness:.17g} N/m of the strap in series with the person's "
                "body: compile it from person.loaded(device)")
    actuator = lay.user_force if strap_mode else lay.user_torque
    drive = profile if hasattr(profile, "torque_at") else None
    if drive is not None and strap_mode:
        raise ParameterError("drive = force_velocity is for the rigid mode (mode = rigid)")
    if person is not None:
        starts, stages = np.zeros(sim.n_steps), None
    else:
        starts, stages = step_inputs(drive.base if drive else profile, sim)
    low, high = (float(v) for v in model.actuator_ctrlrange[actuator])
    check_input_range(starts if stages is None else stages, low, high, "N" if strap_mode else "N m")
    controls = control_matrix(model, actuator, starts, stages, sim,
                              omega_max=drive.omega_max if drive else 0.0, layout=lay)
    if person is not None:
        controls[:, model.nu + PERSON_USERDATA:model.nu + PERSON_USERDATA + len(block)] = block
    init = initial_state(model, omega0=sim.omega0, theta0=sim.theta0)
    stepper = None
    if sim.events == "locate":
        from .events import EventStepper
        stepper = EventStepper(model, controls, actuator, dt=sim.dt, friction=device.friction,
                               inertia=device.inertia, strap=strap_mode, layout=lay,
                               profile=(drive.base if drive else profile) if stages is not None else None,
                               stages=stages)
    with captured_warnings() as messages:
        try:
            states, sensors = (run_fast if fast else run_plain)(model, sim, init, controls, stepper,
                                                                progress)
        except _Warned as err:
            raise SimulationDiverged(_warned_message(err, messages, device, sim)) from None
    _check_finite(states, sim, device)
    applied = states[1:, lay.input_record(actuator)].copy()
    t = sim.times
    qpos = states[:, lay.state_qpos:lay.state_qpos + model.nq]
    qvel = states[:, lay.state_qvel:lay.state_qvel + model.nv]
    theta, omega = qpos[:, lay.hinge_qpos].copy(), qvel[:, lay.hinge_dof].copy()
    meta = {"source": "mujoco", "mode": device.mode, "mujoco": mujoco.__version__,
            "events": sim.events}
    if person is not None:
        from .person import phases, rep_spans
        u = sensors[:, lay.sensors[USER_FORCE]].copy()  # the person's force at each sample
        phase, reps = phases(states, lay.state_plugin + lay.input_state[actuator])
        spans = rep_spans(phase)
        windows = tuple((float(t[a]), float(t[c])) for a, _, c in spans)
        meta.update(person=dataclasses.asdict(person), phase=phase, rep_spans=spans,
                    reps_completed=int(reps[-1]))
    else:
        u = np.asarray(drive.torque_at(t, omega) if drive else profile(t), dtype=float)
        windows = profile.windows() if hasattr(profile, "windows") else ()
    if stepper is not None:
        meta["located_events"] = list(stepper.log)
    friction = functools.partial(constraint_torque, model, sim, states, controls, lay.hinge_dof)
    if not strap_mode:
        return Trajectory(t=t, theta=theta, omega=omega, tau_user=u, tau_step=applied,
                          device=device, sim=sim, windows=windows, meta=meta, measure_constraint=friction)
    record = lay.strap_record
    tension = sensors[:, lay.sensors[STRAP_TENSION]].copy()
    traj = StrapTrajectory(
        t=t, theta=theta, omega=omega, tau_user=sensors[:, lay.sensors[STRAP_TORQUE]].copy(), device=device,
        sim=sim, windows=windows, meta=meta, measure_constraint=friction, x=qpos[:, lay.handle_qpos].copy(),
        v=qvel[:, lay.handle_dof].copy(), force_user=u, force_step=applied,
        tension_step=states[1:, record].copy(), tau_step=states[1:, record + 1].copy(),
        stop_step=states[1:, record + 3].copy(),
        stretch=sensors[:, lay.sensors[STRAP_STRETCH]].copy(),
        stretch_rate=sensors[:, lay.sensors[STRAP_STRETCH_RATE]].copy(),
        paid_out=sensors[:, lay.sensors[STRAP_PAID_OUT]].copy(), tension=tension)
    _check_energy(traj)
    return traj


#: A strap run that creates more energy than this fraction of ∫|F·v| dt (1 J at least)
#: has gone unstable: the strap's dissipation, which physics keeps ≥ 0, went negative.
ENERGY_CREATION_TOL = 1e-2


def _check_energy(traj) -> None:
    """Stop a strap run whose strap created energy: an explicit step too long for the
    strap's ringing grows without bound long before it overflows into NaN."""
    scale = max(float(np.sum(np.abs(traj.force_step * traj.v_mid)) * traj.dt), 1.0)
    created = -float(np.min(traj.dissipated_strap))
    if created > ENERGY_CREATION_TOL * scale:
        from . import strap
        k = int(np.argmin(traj.dissipated_strap))
        wn = strap.natural_frequency(traj.device)
        raise SimulationDiverged(
            f"the strap created {created:.3g} J by t = {traj.t[k]:g} s: unstable, "
            f"strap_stiffness = {traj.device.strap_stiffness:g} N/m is too stiff for dt = "
            f"{traj.sim.dt:g} s with {traj.sim.integrator} (it rings at {wn:.4g} rad/s; "
            f"try dt ≤ {1.0 / wn:.2g} s)")
