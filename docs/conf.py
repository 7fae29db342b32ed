"""Sphinx configuration of the flywheel-mj documentation (docs/README.md says how it builds)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import logging  # noqa: E402

import flywheel_mj  # noqa: E402

# dm_control and PyOpenGL log their start-up at INFO when autodoc imports them: not the build's news.
for _name in ("absl", "OpenGL"):
    logging.getLogger(_name).setLevel(logging.WARNING)
from flywheel_mj.render.gl import select_backend  # noqa: E402

# The offscreen GL backend, chosen before autodoc imports what imports mujoco (as the
# flywheel-mj command does): EGL, then OSMesa; with neither, the API pages still build.
try:
    select_backend()
except Exception:  # noqa: BLE001 - no GL backend: nothing on these pages renders
    pass

project = "flywheel-mj"
author = "the flywheel-mj authors"
copyright = "the flywheel-mj authors, Apache-2.0"
try:
    from importlib.metadata import version as _version
    release = _version("flywheel-mj")
except Exception:  # pragma: no cover - a source tree that is not installed
    release = "0.1.0"
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinxarg.ext",
    "flywheel_docs",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
# docs/README.md says how the site is built; _generated holds what flywheel_docs writes and
# the pages include; bench holds the benchmark records (JSON); _build is the output.
exclude_patterns = ["README.md", "_build", "_generated", "bench", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["colon_fence", "dollarmath", "deflist"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "undoc-members": False}
autodoc_typehints = "description"
autodoc_mock_imports: list[str] = []
# The package's docstrings are plain text with `code` in single backticks and Google-style
# "Args:" sections in places; flywheel_docs reads them so (docstring_to_rst).
default_role = "code"
# Types of other libraries: no inventory of theirs is fetched (the build needs no network).
nitpick_ignore_regex = [("py:class", r"(numpy|np|pathlib|mujoco|dm_control|dm_env|os|typing|collections)\b.*")]

html_theme = "furo"
html_title = f"flywheel-mj {release}"
html_static_path: list[str] = []
html_show_sourcelink = False
html_last_updated_fmt = None

# The package is imported for autodoc and the generated tables; its module is named here so
# that a broken import fails the build at once rather than page by page.
_ = flywheel_mj
