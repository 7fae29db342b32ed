"""The result of a simulation: one trajectory of the wheel, in SI units.

State samples are at t_k = k·dt, k = 0..N (N + 1 values). Step quantities describe
step k, from t_k to t_{k+1} (N values):

- ``tau_step[k]``: the user torque the integrator applied over step k, N m: τ(t_k)
  for held input and for the one-stage integrators (Euler, implicitfast, discrete);
  Simpson's weights (τ(t_k) + 4τ(t_k + h/2) + τ(t_{k+1}))/6 for RK4 with continuous
  input, which are exactly RK4's stage weights.
- ``tau_net`` = I(ω_{k+1} − ω_k)/h: the net torque the integrator applied, N m.
- ``tau_friction`` = tau_net − tau_step: the friction torque (damping + Coulomb) the
  integrator applied, N m.
- ``tau_constraint``: MuJoCo's own constraint torque on the hinge at each sample
  (``qfrc_constraint``, the joint's Coulomb friction), measured by the driver.

Work and dissipation are summed with the same weights, so that they match the
integrator: W_k = h·τ̄_k·ω̄_k with ω̄_k = (ω_k + ω_{k+1})/2. `dissipated` is what friction
took as the rest of I·Δω (so W = ΔK + `dissipated` is an identity, not a check). The
energy balance (`balance_residual`) takes every term on its own: W from the applied
torque, ΔK from the end speeds, the viscous and drag losses integrated law by law from
the samples, and the Coulomb loss from the measured constraint torque; they close only
within the derived `balance_bound` if MuJoCo applied what the laws say.
"""

from __future__ import annotations

import csv
import functools
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .params import Device, Simulation


#: Rows per block when a trajectory is written as CSV.
CSV_BLOCK = 4096


