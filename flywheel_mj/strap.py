"""The strap's geometry and stored energy, for drawing and interpreting trajectories.

The strap's law (its tension and forces) is the `flywheel.strap` engine plugin
(``plugin/strap.c``), checked by the independent event ODE of `flywheel_mj.reference.strap`;
this module holds no copy of it. Wheel angle θ (rad): with the yo-yo, the paid-out strap
length is p(θ) = L − r·|θ − θ_end| (θ_end = L/r): it grows as r·θ until the strap is fully
out, then the still-spinning wheel rewinds it on the other side. σ = sign(θ − θ_end).
"""

from __future__ import annotations

import numpy as np

from .params import Device
# The closed forms of the taut strap live with the rest of the analytic reference;
# re-exported here beside the kinematics they go with.
from .reference.strap_closed_form import (damped_frequency, damping_ratio,
                                          natural_frequency, rigid_limit, rigid_torque_profile)

__all__ = ["side", "paid_out", "stretch", "potential", "display_handle", "damped_frequency", "damping_ratio",
           "natural_frequency",
           "rigid_limit", "rigid_torque_profile"]


def side(theta, device: Device):
    """σ = sign(θ − θ_end): −1 while the strap unwinds from the home side (θ < θ_end)."""
    return np.where(np.asarray(theta) > device.turnaround_angle, 1.0, -1.0)


def paid_out(theta, device: Device):
    """Paid-out strap length p(θ), m."""
    return device.strap_length - device.pulley_radius * np.abs(np.asarray(theta) - device.turnaround_angle)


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
