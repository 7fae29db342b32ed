"""Cross-validation of MuJoCo against the ODE reference: `flywheel-mj validate`.

Every scenario runs for each integrator and input mode at dt = 1 ms with events located
(``events = locate``, the default); the scenarios with events (stops, breakaways, slack ↔
taut, turnarounds) run again with MuJoCo's fixed step (``events = off``), so the table
shows what locating them buys. A row reports the max absolute and relative error of ω and
K against the reference fed the same input, the energy-balance residual (each term
measured on its own, against its derived bound), and the observed
convergence order as dt halves. Each tolerance below says why it is what it is; a row
fails if any check misses.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Callable, cast

import numpy as np

from .agreement import compare
from .driver import simulate
from .effort import ForceVelocity
from .model import compile_model
from .params import EVENT_MODES, INPUT_MODES, INTEGRATORS, Device, Simulation
from .person import Person
from .profiles import ConstantPulse, PulseTrain, SinePulse, seed_workout, zero_profile
from .trajectory import StrapTrajectory

SEED = Device()
LOSSLESS = Device(damping=0.0, friction=0.0)
VISCOUS = Device(friction=0.0)
COULOMB = Device(damping=0.0, friction=0.2)
STICKY = Device(damping=0.03, friction=0.1)
#: Quadratic drag k = 1e-3 N m s² (drag factor 1000, an air rower's range is ~80-220 on
#: its own inertia of ~0.1 kg m²): at ω0 = 60 rad/s drag is 3.6 N m, twice the seed's pull.
DRAG = Device(damping=0.0, friction=0.0, drag=1e-3)

#: dt of every row, s.
DT = 1e-3
#: dt pairs (h, h/2) for the observed order. One-stage integrators are deep in their
#: asymptotic range at 1 ms. RK4 is not: at 1 ms its error is round-off (1e-15), so
#: its order is measured at 100 ms → 50 ms, steps that still land on every breakpoint
#: of the profiles (0, 2, 2.5, 4.5, 5, 7 s), so no kink falls inside a step.
ORDER_DT = {"one-stage": (2e-3, 1e-3), "rk4": (0.1, 0.05)}
#: Strap scenarios ring at ω_n ≈ 318 rad/s (k = 2e4 N/m): RK4 is well above round-off at
#: 1 ms, and 100 ms would be unstable, so every integrator is measured at 1 → 0.5 ms.
STRAP_ORDER_DT = (1e-3, 5e-4)
#: The person's RK4 order, at 0.5 → 0.25 ms: each turnaround yanks the strap's overdamped
#: stretch mode (rate |λ_f| = 165 /s on `SQUAT`, |λ_f|·h = 0.17 at 1 ms), where RK4 is not yet
#: in its asymptotic range at 1 ms (measured with the rigid body: orders 3.71 at 1 → 0.5 ms,
#: 3.85 at 0.5 → 0.25; with the body's give 4.16 and 3.94).
PERSON_ORDER_DT = (5e-4, 2.5e-4)

STRAP = Device(mode="strap")
STRAP_PULLS = PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0))  # 15 N = 1.8 N m / 0.12 m
#: The textbook yo-yo: the strap reverses at once, its lever arm jumping from +r to −r.
KINK = STRAP.replace(turnaround="kink")
#: The anchor's half turn, swung through: one slow pull from home (15 N·sin(πt/16), rising
#: over the 8 s) with no Coulomb friction swings the wheel back and forth through the
#: turnaround like a pendulum about the handle's farthest point, the strap taut, clear of
#: the housing (the first swing comes back to p ≈ 0.1 m), ω passing 0 smoothly: four or
#: five turnarounds and nothing for RK4 to straddle but the joins (p″ jumps by κ there).
ANCHOR = STRAP.replace(friction=0.0)
SWING = PulseTrain(SinePulse(15.0, 16.0), (0.0,))
#: The stiff strap, critically damped (ζ = 1: c = 2ω_n/(1/m + r²/I) = 280.6 N s/m).
STIFF = STRAP.replace(strap_stiffness=1e5, strap_length=100.0, strap_damping=280.6)
#: A stiff strap that winds on itself (1.5 mm on the 0.12 m drum, 20 m: the lever arm is
#: R_w = 0.155 m at home and falls as the strap unwinds), still critically damped there
#: (ζ = 1.005 at R_w) against the rigid limit on that drum (`rigid_strap`).
STIFF_BUILDUP = STIFF.replace(strap_length=20.0, strap_thickness=1.5e-3)


#: The README's squat-like device (bare: the person's body rides on the handle, added by
#: `Person.loaded`), for two reps of a squatter; the runs stop at 2.55 s, after the second
#: rep and before the let-go handle meets the housing.
SQUAT = Device(mode="strap", pulley_radius=0.015, strap_length=0.5, handle_mass=0.2, damping=0.01,
               friction=0.05, strap_stiffness=2e5, strap_damping=8000.0, inertia=0.05)


@dataclass(frozen=True)
class Scenario:
    name: str
    device: Device
    profile: "PulseTrain | ForceVelocity | Person"  #: a pulse train, or a closed-loop drive
    t_end: float = 8.0
    omega0: float = 0.0          #: rad/s
    reference: str = "closed form"  #: which reference applies (for the table)
    smooth: bool = True          #: no stick phase: the observed order is meaningful
    kind: str = "rigid"          #: rigid | strap | yo-yo | stiff (against the rigid limit) | person


SCENARIOS = (
    Scenario("seed", SEED, seed_workout(), reference="stick-slip ODE", smooth=False),
    Scenario("seed, viscous only", VISCOUS, seed_workout()),
    Scenario("lossless", LOSSLESS, seed_workout()),
    Scenario("lossless, zero torque", LOSSLESS, zero_profile(), omega0=5.0),
    Scenario("constant torque", VISCOUS, PulseTrain(ConstantPulse(1.0, 8.0), (0.0,))),
    Scenario("viscous coast-down", VISCOUS, zero_profile(), omega0=20.0),
    Scenario("Coulomb coast-down", COULOMB, zero_profile(), t_end=6.0, omega0=5.0, smooth=False),
    Scenario("force-velocity", SEED, ForceVelocity(seed_workout(), 25.0), reference="stick-slip ODE",
             smooth=False),
    Scenario("force-velocity, viscous", VISCOUS, ForceVelocity(seed_workout(), 25.0)),
    Scenario("drag coast-down", DRAG, zero_profile(), omega0=60.0),
    Scenario("drag + viscous coast-down", DRAG.replace(damping=0.03), zero_profile(), omega0=60.0),
    # stops at 6.18 s (the tangent form: drag and Coulomb, no damping)
    Scenario("drag + Coulomb coast-down", DRAG.replace(friction=1.0), zero_profile(), omega0=60.0,
             smooth=False),
    # stops at 10.07 s (the Bernoulli form with a stop: b² > 4kτ_c)
    Scenario("drag + b + τ_c coast-down", DRAG.replace(damping=0.03, friction=0.2), zero_profile(),
             t_end=12.0, omega0=60.0, smooth=False),
    Scenario("drag, seed workout", SEED.replace(drag=1e-3), seed_workout(),
             reference="stick-slip ODE", smooth=False),
    Scenario("stick-slip", STICKY, PulseTrain(SinePulse(0.3, 2.0), (0.0, 4.5, 9.0)), t_end=12.0,
             reference="stick-slip ODE", smooth=False),
    Scenario("strap, linear", STRAP.replace(strap_model="linear", strap_length=100.0, damping=0.0,
                                            friction=0.0), STRAP_PULLS, reference="strap ODE",
             kind="strap"),
    Scenario("strap, slack phases", STRAP.replace(strap_length=100.0), STRAP_PULLS,
             reference="strap event ODE", smooth=False, kind="strap"),
    Scenario("strap, yo-yo (kink)", KINK, STRAP_PULLS, reference="strap event ODE", smooth=False,
             kind="yo-yo"),
    Scenario("strap, anchor swing", ANCHOR, SWING, reference="strap ODE", kind="anchor"),
    Scenario("strap, anchor, build-up", ANCHOR.replace(strap_thickness=1.5e-3), SWING,
             reference="strap ODE", kind="anchor"),
    Scenario("strap, anchor, cone", ANCHOR.replace(wound_radius=0.16), SWING,
             reference="strap ODE", kind="anchor"),
    # the seed strap workout on the anchor: each rep's rewinding wheel winds the strap
    # fully, pulls the handle into the housing's stop and is stopped through the strap
    Scenario("strap, stop", STRAP, STRAP_PULLS, reference="strap event ODE", smooth=False,
             kind="stop"),
    Scenario("strap, stiff vs rigid", STIFF, PulseTrain(SinePulse(15.0, 2.0), (0.0,)), t_end=2.0,
             reference="rigid ODE", smooth=False, kind="stiff"),
    # the body rigid on the handle: each turnaround yanks the strap to 10.3 kN
    Scenario("person, squat, rigid body", SQUAT, Person(reps=2, body_compliance=0.0), t_end=2.55,
             reference="person ODE", smooth=False, kind="person"),
    # the default squatter, the body's give in series with the strap: the handle meets the
    # housing at the second rep's start (its contact located, stop_eased included)
    Scenario("person, squat", SQUAT, Person(reps=2), t_end=2.55,
             reference="person ODE", smooth=False, kind="person"),
    Scenario("strap, stiff build-up", STIFF_BUILDUP, PulseTrain(SinePulse(15.0, 2.0), (0.0,)),
             t_end=2.0, reference="rigid ODE, R(θ)", smooth=False, kind="stiff"),
)


@functools.lru_cache(maxsize=128)
def _reference(scn: Scenario, input_mode: str, dt: float, times_n: int):
    """The scenario's reference at dt (it depends on the input mode, not the integrator).
    A continuous input's solution does not depend on the grid it is sampled on: where
    this grid is every r-th point of the finest one the scenario needs, exactly, it is
    taken from the solve on that one. Not the person's: it decides at the step starts, so
    its run depends on the grid."""
    fine = min(_grids(scn))
    r = round(dt / fine)
    if input_mode == "continuous" and scn.kind != "person" and r > 1 and abs(dt - r * fine) <= 1e-15 * dt:
        sol = _solve_reference(scn, input_mode, fine, (times_n - 1) * r + 1)
        if np.array_equal(sol.t[::r], np.arange(times_n) * dt):
            n = sol.t.size
            return dataclasses.replace(sol, **{
                f.name: value[::r] for f in dataclasses.fields(sol)
                if isinstance(value := getattr(sol, f.name), np.ndarray) and value.shape[:1] == (n,)})
    return _solve_reference(scn, input_mode, dt, times_n)


def _grids(scn: Scenario) -> tuple[float, ...]:
    """The steps (s) the scenario's rows run at: DT and the convergence-order pairs."""
    if scn.kind == "person":
        return (DT, *PERSON_ORDER_DT)
    if scn.device.mode == "strap":
        return (DT, *STRAP_ORDER_DT)
    return (DT, *ORDER_DT["rk4"], *ORDER_DT["one-stage"])


