"""The package's MuJoCo engine plugins: find the compiled library and register it.

`flywheel.strap` (the strap's passive force with its winding law: a drum whose radius may
grow with the turns or along a cone, and the anchor's half turn or the textbook kink at
the turnaround; and its tension, stretch, stretch-rate, paid-out and lever-arm sensors) and `flywheel.input` (an actuator whose input
RK4's stages see at their own times, with an optional force-velocity factor) are C code in
``plugin/``, compiled into ``flywheel_mj/_plugin*.so`` by ``pip install``. `load` registers
them with the engine; it is the package's ``mujoco.plugins`` entry point, which ``import
mujoco`` calls, so any process where flywheel-mj is installed (the viewer, dm_control,
``mujoco.rollout``, a plain ``mj_step`` loop) compiles the device's MJCF.

This module does not import mujoco at import time: the entry point runs while mujoco is
being imported. Called on its own, `load` imports mujoco first, since the library links
against the engine's shared library that ``import mujoco`` loads.
"""

from __future__ import annotations

import ctypes
import importlib.machinery
import sys
from pathlib import Path
from .errors import PluginUnavailable

#: Names under which the plugins register (the ``plugin=`` of the MJCF).
STRAP_PLUGIN = "flywheel.strap"
INPUT_PLUGIN = "flywheel.input"
#: Their config attributes, in the order the plugins declare them (plugin/strap.c, input.c).
STRAP_ATTRIBUTES = ("hinge", "slide", "radius", "length", "stiffness", "damping", "model",
                    "userdata", "thickness", "wound_radius", "turnaround")
INPUT_ATTRIBUTES = ("userdata", "person", "person_params", "lock")

_handle: ctypes.CDLL | None = None


def library_path() -> Path:
    """Path of the compiled plugin library inside the package, or, when the package is
    imported from a checkout that has none, inside the installed distribution."""
    here = Path(__file__).resolve().parent
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = here / f"_plugin{suffix}"
        if path.is_file():
            return path
    # every distribution of that name on sys.path: a checkout that `pip install .` built in
    # holds its own flywheel_mj.egg-info (its sources only), found first from the checkout
    import importlib.metadata as metadata
    for dist in metadata.distributions(name="flywheel-mj"):
        for entry in dist.files or ():
            if entry.name.startswith("_plugin") and entry.parent.name == "flywheel_mj":
                path = Path(str(entry.locate()))
                if path.is_file():
                    return path
    raise PluginUnavailable(
        f"the flywheel-mj engine plugin is not built (no _plugin*.so in {here}): "
        "reinstall with `pip install .` (needs a C compiler)")


def load() -> ctypes.CDLL:
    """Load and register the plugins once per process; returns the library handle.

    Raises `PluginUnavailable` when the library is missing or the running MuJoCo is not the
    version it was compiled against (plugins share the engine's ABI).
    """
    global _handle
    if _handle is not None:
        return _handle
    if "mujoco" not in sys.modules:
        import mujoco  # noqa: F401 - loads libmujoco; its entry point calls load() again
        if _handle is not None:
            return _handle
    lib = ctypes.CDLL(str(library_path()))
    if not lib.flywheel_mj_plugin_registered():
        built = int(lib.flywheel_mj_plugin_abi())
        raise PluginUnavailable(
            f"the flywheel-mj plugin was compiled against MuJoCo {_version(built)} but MuJoCo "
            f"{_running_version(lib)} is running: reinstall flywheel-mj (pip install .)")
    _handle = lib
    return lib


def _version(code: int) -> str:
    return f"{code // 1000000}.{code // 1000 % 1000}.{code % 1000}"


def _running_version(lib: ctypes.CDLL) -> str:
    """The running engine's version, as `_version` writes it (mujoco is imported by now:
    `load` imports it first; libmujoco's symbols are not global, so not through ctypes)."""
    import mujoco
    return _version(int(mujoco.mj_version()))


def state_index(plugin_name: str, what: str) -> int:
    """The index of record `what` in an instance's plugin state, as the compiled library
    lays it out (``flywheel_mj_state_index`` in plugin/register.c): for `STRAP_PLUGIN`
    "last" (the last step's stage-weighted tension; the torque on the wheel, k·s + c·ṡ and
    the end stop's force follow) and "nstate"; for `INPUT_PLUGIN` "last" (the force),
    "phase", "rep", "xmax" (the person) and "nstate". Raises KeyError for another name."""
    lib = load()
    fn = lib.flywheel_mj_state_index
    fn.restype, fn.argtypes = ctypes.c_int, [ctypes.c_char_p, ctypes.c_char_p]
    index = int(fn(plugin_name.encode(), what.encode()))
    if index < 0:
        raise KeyError(f"{plugin_name} keeps no record {what!r} in its plugin state")
    return index
