"""How far a MuJoCo trajectory is from the ODE reference fed the same input.

The reference gets the same input mode as the simulation: the continuous τ(t), or
τ(t_k) held over each step. Relative errors are scaled by the largest |value| of the
reference over the run (max-norm), so that they stay meaningful where ω crosses zero.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from .trajectory import StrapTrajectory, Trajectory


@dataclass(frozen=True)
class Agreement:
    max_abs_omega: float     #: rad/s
    max_rel_omega: float     #: max|Δω| / max|ω_ref|
    max_abs_theta: float     #: rad
    max_rel_kinetic: float   #: max|ΔK| / max K_ref
    work_error: float        #: J, W_mujoco(t_end) − W_ref(t_end)
    worst_time: float        #: s, where |Δω| is largest
    input: str
    reference: object        #: the ReferenceSolution

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in (
            "max_abs_omega", "max_rel_omega", "max_abs_theta", "max_rel_kinetic", "work_error",
            "worst_time", "input")}

    def summary(self) -> str:
        def relative(x: float, why: str = "") -> str:
            # inf: the reference never moves (`_rel`), no scale to divide by
            return f"no relative error{why}" if math.isinf(x) else f"{x:.3g} relative"
        at_rest = ": the reference's ω is 0 throughout"
        return (f"agreement with the ODE ({self.input} input): max |Δω| = {self.max_abs_omega:.3g} rad/s "
                f"({relative(self.max_rel_omega, at_rest)}) at t = {self.worst_time:g} s, "
                f"max |ΔK| = {relative(self.max_rel_kinetic)}, work differs by {self.work_error:.3g} J")


def _rel(err: float, scale: float) -> float:
    return err / scale if scale > 0 else (0.0 if err == 0 else float("inf"))


def compare(traj: Trajectory, ref) -> Agreement:
    """Compare `traj` with a reference solution sampled at the same times."""
    d_omega = np.abs(traj.omega - ref.omega)
    k = int(np.argmax(d_omega))
    k_ref = 0.5 * traj.device.inertia * ref.omega**2
    return Agreement(
        max_abs_omega=float(d_omega[k]), max_rel_omega=_rel(float(d_omega[k]), float(np.max(np.abs(ref.omega)))),
        max_abs_theta=float(np.max(np.abs(traj.theta - ref.theta))),
        max_rel_kinetic=_rel(float(np.max(np.abs(traj.K - k_ref))), float(np.max(k_ref))),
        work_error=float(traj.work[-1] - ref.work[-1]), worst_time=float(traj.t[k]),
        input=traj.sim.input, reference=ref)


def check_inputs(device, sim) -> None:
    """Refuse (ParameterError), before any run, a strap device the ODE reference cannot
    solve when the run's agreement is on (a strap shorter than a thousandth of a turn)."""
    if device.mode == "strap" and sim.agreement == "on":
        from .reference.strap import check_device
        check_device(device)


def reference_for(traj: Trajectory, profile, *, omega0: float | None = None):
    """The ODE reference for `traj`'s device, profile, times and input mode: the 1-DOF
    stick-slip ODE (rigid mode), the 2-DOF strap ODE with slack and turnaround events, or,
    for a person (`flywheel_mj.person.Person`), the person's own reference on that ODE
    (`reference.person.solve_person`, from rest at home, deciding at the run's step starts)."""
    omega0 = float(traj.omega[0]) if omega0 is None else omega0
    from .person import Person
    if isinstance(profile, Person):   # the closed loop: the person's own reference
        from .reference.person import solve_person
        return solve_person(traj.device, profile, traj.sim.dt, traj.sim.n_steps, loaded=True)[0]
    if traj.device.mode == "strap":
        from .reference import solve_strap  # scipy's integrators: only the strap needs them
        strap = cast(StrapTrajectory, traj)   # a strap-mode device's runs are StrapTrajectory
        return solve_strap(traj.device, profile, traj.t, input=traj.sim.input, dt=traj.sim.dt,
                           omega0=omega0, x0=float(strap.x[0]), v0=float(strap.v[0]))
    # One-stage integrators see τ(t_k) only; with input = continuous their reference
    # is still the continuous ODE, against which they are first order.
    from .reference import solve
    ref = solve(traj.device, profile, traj.t, input=traj.sim.input, dt=traj.sim.dt, omega0=omega0)
    theta0 = float(traj.theta[0])
    return dataclasses.replace(ref, theta=ref.theta + theta0) if theta0 else ref


def agreement(traj: Trajectory, profile) -> Agreement | None:
    """Solve the reference for `traj` and compare; None with ``agreement = "off"`` (the
    run's Simulation: MuJoCo alone). A run whose agreement falls outside the bound that
    `flywheel-mj validate` holds such a run to (`validate.run_bound`) is warned of in one
    line."""
    if traj.sim.agreement == "off":
        return None
    agree = compare(traj, reference_for(traj, profile))
    warn_outside(traj, agree)
    return agree


def warn_outside(traj: Trajectory, agree: Agreement) -> bool:
    """Warn (`flywheel_mj.errors.warn`, one line) when max|Δω| exceeds the bound of
    `validate.run_bound` for this run; True if it did. A person's run has no such bound
    (`validate` holds its two scenarios to their own: docs/person.md), so none is warned of."""
    if "person" in traj.meta:
        return False
    from .validate import run_bound
    bound = run_bound(traj.device, traj.sim, agree.reference)
    if bound is None or agree.max_abs_omega <= bound:
        return False
    from .errors import warn
    warn(f"MuJoCo is {agree.max_rel_omega:.3g} (relative) off the ODE reference, max |Δω| = "
         f"{agree.max_abs_omega:.3g} rad/s at t = {agree.worst_time:g} s, beyond the {bound:.3g} rad/s "
         f"that validate holds such a run to: lower dt (now {traj.sim.dt:g} s) or check the device")
    return True