@functools.lru_cache(maxsize=128)
def _solve_reference(scn: Scenario, input_mode: str, dt: float, times_n: int):
    from .reference import rigid_limit, rigid_torque_profile, solve, solve_strap
    t = np.arange(times_n) * dt
    dev = scn.device
    if scn.kind == "person":
        from .reference.person import solve_person
        return solve_person(dev, cast(Person, scn.profile), dt, times_n - 1)[0]
    if scn.kind == "stiff":
        if dev.strap_thickness == 0.0 and dev.wound_radius is None:
            return solve(rigid_limit(dev), rigid_torque_profile(scn.profile, dev), t, input=input_mode, dt=dt)
        from .reference.strap_closed_form import rigid_strap   # the radius changes: R(θ)
        return rigid_strap(dev, scn.profile, t, input=input_mode, dt=dt)
    if dev.mode == "strap":
        return solve_strap(dev, scn.profile, t, input=input_mode, dt=dt, omega0=scn.omega0)
    return solve(dev, scn.profile, t, input=input_mode, dt=dt, omega0=scn.omega0)


def stiff_bound(dev: Device, force: float, duration: float, radii: tuple[float, ...] = ()) -> float:
    """max|ω_strap − ω_rigid| (rad/s) for a critically damped stiff strap under one sine
    pull F0·sin(πt/T): with M = I/r², the wheel's speed error e obeys
    (m + M)·ė = −b·e/r² − m·s̈, so |e| ≤ m/(m + M)·TV(ṡ); quasi-statically
    s = T/k ≈ M·F/((m + M)·k), and ṡ goes 0 → +Ṡ → −Ṡ → 0 over the pulse (total variation
    3Ṡ, Ṡ = M·Ḟmax/((m + M)k), Ḟmax = π·F0/T): |e| ≤ 3·m·M·Ḟmax/((m + M)²·r·k). On a drum
    whose lever arm r changes over the run (`radii`: its values, m), the largest of that
    bound over them (the radius changes slowly against the strap's ringing: r is frozen
    over the few ms in which s follows F)."""
    m = dev.handle_mass
    out = 0.0
    for r in radii or (dev.pulley_radius,):
        big = dev.inertia / r**2
        out = max(out, 3 * m * big * (math.pi * force / duration)
                  / ((m + big) ** 2 * r * dev.strap_stiffness))
    return out


