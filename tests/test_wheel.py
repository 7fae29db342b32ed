"""What a user installs is what is tested.

`bash scripts/test.sh pytest` builds the wheel, installs it with the test extras into a fresh
venv and runs this suite there with `flywheel_mj` imported from that venv's site-packages
(it sets ``FLYWHEEL_MJ_TEST_INSTALLED=1``). These tests then check that install against the
checkout: every tracked file of the package (`git ls-files flywheel_mj models plugin`) is in
it with the same bytes, nothing else is, the C plugin is compiled into it, and every module
imports from it. In an editable install (``pip install -e``) there is no separate install to
compare, and they are skipped.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.metadata
import os
import pkgutil
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import flywheel_mj

CHECKOUT = Path(__file__).resolve().parents[1]
INSTALLED = os.environ.get("FLYWHEEL_MJ_TEST_INSTALLED") == "1"
PACKAGE = Path(flywheel_mj.__file__).resolve().parent

installed_only = pytest.mark.skipif(not INSTALLED, reason="checks an install from the wheel: "
                                    "run `bash scripts/test.sh pytest`")


def tracked() -> list[str]:
    if shutil.which("git") is None or not (CHECKOUT / ".git").exists():
        pytest.skip("needs the git checkout the tests come from")
    out = subprocess.run(["git", "ls-files", "flywheel_mj", "models", "plugin"], cwd=CHECKOUT,
                         check=True, capture_output=True, text=True).stdout
    return out.split()


def expected_files() -> dict[str, Path]:
    """Path inside the installed `flywheel_mj` → the checkout's file it must equal: the
    package's files as they are, models/ as flywheel_mj/models/. plugin/ ships compiled
    (`test_the_plugin_is_compiled_into_the_install`), not as sources."""
    out = {}
    for name in tracked():
        top, rest = name.split("/", 1)
        if top == "flywheel_mj":
            out[rest] = CHECKOUT / name
        elif top == "models":
            out["models/" + rest] = CHECKOUT / name
    return out


def installed_files() -> set[str]:
    return {p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


def plugin_libraries() -> set[str]:
    return {f"_plugin{s}" for s in importlib.machinery.EXTENSION_SUFFIXES}


@installed_only
def test_the_package_is_imported_from_the_install_not_the_checkout():
    """The script's premise: `flywheel_mj` here is site-packages', and a child process
    started as the tests start them (``python -m flywheel_mj``) sees the same one."""
    assert not PACKAGE.is_relative_to(CHECKOUT), PACKAGE
    assert "site-packages" in PACKAGE.parts, PACKAGE
    child = subprocess.run([sys.executable, "-c", "import flywheel_mj; print(flywheel_mj.__file__)"],
                           check=True, capture_output=True, text=True).stdout.strip()
    assert Path(child).resolve().parent == PACKAGE


@installed_only
def test_the_install_holds_exactly_the_tracked_files():
    expected = expected_files()
    have = installed_files()
    libraries = plugin_libraries() & have
    assert sorted(set(expected) - have) == [], "tracked but not installed"
    assert sorted(have - set(expected) - libraries) == [], "installed but not tracked"
    changed = [name for name, source in expected.items()
               if (PACKAGE / name).read_bytes() != source.read_bytes()]
    assert changed == [], "installed files that differ from the checkout's"


@installed_only
def test_the_plugin_is_compiled_into_the_install():
    """plugin/*.c ships as the compiled library inside the package, which `load` finds
    there and registers (the strap and input plugins are then known to MuJoCo)."""
    assert any(name.startswith("plugin/") and name.endswith(".c") for name in tracked())
    (library,) = plugin_libraries() & installed_files()
    from flywheel_mj import plugin
    assert plugin.library_path() == PACKAGE / library
    from flywheel_mj.model import compile_model
    from flywheel_mj.params import Device
    model = compile_model(Device(mode="strap"))  # the MJCF names both plugins
    assert model.nplugin >= 2
    dist = importlib.metadata.distribution("flywheel-mj")
    assert any(f.name == library for f in dist.files or ())
    wheel = dist.read_text("WHEEL") or ""
    assert "Root-Is-Purelib: false" in wheel and "-none-any" not in wheel  # a platform wheel


@installed_only
def test_every_module_imports_from_the_install():
    """Every module of the package, found in the install, imports from it; `__main__`
    (which runs the command line) runs as ``python -m flywheel_mj --help``."""
    names = [m.name for m in pkgutil.walk_packages([str(PACKAGE)], prefix="flywheel_mj.")]
    expected = {("flywheel_mj." + name[:-len(".py")].replace("/", ".")).removesuffix(".__init__")
                for name in expected_files() if name.endswith(".py")}
    assert set(names) - {"flywheel_mj._plugin"} | {"flywheel_mj"} == expected
    for name in names:
        if name in ("flywheel_mj.__main__", "flywheel_mj._plugin"):  # the C library: loaded by `plugin.load`
            continue
        module = importlib.import_module(name)
        assert Path(module.__file__).resolve().is_relative_to(PACKAGE), name
    proc = subprocess.run([sys.executable, "-m", "flywheel_mj", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "usage: flywheel-mj" in proc.stdout, proc.stderr


@installed_only
def test_a_checkout_that_shadows_the_install_loads_its_plugin(tmp_path):
    """Python started in a checkout where `pip install .` ran imports the checkout's
    `flywheel_mj` (no compiled plugin there), and `importlib.metadata` finds the checkout's
    own flywheel_mj.egg-info first (its sources only): the plugin is still found, in the
    installed distribution's files, and loads."""
    shutil.copytree(PACKAGE, tmp_path / "flywheel_mj",
                    ignore=shutil.ignore_patterns("_plugin*", "__pycache__"))
    info = tmp_path / "flywheel_mj.egg-info"
    info.mkdir()
    (info / "PKG-INFO").write_text("Metadata-Version: 2.1\nName: flywheel-mj\nVersion: 0.0\n")
    (info / "SOURCES.txt").write_text("flywheel_mj/__init__.py\nflywheel_mj/plugin.py\n")
    code = ("import flywheel_mj, flywheel_mj.plugin as p; "
            "assert flywheel_mj.__file__.startswith(%r); print(p.library_path()); p.load()" % str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert Path(out.stdout.strip()).parent == PACKAGE
