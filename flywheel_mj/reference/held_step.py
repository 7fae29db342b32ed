"""The exact step of the held-input wheel, for a vector of users: one implementation, which
the reference (`closed_form.zero_order_hold`, one user) and the population's fast path
(`flywheel_mj.studies.fast.run_batch`, many) both step with.

Over [t_k, t_k + h) the torque τ_k is held, and I ω' = τ_k − bω − kω|ω| − τ_c·s with the
slip direction s fixed is solved in closed form on each slip stretch:

- k = 0, linear: ω(t) = e^{−ct}·ω_k + t·φ1(−ct)·a, θ(t) − θ_k = t·φ1(−ct)·ω_k + t²·φ2(−ct)·a,
  c = b/I, a = (τ_k − τ_c s)/I; a slipping wheel stops at t* = (I/b)·ln(1 + b|ω_k|/|τ_k − τ_c s|)
  (I|ω_k|/|τ_k − τ_c s| when b = 0) when the net torque opposes its motion;
- k > 0: y = s·ω obeys the Riccati equation y' = c − βy − αy² of
  `flywheel_mj.reference.quadratic_drag` (`slip`, `slip_stop`).

The stick rule inside a step: a slipping wheel that stops within the step (0 < t* < h)
then sticks for the rest of it if |τ_k| ≤ τ_c, else slips the other way (in the direction
of τ_k) for the rest; a wheel at rest stays at rest while |τ_k| ≤ τ_c and slips in the
direction of τ_k otherwise. Without friction and drag nothing stops the wheel: one linear
stretch covers the step whatever the sign of ω. The result is exact to round-off.

One user's run of steps (`HeldStep.run`) is this step, taken block by block: a predictor
guesses the block's start states (at rest: zeros; slipping without drag: the linear
recursion ω_k+1 = e^{−ch}·ω_k + h·φ1(−ch)·a_k on floats), the step
is taken for the whole block at once, and only the steps whose start state equals the
previous step's result are kept. So the run is the step-by-step chain of `__call__`
bit for bit, whatever the predictor does; a good guess only makes it fast (the seed
workout: about 1 µs per step instead of 25).
"""

from __future__ import annotations

import math
from itertools import accumulate
from typing import NamedTuple

import numpy as np

from .closed_form import phi
from .quadratic_drag import riccati_parts, slip, slip_stop

#: Steps taken at once by `HeldStep.run`
RUN_BLOCK = 256


class Step(NamedTuple):
    """One step of n users, each (n,): the angle turned (rad), ω at the step's end (rad/s),
    the slip direction the step starts in and the one it ends in (±1, or 0 at rest)."""

    dtheta: np.ndarray | None
    omega: np.ndarray
    first: np.ndarray
    last: np.ndarray

    @property
    def angle(self) -> np.ndarray:
        """Δθ (rad) of a step taken with ``angle=True`` (the default)."""
        if self.dtheta is None:
            raise ValueError("this step was taken with angle=False")
        return self.dtheta