def ringing_bound(dev: Device, ref, dt: float) -> float:
    """max|Δω| (rad/s) RK4 leaves after the strap's kinks once they are located: each
    turnaround (the damper's tension jumps by ΔT = 2c·r·|ω|) and each snap taut (ΔT = c·ṡ)
    sets the strap ringing at ω_n with a wheel-speed amplitude of about r·ΔT/(I·ω_n); RK4
    misrepresents a ringing by (ω_n·h)⁴/120 per radian of it, and the ringing lasts about
    1/ζ radians (ζ its damping ratio), so each kink leaves (ω_n h)⁴/(120 ζ)·r·ΔT/(I·ω_n).
    The bound adds that over the reference's kinks (an estimate of the error's size: the
    check allows twice it, and the observed order must be 4)."""
    from .reference import damping_ratio, natural_frequency
    wn, zeta = natural_frequency(dev), damping_ratio(dev)
    per = (wn * dt) ** 4 / (120.0 * zeta) * dev.pulley_radius / (dev.inertia * wn)
    total = 0.0
    for t, kind in ref.events:
        if kind == "turnaround" and dev.turnaround == "kink":     # the anchor's is smooth
            total += per * 2 * dev.strap_damping * dev.pulley_radius * abs(np.interp(t, ref.t, ref.omega))
        elif kind == "taut":
            total += per * dev.strap_damping * abs(np.interp(t, ref.t, ref.stretch_rate))
        elif kind in ("end_stop", "end_release"):
            total += per * stop_jump(dev, ref, t)
    return float(total)


