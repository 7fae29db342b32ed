"""flywheel-mj: a flywheel (isoinertial) exercise device in MuJoCo, checked against its ODE.

The public names below are loaded on first use, so ``import flywheel_mj`` itself stays
light and has no side effects: ``import mujoco`` imports it to register the device's engine
plugins (`flywheel_mj.plugin`). The offscreen OpenGL backend (``MUJOCO_GL``) is chosen by
the ``flywheel-mj`` command and by ``flywheel_mj.render``, not here.
"""

from .lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    "Agreement": "agreement", "agreement": "agreement",
    "FlywheelError": "errors", "ParameterError": "errors", "SimulationDiverged": "errors",
    "RenderUnavailable": "errors", "PluginUnavailable": "errors", "VideoError": "errors",
    "ReferenceFailed": "errors", "simulate": "driver",
    "rep_metrics": "metrics", "session_metrics": "metrics",
    "build_spec": "model", "compile_model": "model", "scene_path": "model",
    "Device": "params", "Simulation": "params",
    "ConstantPulse": "profiles", "PulseTrain": "profiles", "SinePulse": "profiles",
    "TrapezoidPulse": "profiles", "make_profile": "profiles", "seed_workout": "profiles",
    "zero_profile": "profiles", "Trajectory": "trajectory", "StrapTrajectory": "trajectory",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)
