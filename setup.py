"""Build the engine plugin library (flywheel_mj/_plugin*.so) beside the Python package.

The plugins (plugin/*.c) are compiled against the C headers that the `mujoco-core` wheel
ships (mujoco/include) and linked against its libmujoco, the exact version that
pyproject.toml pins for building and running: a plugin shares the engine's ABI.
The packages are found here, not listed: every package under flywheel_mj/, and the MJCF
folder models/ as flywheel_mj.models (its mapping is in pyproject.toml, where everything
else about the package is declared).
"""

import importlib.util
import shutil
import sys
from pathlib import Path

from setuptools import Extension, find_packages, setup
from setuptools.command.build_ext import build_ext


def mujoco_dir() -> Path:
    spec = importlib.util.find_spec("mujoco")  # locates the package without importing it
    if spec is None or not spec.submodule_search_locations:
        sys.exit("error: building flywheel-mj needs the mujoco-core wheel (pip install mujoco-core)")
    return Path(list(spec.submodule_search_locations)[0])


class BuildPlugin(build_ext):
    """build_ext that finds MuJoCo's headers and fails in one line without a C compiler."""

    def build_extensions(self):
        compiler = getattr(self.compiler, "compiler_so", None) or ["cc"]
        if shutil.which(compiler[0]) is None:
            sys.exit(f"error: flywheel-mj compiles a MuJoCo engine plugin and needs a C compiler "
                     f"('{compiler[0]}' not found): install gcc (Debian/Ubuntu: apt-get install gcc)")
        root = mujoco_dir()
        libs = sorted(root.glob("libmujoco.so*")) + sorted(root.glob("libmujoco*.dylib"))
        if not (root / "include" / "mujoco" / "mjplugin.h").is_file() or not libs:
            sys.exit(f"error: no MuJoCo headers and library in {root} (pip install mujoco-core)")
        for ext in self.extensions:
            ext.include_dirs.append(str(root / "include"))
            ext.extra_link_args += [str(libs[0]), "-Wl,-rpath,$ORIGIN/../mujoco"]
        super().build_extensions()


setup(
    packages=find_packages(include=["flywheel_mj", "flywheel_mj.*"]) + ["flywheel_mj.models"],
    ext_modules=[Extension(
        "flywheel_mj._plugin",
        sources=["plugin/strap.c", "plugin/input.c", "plugin/register.c"],
        depends=["plugin/stage.h"],
        extra_compile_args=["-O2", "-std=c99", "-Wall", "-Wextra", "-Wno-unused-parameter"],
    )],
    cmdclass={"build_ext": BuildPlugin},
)
