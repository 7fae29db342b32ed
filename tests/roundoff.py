"""Round-off bounds shared by the tests that check a step's momentum against the records.

Over one step of length h, mass·Δspeed = h·Σ forces (the plugins' stage-weighted records):
both sides are computed from numbers of their own size, so they agree to a few ulp of each:
16 ulp of mass·(|speed_k| + |speed_k+1|), and 16 ulp of h·|force| for each force.
"""

import numpy as np

EPS = np.finfo(float).eps


def step_impulse_error(mass, speed, dt, net, *forces, floor=0.0):
    """(|mass·Δspeed − h·net|, its round-off bound) per step (arrays of the steps): `speed`
    at the grid points (N + 1), `net` and the `forces` it sums per step (N), `floor` a speed
    (m/s or rad/s) added to both ends' for steps that start from rest."""
    speed = np.asarray(speed)
    error = np.abs(mass * np.diff(speed) - dt * np.asarray(net))
    bound = 16 * EPS * mass * (np.abs(speed[1:]) + np.abs(speed[:-1]) + floor)
    for force in forces:
        bound = bound + 16 * EPS * dt * np.abs(force)
    return error, bound
