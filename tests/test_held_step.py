"""The exact held-input step, `HeldStep`, for a vector of users: every branch of the stick
rule in one call, each user equal to the same user stepped alone, and each against the
scalar closed forms of `closed_form.stop_time` and the constant-torque solution.

Tolerances: the closed forms are evaluated along other paths (log1p against the φ-forms),
so they agree to a few ulp: relative 1e-14, with no absolute floor (pytest's approx adds
1e-12 unless told otherwise, which would be 3e-8 of the smallest Δθ here). The test's own
forms avoid the cancellation of w_∞·t against (w − w_∞)(1 − e^{−ct})/c, which lost up to
2e-11 relative.
"""

import math

import numpy as np
import pytest

from flywheel_mj.reference.closed_form import stop_time
from flywheel_mj.reference.held_step import HeldStep

I, B, TC, H = 0.05, 0.02, 0.3, 0.01
#: users: at rest under |τ| < τ_c; at rest under |τ| > τ_c; slipping through the step;
#: stopping inside and sticking; stopping inside and slipping back; negative twins
W0 = np.array([0.0, 0.0, 5.0, 0.02, 0.02, -0.02, -5.0])
TAU = np.array([0.1, 1.0, 0.0, 0.0, -1.0, 1.0, 0.2])


def _phi2(x):
    """(x − 1 + e^{−x})/x², by its series Σ (−x)^n/(n + 2)! where x is small (no
    cancellation), directly elsewhere."""
    if abs(x) > 0.5:
        return (x - 1.0 + math.exp(-x)) / (x * x)
    return sum((-x) ** n / math.factorial(n + 2) for n in range(25))


def _linear(t, w, tau, s):
    """(Δθ, ω) of I ω' = τ − bω − τ_c s from w after t, from the exponential directly:
    ω = w·e^{−ct} + a·t·φ1(ct), Δθ = w·t·φ1(ct) + a·t²·φ2(ct), a = (τ − τ_c s)/I, c = b/I,
    φ1(x) = (1 − e^{−x})/x."""
    c, a = B / I, (tau - TC * s) / I
    x = c * t
    phi1 = -math.expm1(-x) / x
    return w * t * phi1 + a * t * t * _phi2(x), w * math.exp(-x) + a * t * phi1


@pytest.mark.parametrize("drag", [0.0, 1e-3])
def test_each_user_of_a_batch_is_that_user_stepped_alone(drag):
    step = HeldStep(dt=H, inertia=I, damping=B, friction=TC, drag=drag)
    both = step(W0, TAU)
    # the population's form (ω alone) is the same step
    np.testing.assert_array_equal(step(W0, TAU, angle=False).omega, both.omega)
    for j in range(W0.size):
        alone = step(W0[j:j + 1], TAU[j:j + 1])
        for name in both._fields:
            assert getattr(both, name)[j] == getattr(alone, name)[0], (j, name)


def test_every_branch_meets_the_closed_forms():
    st = HeldStep(dt=H, inertia=I, damping=B, friction=TC)(W0, TAU)
    # at rest, stays at rest
    assert st.omega[0] == 0.0 and st.dtheta[0] == 0.0 and st.first[0] == st.last[0] == 0.0
    # at rest, slips along τ for the whole step; slipping through the step without a stop
    for j, s in ((1, 1.0), (2, 1.0), (6, -1.0)):
        dth, w = _linear(H, W0[j], TAU[j], s)
        assert st.omega[j] == pytest.approx(w, rel=1e-14, abs=0.0)
        assert st.dtheta[j] == pytest.approx(dth, rel=1e-14, abs=0.0)
        assert st.first[j] == st.last[j] == s
    # stops inside at t* (the scalar `stop_time`), then sticks or slips back for h − t*
    for j, sticks in ((3, True), (4, False), (5, False)):
        s = math.copysign(1.0, W0[j])
        t_stop = stop_time(inertia=I, damping=B, friction=TC, omega0=W0[j], tau=TAU[j])
        assert 0.0 < t_stop < H
        dth = _linear(t_stop, W0[j], TAU[j], s)[0]
        w = 0.0
        if not sticks:
            back = math.copysign(1.0, TAU[j])
            more, w = _linear(H - t_stop, 0.0, TAU[j], back)
            dth += more
        assert st.omega[j] == pytest.approx(w, rel=1e-14, abs=0.0)
        assert st.dtheta[j] == pytest.approx(dth, rel=1e-14, abs=0.0)
        assert st.first[j] == s and st.last[j] == (0.0 if sticks else -s)