def _extend(step_values: np.ndarray) -> np.ndarray:
    """Step values (N,) as samples (N + 1,): the last step's value repeated at t_N."""
    return np.append(step_values, step_values[-1])


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A simulated workout. Arrays of shape (N + 1,) unless said otherwise."""

    t: np.ndarray           #: time, s
    theta: np.ndarray       #: wheel angle, rad
    omega: np.ndarray       #: wheel angular velocity, rad/s
    tau_user: np.ndarray    #: user torque τ(t_k) at the samples, N m
    tau_step: np.ndarray    #: (N,) user torque applied over each step, N m
    device: Device
    sim: Simulation
    windows: tuple = ()     #: rep windows (start, end), s
    meta: dict = field(default_factory=dict)
    #: measures `tau_constraint` when first asked (`driver.constraint_torque` over the run's
    #: states: a pass of `mj_forward` that runs that need no balance do not pay)
    measure_constraint: Callable[[], np.ndarray] | None = field(default=None, repr=False)

    @functools.cached_property
    def tau_constraint(self) -> np.ndarray:
        """MuJoCo's constraint torque on the hinge at the samples (``qfrc_constraint``: the
        Coulomb friction, −τ_c·sign ω slipping, the holding torque stuck), each with the
        input of the step it starts, N m."""
        if self.measure_constraint is None:
            raise ValueError("this trajectory has no measured constraint torque (no MuJoCo run)")
        return np.asarray(self.measure_constraint(), dtype=float)

    @property
    def dt(self) -> float:
        return self.sim.dt

    @property
    def n_steps(self) -> int:
        return len(self.t) - 1

    @property
    def tau_net_step(self) -> np.ndarray:
        """(N,) net torque applied over each step, I·Δω/h, N m."""
        return self.device.inertia * np.diff(self.omega) / self.dt

    @property
    def tau_friction_step(self) -> np.ndarray:
        """(N,) friction torque (damping + Coulomb) applied over each step, N m."""
        return self.tau_net_step - self.tau_step

    @property
    def tau_viscous_step(self) -> np.ndarray:
        """(N,) the viscous law −b·ω̄_k at each step's mean speed, N m."""
        return -self.device.damping * self.omega_mid

    @property
    def tau_drag_step(self) -> np.ndarray:
        """(N,) the quadratic drag law −k·ω̄_k|ω̄_k| at each step's mean speed, N m."""
        w = self.omega_mid
        return -self.device.drag * w * np.abs(w)

    @property
    def tau_coulomb_step(self) -> np.ndarray:
        """(N,) the Coulomb friction over each step, N m, measured: MuJoCo's constraint
        torque on the hinge at the step's start (`tau_constraint`), which the integrator
        applies over the whole step while the wheel slips (−τ_c·sign ω) and, while it is
        stuck, at the step's first stage."""
        return self.tau_constraint[:-1]

    @property
    def tau_net(self) -> np.ndarray:
        """Net torque over the step starting at each sample (last one repeated), N m."""
        return _extend(self.tau_net_step)

    @property
    def tau_friction(self) -> np.ndarray:
        """Friction torque over the step starting at each sample (last repeated), N m."""
        return _extend(self.tau_friction_step)

    @property
    def L(self) -> np.ndarray:
        """Angular momentum I·ω, kg m²/s."""
        return self.device.inertia * self.omega

    @property
    def K(self) -> np.ndarray:
        """Kinetic energy ½Iω², J."""
        return 0.5 * self.device.inertia * self.omega**2

    @property
    def P(self) -> np.ndarray:
        """Instantaneous user power τ_user(t_k)·ω(t_k), W."""
        return self.tau_user * self.omega

    @property
    def omega_mid(self) -> np.ndarray:
        """(N,) mean angular velocity over each step, rad/s."""
        return 0.5 * (self.omega[1:] + self.omega[:-1])

    @property
    def work(self) -> np.ndarray:
        """Cumulative work by the user, Σ h·τ̄_k·ω̄_k, from 0 at t_0, J."""
        return np.concatenate(([0.0], np.cumsum(self.dt * self.tau_step * self.omega_mid)))

    @property
    def dissipated(self) -> np.ndarray:
        """Cumulative energy taken by friction, −Σ h·τ_f,k·ω̄_k, J."""
        return np.concatenate(([0.0], np.cumsum(-self.dt * self.tau_friction_step * self.omega_mid)))

    @property
    def dissipated_by_law(self) -> np.ndarray:
        """Cumulative energy taken at the axle, each loss measured on its own, J: the viscous
        and drag laws integrated from the samples by the trapezoid rule (∫bω² dt, ∫k|ω|³ dt)
        and the measured Coulomb torque's work, −Σ h·τ_c,k·ω̄_k (never the rest of I·Δω)."""
        d, h, w = self.device, self.dt, np.abs(self.omega)
        power = d.damping * w**2 + d.drag * w**3
        per_step = 0.5 * h * (power[1:] + power[:-1]) - h * self.tau_coulomb_step * self.omega_mid
        return np.concatenate(([0.0], np.cumsum(per_step)))

    def _wheel_residual(self) -> float:
        """|Σh·τ̄ω̄ − ΔK − D_law| of the wheel, J (τ̄: the torque applied to it but friction)."""
        wheel_work = float(np.sum(self.dt * self.tau_step * self.omega_mid))
        return abs(wheel_work - float(self.K[-1] - self.K[0]) - float(self.dissipated_by_law[-1]))

    def balance_residual(self) -> float:
        """|W − ΔK − D| at the end, J, with every term measured on its own (D:
        `dissipated_by_law`): within `balance_bound` if MuJoCo applied the laws."""
        return self._wheel_residual()

    def balance_bound(self) -> float:
        """The bound of `balance_residual`, J, from the numerics:

        - the trapezoid rule's error on the loss power p = bω² + k|ω|³, (h/12)·Σ|Δ²p| over
          the samples, twice (the integrator's stage-weighted damping against the law at
          the samples). The applied torque's work does not enter: W − ΔK is the rest of
          I·Δω by construction, so the residual is the axle's applied losses against their
          laws and the measured Coulomb torque;
        - for the one-stage integrators, which apply the damping at the step's end speed
          (implicitly), not at the mean speed the estimators use:
          Σ h·(b + 2k|ω̄|)·|ω̄|·|Δω|/2, twice;
        - for RK4, whose later stages see the constraint torque of their trial states: the
          change of the measured constraint torque over each step times its speed,
          Σ h·|Δτ_c|·|ω̄| (zero while slipping);
        - at each step that ends at rest (a stop), the Coulomb torque over it, τ_c·h·|ω̄|:
          near rest the soft friction constraint's torque depends on how it is solved over
          the step (the `discrete` integrator's implicit solve applies τ_c where
          `mj_forward` at the step's start gives half of it);
        - with the fixed step (events off), the Coulomb torque over one step at each stop
          inside a step, τ_c·h·max|ω| (none once stops are located);
        - round-off, 1e-12 of Σ h·|τ̄ω̄|.
        """
        d, h, sim = self.device, self.dt, self.sim
        w = np.abs(self.omega)

        def trapezoid_error(f):
            return h / 12.0 * float(np.sum(np.abs(np.diff(f, 2)))) if f.size > 2 else 0.0
        bound = 2.0 * trapezoid_error(d.damping * w**2 + d.drag * w**3)
        wm = np.abs(self.omega_mid)
        if sim.integrator != "rk4":
            per_speed = (d.damping + 2 * d.drag * wm) * wm
            bound += 2.0 * float(np.sum(h * per_speed * 0.5 * np.abs(np.diff(self.omega))))
        else:
            bound += float(np.sum(h * np.abs(np.diff(self.tau_constraint)) * wm))
        moving = w > 0.0
        stopping = moving[:-1] & ~moving[1:]
        bound += d.friction * h * float(np.sum(wm[stopping]))
        if sim.events == "off":
            bound += d.friction * h * int(np.count_nonzero(stopping)) * float(np.max(w))
        scale = float(np.sum(np.abs(self.tau_step * self.omega_mid)) * h)
        return bound + 1e-12 * max(scale, 1.0)

    def axle_losses(self) -> dict[str, float]:
        """The axle's dissipation by law, each term measured on its own from the samples, J:
        ``viscous`` ∫bω² dt and ``drag`` ∫k|ω|³ dt by the trapezoid rule (error O(h²)),
        ``coulomb`` τ_c·Σ|Δθ| (exact while the wheel does not reverse inside a step). Their
        sum differs from the axle's total, which the integrator fixes, by the quadrature
        error only."""
        d, h, w = self.device, self.dt, np.abs(self.omega)
        return {"viscous": float(d.damping * np.sum(0.5 * h * (w[1:] ** 2 + w[:-1] ** 2))),
                "drag": float(d.drag * np.sum(0.5 * h * (w[1:] ** 3 + w[:-1] ** 3))),
                "coulomb": float(d.friction * np.sum(np.abs(np.diff(self.theta))))}

    def columns(self) -> dict[str, np.ndarray]:
        """The CSV columns, name → (N + 1,) array; names carry no units (see `UNITS`).

        ``tau_user`` is the sample τ_user(t_k). The torques of the step from t_k to t_k+1
        (the last row repeats the last step's), each measured on its own: ``tau_applied``
        (the user torque the integrator applied over the step), ``tau_viscous`` and
        ``tau_drag`` (the laws at the step's mean speed), ``tau_coulomb`` (MuJoCo's
        constraint torque on the hinge) and ``tau_net`` = I·Δω/h. Their sum differs from
        tau_net by what the integrator's stages add to the laws at the mean speed: O(h²)
        for RK4, O(h) for the one-stage integrators' implicit damping.
        """
        return {
            "t": self.t, "theta": self.theta, "omega": self.omega,
            "tau_user": self.tau_user, "tau_applied": _extend(self.tau_step),
            "tau_viscous": _extend(self.tau_viscous_step), "tau_drag": _extend(self.tau_drag_step),
            "tau_coulomb": _extend(self.tau_coulomb_step), "tau_net": self.tau_net,
            "L": self.L, "K": self.K, "P": self.P,
            "work": self.work, "dissipated": self.dissipated,
        }

    def to_csv(self, path: str | Path | None = None) -> str | None:
        """Write the columns as CSV (header row, one row per sample) to `path`, streamed in
        blocks of `CSV_BLOCK` rows so that memory stays flat; without a path, return the
        text instead."""
        cols = self.columns()
        names = list(cols)
        if path is None:
            buf = io.StringIO()
            self._write_csv(buf, names, cols)
            return buf.getvalue()
        with open(path, "w", newline="") as f:
            self._write_csv(f, names, cols)
        return None

    @staticmethod
    def _write_csv(f, names, cols) -> None:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(names)
        n = len(cols[names[0]])
        for a in range(0, n, CSV_BLOCK):
            block = np.column_stack([cols[name][a:a + CSV_BLOCK] for name in names]).tolist()
            writer.writerows([[repr(v) for v in row] for row in block])

