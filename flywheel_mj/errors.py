"""The package's exceptions: one family, `FlywheelError`, so a caller can catch them all.

Each also derives from the built-in it refines (``ValueError`` for bad input,
``RuntimeError`` for a run that cannot go on), so code that caught those still does. Every
message is one line, naming the parameter or the cause.
"""

from __future__ import annotations


class FlywheelError(Exception):
    """Base of every error flywheel-mj raises on purpose."""


class ParameterError(FlywheelError, ValueError):
    """A parameter is outside its accepted range (one-line message)."""


class SimulationDiverged(FlywheelError, RuntimeError):
    """MuJoCo's state became non-finite or it raised a numerical warning."""


class RenderUnavailable(FlywheelError, RuntimeError):
    """No OpenGL backend for offscreen rendering works in this process (one-line message)."""


class PluginUnavailable(FlywheelError, RuntimeError):
    """The compiled engine plugin library is missing or was built for another MuJoCo."""


class VideoError(FlywheelError, RuntimeError):
    """Writing or reading a video clip failed (the encoder, ffmpeg)."""


class ReferenceFailed(FlywheelError, RuntimeError):
    """The reference ODE solver could not finish (it reports where it stopped)."""


class FlywheelWarning(UserWarning):
    """Something the run did that the user may not expect (one-line message): a config
    file with no keys, reps that fall outside the run, a rep cut at t_end."""


def warn(message: str) -> None:
    """Issue a `FlywheelWarning` (the command prints it as one line on stderr)."""
    import warnings
    warnings.warn(message, FlywheelWarning, stacklevel=3)