def yank_bound(dev: Device, ref, dt: float) -> float:
    """max|Δω| (rad/s) RK4 leaves after the turnarounds of a heavy handle (a person's body on
    it): each one yanks the strap, its tension rising to a peak T_p within a few ms, which
    sets off the strap's stretch mode. Its fastest rate is |λ_f| = ω_n·(ζ + √(ζ² − 1)) when
    overdamped (ζ ≥ 1; ω_n when it rings), with ω_n, ζ those of the drum's full lever arm
    (`natural_frequency`, `damping_ratio`); the wheel-speed amplitude of the transient is
    about r·T_p/(I·|λ_f|), and RK4 misrepresents a decaying mode by (λ_f·h)⁴/120 over its
    life. The estimate adds (λ_f h)⁴/120·r·T_p/(I·|λ_f|) over the reference's turnarounds
    (T_p the largest tension within 50 ms of each); `dev` carries the moving body
    (`Person.loaded`). An estimate of the error's size: the check allows twice it, and the
    observed order must be 4."""
    from .reference import damping_ratio, natural_frequency
    wn, zeta = natural_frequency(dev), damping_ratio(dev)
    rate = wn * (zeta + math.sqrt(zeta * zeta - 1.0)) if zeta >= 1.0 else wn
    total = 0.0
    for t in np.asarray(ref.turnarounds):
        near = np.abs(ref.t - t) < 0.05
        peak = float(np.max(ref.tension[near])) if near.any() else 0.0
        total += (rate * dt) ** 4 / 120.0 * dev.pulley_radius * peak / (dev.inertia * rate)
    return total


def stop_jump(dev: Device, ref, t: float) -> float:
    """The jump (N) of the housing's push on the handle when it starts or ends at x = 0 at
    time t (s) of the strap reference `ref`: f = d·(−m·b_s·v − F + T) there (0 when the
    push eases to 0 by itself)."""
    from .reference.strap import STOP_IMPEDANCE, STOP_TIMECONST
    b_stop = 2.0 / (STOP_IMPEDANCE * STOP_TIMECONST)
    v, F, T = (float(np.interp(t, ref.t, q)) for q in (ref.v, ref.force, ref.tension))
    return STOP_IMPEDANCE * max(0.0, -dev.handle_mass * b_stop * v - F + T)


def turnaround_bound(dev: Device, ref, dt: float, one_stage: bool = False) -> float:
    """max|Δω| (rad/s) the yo-yo's kinks allow a fixed step: at each turnaround ṡ jumps by
    2r|ω|, so the damper's tension jumps by 2c·r·|ω|; a step that straddles it applies the
    wrong tension for up to one step, an angular-impulse error of 2c·r²·|ω|·h on I. Likewise
    the housing's push, which jumps by `stop_jump` at a contact: up to r·jump·h on I through
    the strap. The bound adds both over the run. `one_stage` (semi-implicit Euler,
    implicitfast, discrete): these are first order on the stop's own mode too (rate
    1/τ_s, critically damped), misrepresenting what it transmits by about (h/τ_s)/2 of its
    impulse ∫f dt, which reaches the wheel through the strap: r·(h/2τ_s)·∫f dt/I more."""
    omegas = np.interp(np.asarray(ref.turnarounds), ref.t, np.abs(ref.omega))
    total = float(np.sum(2 * dev.strap_damping * dev.pulley_radius**2 * omegas * dt / dev.inertia))
    for t, kind in getattr(ref, "events", ()):
        if kind in ("end_stop", "end_release"):
            total += dev.pulley_radius * stop_jump(dev, ref, t) * dt / dev.inertia
    if one_stage and hasattr(ref, "stop_force"):
        from .reference.strap import STOP_TIMECONST
        impulse = float(np.trapezoid(ref.stop_force, ref.t))
        total += dev.pulley_radius * dt / (2.0 * STOP_TIMECONST) * impulse / dev.inertia
    return total


def run_bound(dev: Device, sim: Simulation, ref) -> float | None:
    """The bound (rad/s) on max|Δω| against the reference that these rows hold a run of
    this kind to, or None where they check only the order or the balance:

    - rigid, RK4: 1e-9 of max|ω| without Coulomb friction; with it and events located,
      1e-8 (`checks_for`);
    - strap, RK4, events located: 1e-8 of max|ω| (the smooth, slack-phase and anchor
      rows); with the kink's turnarounds, twice `ringing_bound`; with the housing's stop
      in the run, none (the stop row checks the order);
    - strap with the kink and a fixed step: `turnaround_bound`.

    The fixed bounds are those of the rows' dt = 1 ms: RK4's error grows as h⁴, so at another
    dt (rigid) or another ω_n·h (strap: the rows' ω_n·h = 0.32) they grow by that ratio to
    the fourth power (never shrink: below, round-off sets them). The scale max|ω| is taken
    as at least 1 rad/s, as the rows' order floor is: a wheel that never turns (a pull
    below the wheel's friction) has no scale for a relative bound, and MuJoCo's round-off
    (~1e-21 rad/s) is held to 1e-8 rad/s instead of to 0.
    """
    scale = max(float(np.max(np.abs(ref.omega))) if np.size(ref.omega) else 0.0, 1.0)
    if dev.mode == "rigid":
        scale *= max(1.0, (sim.dt / DT) ** 4)
    else:
        from .reference import natural_frequency
        rows_wh = natural_frequency(STRAP) * DT
        scale *= max(1.0, (natural_frequency(dev) * sim.dt / rows_wh) ** 4)
    if dev.mode == "rigid":
        if sim.integrator != "rk4":
            return None
        if dev.friction == 0.0:
            return 1e-9 * scale
        return 1e-8 * scale if sim.events == "locate" else None
    kinds = {kind for _, kind in getattr(ref, "events", ())}
    if sim.events != "locate":
        return (turnaround_bound(dev, ref, sim.dt, one_stage=sim.integrator != "rk4")
                if dev.turnaround == "kink" and kinds else None)
    if sim.integrator != "rk4" or kinds & {"end_stop", "end_release"}:
        return None
    if dev.turnaround == "kink" and "turnaround" in kinds:
        return 2.0 * ringing_bound(dev, ref, sim.dt)
    return 1e-8 * scale


