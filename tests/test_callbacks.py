"""No global MuJoCo callback: the device's forces are its engine plugins' (`flywheel.strap`,
`flywheel.input`), never a process-global `mjcb_*` hook, which would leak into every other
model of the process and which `mujoco.batch` refuses.

Checked where it matters, in the engine during a run: the `mjcb_*` function pointers of
the loaded libmujoco, read with ctypes from inside `simulate` (through its progress
callback, called between the steps) in both the rollout and the plain-loop path, in rigid
and strap mode. `mjcb_time` is the timer `import mujoco` installs: it must be unchanged.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco
import pytest

from flywheel_mj.driver import simulate
from flywheel_mj.params import Device, Simulation
from flywheel_mj.profiles import PulseTrain, SinePulse

HOOKS = ("mjcb_passive", "mjcb_control", "mjcb_contactfilter", "mjcb_sensor", "mjcb_act_dyn",
         "mjcb_act_gain", "mjcb_act_bias")


def _engine() -> ctypes.CDLL:
    (library,) = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*"))
    return ctypes.CDLL(str(library))  # the library `import mujoco` loaded: the same globals


def hooks() -> dict[str, int | None]:
    lib = _engine()
    return {name: ctypes.c_void_p.in_dll(lib, name).value for name in HOOKS + ("mjcb_time",)}


def test_the_pointers_read_are_the_engines():
    """The reading sees a callback when one is installed (so the test below can fail)."""
    before = hooks()
    mujoco.set_mjcb_control(lambda m, d: None)
    try:
        assert hooks()["mjcb_control"] is not None
    finally:
        mujoco.set_mjcb_control(None)
    assert hooks() == before


@pytest.mark.parametrize("mode,fast", [("rigid", True), ("rigid", False), ("strap", True), ("strap", False)])
def test_no_global_callback_is_installed_during_a_run(mode, fast):
    timer = hooks()["mjcb_time"]
    seen = []
    force = 1.0 if mode == "rigid" else 15.0
    simulate(Device(mode=mode), PulseTrain(SinePulse(force, 0.5), (0.0,)), Simulation(t_end=0.5),
             fast=fast, progress=lambda done, total: seen.append(hooks()))
    assert len(seen) >= (1 if fast else 2)  # the plain loop reports before its first step too
    for state in seen:
        assert state == {**{name: None for name in HOOKS}, "mjcb_time": timer}
