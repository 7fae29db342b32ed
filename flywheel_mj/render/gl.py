"""Choosing the OpenGL backend for offscreen rendering (EGL, OSMesa) and making renderers.

MuJoCo's Python bindings read ``MUJOCO_GL`` once, when ``mujoco`` is first imported, and
pick their OpenGL context class from it (``glfw`` when it is unset, which needs a display).
So the backend must be chosen *before* ``import mujoco``:

- `select_backend` (cheap: a few ``dlopen`` calls, no context, about 1 ms) keeps a
  ``MUJOCO_GL`` that is already set, and otherwise sets it to the first of ``egl``, ``osmesa``
  whose libraries load. The package calls it from ``flywheel_mj/__init__.py``.
- `require_backend` (when rendering is actually requested) creates one small context to
  prove the backend works, and raises `RenderUnavailable` with what to install if not.

Limitation, when ``mujoco`` was imported before `select_backend` ran with ``MUJOCO_GL``
unset: MuJoCo has then chosen GLFW for good. On a headless machine (no ``DISPLAY`` /
``WAYLAND_DISPLAY``) `make_renderer` works around it by building its own renderer's
context with the EGL (or OSMesa) context class instead; this needs PyOpenGL not to be
bound to another platform yet (``PYOPENGL_PLATFORM`` unset or equal). Other renderers in
the process (``mujoco.Renderer`` made directly, dm_control) are not changed.
"""

from __future__ import annotations

import ctypes
import contextlib
import glob
import importlib
import os
import sys
import threading
from ..errors import RenderUnavailable

#: Offscreen backends tried by `select_backend`, in order.
CANDIDATES = ("egl", "osmesa")

INSTALL_HINT = ("apt-get install libegl1 libgl1-mesa-dri (then MUJOCO_GL=egl), "
                "or libosmesa6 and MUJOCO_GL=osmesa")

_LIBS = {
    "egl": ("libEGL.so.1", "libEGL.so"),
    "osmesa": ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"),
}
_EGL_VENDOR_DIRS = ("/usr/share/glvnd/egl_vendor.d", "/etc/glvnd/egl_vendor.d")

_lock = threading.Lock()
_verified: str | None = None  # backend proven to create a context in this process




def _loads(names) -> bool:
    for name in names:
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return False


def backend_libraries_present(name: str) -> bool:
    """True if the shared libraries backend `name` needs can be loaded (no context made).

    For EGL through glvnd, a vendor file (e.g. Mesa's) must exist as well, or libEGL
    loads but has no driver behind it.
    """
    if name == "egl":
        if not _loads(_LIBS["egl"]):
            return False
        vendors = [p for d in _EGL_VENDOR_DIRS for p in glob.glob(os.path.join(d, "*.json"))]
        return bool(vendors) or _loads(("libEGL_mesa.so.0", "libEGL_nvidia.so.0"))
    if name == "osmesa":
        return _loads(_LIBS["osmesa"])
    return False


def select_backend() -> str | None:
    """Choose the backend and set ``os.environ["MUJOCO_GL"]``; return its name or None.

    Call before anything imports ``mujoco``. A non-empty ``MUJOCO_GL`` is kept as it is.
    Otherwise the first of `CANDIDATES` whose libraries load is written to ``MUJOCO_GL``
    (and ``PYOPENGL_PLATFORM`` left to MuJoCo, which sets it to match). Returns None and
    changes nothing when none is found (a machine with a display can still use GLFW).
    Never raises; costs about a millisecond.
    """
    current = os.environ.get("MUJOCO_GL", "").strip().lower()
    if current:
        return current
    for name in CANDIDATES:
        if backend_libraries_present(name):
            os.environ["MUJOCO_GL"] = name
            return name
    return None