def independent_balance(traj) -> tuple[float, float]:
    """(|W − ΔK − D|, its bound), J, each term measured on its own: W from the torque the
    integrator applied, ΔK from the end speeds, D the losses law by law from the samples
    with the Coulomb torque measured in MuJoCo (`Trajectory.balance_residual`,
    `Trajectory.balance_bound`, where the bound is derived)."""
    return traj.balance_residual(), traj.balance_bound()


@dataclass(frozen=True)
class Check:
    name: str
    value: float
    low: float
    high: float
    why: str

    @property
    def passed(self) -> bool:
        return self.low <= self.value <= self.high


@dataclass
class Row:
    scenario: str
    integrator: str
    input: str
    events: str               #: locate | off
    reference: str
    max_abs_omega: float
    max_rel_omega: float
    max_rel_kinetic: float
    balance_residual: float   #: J
    work_scale: float         #: ∫|P|dt, J
    order: float | None
    n_stops: int = 0          #: slip → stick transitions in the reference
    omega_scale: float = 0.0  #: max |ω_ref|, rad/s
    bound: float = float("nan")  #: rad/s, the derived error bound of yo-yo and stiff rows
    balance_laws: float = 0.0       #: J, |W − ΔK − D| with D law by law (`independent_balance`)
    balance_laws_bound: float = 1.0  #: J, its derived bound
    stop_depth: float = 0.0   #: max(−x) over twice the stop's static give at the largest push (strap)
    checks: list[Check] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


def _error(scn: Scenario, integrator: str, input_mode: str, dt: float, events: str = "locate") -> tuple:
    sim = Simulation(dt=dt, t_end=scn.t_end, integrator=integrator, input=input_mode, events=events,
                     omega0=scn.omega0)
    person = isinstance(scn.profile, Person)  # the person's body rides on the handle
    model = compile_model(cast(Person, scn.profile).loaded(scn.device) if person else scn.device)
    traj = simulate(scn.device, scn.profile, sim, model=model)
    return traj, compare(traj, _reference(scn, input_mode, dt, len(traj.t)))


def _observed_order(scn, integrator, input_mode, events="locate", known=None) -> float | None:
    """log2 of the max|Δω| ratio between the scenario's dt pair; `known`: {dt (s): max|Δω|
    (rad/s)} of runs already made (the row's own at DT), not run again."""
    if scn.kind == "stiff":
        return None  # the gap to the rigid model does not vanish with dt
    if events == "off" and not scn.smooth:
        return None  # the step's position against the kink sets the error, not dt alone
    if scn.kind == "person" and integrator != "rk4":
        return None  # a one-stage error moves the person's decisions: no order to see
    h, h2 = (PERSON_ORDER_DT if scn.kind == "person" else STRAP_ORDER_DT if scn.device.mode == "strap"
             else ORDER_DT["rk4" if integrator == "rk4" else "one-stage"])
    known = known or {}
    e1, e2 = (known[dt] if dt in known else _error(scn, integrator, input_mode, dt, events)[1].max_abs_omega
              for dt in (h, h2))
    floor = 1e-12 * max(abs(scn.omega0), 1.0)  # round-off of ~1e4 steps: no order to see
    if e1 == 0.0 or e2 == 0.0 or max(e1, e2) < floor:
        return None
    return math.log2(e1 / e2)


