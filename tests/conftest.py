"""Test-session set-up: choose the offscreen GL backend before any test imports mujoco,
as the ``flywheel-mj`` command does (``import flywheel_mj`` itself has no side effects);
and group the tests for pytest-xdist (``-n auto --dist loadgroup`` in pyproject.toml):
a file's tests run in one worker, so its module fixtures run once, and every test of
`validation_report` runs in the same worker, so `validate` runs once per session."""

import pytest

from flywheel_mj.render.gl import select_backend

select_backend()


@pytest.fixture(scope="session")
def validation_report():
    """`flywheel-mj validate`'s full report, run once per test session, its rows in one
    process per core (about 30 s on 2 cores)."""
    from flywheel_mj.validate import run_validation
    return run_validation(workers=None)


def pytest_collection_modifyitems(config, items):
    for item in items:
        group = "validate" if "validation_report" in item.fixturenames else item.nodeid.split("::")[0]
        item.add_marker(pytest.mark.xdist_group(group))