def _headless() -> bool:
    return not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def context_class():
    """The OpenGL context class our renderers use, and the backend's name.

    MuJoCo's own choice, except when MuJoCo chose GLFW on a headless machine while
    ``MUJOCO_GL`` (set by `select_backend` after ``mujoco`` was imported) names an
    offscreen backend: then that backend's context class.
    """
    from mujoco.rendering.classic import gl_context
    cls = getattr(gl_context, "GLContext", None)
    module = getattr(cls, "__module__", "") or ""
    name = module.rsplit(".", 1)[-1] if module.startswith("mujoco.") else module
    wanted = os.environ.get("MUJOCO_GL", "").strip().lower()
    if wanted == "glfw" and _headless():
        raise RenderUnavailable("MUJOCO_GL=glfw renders through a window and needs a display "
                                "(DISPLAY and WAYLAND_DISPLAY are unset): unset MUJOCO_GL, or "
                                "set it to egl or osmesa")
    if name == "glfw" and _headless():
        for alt in ([wanted] if wanted in CANDIDATES else []) + [c for c in CANDIDATES if c != wanted]:
            platform = os.environ.get("PYOPENGL_PLATFORM", "")
            if platform and platform.lower() != alt:
                continue
            if "OpenGL" in sys.modules and not platform:
                break  # PyOpenGL already bound to its default (GLX) platform
            if not backend_libraries_present(alt):
                continue
            try:
                return importlib.import_module(f"mujoco.{alt}").GLContext, alt
            except Exception:  # noqa: BLE001 (ImportError, OSError, ctypes errors)
                continue
    return cls, name or "none"


def _probe_class(cls):
    """`cls` whose finalizer tolerates a half-built context: MuJoCo's OSMesa context frees
    `_context` in ``__del__``, which a constructor that failed never set, so the failure's
    one-line message would be followed by an "Exception ignored in __del__" traceback."""
    def __del__(self):
        with contextlib.suppress(AttributeError):
            cls.__del__(self)
    return type(f"Probe{cls.__name__}", (cls,), {"__del__": __del__} if hasattr(cls, "__del__") else {})


def require_backend() -> str:
    """Prove that offscreen rendering works here; return the backend's name.

    Creates (and frees) one 8×8 context the first time; later calls are free.

    Raises:
      RenderUnavailable: no backend works; the message says what to install.
    """
    global _verified
    if _verified is not None:
        return _verified
    with _lock:
        if _verified is not None:
            return _verified
        if "mujoco" not in sys.modules:
            select_backend()
        try:
            cls, name = context_class()
        except Exception as err:  # noqa: BLE001
            raise RenderUnavailable(_message(None, err)) from None
        if cls is None:
            raise RenderUnavailable(_message(name, "MuJoCo has no OpenGL context class"))
        try:
            ctx = _probe_class(cls)(8, 8)
            try:
                ctx.make_current()
            finally:
                ctx.free()
        except Exception as err:  # noqa: BLE001 (ImportError, EGL/OSMesa/GLFW errors)
            raise RenderUnavailable(_message(name, err)) from None
        _verified = name
        return name


def _message(name, err) -> str:
    first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    where = f", {name} context" if name else ""
    return (f"no OpenGL backend for offscreen rendering works (MUJOCO_GL="
            f"{os.environ.get('MUJOCO_GL', '') or 'unset'}{where}: {first}); "
            f"install one: {INSTALL_HINT}")


def make_renderer(model, *, width: int, height: int):
    """A ``mujoco.Renderer`` of `width` × `height` px on the backend of `context_class`.

    Use it as a context manager (it frees its GL context on exit).

    Raises:
      RenderUnavailable: see `require_backend`.
    """
    require_backend()
    import mujoco
    from mujoco.rendering.classic import gl_context
    cls, _ = context_class()
    with _lock:
        original = getattr(gl_context, "GLContext", None)
        swap = cls is not original
        if swap:
            gl_context.GLContext = cls  # read once, in Renderer.__init__
        try:
            return mujoco.Renderer(model, height=height, width=width)
        finally:
            if swap:
                gl_context.GLContext = original
