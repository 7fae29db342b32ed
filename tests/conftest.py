"""Test-session set-up: choose the offscreen GL backend before any test imports mujoco,
as the ``flywheel-mj`` command does (``import flywheel_mj`` itself has no side effects)."""

import pytest

from flywheel_mj.render.gl import select_backend

select_backend()


@pytest.fixture(scope="session")
def validation_report():
    """`flywheel-mj validate`'s full report, run once per test session, its rows in one
    process per core (about 30 s on 2 cores)."""
    from flywheel_mj.validate import run_validation
    return run_validation(workers=None)