def checks_for(scn: Scenario, row: Row) -> list[Check]:
    """The tolerances a row must meet, each with its reason."""
    out: list[Check] = []
    d = scn.device
    rk4 = row.integrator == "rk4"
    if d.mode == "strap":
        return out + _strap_checks(scn, row, rk4)
    lossless = d.damping == 0.0 and d.friction == 0.0 and d.drag == 0.0
    if lossless:
        # No loss: W = ΔK exactly (W from the applied torque, ΔK from the end speeds);
        # 1e-9·∫|P|dt is far above the round-off of 8000 sums (~1e-13 J).
        scale = max(row.work_scale, 1.0)
        out.append(Check("|W − ΔK| / max(∫|P|dt, 1 J)", row.balance_residual / scale, 0.0, 1e-9,
                         "lossless: the work of the applied torque is the kinetic energy gained"))
    out.append(Check("|W − ΔK − D| / its bound", row.balance_laws / row.balance_laws_bound, 0.0, 1.0,
                     "the work of the applied torque, ΔK, each loss law integrated on its own and "
                     "the measured Coulomb torque's work close within the trapezoid rule's error: "
                     "MuJoCo applied the laws' torques"))
    if lossless and getattr(scn.profile, "starts", None) == ():
        out.append(Check("max |ω − ω0| (rad/s)", row.max_abs_omega, 0.0, 0.0,
                         "no torque, no loss: every integrator must keep ω exactly"))
    located = row.events == "locate"
    if rk4 and d.friction == 0.0:
        out.append(Check("max rel ω error", row.max_rel_omega, 0.0, 1e-9,
                         "RK4 local error O(h⁵): at h = 1 ms it is at round-off (~1e-15); "
                         "1e-9 allows round-off to build up over the run"))
    if rk4 and d.friction > 0.0 and located:
        out.append(Check("max rel ω error", row.max_rel_omega, 0.0, 1e-8,
                         "every stop and breakaway located to round-off and stepped to, the "
                         "Coulomb torque applied as a constant while slipping: what is left is "
                         "RK4's own error between events, O(h⁴), ~1e-11 at 1 ms (measured)"))
    if rk4 and d.friction > 0.0 and not located and row.n_stops == 0:
        out.append(Check("max rel ω error", row.max_rel_omega, 0.0, 1e-5,
                         "friction made hard (impedance 0.9999, time constant 2·dt, one no-slip "
                         "iteration): exact τ_c while slipping and exactly still while stuck; "
                         "measured ~7e-9 on the seed"))
    if rk4 and d.friction > 0.0 and not located and row.n_stops > 0:
        bound = d.friction * DT / (d.inertia * row.omega_scale)
        out.append(Check("max rel ω error", row.max_rel_omega, 0.0, bound,
                         "a stop from slipping puts the jump of the friction torque at ω = 0 "
                         "inside one step, which RK4's stages cannot resolve: each stop costs "
                         "up to one step's friction impulse, τ_c·h/I (relative to max|ω|). "
                         "Above the 1e-5 that holds without stops; first order in h"))
    if row.order is not None:
        if rk4:
            out.append(Check("observed order", row.order, 3.7, 4.3,
                             "RK4 is 4th order when its stages see τ at their own times "
                             "(continuous) or the reference gets the same held input, and "
                             "with events located, also across stops and breakaways"))
        else:
            out.append(Check("observed order", row.order, 0.9, 1.1,
                             "one-stage integrators (semi-implicit Euler, implicitfast, discrete) "
                             "are 1st order, against the continuous and the held reference"))
    return out


