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


BARE = """<mujoco><worldbody><body><joint name="j" type="hinge"/><geom size=".1"/></body>
</worldbody><actuator><motor joint="j"/></actuator></mujoco>"""


def _warn_once(model) -> None:
    """One MuJoCo warning (a NaN control: mjWARN_BADCTRL) raised on this thread."""
    data = mujoco.MjData(model)
    data.ctrl[0] = float("nan")
    mujoco.mj_step(model, data)


def test_warnings_go_to_the_run_of_the_thread_that_raised_them():
    """MuJoCo's warning handler is one per process; each capture (`captured_warnings`, one
    per run) gets the warnings of its own thread only, a thread with none gets the handler
    that was there before, and that handler is back when the last capture ends."""
    import threading

    from flywheel_mj.driver import captured_warnings
    model = mujoco.MjModel.from_xml_string(BARE)
    outside: list[str] = []
    mujoco.set_mju_user_warning(outside.append)
    try:
        inside_a, started, done = {}, threading.Barrier(2), threading.Event()

        def run_a():
            with captured_warnings() as messages:
                started.wait()
                _warn_once(model)
                done.wait()
                inside_a["a"] = list(messages)

        thread = threading.Thread(target=run_a)
        thread.start()
        with captured_warnings() as mine:
            started.wait()
            with captured_warnings() as nested:
                _warn_once(model)
            uncaptured = threading.Thread(target=_warn_once, args=(model,))
            uncaptured.start()
            uncaptured.join()
            done.set()
        thread.join()
        assert len(inside_a["a"]) == 1 and "ctrl" in inside_a["a"][0].lower()
        assert len(nested) == 1 and mine == []
        assert len(outside) == 1  # the thread without a capture: the previous handler
        _warn_once(model)
        assert len(outside) == 2  # restored once the last capture ended
    finally:
        mujoco.set_mju_user_warning(None)
