"""A person doing the workout: a closed-loop user over a fixed range of motion (strap mode).

The person pulls the handle through the strap's length as hard as their force-velocity
relation allows (concentric), lets the rewinding wheel draw the handle back, then brakes it
to rest near the start, up to an eccentric force limit (eccentric); then the next rep. The
law runs natively: it is the `flywheel.input` plugin's person (plugin/input.c), which holds
its phase in the plugin state, so a plain `mj_step` loop, `mujoco.rollout` and the viewer
run the same person. `Person` holds the parameters (SI units) and writes them into the
model's userdata slots; `rep_spans` and `phases` read the plugin's phase record back.

Defaults (an adult's leg drive, as in a flywheel squat): f_max = 2400 N and v_max = 3 m/s,
the order of the force-velocity profiles measured in loaded squat jumps (about 30 N/kg and
3 m/s for an 80 kg athlete; e.g. doi:10.1371/journal.pone.0245791); a linear relation by
default, Hill's hyperbola with curvature a/F0 = 0.25 as an option (Hill 1938); an eccentric
limit of 1.3 f_max (eccentric strength exceeds concentric by 20-40% in most reports); braking
from the turnaround (brake_onset = 1; a smaller onset lets the strap draw the handle back
freely first); 7 reps without rest, as flywheel sets are done. The force takes no time to
rise or fall by default (force_rise_time = force_fall_time = 0: the laws at once); given, it
follows a first-order activation towards each phase's law (plugin/input.c), the rate of
force development that a real pull has.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from .params import USER_FORCE_RANGE, ParameterError, check_integer, check_number

#: The userdata address of the person's slots (the `person` attribute of user_force in
#: models/flywheel.xml; a test pins it), and their order (plugin/input.c, P_*).
PERSON_USERDATA = 10
SLOTS = ("f_max", "v_max", "hill", "onset", "eccentric", "m_eff", "x_stop", "rest", "reps",
         "fatigue", "length", "start", "shape", "rise", "fall")
#: The phases in the plugin state (plugin/input.c, PH_*).
REST, CONCENTRIC, RELEASE, BRAKE, DONE = range(5)
PHASE_NAMES = ("rest", "concentric", "release", "brake", "done")
#: Offsets in the input plugin instance's state (plugin/input.c): phase, reps done, x_max.
STATE_PHASE, STATE_REP, STATE_XMAX = 5, 6, 7


@dataclass(frozen=True)
class Person:
    """The person's parameters, SI units (module docstring for the defaults)."""

    f_max: float = 2400.0          #: N, isometric (zero-speed) pulling force
    v_max: float = 3.0             #: m/s, handle speed at which the force reaches zero
    hill_curvature: float = 0.0    #: a/F0 of Hill's hyperbola; 0: the linear relation
    brake_onset: float = 1.0       #: fraction of the range (from the start) where braking begins
    eccentric_factor: float = 1.3  #: braking force limit, in units of f_max (≥ 1)
    stop_margin: float = 0.05      #: m, where the handle is brought to rest, from the start
    reps: int = 7                  #: completed cycles
    rest: float = 0.0              #: s, at rest between reps
    fatigue_per_rep: float = 0.0   #: fraction of f_max lost per completed rep
    start: float = 0.0             #: s, when the first rep begins
    #: c of the strength curve over the range, force × max(0, 1 + c·(2x/L − 1)): 0 flat,
    #: > 0 stronger towards full extension (as in a squat), < 0 stronger at the start
    strength_curve: float = 0.0
    #: s, the time constant of the force's first-order rise at the start of a pull and of a
    #: brake (the rate of force development); 0: at once
    force_rise_time: float = 0.0
    #: s, the time constant of its fall after the pull and after the brake; 0: at once
    force_fall_time: float = 0.0

    def __post_init__(self):
        lo, hi = 0.0, USER_FORCE_RANGE[1]
        checks: dict[str, dict[str, Any]] = {
            "f_max": dict(low=lo, high=hi, low_open=True, unit="N"),
            "v_max": dict(low=0.0, high=100.0, low_open=True, unit="m/s"),
            "hill_curvature": dict(low=0.0, high=10.0),
            "brake_onset": dict(low=0.0, high=1.0),
            "eccentric_factor": dict(low=1.0, high=10.0),
            "stop_margin": dict(low=0.0, high=1e3, unit="m"),
            "rest": dict(low=0.0, high=1e4, unit="s"),
            "fatigue_per_rep": dict(low=0.0, high=1.0),
            "start": dict(low=0.0, high=1e5, unit="s"),
            "strength_curve": dict(low=-1.0, high=1.0),
            "force_rise_time": dict(low=0.0, high=10.0, unit="s"),
            "force_fall_time": dict(low=0.0, high=10.0, unit="s"),
        }
        for name, kw in checks.items():
            object.__setattr__(self, name, check_number(name, getattr(self, name), **kw))
        object.__setattr__(self, "reps", check_integer("reps", self.reps, 1, 10_000, whole_floats=True))
        if self.fatigue_per_rep >= 1.0:
            raise ParameterError(f"fatigue_per_rep must be in [0, 1) (got {self.fatigue_per_rep:g})")

    def check_device(self, device) -> None:
        """The person needs the strap mode and a stop margin inside the range of motion."""
        if device.mode != "strap":
            raise ParameterError("drive = person pulls the handle: it needs mode = strap")
        if self.stop_margin >= device.strap_length:
            raise ParameterError(f"stop_margin must be below strap_length = {device.strap_length:g} m "
                                 f"(got {self.stop_margin:g} m)")

    def userdata(self, device) -> np.ndarray:
        """The person's slots (`SLOTS`) for `device`; m_eff = m + I/r², the mass the brake
        decelerates with the strap taut."""
        self.check_device(device)
        m_eff = device.handle_mass + device.inertia / device.pulley_radius**2
        values = dict(f_max=self.f_max, v_max=self.v_max, hill=self.hill_curvature,
                      onset=self.brake_onset, eccentric=self.eccentric_factor, m_eff=m_eff,
                      x_stop=self.stop_margin, rest=self.rest, reps=float(self.reps),
                      fatigue=self.fatigue_per_rep, length=device.strap_length, start=self.start,
                      shape=self.strength_curve, rise=self.force_rise_time,
                      fall=self.force_fall_time)
        return np.array([values[name] for name in SLOTS])

    def replace(self, **changes) -> "Person":
        return dataclasses.replace(self, **changes)

    def windows(self) -> tuple:
        """Reps are found from the run (`rep_spans`), not known in advance."""
        return ()


