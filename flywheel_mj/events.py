"""Event-accurate stepping: a step with a kink of the dynamics inside it is cut there.

The right-hand side of the device is smooth except at four kinds of event:

- ``stop``: the slipping wheel reaches ω = 0 (the Coulomb torque −τ_c·sign ω jumps);
- ``breakaway``: the stuck wheel's torque reaches τ_c in magnitude (it starts to slip);
- ``slack`` / ``taut``: the strap's k·s + c·ṡ crosses 0 (the tension's slope jumps);
- ``turnaround`` (``turnaround = "kink"`` only): θ crosses θ_end (the lever arm jumps from
  +R to −R, ṡ by 2R|ω|, the damper's tension with it);
- ``join`` (``turnaround = "anchor"``): θ crosses θ_end or θ_end + π, where the anchor's
  half turn meets the drum: p″ jumps by κ (a strap that builds up, a cone), and on a plain
  drum p‴ jumps by r0, so the damper's c·ṡ = c·(v − p′(θ)·ω) is only C1 in time there (its
  second derivative jumps by c·r0·ω³): RK4 straddling it is third order in that step
  (measured: a 50 kg handle at 115 rad/s on the squat-like device, c = 8000 N s/m, left
  4.3e-5 rad/s against 1.2e-7 before the join). They are located unless κ = 0 and c = 0
  (then p is C2 and the tension k·s C2 too);
- ``end_stop`` / ``end_release``: the handle's x crosses 0, where the joint limit of
  `handle_slide` (the housing's end stop) switches on, or off (its force jumps by the
  limit's damping term);
- ``stop_eased``: inside x < 0 the limit's push eases to 0 (its unclamped force
  d·m·(a_ref − a_unc) crosses 0, and MuJoCo clamps it there: a kink of the force). MuJoCo's
  limit cannot be continued past it, so it is located on the trajectory itself: the event
  function (the sign of a_ref − a_unc, from MuJoCo's own efc_b) is continuous across it and
  has a simple root. Not locating it left an error that does not converge as dt halves
  (a 50 kg handle leaving the stop: Δv 1.4e-5, 4.5e-6, 4.1e-6 m/s at 1, 0.5, 0.25 ms).

A fixed step that straddles one is first order at best. `EventStepper.step` takes a grid
step from a saved state; where the step's end state shows an event inside it, it goes back
to the start and locates the event on the branch the step started on, continued smoothly
past the event (the slipping wheel as a constant torque −τ_c·sign ω₀ with the friction
constraint off; the stuck wheel with the friction raised out of reach; the strap's taut or
slack law, or the piece of the winding law, held by the plugin's branch locks; the
handle free of the end stop, its limit off). The event time is the root of
the event function (ω; |τ| − τ_c; k·s + c·ṡ; θ − the join; x) over the sub-step length, found by
the Anderson-Björck method (a regula falsi) from MuJoCo's own sub-steps to a few ulps of
dt, or until the function's value past the root is its round-off. The stepper steps
exactly to it with a shortened ``opt.timestep`` (and the friction constraint's time
constant scaled with it), applies the event (a stop sets ω = 0 exactly), and finishes the
rest of the grid step the same way, so the output grid stays uniform.

Within a grid step the input keeps its quadratic in time (re-expanded about each
sub-step's start), and a held closed-loop torque is held from the grid step's start. The
plugins' stage-weighted records of the step are the sub-steps' records weighted by their
lengths, so the energy accounting is unchanged.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .model import (HANDLE_SLIDE, HINGE, STRAP_TENSION, STRAP_TORQUE, STRAP_UNCLIPPED, USER_FORCE,
                    USER_TORQUE, input_slot, person_lock_slot, strap_config, strap_lock_slot)
from .reference.pulley import ARC, FIRST, SECOND, PulleyGeometry

#: The piece lock's value (the strap's second lock slot) of each piece of the law.
PIECE_LOCK = {FIRST: -1.0, SECOND: 1.0, ARC: 2.0}

#: |ω| at or below this counts as stuck (rad/s): the no-slip pass holds a stuck wheel to
#: ~1e-19 rad/s, a located stop sets ω = 0 exactly, and no slipping wheel of the
#: reference's workouts passes this close to 0 inside a step without stopping.
STUCK_SPEED = 1e-13
#: A slipping wheel that ends a step within STOP_BAND steps' speed change of ω = 0 is taken
#: on the slipping branch (measured: the friction constraint softens within ~1 step's |Δω|).
STOP_BAND = 4.0
#: Events located within one grid step before the rest is taken as a plain step.
MAX_EVENTS_PER_STEP = 8
#: The root is bracketed to this fraction of the step (a few ulps of the sub-step time),
ROOT_TOL = 1e-13
#: or the event function's value past it is within this fraction of its change over the
#: step (its round-off: a root cannot be resolved further than its sign is).
ROOT_FTOL = 1e-10
#: The end stop held on at x = 0 after a located entry: the limit acts where x < margin.
STOP_HOLD_MARGIN = float(np.nextafter(0.0, 1.0))
#: The stuck branch: a friction torque no input of the actuators' range can overcome.
HOLD_FRICTION = 1e12


def _first_root_ahead(q0: float, q1: float, q2: float) -> int | None:
    """The step, counted from the last of three equally spaced samples q0, q1, q2, at whose
    end the quadratic through them (Newton's backward form, q(n) = q2 + n·∇q +
    n(n + 1)/2·∇²q) first changes sign or reaches 0: ⌈n*⌉ of its smallest root n* > 0;
    None if it has none (a double root, which touches 0 without crossing, counts as none)."""
    d1, d2 = q2 - q1, q2 - 2.0 * q1 + q0
    a, b, c = 0.5 * d2, d1 + 0.5 * d2, q2
    roots: tuple[float, ...]
    if a == 0.0:
        roots = (-c / b,) if b != 0.0 else ()
    else:
        disc = b * b - 4.0 * a * c
        if disc <= 0.0:
            return None
        r = math.sqrt(disc)
        # the two roots without cancellation: q = −(b + sign(b)·r)/2, roots q/a and c/q
        half = -0.5 * (b + math.copysign(r, b))
        roots = (half / a, c / half)   # half ≠ 0: r > 0
    ahead = [n for n in roots if n > 0.0 and math.isfinite(n)]
    if not ahead:
        return None
    return max(1, math.ceil(min(ahead)))


class EventStepper:
    """Grid steps of one model and run, with its events located.

    `controls` (N, nu + nuserdata) are the run's per-step control vectors
    (`flywheel_mj.driver.control_matrix`); `actuator` the user actuator; `friction` the
    device's τ_c (N m), `inertia` its I (kg m²) and `strap` whether the strap acts. With
    continuous input, `profile` (the open-loop input u(t)) and the grid's `stages` ((N, 3):
    u at each step's start, middle and end, the latter a left limit) give every sub-step
    the quadratic through u at its own start, middle and end. `step(data, k)` takes data
    from the state at t_k to t_{k+1}. `log` collects (time, kind) of every event located.

    A location changes the model in place for the length of a sub-step (``opt.timestep``,
    the hinge's friction ``dof_solref`` and ``dof_frictionloss``, the slide's
    ``jnt_limited`` and ``jnt_margin``) and restores each in a ``finally``: a model is not
    shared with other code or threads while a run steps it.
    """

    def __init__(self, model: mujoco.MjModel, controls: np.ndarray, actuator: int, *,
                 dt: float, friction: float, inertia: float, strap: bool, layout,
                 profile=None, stages: np.ndarray | None = None):
        self.model, self.controls, self.h = model, controls, dt
        self.lay, self.actuator, self.friction = layout, actuator, friction
        self.dof = int(model.joint(HINGE).dofadr[0])
        self.qpos = int(model.joint(HINGE).qposadr[0])
        self.nu = model.nu
        self.uslot = input_slot(model, layout.actuator_name(actuator))  # in userdata
        self.lock_slot = strap_lock_slot(model) if strap else -1
        # the person decides at the grid step's start only, not at the sub-steps' (input.c)
        self.person_lock = person_lock_slot(model, layout.actuator_name(actuator))
        self.slot = model.nu + self.uslot                          # in a control row
        self.strap = strap
        self.slide_qpos = int(model.joint(HANDLE_SLIDE).qposadr[0])
        self.slide_joint = int(model.joint(HANDLE_SLIDE).id)
        self.slide_limited = bool(model.jnt_limited[self.slide_joint])
        self.slide_margin = float(model.jnt_margin[self.slide_joint])
        self.slide_dof = int(model.joint(HANDLE_SLIDE).dofadr[0])
        # the limit's reference acceleration −b·v − k·x (MuJoCo's solref, solimp; constant
        # impedance d0 = dwidth, as the shipped model's), for detecting stop_eased
        tc, zeta = (float(v) for v in model.jnt_solref[self.slide_joint])
        imp = model.jnt_solimp[self.slide_joint]
        self.stop_ab = None
        if self.slide_limited and tc > 0.0 and imp[0] == imp[1]:
            dmax = float(imp[1])
            self.stop_ab = (2.0 / (dmax * tc), float(imp[0]) / (dmax * dmax * tc * tc * zeta * zeta))
        self.slide_mass = 1.0 / float(model.dof_invweight0[self.slide_dof])
        self.force_adr = int(model.sensor(USER_FORCE).adr[0])
        self.tension_adr = int(model.sensor(STRAP_TENSION).adr[0])
        self.joins: tuple[float, ...] = ()
        if strap:
            config = strap_config(model)
            self.geometry = geometry_of(config)
            self.theta_end = self.geometry.theta_end
            self.tension_model = config["model"] == "tension"
            if self.geometry.turnaround == "kink":
                self.joins = (self.theta_end,)
            elif self.geometry.kappa != 0.0 or float(config["damping"]) != 0.0:
                self.joins = self.geometry.joins()
        self.g_adr = int(model.sensor(STRAP_UNCLIPPED).adr[0])
        # the torque on the wheel other than friction: the user's (rigid mode) and the strap's
        self.torque_adr = [int(model.sensor(STRAP_TORQUE).adr[0])]
        if layout.actuator_name(actuator) == USER_TORQUE:
            self.torque_adr.append(int(model.sensor(USER_TORQUE).adr[0]))
        self.solref = float(model.dof_solref[self.dof, 0])
        self.frictionloss = float(model.dof_frictionloss[self.dof])
        self.profile, self.stages = profile, stages
        self.log: list[tuple[float, str]] = []
        # MuJoCo's friction constraint softens as ω nears 0 (it neither applies the full
        # τ_c in the last steps of a slip nor stops the wheel dead: it leaves a speed that
        # decays geometrically). So a step is a stop candidate when the wheel slows and ends
        # within a few steps' speed change of ω = 0 (STOP_BAND times the larger of the
        # step's |Δω| and h·τ_c/I); the slipping branch then decides: it crosses 0 (a stop,
        # located) or not (the step is taken on it: the Coulomb law's constant torque).
        self.stop_band = STOP_BAND * dt * friction / inertia
        self.state = np.empty(layout.nstate)
        # (kind, τ) → the branch's state and warm start at τ into the current sub-step, as
        # `_locate` reached them (`_branch_to` takes them instead of stepping again)
        self._ends: dict[tuple[str, float], tuple[np.ndarray, np.ndarray]] = {}

    # -- what a state says ------------------------------------------------------------
    def straddled(self, a: dict, b: dict) -> dict:
        """Kind → boolean (array): which steps from samples `a` to `b` straddle an event of
        that kind. Samples hold arrays, or floats for one step (a grid step's sub-steps:
        plain Python arithmetic then, 7× cheaper than numpy's on one element), of ω
        (rad/s), θ (rad), k·s + c·ṡ (N), ..."""
        wa, wb = a["omega"], b["omega"]
        arrays = isinstance(wa, np.ndarray)
        none = np.zeros(np.broadcast(wa, wb).shape, dtype=bool) if arrays else False
        larger = np.maximum if arrays else max
        out = {}
        if self.friction > 0.0:
            moving_a, moving_b = abs(wa) > STUCK_SPEED, abs(wb) > STUCK_SPEED
            band = larger(self.stop_band, STOP_BAND * abs(wb - wa))
            slowing = abs(wb) < abs(wa)
            out["stop"] = moving_a & ((wa * wb < 0.0) | ((abs(wb) <= band) & slowing))
            # stuck, below τ_c at the start; moving, or above τ_c, at the end (the friction
            # constraint may hold the wheel a step longer than the Coulomb law does)
            fa = abs(a["torque"]) - self.friction
            fb = abs(b["torque"]) - self.friction
            out["breakaway"] = (abs(wa) <= STUCK_SPEED) & (fa < 0.0) & (moving_b | (fb > 0.0))
        if self.strap:
            ga, gb = a["g"], b["g"]
            crossing = (ga * gb < 0.0) if self.tension_model else none
            # a slack or taut phase shorter than the step: both ends on one side, and the
            # step's stage-weighted record shows a stage on the other (T̄ ≠ ḡ while taut at
            # both ends: some stage was clipped; T̄ > 0 while slack at both ends)
            tbar, gbar = b["tbar"], b["gbar"]
            blip_slack = (ga > 0.0) & (gb > 0.0) & (tbar != gbar) if self.tension_model else none
            blip_taut = (ga < 0.0) & (gb < 0.0) & (tbar > 0.0) if self.tension_model else none
            out["slack"] = (crossing & (ga > 0.0)) | blip_slack
            out["taut"] = (crossing & (ga < 0.0)) | blip_taut
            ta, tb = a["theta"], b["theta"]
            crossed = none | False   # a new array, or a bool
            for join in self.joins:
                crossed = crossed | ((ta - join) * (tb - join) < 0.0)
            out["turnaround" if self.geometry.turnaround == "kink" else "join"] = crossed
        if self.slide_limited:
            xa, xb = a["x"], b["x"]
            out["end_stop"] = (xa >= 0.0) & (xb < 0.0)
            out["end_release"] = (xa < 0.0) & (xb >= 0.0)
            if self.stop_ab is not None:
                pa, pb = a["push"], b["push"]
                out["stop_eased"] = (xa < 0.0) & (xb < 0.0) & (pa > 0.0) & (pb <= 0.0)
        return out

    def detect(self, a: dict, b: dict) -> list[str]:
        """The kinds of event that the one step from sample `a` to `b` straddles."""
        return [kind for kind, hit in self.straddled(a, b).items() if bool(hit)]

    def straddles(self, states: np.ndarray, sensors: np.ndarray) -> bool:
        """Whether the one step between two states (rows) straddles an event."""
        return self.scan(states, sensors)[0] is not None

    def scan(self, states: np.ndarray, sensors: np.ndarray, first: int = 0,
             horizon: int = 0) -> tuple[int | None, int]:
        """(j, ahead) of consecutive grid states (rows) and their sensor values: j, the
        first step at or after row `first` (states[j] → states[j + 1], counted from
        `first`) that straddles an event, or None; and, with none and `horizon` > 0, the
        length of the next chunk of a run that goes on from the last row (`_steps_ahead`
        of the last three rows), else 0."""
        s = self.samples(states, sensors)
        a = {key: v[first:-1] for key, v in s.items()}
        b = {key: v[first + 1:] for key, v in s.items()}
        hits = np.zeros(len(states) - 1 - first, dtype=bool)
        for mask in self.straddled(a, b).values():
            hits |= mask
        if hits.any():
            return int(np.argmax(hits)), 0
        if horizon <= 0 or len(states) < 3:
            return None, 0
        return None, self._steps_ahead({key: v[-3:] for key, v in s.items()}, horizon)

    def _steps_ahead(self, s: dict, horizon: int) -> int:
        """The steps up to and including the first step that a quadratic through three
        consecutive samples of the event functions (`s`, as `samples` gives them) predicts
        to straddle an event; `horizon` if none does within it. Only a run's chunking reads
        it: a wrong guess costs a short chunk or a wasted stretch of one, never a
        different trajectory."""
        series = []   # (three samples of an event function, steps its event comes before the root)
        if self.strap:
            series += [(s["theta"] - join, 0) for join in self.joins]
            if self.tension_model:
                series.append((s["g"], 0))
        if self.slide_limited:
            series.append((s["x"], 0))
            if self.stop_ab is not None and self.strap and s["x"][-1] < 0.0:
                series.append((s["push"], 0))
        if self.friction > 0.0:
            if abs(s["omega"][-1]) > STUCK_SPEED:
                # a stop is taken up once |ω| is within STOP_BAND steps' change of 0
                series.append((s["omega"], int(STOP_BAND) + 1))
            else:
                series.append((np.abs(s["torque"]) - self.friction, 0))
        best = horizon
        for (q0, q1, q2), ahead in series:
            n = _first_root_ahead(float(q0), float(q1), float(q2))
            if n is not None and n - ahead < best:
                best = max(1, n - ahead)
        return best

    def samples(self, states: np.ndarray, sensors: np.ndarray) -> dict:
        """ω, θ, k·s + c·ṡ, ... of full physics states (rows, or one state) and their
        sensor values."""
        lay = self.lay
        rec = lay.strap_record
        return self._event_values(
            x=states[..., lay.state_qpos + self.slide_qpos], v=states[..., lay.state_qvel + self.slide_dof],
            force=sensors[..., self.force_adr], tension=sensors[..., self.tension_adr],
            omega=states[..., lay.state_qvel + self.dof], theta=states[..., lay.state_qpos + self.qpos],
            g=sensors[..., self.g_adr], torque=sensors[..., self.torque_adr].sum(axis=-1),
            tbar=states[..., rec], gbar=states[..., rec + 2], zero=np.zeros(states.shape[:-1]))

    def sample(self, data: mujoco.MjData) -> dict:
        """`samples` of the current state (its sensors as the last mj_forward left them), in
        floats read from `data` itself (no copy of the state, none of numpy's per-call
        cost), through the same arithmetic (tested equal)."""
        qpos, qvel, sens = data.qpos, data.qvel, data.sensordata
        torque = float(sens[self.torque_adr[0]])
        for adr in self.torque_adr[1:]:
            torque += float(sens[adr])
        rec = self.lay.strap_record - self.lay.state_plugin
        plugin = data.plugin_state
        return self._event_values(
            x=float(qpos[self.slide_qpos]), v=float(qvel[self.slide_dof]),
            force=float(sens[self.force_adr]), tension=float(sens[self.tension_adr]),
            omega=float(qvel[self.dof]), theta=float(qpos[self.qpos]), g=float(sens[self.g_adr]),
            torque=torque, tbar=float(plugin[rec]), gbar=float(plugin[rec + 2]), zero=0.0)

    def _event_values(self, *, x, v, force, tension, omega, theta, g, torque, tbar, gbar, zero):
        """The samples' dict from the raw quantities (arrays, or floats for one state)."""
        push = zero
        if self.stop_ab is not None and self.strap:
            # a_ref − a_unc of the limit, a_unc = (F − T)/m on the slide (no other force there)
            b_s, k_s = self.stop_ab
            push = -b_s * v - k_s * x - (force - tension) / self.slide_mass
        return {"omega": omega, "theta": theta, "g": g if self.strap else zero, "torque": torque,
                "x": x, "push": push, "tbar": tbar, "gbar": gbar}

    # -- one grid step ------------------------------------------------------------------
    def step(self, data: mujoco.MjData, k: int) -> None:
        """From the state at t_k in `data` to t_{k+1}, every event inside located."""
        m, h = self.model, self.h
        t_start = data.time
        data.qacc_warmstart[:] = 0.0  # the same start for the plain loop and the rollout path
        held_torque = self._held_torque(data, k)
        offset = 0.0
        records: list[tuple] = []
        for _ in range(MAX_EVENTS_PER_STEP + 1):
            span = h - offset
            self._ends = {}   # the branch states of this sub-step's locations
            a = self._forward_sample(data, k, offset, held_torque)
            saved = np.empty(self.lay.nstate)
            mujoco.mj_getState(m, data, saved, mujoco.mjtState.mjSTATE_FULLPHYSICS)
            warm = data.qacc_warmstart.copy()
            self._substep(data, k, offset, span, held_torque)
            b = self._forward_sample(data, k, offset + span, held_torque)
            kinds = self.detect(a, b) if len(records) < MAX_EVENTS_PER_STEP else []
            best = None
            if kinds:
                end = np.empty(self.lay.nstate)
                mujoco.mj_getState(m, data, end, mujoco.mjtState.mjSTATE_FULLPHYSICS)
                end_warm = data.qacc_warmstart.copy()
            for kind in kinds:
                tau = self._locate(kind, data, saved, warm, k, offset, span, a, held_torque)
                if tau is not None and (best is None or tau < best[0]):
                    best = (tau, kind)
            if best is None and "stop" in kinds and self._slips_through(
                    data, saved, warm, k, offset, span, a, held_torque):
                # Slipping all along, within a few steps of ω = 0: the Coulomb law's constant
                # torque, where MuJoCo's friction constraint would already soften.
                records.append((span, self._records(data)))
                break
            if best is None:
                if kinds:  # false alarms: back to the plain sub-step's end
                    mujoco.mj_setState(m, data, end, mujoco.mjtState.mjSTATE_FULLPHYSICS)
                    data.qacc_warmstart[:] = end_warm
                records.append((span, self._records(data)))
                break
            tau, kind = best
            if tau > 0.0:
                self._branch_to(data, kind, tau, saved, warm, k, offset, a, held_torque)
                records.append((tau, self._records(data)))
            else:
                mujoco.mj_setState(m, data, saved, mujoco.mjtState.mjSTATE_FULLPHYSICS)
                data.qacc_warmstart[:] = warm
            if kind == "stop":
                data.qvel[self.dof] = 0.0
            if kind in ("end_stop", "end_release"):
                # x = 0 itself belongs to the free side (MuJoCo's limit acts where x < 0) and
                # the root may leave x there: entering, hold the limit on for the rest of
                # the step (a margin of the smallest double: the limit's spring moves by
                # 5e-324 m).
                self.post_stop = kind == "end_stop"
            if kind in ("turnaround", "join"):
                # The rest of the step is on the piece past the join (θ moves away from
                # it; the root may leave θ on the join itself): hold it, so that no stage
                # near the join takes the old one.
                self.post_piece = PIECE_LOCK[self._next_piece(a["theta"], b["theta"])]
            self.log.append((k * h + offset + tau, kind))
            offset += tau
        self.post_piece = 0.0
        self.post_stop = False
        data.time = t_start + h
        self._write_records(data, records)

    # -- locating one event ---------------------------------------------------------------
    def _locate(self, kind, data, saved, warm, k, offset, span, a, held_torque):
        """The sub-step length τ in (0, span] at which `kind` happens on the branch the
        step started on, or None if that branch shows no sign change over the step."""
        def f(tau):
            mujoco.mj_setState(self.model, data, saved, mujoco.mjtState.mjSTATE_FULLPHYSICS)
            data.qacc_warmstart[:] = warm
            with self._branch(data, kind, a):
                if tau > 0.0:
                    self._substep(data, k, offset, tau, held_torque)
                    end = np.empty(self.lay.nstate)
                    mujoco.mj_getState(self.model, data, end, mujoco.mjtState.mjSTATE_FULLPHYSICS)
                    self._ends[(kind, tau)] = (end, data.qacc_warmstart.copy())
                return self._event_value(kind, data, k, offset + tau, held_torque)

        def changes(u, v):
            return u != 0.0 and v != 0.0 and math.copysign(1.0, u) != math.copysign(1.0, v)

        lo, hi = 0.0, span
        f_lo, f_hi = f(lo), f(hi)
        if not changes(f_lo, f_hi) and kind in ("slack", "taut"):
            # a phase shorter than the step: look for it at RK4's middle stages, which saw it
            hi = 0.5 * span
            f_hi = f(hi)
        if not changes(f_lo, f_hi):
            return None
        side = 0
        # near the root the event function is round-off (a tension of ±1e-12 N where k·s
        # and c·ṡ cancel), so its sign there is noise: the past side's value within
        # ROOT_FTOL of the function's change over the bracket ends the search (the event
        # time then within about ROOT_FTOL·h)
        f_floor = ROOT_FTOL * abs(f_hi - f_lo)
        for _ in range(200):
            # Anderson-Björck: regula falsi that, when one end is kept twice, scales its
            # value by 1 − f(τ)/f(replaced end) (or ½, the Illinois factor, if that is not
            # positive): superlinear (order 1.7 against Illinois's 1.44) on these smooth
            # event functions, so fewer sub-steps per event
            tau = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
            if not lo < tau < hi:
                tau = 0.5 * (lo + hi)
            f_tau = f(tau)
            if f_tau == 0.0:
                return tau
            if math.copysign(1.0, f_tau) == math.copysign(1.0, f_hi):
                if side == 1:
                    m = 1.0 - f_tau / f_hi
                    f_lo *= m if m > 0.0 else 0.5
                hi, f_hi = tau, f_tau
                side = 1
                if abs(f_hi) <= f_floor:
                    break
            else:
                if side == -1:
                    m = 1.0 - f_tau / f_lo
                    f_hi *= m if m > 0.0 else 0.5
                lo, f_lo = tau, f_tau
                side = -1
            if hi - lo <= ROOT_TOL * self.h:
                break
        return hi  # the first τ past the event: the branch is continued by at most ROOT_TOL·h

    def _slips_through(self, data, saved, warm, k, offset, span, a, held_torque) -> bool:
        """Steps `data` over the span on the slipping branch from `saved`; True if ω keeps
        its sign (the wheel slips all the way), else restores nothing and returns False."""
        self._branch_to(data, "stop", span, saved, warm, k, offset, a, held_torque)
        return float(data.qvel[self.dof]) * a["omega"] > 0.0

    def _branch_to(self, data, kind, tau, saved, warm, k, offset, a, held_torque) -> None:
        """`data` at τ (s) into the sub-step on `kind`'s branch from `saved` (and its warm
        start): the state `_locate` reached there if it stepped to τ (the same sub-step, so
        the same numbers), else the sub-step taken."""
        end = self._ends.get((kind, tau))
        if end is not None:
            mujoco.mj_setState(self.model, data, end[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
            data.qacc_warmstart[:] = end[1]
            return
        mujoco.mj_setState(self.model, data, saved, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        data.qacc_warmstart[:] = warm
        with self._branch(data, kind, a):
            self._substep(data, k, offset, tau, held_torque)

    def _event_value(self, kind, data, k, offset, held_torque) -> float:
        if kind == "stop":
            return float(data.qvel[self.dof])
        if kind in ("turnaround", "join"):
            theta = float(data.qpos[self.qpos])
            return theta - self._join_of(theta)
        if kind in ("end_stop", "end_release"):
            return float(data.qpos[self.slide_qpos])
        if kind == "stop_eased":   # the limit's a_ref − J·a_unc (MuJoCo's −efc_b), x < 0
            self._set_input(data, k, offset, held_torque, exact=True)
            mujoco.mj_forward(self.model, data)
            for row in range(data.nefc):
                if (data.efc_type[row] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT
                        and data.efc_id[row] == self.slide_joint):
                    return -float(data.efc_b[row])
            return -1.0   # the limit has let go (x ≥ 0): past the event
        # only the breakaway's event function reads the input (the wheel's torque)
        self._set_input(data, k, offset, held_torque, exact=kind == "breakaway")
        mujoco.mj_forward(self.model, data)
        if kind == "breakaway":
            return abs(float(data.qfrc_smooth[self.dof])) - self.friction
        return float(data.sensordata[self.g_adr])  # slack, taut

    class _Branch:
        def __init__(self, stepper, data, kind, a):
            self.s, self.data, self.kind, self.a = stepper, data, kind, a

        def __enter__(self):
            s, d, m = self.s, self.data, self.s.model
            if self.kind == "stop":
                m.dof_frictionloss[s.dof] = 0.0
                d.qfrc_applied[s.dof] = -s.friction * math.copysign(1.0, self.a["omega"])
            elif self.kind == "breakaway":
                m.dof_frictionloss[s.dof] = HOLD_FRICTION
            elif self.kind in ("slack", "taut"):
                s.lock_law = 1.0 if self.kind == "slack" else -1.0  # the branch it leaves
            elif self.kind in ("turnaround", "join"):
                s.lock_piece = PIECE_LOCK[int(s.geometry.piece(self.a["theta"]))]
                s.join = s._join_of(self.a["theta"])
            elif self.kind == "end_stop":
                m.jnt_limited[s.slide_joint] = 0  # the free handle, continued past x = 0

        def __exit__(self, *exc):
            s, d, m = self.s, self.data, self.s.model
            m.dof_frictionloss[s.dof] = s.frictionloss
            m.jnt_limited[s.slide_joint] = s.slide_limited
            d.qfrc_applied[s.dof] = 0.0
            s.lock_law = s.lock_piece = 0.0
            s.join = None
            return False

    lock_law = 0.0    # the strap's tension law held during a location (plugin branch lock)
    lock_piece = 0.0  # the piece of the winding law held during a location
    post_piece = 0.0  # the piece held for the rest of a grid step after a join
    post_stop = False  # the end stop's limit held on for the rest of a grid step
    join: float | None = None  # the join being located

    def _next_piece(self, theta_a: float, theta_b: float) -> int:
        """The piece past the join crossed from θ_a towards θ_b (rad)."""
        start = int(self.geometry.piece(theta_a))
        up = theta_b > theta_a
        if self.geometry.turnaround == "kink":
            return SECOND if up else FIRST
        order = (FIRST, ARC, SECOND)
        return order[min(max(order.index(start) + (1 if up else -1), 0), 2)]

    def _join_of(self, theta: float) -> float:
        """The join being located, or the join nearest to θ (rad)."""
        if self.join is not None:
            return self.join
        return min(self.joins, key=lambda j: abs(theta - j))

    def _branch(self, data, kind, a):
        return self._Branch(self, data, kind, a)

    # -- sub-steps --------------------------------------------------------------------------
    def _held_torque(self, data, k):
        """A closed-loop torque held over the grid step (held input): the force the input
        plugin applies at the step's start (its law, evaluated once here), which the
        sub-steps then hold as a plain ctrl; None otherwise."""
        row = self.controls[k]
        if not (row[self.slot + 2] > 0.0 and row[self.slot + 3] != 0.0):
            return None
        self._set_input(data, k, 0.0, None)
        mujoco.mj_forward(self.model, data)
        return float(data.actuator_force[self.model.actuator_outadr[self.actuator]])

    def _set_input(self, data, k, offset, held_torque, length=None, exact=True):
        """ctrl and userdata of grid step k for a sub-step from `offset` (s into the step)
        of `length` s (None: an evaluation at `offset` alone, from the profile itself if
        `exact`, else from the grid step's quadratic); the branch locks."""
        row = self.controls[k]
        data.ctrl[:] = row[:self.nu]
        data.userdata[:] = row[self.nu:]
        if held_torque is not None:
            data.ctrl[self.actuator] = held_torque
            data.userdata[self.uslot + 2] = 0.0
        elif self.profile is not None and length is None and not exact:
            a, b = row[self.slot], row[self.slot + 1]
            data.ctrl[self.actuator] = row[self.actuator] + offset * (a + offset * b)
            data.userdata[self.uslot] = data.userdata[self.uslot + 1] = 0.0
        elif self.profile is not None and not (offset == 0.0 and length in (None, self.h)):
            u = self._stage_values(k, offset, length)
            data.ctrl[self.actuator] = u[0]
            if length is None:
                data.userdata[self.uslot] = data.userdata[self.uslot + 1] = 0.0
            else:
                data.userdata[self.uslot] = (4.0 * u[1] - 3.0 * u[0] - u[2]) / length
                data.userdata[self.uslot + 1] = 2.0 * (u[0] - 2.0 * u[1] + u[2]) / (length * length)
        if self.person_lock >= 0:
            data.userdata[self.person_lock] = 1.0 if offset > 0.0 else 0.0
        if self.lock_slot >= 0:
            data.userdata[self.lock_slot] = self.lock_law
            data.userdata[self.lock_slot + 1] = self.lock_piece or self.post_piece

    def _stage_values(self, k, offset, length):
        """u at the sub-step's start, middle and end (the grid step's own values where they
        coincide: its start, and its end as a left limit)."""
        t0 = k * self.h + offset
        assert self.profile is not None and self.stages is not None  # stage input only
        if length is None:
            return [float(np.asarray(self.profile(np.array([t0])))[0])]
        u = np.asarray(self.profile(np.array([t0, t0 + 0.5 * length, t0 + length])), dtype=float)
        if offset == 0.0:
            u[0] = self.stages[k, 0]
        if abs(offset + length - self.h) <= 1e-12 * self.h:
            u[2] = self.stages[k, 2]
        return u

    def _substep(self, data, k, offset, length, held_torque):
        m = self.model
        self._set_input(data, k, offset, held_torque, length)
        m.opt.timestep = length
        m.dof_solref[self.dof, 0] = self.solref * (length / self.h)
        if self.post_stop:
            m.jnt_margin[self.slide_joint] = STOP_HOLD_MARGIN
        try:
            mujoco.mj_step(m, data)
        finally:
            m.opt.timestep = self.h
            m.dof_solref[self.dof, 0] = self.solref
            m.jnt_margin[self.slide_joint] = self.slide_margin

    def _forward_sample(self, data, k, offset, held_torque) -> dict:
        self._set_input(data, k, offset, held_torque, exact=False)  # for detection only
        mujoco.mj_forward(self.model, data)
        return self.sample(data)

    # -- the plugins' records ------------------------------------------------------------
    def _record_slots(self):
        return self.lay.input_record(self.actuator), self.lay.strap_record

    def _records(self, data) -> np.ndarray:
        mujoco.mj_getState(self.model, data, self.state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        inp, strap = self._record_slots()
        return np.array([self.state[inp], *self.state[strap:strap + 4]])

    def _write_records(self, data, records) -> None:
        """The grid step's stage-weighted input, tension and strap torque: the sub-steps'
        records weighted by their share of the step."""
        if len(records) == 1:
            return
        total = np.sum([length * r for length, r in records], axis=0) / self.h
        state = np.empty(self.lay.nstate)
        mujoco.mj_getState(self.model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        inp, strap = self._record_slots()
        state[inp] = total[0]
        state[strap:strap + 4] = total[1:]
        mujoco.mj_setState(self.model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)


def geometry_of(config: dict[str, str]) -> PulleyGeometry:
    """The winding law of a compiled model's strap, from its plugin config attributes."""
    wound = config.get("wound_radius", "").strip()
    thickness = config.get("thickness", "").strip()
    return PulleyGeometry.build(
        pulley_radius=float(config["radius"]), strap_length=float(config["length"]),
        strap_thickness=float(thickness) if thickness else 0.0,
        wound_radius=float(wound) if wound else None,
        turnaround=config.get("turnaround", "").strip() or "anchor")