def _strap_checks(scn: Scenario, row: "Row", rk4: bool) -> list[Check]:
    out = [Check("|W − ΔK_handle − ΔK_wheel − ΔU − D| / its bound", row.balance_laws / row.balance_laws_bound,
                 0.0, 1.0, "the user's work, the energies and the losses (the axle's law by law, "
                 "the measured Coulomb torque's; the strap's from its tension) close within the "
                 "trapezoid rule's error (the integrator's error sits in the strap's dissipation)")]
    located = row.events == "locate"
    if scn.kind == "strap" and scn.smooth:
        if rk4:
            out.append(Check("max rel ω error", row.max_rel_omega, 0.0, 1e-8,
                             "RK4 on the strap's ringing (ω_n·h = 0.32 at 1 ms): error "
                             "(ω_n h)⁴/120 ≈ 9e-5 of the ringing, itself ~1e-4 of max ω; measured 3.6e-10"))
        if row.order is not None and (rk4 or row.input == "continuous"):
            lo, hi = (3.7, 4.3) if rk4 else (0.9, 1.1)
            out.append(Check("observed order", row.order, lo, hi,
                             "no kinks (linear strap, no turnaround, no friction): the "
                             "integrator's own order (one-stage + held: reported only; at "
                             "ω_n·h = 0.32 its h² term still shows, 1.16 measured)"))
    elif scn.kind == "strap" and located:  # slack phases, located
        if rk4:
            out.append(Check("max rel ω error", row.max_rel_omega, 0.0, 1e-8,
                             "each slack ↔ taut switch located and stepped to: the tension's "
                             "slope kink no longer falls inside a step; measured 7e-10 (continuous)"
                             " and 4e-9 (held: a sharper snap taut)"))
        if row.order is not None:
            lo, hi = (3.7, 4.3) if rk4 else (0.9, 1.1)
            out.append(Check("observed order", row.order, lo, hi,
                             "with the switches located, the integrator's own order"))
    elif scn.kind == "strap":  # slack phases, fixed step
        if rk4:
            out.append(Check("max rel ω error", row.max_rel_omega, 0.0, 1e-7,
                             "the tension's slope jumps at every slack ↔ taut switch, which "
                             "a fixed step straddles: RK4 drops to second order there; measured 3e-9"))
    elif scn.kind == "anchor":
        if rk4 and located:
            out.append(Check("max rel ω error", row.max_rel_omega, 0.0, 1e-8,
                             "the anchor's half turn has no kink (p, p′ continuous; at the joins p″ "
                             "jumps by κ and p‴ by r0, so the damper's tension is C1 there: they are "
                             "located), the strap stays taut and clear of the housing: RK4 on the "
                             "strap's ringing as in the smooth rows, measured 7.8e-9 to 8.6e-9"))
            if row.order is not None:
                out.append(Check("observed order", row.order, 3.7, 4.3,
                                 "through four or more turnarounds of the anchor: RK4's own order"))
    elif scn.kind == "stop" and located:
        if rk4:
            if row.order is not None:
                out.append(Check("observed order", row.order, 3.7, 4.3,
                                 "with every contact, snap and stop located, RK4's own fourth order"))
            out.append(Check("max |Δω| / (3 × ringing estimate)", row.max_abs_omega / (3 * row.bound),
                             0.0, 1.0,
                             "what is left is RK4's error on the strap's ringing after each snap "
                             "taut and each contact with the housing (`ringing_bound`, which does "
                             "not count the slope jumps of the snaps after the stop's bounce: "
                             "measured 2.4 × the estimate with either input)"))
        out.append(Check("handle past the housing / the stop's give", row.stop_depth, 0.0, 1.0,
                         "MuJoCo's soft limit lets the handle into the housing by its give, "
                         "(1 − d)·τ²·f/m at the largest push f of the reference, and the "
                         "arrival's overshoot (twice that allowed: measured 0.80 of it)"))
    elif scn.kind == "yo-yo" and located:
        if rk4:
            out.append(Check("max |Δω| / (2 × ringing estimate)", row.max_abs_omega / (2 * row.bound),
                             0.0, 1.0,
                             "the turnarounds and snaps located: what is left is RK4's error on the "
                             "strap ringing they set off (ω_n·h = 0.32 at 1 ms), estimated in "
                             "`ringing_bound`; the 1e-8 of smooth rows is not reached at 1 ms "
                             "(measured 1.4e-5 relative, 5e-8 at 0.25 ms)"))
            if row.order is not None:
                out.append(Check("observed order", row.order, 3.7, 4.3,
                                 "with every kink located, RK4's own fourth order"))
    elif scn.kind == "yo-yo":
        out.append(Check("max |Δω| / turnaround bound", row.max_abs_omega / row.bound, 0.0, 1.0,
                         "each turnaround makes the damper's tension jump by 2c·r·|ω|, which a "
                         "fixed step cannot place: up to 2c·r²·|ω|·h/I of ω per turnaround, "
                         "first order with a coefficient set by where the kink falls in the step; the housing's "
                         "push jumps too, and a one-stage integrator misses (h/2τ_s) of the stop's impulse"))
    elif scn.kind == "person" and rk4 and located:
        if cast(Person, scn.profile).body_compliance > 0.0:
            out.append(Check("max rel ω error", row.max_rel_omega, 0.0, 1e-6,
                             "the body's give in series with the strap softens the yank (3.8 kN); "
                             "RK4's error builds up over the first turnaround (1.9e-6 rad/s at 1 ms, "
                             "order 4.0 there), the first brake and the housing's contact (to "
                             "2.2e-5 rad/s, order 2.9 → 3.9 as dt halves) and the second rep: "
                             "measured 4.7e-7 relative (2.6e-8 at 0.5 ms, 1.7e-9 at 0.25 ms), not "
                             "the 1e-8 of the smooth rows; the bound keeps a factor 2"))
        else:
            out.append(Check("max |Δω| / (2 × yank estimate)", row.max_abs_omega / (2 * row.bound),
                             0.0, 1.0,
                             "the body rigid on the handle: what is left is RK4's error on the "
                             "strap's stretch mode, which each turnaround's yank sets off "
                             "(|λ_f|·h = 0.17 at 1 ms), estimated in `yank_bound`; the 1e-8 of the "
                             "smooth rows is not reached at 1 ms (measured 2.2e-6 relative, 1.14× "
                             "the estimate; 1.1e-8 at 0.25 ms)"))
        if row.order is not None:
            out.append(Check("observed order", row.order, 3.7, 4.3,
                             "at 0.5 → 0.25 ms (`PERSON_ORDER_DT`): the person decides its phase and "
                             "its law's pieces at the step starts in both models (its force is "
                             "smooth within each step) and every strap switch and contact is "
                             "located, so RK4's own fourth order"))
    elif scn.kind == "stiff" and rk4:
        out.append(Check("max |ω − ω_rigid| / compliance bound", row.max_abs_omega / row.bound, 0.0, 1.0,
                         "a critically damped strap of k = 1e5 N/m lags the rigid device "
                         "(I + m·r², torque r·F) by at most 3·m·M·Ḟmax/((m + M)²·r·k) "
                         "(derived in `stiff_bound`); RK4's own error is far below"))
    return out


