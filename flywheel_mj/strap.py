"""The strap's geometry and stored energy, for drawing and interpreting trajectories.

The strap's law (its tension and forces) is the `flywheel.strap` engine plugin
(``plugin/strap.c``), checked by the independent event ODE of `flywheel_mj.reference.strap`;
this module holds no copy of it. Its winding (how much strap is paid out at a wheel angle θ,
rad, and at what radius it leaves the drum) is `flywheel_mj.reference.pulley.PulleyGeometry`
(``Device.geometry``), the one Python statement of it; the functions here read it.

With θ = 0 at the home pose (the strap fully wound) the paid-out length p(θ) grows with the
lever arm p′(θ) = dp/dθ > 0 while the strap unwinds (the wound side, θ < θ_end), and falls
(p′ < 0) once the still-spinning wheel rewinds it on the other side. σ = sign of the second
side: −1 up to the turnaround, +1 once the strap rewinds (for the anchor turnaround, from
θ_end + π/2, the farthest handle).
"""

from __future__ import annotations

import numpy as np

from .params import Device
# The closed forms of the taut strap live with the rest of the analytic reference;
# re-exported here beside the kinematics they go with.
from .reference.strap_closed_form import (damped_frequency, damping_ratio,
                                          natural_frequency, rigid_limit, rigid_torque_profile)

__all__ = ["side", "paid_out", "lever_arm", "exit_radius", "payout_rate", "effective_mass",
           "stretch", "potential", "display_handle", "damped_frequency", "damping_ratio",
           "natural_frequency", "rigid_limit", "rigid_torque_profile"]


def side(theta, device: Device):
    """σ: −1 while the strap pays out (p′(θ) > 0, the home side up to the turnaround), +1
    while it rewinds (p′ ≤ 0). On a kinked drum σ = sign(θ − θ_end)."""
    return np.where(lever_arm(theta, device) > 0.0, -1.0, 1.0)


def paid_out(theta, device: Device):
    """Paid-out strap length p(θ), m."""
    return device.geometry.payout(theta)[0]


def lever_arm(theta, device: Device):
    """The strap's lever arm on the wheel p′(θ) = dp/dθ, m (m/rad): +R(θ) on the home side,
    r0·cos(θ − θ_end) over the anchor's half turn, −R(θ) on the rewinding side."""
    return device.geometry.payout(theta)[1]


def exit_radius(theta, device: Device):
    """R(θ): the radius at which the strap leaves the drum at θ, m (r0 over the anchor's
    half turn, where the anchor itself turns round the shaft)."""
    return device.geometry.radius(theta)


def payout_rate(theta, omega, device: Device):
    """ṗ = p′(θ)·ω, m/s: the speed at which the strap pays out (the handle's speed R(θ)·ω
    while the strap is taut and stretches no further); ω in rad/s."""
    return lever_arm(theta, device) * np.asarray(omega, dtype=float)


def effective_mass(theta, device: Device):
    """The mass felt at the handle with the strap taut, m + I/R(θ)², kg, with R(θ) the radius
    at which the strap leaves the drum (`exit_radius`; the handle's mass m, the wheel's I)."""
    radius = exit_radius(theta, device)
    return device.handle_mass + device.inertia / (radius * radius)


def stretch(x, theta, device: Device):
    """Strap stretch s = x − p(θ), m (negative: slack), from the handle position x (m)."""
    return np.asarray(x) - paid_out(theta, device)


def potential(s, device: Device):
    """Strap potential energy, J: ½k·max(s, 0)² (tension model) or ½k·s² (linear)."""
    s = np.asarray(s)
    if device.strap_model != "linear":
        s = np.maximum(s, 0.0)
    return 0.5 * device.strap_stiffness * s**2


def display_handle(theta, device: Device):
    """Handle position (m) drawn in rigid-mode clips: where a yo-yo strap of
    `strap_length` would hold it, L − |(r·θ mod 2L) − L| (out and back every 2L of
    strap). A display convention only: the rigid model has no handle dynamics."""
    length = device.strap_length
    u = np.mod(device.pulley_radius * np.asarray(theta, dtype=float), 2.0 * length)
    return length - np.abs(u - length)
