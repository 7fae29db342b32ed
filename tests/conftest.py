"""Test-session set-up: choose the offscreen GL backend before any test imports mujoco,
as the ``flywheel-mj`` command does (``import flywheel_mj`` itself has no side effects)."""

from flywheel_mj.render.gl import select_backend

select_backend()