class HeldStep:
    """The exact held-input step of h = `dt` s for a wheel of inertia I (kg m²), viscous
    damping b (N m s), Coulomb friction τ_c (N m) and quadratic drag k (N m s²)."""

    def __init__(self, *, dt: float, inertia: float, damping: float, friction: float,
                 drag: float = 0.0):
        self.dt, self.inertia, self.damping, self.friction, self.drag = (
            float(dt), float(inertia), float(damping), float(friction), float(drag))
        self.c = self.damping / self.inertia
        #: a stretch has a direction (split where ω reaches 0) when something can stop it
        self.signed = self.friction > 0.0 or self.drag > 0.0
        z = np.array(-self.c * self.dt)
        self._full = (math.exp(float(z)), float(phi(1, z)), float(phi(2, z)))

    @classmethod
    def of(cls, device, dt: float) -> "HeldStep":
        """The step of a `flywheel_mj.params.Device`."""
        return cls(dt=dt, inertia=device.inertia, damping=device.damping,
                   friction=device.friction, drag=device.drag)

    def stretch(self, t, w, tau, s, *, angle: bool = True, parts=None):
        """(Δθ rad, ω rad/s) after t (s) of slip in direction s from ω = w under τ (N m);
        Δθ None without `angle` (a full linear step only); with drag, `parts` the stretch's
        `quadratic_drag.riccati_parts` if already formed."""
        I, tc = self.inertia, self.friction
        if self.drag:
            Y, y = slip(t, s * w, (s * tau - tc) / I, self.c, self.drag / I, parts=parts)
            return s * Y, s * y
        a = (tau - tc * s) / I
        if np.ndim(t) == 0 and t == self.dt:
            e, p1, p2 = self._full
            return (w * t * p1 + a * t * t * p2) if angle else None, w * e + a * t * p1
        z = -self.c * np.asarray(t, dtype=float)
        ez, q1, q2 = np.exp(z), phi(1, z), phi(2, z)
        return w * t * q1 + a * t * t * q2, w * ez + a * t * q1

    def stop(self, w, tau, s, *, parts=None) -> np.ndarray:
        """Time (s) for a wheel slipping at w ≠ 0 in direction s under τ to stop; inf when
        the net torque never brings it to rest."""
        I, b, tc = self.inertia, self.damping, self.friction
        if self.drag:
            return slip_stop(s * w, (s * tau - tc) / I, self.c, self.drag / I, parts=parts)
        net = tau - tc * s
        with np.errstate(divide="ignore", invalid="ignore"):   # at rest: 0/0, not used
            x = np.abs(w) / np.abs(net)
        t_stop = I * x if b == 0.0 else I / b * np.log1p(b * x)
        return np.where(s * net < 0.0, t_stop, np.inf)

    def run(self, omega0: float, taus: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One user's steps under the held torques taus (N m, (n,)) from ω = omega0 (rad/s):
        (Δθ (n,) rad, ω (n + 1,) rad/s, first (n,), last (n,)), the chain of `__call__`."""
        taus = np.asarray(taus, dtype=float)
        n = taus.size
        dth, omega = np.zeros(n), np.full(n + 1, float(omega0))
        first, last = np.zeros(n), np.zeros(n)
        k, w = 0, float(omega0)
        while k < n:
            block = taus[k:k + RUN_BLOCK]
            starts = self._predict(w, block)
            st = self(starts, block[:starts.size])
            ok = np.flatnonzero(starts[1:] != st.omega[:-1])
            m = int(ok[0]) + 1 if ok.size else starts.size   # steps whose start was right
            dth[k:k + m], omega[k + 1:k + m + 1] = st.angle[:m], st.omega[:m]
            first[k:k + m], last[k:k + m] = st.first[:m], st.last[:m]
            k, w = k + m, float(st.omega[m - 1])
        return dth, omega, first, last

    def _predict(self, w: float, block: np.ndarray) -> np.ndarray:
        """Guessed start states of the block's steps (the first is w itself)."""
        if w == 0.0:
            return np.zeros(block.size)
        if self.drag:
            return np.array([w])                       # no cheap guess: one step at a time
        e, p1, _ = self._full
        s = math.copysign(1.0, w) if self.signed else 0.0
        ah = ((block[:-1] - self.friction * s) / self.inertia * self.dt).tolist()
        # the full-step stretch's ω in the same operations, on floats: a guess, checked
        return np.fromiter(accumulate(ah, lambda v, x: v * e + x * p1, initial=w), float, block.size)

    def __call__(self, w: np.ndarray, tau: np.ndarray, *, angle: bool = True) -> Step:
        """The step from ω_k = w (rad/s) under the held τ_k = tau (N m), both (n,); without
        `angle` the full step's Δθ is not formed (`Step.dtheta` is None: a population
        needs ω alone)."""
        w, tau = np.asarray(w, dtype=float), np.asarray(tau, dtype=float)
        if not self.signed:
            zero = np.zeros_like(w)
            dth, w1 = self.stretch(self.dt, w, tau, zero, angle=angle)
            return Step(dth, w1, zero, zero)
        h, tc = self.dt, self.friction
        s = np.sign(w)
        still = s == 0.0
        any_still = bool(still.any())
        if any_still:
            s = np.where(still, np.sign(tau), s)
        # with drag, the full step and the stop time share the stretch's coefficients
        parts = riccati_parts(s * w, (s * tau - tc) / self.inertia, self.c,
                              self.drag / self.inertia) if self.drag else None
        dth, w1 = self.stretch(h, w, tau, s, angle=angle, parts=parts)
        first = s
        if any_still:
            rest = still & (np.abs(tau) <= tc)           # at rest, stays at rest
            if rest.any():
                first = np.where(rest, 0.0, s)
                w1[rest] = 0.0
                if dth is not None:
                    dth[rest] = 0.0
        # who may stop inside: with drag, any moving wheel; without, one whose full-step ω
        # does not keep its sign (ω is monotone along a linear stretch)
        maybe = np.flatnonzero(~still if self.drag else (s * w1 <= 0.0) & ~still)
        last = first
        if maybe.size:
            if parts is not None and maybe.size == w.size:
                t_stop = self.stop(w, tau, s, parts=parts)
            else:
                t_stop = self.stop(w[maybe], tau[maybe], s[maybe])
            keep = (t_stop > 0.0) & (t_stop < h)
            inside, stop = maybe[keep], t_stop[keep]
            if inside.size:
                wi, ti, si = w[inside], tau[inside], s[inside]
                dth1 = self.stretch(stop, wi, ti, si)[0]
                back = np.sign(ti)
                dth2, w2 = self.stretch(h - stop, np.zeros_like(wi), ti, back)
                sticks = np.abs(ti) <= tc
                if dth is not None:
                    dth[inside] = dth1 + np.where(sticks, 0.0, dth2)
                w1[inside] = np.where(sticks, 0.0, w2)
                last = first.copy()
                last[inside] = np.where(sticks, 0.0, back)
        return Step(dth, w1, first, last)
