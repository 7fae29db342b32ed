"""Test-session set-up: choose the offscreen GL backend before any test imports mujoco,
as the ``flywheel-mj`` command does (``import flywheel_mj`` itself has no side effects);
and group the tests for pytest-xdist (``-n auto --dist loadgroup`` in pyproject.toml):
a file's tests run in one worker, so its module fixtures run once, and every test of
`validation_report` (of `demo_run`) runs in one worker, so `validate` (`demo`) runs once
per session."""

import pytest

from flywheel_mj.render.gl import select_backend

select_backend()


@pytest.fixture(scope="session")
def validation_report():
    """`flywheel-mj validate`'s full report, run once per test session, its rows in one
    process per core (about 30 s on 2 cores)."""
    from flywheel_mj.validate import run_validation
    return run_validation(workers=None)


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory):
    """`flywheel-mj demo` as the README's first command runs it: (its folder, what it
    printed). Its clip is the seed workout at 640×480, 30 fps, with the overlay, which the
    video tests read too."""
    import contextlib
    import io

    from flywheel_mj.cli import main
    out = tmp_path_factory.mktemp("demo") / "out"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        code = main(["demo", "--out", str(out)])
    assert code == 0, printed.getvalue()[-2000:]
    return out, printed.getvalue()


SHARED = {"validation_report": "validate", "demo_run": "demo"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("xdist_group") is not None:   # the test names its group
            continue
        groups = [g for name, g in SHARED.items() if name in item.fixturenames]
        item.add_marker(pytest.mark.xdist_group(groups[0] if groups else item.nodeid.split("::")[0]))