def phases(states: np.ndarray, input_state: int) -> tuple[np.ndarray, np.ndarray]:
    """(phase, reps done) applied over each step, (N,) ints, from the full physics states
    (N + 1, nstate) of a run; `input_state` is the index of user_force's plugin state in a
    state vector. The phase of step k is decided at the step's start and recorded in the
    state after it."""
    phase = np.rint(states[1:, input_state + STATE_PHASE]).astype(int)
    reps = np.rint(states[1:, input_state + STATE_REP]).astype(int)
    return phase, reps


def rep_spans(phase: np.ndarray) -> list[tuple[int, int, int]]:
    """Per completed rep: (first concentric step, first eccentric step, first step after
    the brake), step indices; a rep still running at the end is left out."""
    spans, k, n = [], 0, len(phase)
    while True:
        con = np.flatnonzero(phase[k:] == CONCENTRIC)
        if not con.size:
            break
        a = k + int(con[0])
        ecc = np.flatnonzero(phase[a:] != CONCENTRIC)
        if not ecc.size:
            break
        b = a + int(ecc[0])
        end = np.flatnonzero((phase[b:] == REST) | (phase[b:] == DONE) | (phase[b:] == CONCENTRIC))
        if not end.size:
            break
        c = b + int(end[0])
        spans.append((a, b, c))
        k = c
        if c >= n:
            break
    return spans