#: Unit of each CSV column.
UNITS = {"t": "s", "theta": "rad", "omega": "rad/s", "tau_user": "N m", "tau_applied": "N m",
         "tau_viscous": "N m", "tau_drag": "N m", "tau_coulomb": "N m", "tau_net": "N m", "L": "kg m^2/s", "K": "J", "P": "W", "work": "J", "dissipated": "J"}


def _no_samples() -> np.ndarray:
    return np.empty(0)


@dataclass(frozen=True, eq=False)
class StrapTrajectory(Trajectory):
    """A strap-mode run: the user pulls the handle, the strap turns the wheel.

    `tau_user` is here the strap's torque on the wheel at the samples (N m), `tau_step`
    the strap torque the integrator applied over each step, and `P` the user's power
    F_user·v (W). The energy accounting matches the integrator, as in rigid mode: with
    F̄_k, T̄_k and τ̄_k the user force, tension and strap torque applied over step k
    (stage-weighted) and v̄_k, ω̄_k the step's mean speeds,

    - user work W = Σ h·F̄_k·v̄_k; the handle gets exactly ΔK_h = Σ h·(F̄_k − T̄_k + S̄_k)·v̄_k,
      S̄_k the end stop's force (the handle's joint limit at x = 0; 0 away from it), whose
      share D_stop = −Σ h·S̄_k·v̄_k is the stop's;
    - energy into the strap Σ h·(T̄_k·v̄_k − τ̄_k·ω̄_k); its dissipation D_s is that minus
      ΔU (U = ½k·max(s, 0)², or ½k·s² for the linear strap);
    - axle dissipation D_a = −Σ h·τ_f,k·ω̄_k with τ_f,k = I·Δω/h − τ̄_k (`dissipated_axle`).

    With D_a as that rest, W = ΔK_h + ΔK_w + ΔU + D_s + D_a + D_stop is an identity; the
    energy balance (`balance_residual`) takes the axle's losses law by law instead, with the
    measured Coulomb torque (`dissipated_by_law`), and holds within `balance_bound`. The
    integrator's error shows where it belongs: in D_s, which for the linear strap must
    equal ∫c·ṡ² dt (a test checks that it converges to it at the integrator's order).

    In a MuJoCo run the samples of the strap (``tension``, ``stretch``, ``stretch_rate``,
    ``paid_out``, and ``tau_user``, its torque on the wheel) are the `flywheel.strap`
    plugin's sensors, and the step values (``tension_step``, ``tau_step``, ``force_step``)
    the stage-weighted values the plugins recorded while the integrator applied them.
    """

    # (defaults only because the base class has defaulted fields; `simulate` gives them all)
    x: np.ndarray = field(default_factory=_no_samples)            #: handle position, m
    v: np.ndarray = field(default_factory=_no_samples)            #: handle velocity, m/s
    force_user: np.ndarray = field(default_factory=_no_samples)   #: user force at the samples, N
    force_step: np.ndarray = field(default_factory=_no_samples)   #: (N,) user force over each step, N
    tension_step: np.ndarray = field(default_factory=_no_samples)  #: (N,) tension over each step, N
    stretch: np.ndarray = field(default_factory=_no_samples)      #: strap stretch s, m
    stretch_rate: np.ndarray = field(default_factory=_no_samples)  #: ṡ, m/s
    tension: np.ndarray = field(default_factory=_no_samples)      #: strap tension T at the samples, N
    paid_out: np.ndarray = field(default_factory=_no_samples)     #: paid-out strap length p(θ), m
    #: (N,) the end stop's force on the handle over each step, N (≥ 0, pushing out of the
    #: housing; empty: no stop acted, as for a trajectory without one)
    stop_step: np.ndarray = field(default_factory=_no_samples)

    @property
    def v_mid(self) -> np.ndarray:
        """(N,) mean handle velocity over each step, m/s."""
        return 0.5 * (self.v[1:] + self.v[:-1])

    @property
    def P(self) -> np.ndarray:
        """The user's power F_user·v, W (positive: concentric, negative: braking)."""
        return self.force_user * self.v

    @property
    def wheel_power(self) -> np.ndarray:
        """Power the strap delivers to the wheel, τ_strap·ω, W."""
        return self.tau_user * self.omega

    @property
    def kinetic_handle(self) -> np.ndarray:
        """½mv², J."""
        return 0.5 * self.device.handle_mass * self.v**2

    @property
    def potential(self) -> np.ndarray:
        """Strap potential energy, J."""
        from . import strap
        return strap.potential(self.stretch, self.device)

    @property
    def work(self) -> np.ndarray:
        """Cumulative work by the user on the handle, Σ h·F̄_k·v̄_k, J."""
        return np.concatenate(([0.0], np.cumsum(self.dt * self.force_step * self.v_mid)))

    @property
    def wheel_work(self) -> np.ndarray:
        """Cumulative energy delivered to the wheel by the strap, Σ h·τ̄_k·ω̄_k, J."""
        return super().work

    @property
    def dissipated_axle(self) -> np.ndarray:
        """Cumulative energy lost at the axle, J."""
        return super().dissipated

    @property
    def dissipated_strap(self) -> np.ndarray:
        """Cumulative energy lost in the strap, J."""
        into = np.concatenate(([0.0], np.cumsum(self.dt * (self.tension_step * self.v_mid
                                                           - self.tau_step * self.omega_mid))))
        return into - (self.potential - self.potential[0])

    @property
    def dissipated_stop(self) -> np.ndarray:
        """Cumulative energy taken by the end stop (the handle's joint limit), −Σ h·S̄_k·v̄_k
        with S̄_k its stage-weighted force, J (what it still stores while the handle is in
        it included: 0 again once the handle is out)."""
        if len(self.stop_step) == 0:
            return np.zeros(len(self.t))
        return np.concatenate(([0.0], np.cumsum(-self.dt * self.stop_step * self.v_mid)))

    @property
    def dissipated(self) -> np.ndarray:
        """Cumulative energy lost in the strap, at the axle and in the end stop, J."""
        return self.dissipated_strap + self.dissipated_axle + self.dissipated_stop

    def balance_residual(self) -> float:
        """|W − ΔK_handle − ΔK_wheel − ΔU − D_s − D_a − D_stop| at the end, J, with the axle's
        losses D_a measured law by law (`dissipated_by_law`). The handle, strap and stop terms
        close to round-off by construction (m·Δv = h·(F̄ − T̄ + S̄) is what the integrator did), so what
        remains is the wheel's balance: within `balance_bound`."""
        stored = (self.K[-1] - self.K[0] + self.kinetic_handle[-1] - self.kinetic_handle[0]
                  + self.potential[-1] - self.potential[0])
        return float(abs(self.work[-1] - stored - self.dissipated_strap[-1]
                         - self.dissipated_by_law[-1] - self.dissipated_stop[-1]))

    def balance_bound(self) -> float:
        """The bound of `balance_residual`, J: the wheel's (`Trajectory.balance_bound`, its
        applied torque the strap's) plus round-off, 1e-12 of Σ h·|F̄v̄|."""
        scale = float(np.sum(np.abs(self.force_step * self.v_mid)) * self.dt)
        return super().balance_bound() + 1e-12 * max(scale, 1.0)

    def columns(self) -> dict[str, np.ndarray]:
        cols = super().columns()
        cols.update({"x_handle": self.x, "v_handle": self.v, "strap_stretch": self.stretch,
                     "strap_tension": self.tension, "F_user": self.force_user,
                     "P_wheel": self.wheel_power})
        return cols


UNITS.update({"x_handle": "m", "v_handle": "m/s", "strap_stretch": "m", "strap_tension": "N",
              "F_user": "N", "P_wheel": "W"})
