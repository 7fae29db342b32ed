"""The unrolled DOP853 step (flywheel_mj.reference.dop853_step) against scipy's own solver.

`dop853_step` claims to be the first step of `scipy.integrate.DOP853` (its tableau, stage
times, error norm and acceptance test), written on floats. The two form each stage's sum
in a different order, so their results differ by round-off only: each component of y1 is
y0 + h·Σ b_j k_j over 12 stages whose own inputs carry the same kind of rounding, a few
ulp of the terms' size; 64 ulp of |y0| + h·Σ|b_j k_j| leaves a margin of ten or more. The
acceptance decision is compared 0.2% either side of the longest step the solver accepts,
where round-off cannot flip it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import DOP853
from scipy.integrate._ivp import dop853_coefficients as coefficients

from flywheel_mj.params import Device
from flywheel_mj.profiles import PulseTrain, SinePulse
from flywheel_mj.reference.dop853_step import dop853_step

EPS = np.finfo(float).eps


def _arc(t, x, v, th, w):
    """The strap on the anchor's arc (a far handle, p = L + r0·sin θ) pulled by a force that
    changes in time, with two accumulated energies: a nonlinear, time-dependent right-hand
    side of the shape the strap reference gives (four states feeding back, eight rates)."""
    m, inertia, k, c, r0, length = 0.2, 0.18, 2e4, 30.0, 0.12, 0.4
    p, p1 = length + r0 * math.sin(th), r0 * math.cos(th)
    force = 15.0 * math.sin(2.0 * t)
    sd = v - p1 * w
    tension = k * (x - p) + c * sd
    return (v, (force - tension) / m, w, (p1 * tension - 0.03 * w) / inertia, force * v,
            tension * sd, 0.03 * w * w, 0.0)


def _as_array(t, y):
    return np.array(_arc(t, *y[:4]))


Y0 = (0.42, 0.8, 0.3, 2.0, 1.5, 0.2, 0.01, 0.0)


def _scipy_first_step(t0, y0, t1, rtol, atol):
    solver = DOP853(_as_array, t0, np.array(y0), t1, rtol=rtol, atol=atol, first_step=t1 - t0)
    solver.step()
    return solver


@pytest.mark.parametrize("h", [1e-4, 4e-4, 1e-3])
def test_the_step_is_scipys_first_step_to_round_off(h):
    rtol, atol = 1e-6, 1e-9       # loose enough that the solver accepts its first step
    t0 = 0.37
    t1 = t0 + h
    solver = _scipy_first_step(t0, Y0, t1, rtol, atol)
    assert solver.t == t1                                     # accepted, whole
    step = dop853_step(_arc, t0, Y0, t1, rtol, atol)
    assert step is not None
    f0, y1, f1, norm = step
    assert 0.0 <= norm < 1.0
    assert f0 == _arc(t0, *Y0[:4])
    # the stages' sizes: the rates at the ends bound them closely over these short steps
    scale = np.abs(np.array(Y0)) + 2.0 * h * (np.abs(f0) + np.abs(f1))
    assert np.all(np.abs(np.array(y1) - solver.y) <= 64 * EPS * scale)
    assert f1 == _arc(t1, *y1[:4])


def test_it_accepts_and_rejects_as_the_solver_does():
    """The longest step scipy's solver accepts from here, h*, found by bisection to 1e-6
    relative; 0.2% either side of it the two decide alike. The error norm grows here as
    h^10 (measured: ×1.106 from h* to 1.01·h*), so 0.2% changes it by 2%: far beyond the
    round-off of the two sums (~1e-13 relative), while an error estimate or a scale off by
    3% would decide differently on one side."""
    rtol, atol = 1e-11, 1e-12
    t0 = 0.2

    def scipy_accepts(h):
        t1 = t0 + h
        return bool(_scipy_first_step(t0, Y0, t1, rtol, atol).t == t1)

    lo, hi = 1e-5, 1e-1
    assert scipy_accepts(lo) and not scipy_accepts(hi)
    while hi / lo > 1.0 + 1e-6:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if scipy_accepts(mid) else (lo, mid)
    for h, accepted in ((0.998 * lo, True), (1.002 * hi, False)):
        assert scipy_accepts(h) is accepted
        assert (dop853_step(_arc, t0, Y0, t0 + h, rtol, atol) is not None) is accepted


def test_the_tableau_is_scipys():
    """A step on y' = t^7 (a polynomial of degree 7, which an order-8 method integrates
    exactly): y1 − y0 = (t1⁸ − t0⁸)/8 to round-off, the stage times (C) and the weights (B)
    all taking part."""
    def core(t, y):
        return (t ** 7,)
    t0, t1 = 0.3, 1.1
    step = dop853_step(core, t0, (0.0,), t1, rtol=1.0, atol=1.0, n_in=1)
    assert step is not None
    exact = (t1 ** 8 - t0 ** 8) / 8.0
    assert abs(step[1][0] - exact) <= 16 * EPS * exact
    assert coefficients.N_STAGES == 12


def test_a_step_too_short_to_represent_is_refused():
    t0 = 1e6
    assert dop853_step(_arc, t0, Y0, math.nextafter(t0, math.inf), 1e-11, 1e-12) is None


@pytest.mark.parametrize("input_mode,dt", [("held", 1e-3), ("continuous", 1e-3), ("held", 2e-2)])
def test_the_strap_reference_on_floats_is_the_solver(monkeypatch, input_mode, dt):
    """The strap reference takes an output step as DOP853 steps on floats where no event can
    lie inside (`reference.strap._float_steps`: as many equal steps as the error estimate
    accepts, none longer than the solver's max_step, so at 20 ms several), the solver
    elsewhere. Against the solver everywhere (`_MAX_PIECES = 0`: no step on floats) on the
    seed strap workout's first 4 s on a cone (every piece of the law nonlinear but the
    stop's; turnarounds, slack, the stop): the same events, to 1e-9 s; the states to 1e-9 of
    their range. Both run DOP853 at rtol 1e-11 with different steps: their global errors
    are each ~1e-11 to 1e-10 of the range over runs of this length; the two differ here by
    at most 1.8e-11 (the tension at 20 ms) and 1e-12 s in the events: 1e-9 leaves a margin
    of 50 or more, and a step off by 1e-12 relative in x fails it."""
    from flywheel_mj.reference import strap
    dev = Device(mode="strap", wound_radius=0.16)
    pulls = PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5))
    t = np.arange(int(round(4.0 / dt)) + 1) * dt
    kw = dict(input=input_mode, dt=dt)
    floats = strap.solve_strap(dev, pulls, t, **kw)
    monkeypatch.setattr(strap, "_MAX_PIECES", 0)
    solver = strap.solve_strap(dev, pulls, t, **kw)
    assert [k for _, k in floats.events] == [k for _, k in solver.events]
    assert {"turnaround", "slack", "end_stop"} <= {k for _, k in floats.events}
    assert np.allclose([e for e, _ in floats.events], [e for e, _ in solver.events], rtol=0, atol=1e-9)
    for name in ("x", "v", "theta", "omega", "work", "tension"):
        a, b = getattr(floats, name), getattr(solver, name)
        assert np.max(np.abs(a - b)) <= 1e-9 * np.ptp(b), name
    assert floats.nfev != solver.nfev        # two integrations, not one twice