def run_row(scn: Scenario, integrator: str, input_mode: str, *, with_order: bool = True,
            events: str = "locate") -> Row:
    traj, agree = _error(scn, integrator, input_mode, DT, events)
    if scn.device.mode == "strap":
        work_scale = float(np.sum(np.abs(traj.force_step * traj.v_mid)) * traj.dt)
    else:
        work_scale = float(np.sum(np.abs(traj.tau_step * traj.omega_mid)) * traj.dt)
    lossless = (scn.device.damping == 0.0 and scn.device.friction == 0.0
                and scn.device.drag == 0.0 and scn.device.mode == "rigid")
    # Lossless: D must vanish, so check W − ΔK directly (W uses only τ̄ and ω).
    residual = (abs(traj.work[-1] - (traj.K[-1] - traj.K[0])) if lossless
                else traj.balance_residual())
    stuck = agree.reference.stuck
    laws, laws_bound = independent_balance(traj)
    row = Row(scn.name, integrator, input_mode, events, scn.reference, agree.max_abs_omega,
              agree.max_rel_omega, agree.max_rel_kinetic, residual, work_scale,
              _observed_order(scn, integrator, input_mode, events, {DT: agree.max_abs_omega})
              if with_order else None,
              n_stops=int(np.count_nonzero(~stuck[:-1] & stuck[1:])),
              omega_scale=float(np.max(np.abs(agree.reference.omega))),
              balance_laws=laws, balance_laws_bound=laws_bound)
    if scn.kind == "yo-yo" and events == "locate":
        row.bound = ringing_bound(scn.device, agree.reference, DT)
    elif scn.kind == "yo-yo":
        row.bound = turnaround_bound(scn.device, agree.reference, DT, one_stage=integrator != "rk4")
    elif scn.kind == "person":
        row.bound = yank_bound(cast(Person, scn.profile).loaded(scn.device), agree.reference, DT)
    elif scn.kind == "stop":
        from .reference.strap import STOP_IMPEDANCE, STOP_TIMECONST
        ref = agree.reference
        row.bound = ringing_bound(scn.device, ref, DT)
        # the limit's static give under a push f: (1 − d)·τ²·f/m (its force d·m·(a_ref − a_unc)
        # with a_ref = −x/τ² holds a = (1 − d)·a_unc + d·a_ref at 0)
        give = (float(np.max(ref.stop_force)) * (1.0 - STOP_IMPEDANCE) * STOP_TIMECONST**2
                / scn.device.handle_mass)
        row.stop_depth = float(max(0.0, -np.min(cast(StrapTrajectory, traj).x))) / (2.0 * give)
    elif scn.kind == "stiff":
        pulse = cast(PulseTrain, scn.profile).pulse   # the stiff scenario: open-loop pulses
        ref = agree.reference
        arms = np.abs(ref.v[ref.omega != 0] / ref.omega[ref.omega != 0]) if hasattr(ref, "v") else ()
        radii = (float(np.min(arms)), float(np.max(arms))) if len(arms) else ()
        row.bound = stiff_bound(scn.device, pulse.amplitude, pulse.duration, radii)
    row.checks = checks_for(scn, row)
    return row


@dataclass
class Report:
    rows: list[Row]

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.rows)

    def table(self) -> str:
        head = (f"{'scenario':<24} {'integrator':<12} {'input':<10} {'events':<6} {'max|Δω| rad/s':>13} "
                f"{'rel ω':>9} {'rel K':>9} {'balance J':>9} {'order':>6}  result")
        lines = [head, "-" * len(head)]
        for r in self.rows:
            order = "—" if r.order is None else f"{r.order:.2f}"
            failed = [c.name for c in r.checks if not c.passed]
            result = "ok" if not failed else "FAIL: " + "; ".join(failed)
            lines.append(f"{r.scenario:<24} {r.integrator:<12} {r.input:<10} {r.events:<6} {r.max_abs_omega:>13.3e} "
                         f"{r.max_rel_omega:>9.2e} {r.max_rel_kinetic:>9.2e} {r.balance_residual:>9.1e} "
                         f"{order:>6}  {result}")
        n_fail = sum(not r.passed for r in self.rows)
        lines.append(f"{len(self.rows) - n_fail} rows passed, {n_fail} failed")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return {"passed": self.passed, "rows": [
            {**{k: v for k, v in r.__dict__.items() if k != "checks"}, "passed": r.passed,
             "checks": [{**c.__dict__, "passed": c.passed} for c in r.checks]} for r in self.rows]}


def _scenario_task(task) -> list[Row]:
    """Every event mode × integrator × input mode of one scenario in one process, so that
    its references (one per input mode and grid, cached by `_reference`) are computed once."""
    scn, with_order = task
    # the person ignores ctrl: its force is its own law at each evaluation (continuous)
    modes = ("continuous",) if scn.kind == "person" else INPUT_MODES
    return [run_row(scn, integrator, input_mode, with_order=with_order, events=events)
            for events in EVENT_MODES if events == "locate" or not scn.smooth
            for integrator in INTEGRATORS for input_mode in modes]


def run_validation(*, quick: bool = False, scenarios=SCENARIOS,
                   progress: Callable[[str], None] | None = None,
                   workers: int | None = 1) -> Report:
    """Run every scenario × integrator × input mode with events located, and those with
    events again with the fixed step; `quick` skips the order runs. The scenarios run in
    `workers` processes (None: one per core), the strap's (the costliest) first; the
    report, in the order of `scenarios`, does not depend on it. Every scenario is submitted
    at once (their rows are small), so no worker waits for a long one ahead of it."""
    from .studies.parallel import ordered_map
    scenarios = list(scenarios)
    order = sorted(range(len(scenarios)), key=lambda i: scenarios[i].device.mode != "strap")
    tasks = [(scenarios[i], not quick) for i in order]
    done: dict[int, list[Row]] = {}
    for count, (i, rows) in enumerate(zip(order, ordered_map(_scenario_task, tasks, workers=workers,
                                                                         in_flight=len(tasks))), 1):
        done[i] = rows
        if progress:
            progress(f"validate: {count}/{len(scenarios)} scenarios ({scenarios[i].name})")
    rows = [row for i in range(len(scenarios)) for row in done[i]]
    return Report(rows)
