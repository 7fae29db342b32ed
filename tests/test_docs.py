"""The documentation runs and is made from the code.

- Every Python and shell example of the README and of docs/*.md runs, page by page in a fresh
  folder, in order (a later block may read what an earlier one wrote), with the smaller
  settings that the HTML comment above a block gives (``<!-- test: replace OLD => NEW -->``),
  or is skipped with the reason the comment gives (``<!-- test: skip REASON -->``), or runs
  only where the data it reads exists (``<!-- test: needs PATH -->``, from the source tree's
  root: the recordings beside a clone, which the package does not ship). Every TOML
  example reads with the package's own config reader.
- Every heading of the README before the site existed (commit f10a02a) has a page.
- The key table is generated (docs/keys.md holds none of its rows) and covers every key the
  config reader accepts; the optional pages, the benchmark records and the docstring reader
  of docs/_ext/flywheel_docs.py do what docs/README.md says.

The site's own build (Sphinx with warnings as errors, and its local links) is
``python scripts/build_docs.py``, which scripts/test.sh runs.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(ROOT / "scripts"))

FENCE = re.compile(r"^```(\S*)")
MARK = re.compile(r"^<!--\s*test:\s*(skip|replace|needs)\b\s*(.*?)\s*-->\s*$")
RUNNABLE = ("python", "bash", "toml")
#: One block may take this long; the slowest here take a few seconds (a 1 s render).
BLOCK_TIMEOUT_S = 240


@dataclasses.dataclass
class Block:
    page: str
    line: int           # 1-based line of the opening fence
    lang: str
    code: str
    skip: str | None
    replacements: list[tuple[str, str]]
    needs: list[str] = dataclasses.field(default_factory=list)   # paths from the source tree's root

    def prepared(self) -> str:
        code = self.code
        for old, new in self.replacements:
            if old not in code:
                raise AssertionError(f"{self.page}:{self.line}: the test comment replaces {old!r}, "
                                     "which the block does not contain")
            code = code.replace(old, new)
        return code


def blocks(path: Path) -> list[Block]:
    """The fenced code blocks of a Markdown file that are Python, shell or TOML, each with the
    test comments on the lines just above its fence."""
    lines = path.read_text(encoding="utf-8").split("\n")
    found, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        lang, start = m.group(1), i
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        if lang in RUNNABLE:
            skip, repl, needs, k = None, [], [], start - 1
            while k >= 0 and (mark := MARK.match(lines[k])) is not None:
                kind, arg = mark.groups()
                if kind == "skip":
                    skip = arg or "no reason given"
                elif kind == "needs":
                    needs.append(arg)
                else:
                    old, sep, new = arg.partition(" =>")
                    assert sep and old, f"{path.name}:{k + 1}: replace needs OLD => NEW"
                    repl.append((old, new[1:] if new.startswith(" ") else new))
                k -= 1
            found.append(Block(path.name, start + 1, lang, "\n".join(lines[start + 1:j]) + "\n", skip,
                               repl[::-1], needs))
        i = j + 1
    return found


def pages() -> list[Path]:
    own = [p for p in sorted(DOCS.glob("*.md")) if not p.name.startswith("_")]
    return [ROOT / "README.md", *own, ROOT / "CHANGELOG.md"]


def _env() -> dict:
    env = dict(os.environ, MPLBACKEND="Agg", ROOT=str(ROOT), PYTHONUNBUFFERED="1")
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return env


def _run_block(block: Block, folder: Path, number: int) -> None:
    code = block.prepared()
    where = f"{block.page}:{block.line}"
    if block.lang == "toml":
        from flywheel_mj.config import COMMAND_TABLES, read_toml
        first = code.split("\n", 1)[0]
        name = re.match(r"#\s*([\w.\-]+\.toml)\b", first)
        path = folder / (name.group(1) if name else f"block{number}.toml")
        path.write_text(code, encoding="utf-8")
        read_toml(path, extra=COMMAND_TABLES)   # raises ParameterError on an unknown key or table
        return
    if block.lang == "python":
        script = folder / f"block{number}.py"
        script.write_text(code, encoding="utf-8")
        cmd = [sys.executable, str(script)]
    else:
        script = folder / f"block{number}.sh"
        script.write_text("set -eo pipefail\n" + code, encoding="utf-8")
        cmd = ["bash", str(script)]
    proc = subprocess.run(cmd, cwd=folder, env=_env(), capture_output=True, text=True,
                          timeout=BLOCK_TIMEOUT_S)
    assert proc.returncode == 0, (f"{where}: the {block.lang} example failed (exit {proc.returncode})\n"
                                  f"{code}\n--- stdout\n{proc.stdout[-3000:]}\n--- stderr\n{proc.stderr[-3000:]}")


def _page_params():
    params = []
    for page in pages():
        if any(b.skip is None for b in blocks(page)):
            params.append(pytest.param(page, id=page.name,
                                       marks=pytest.mark.xdist_group(f"docs-{page.name}")))
    return params


@pytest.mark.parametrize("page", _page_params())
def test_the_examples_of_a_page_run(page, tmp_path):
    for link in ("scripts", "notebooks", "models"):   # the source tree's scripts, as a clone has them
        (tmp_path / link).symlink_to(ROOT / link)
    missing = []
    for number, block in enumerate(blocks(page)):
        absent = [p for p in block.needs if not (ROOT / p).exists()]
        if absent:
            missing.append(f"{page.name}:{block.line} needs {', '.join(absent)}")
        elif block.skip is None:
            _run_block(block, tmp_path, number)
    if missing:   # the other blocks ran and passed
        pytest.skip("; ".join(missing))


def test_every_example_runs_or_says_why_not():
    """A skipped block names its reason; a comment that replaces text names text of its block."""
    seen = 0
    for page in pages():
        for block in blocks(page):
            seen += 1
            if block.skip is not None:
                assert len(block.skip) > 10, f"{page.name}:{block.line}: say why the block is skipped"
            else:
                block.prepared()
    assert seen > 20


def test_a_broken_example_fails(tmp_path):
    """The runner reports a failing example with its page and line (a key renamed, here)."""
    page = tmp_path / "broken.md"
    page.write_text("text\n\n```bash\nflywheel-mj simulate --set inertiaa=0.2 --set t_end=0.1\n```\n",
                    encoding="utf-8")
    (block,) = blocks(page)
    with pytest.raises(AssertionError, match=r"broken.md:3: the bash example failed \(exit 2\)"):
        _run_block(block, tmp_path, 0)
    page.write_text("```toml\n[device]\ninertiaa = 0.2\n```\n", encoding="utf-8")
    from flywheel_mj.params import ParameterError
    with pytest.raises(ParameterError, match="inertiaa"):
        _run_block(blocks(page)[0], tmp_path, 1)


# ------------------------------------------------------------------------- nothing lost

#: Every heading of the README at commit f10a02a → (the page that holds it, its heading there).
OLD_README_HEADINGS = {
    "Set-up: two commands": ("install.md", "## Set-up: two commands"),
    "Python API": ("quickstart.md", "## In Python"),
    "The command": ("cli.md", "# The command line"),
    "The physics and its assumptions": ("physics.md", "# The physics and its assumptions"),
    "Cross-validation": ("validation.md", "# Cross-validation"),
    "Video clips": ("clips.md", "# Video clips"),
    "The elastic strap and the strap study": ("strap.md", "# The elastic strap and the strap study"),
    "The person doing the workout": ("person.md", "# The person doing the workout"),
    "Realistic users": ("users.md", "# Realistic users"),
    "Sweeps": ("studies.md", "## Sweeps"),
    "Populations": ("studies.md", "## Populations"),
    "Fitting a recorded trace": ("fitting.md", "# Fitting a recorded trace"),
    "A body on the device": ("body.md", "# A body on the device"),
    "Designing the wheel": ("design.md", "# Designing the wheel"),
    "Control environment (dm_control)": ("environment.md", "# Control environment (dm_control)"),
    "Interactive notebook": ("notebook.md", "# Interactive notebook"),
    "MJX and MuJoCo Warp": ("mjx.md", "# MJX and MuJoCo Warp"),
    "Speed": ("speed.md", "# Speed"),
    "Dependencies": ("install.md", "## Dependencies"),
    "License": ("index.md", "## License"),
    "Layout": ("install.md", "## Layout"),
}


def test_every_heading_of_the_old_readme_has_a_page():
    index = (DOCS / "index.md").read_text(encoding="utf-8")
    toc = {line.strip() for line in index.split("\n")}
    for old, (page, heading) in OLD_README_HEADINGS.items():
        text = (DOCS / page).read_text(encoding="utf-8").split("\n")
        assert heading in text, f"README heading {old!r}: {page} has no line {heading!r}"
        assert page == "index.md" or page[:-3] in toc, f"{page} is not in index.md's toctrees"


def test_the_readme_is_short_and_its_links_exist():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(readme.split("\n")) <= 200
    for target in re.findall(r"\]\(([^)#\s]+)\)", readme):
        if not re.match(r"[a-z]+://", target):
            assert (ROOT / target).exists(), f"README links to {target}, which does not exist"


# ------------------------------------------------------------------------- generated parts

def test_the_key_table_is_generated_and_covers_every_key():
    import flywheel_docs
    from flywheel_mj import params
    from flywheel_mj.config import TABLES
    keys_page = (DOCS / "keys.md").read_text(encoding="utf-8")
    assert "```{include} _generated/keys.md" in keys_page
    assert not re.search(r"^\| `\w+` \|", keys_page, re.M), "a hand-written row"
    rows = flywheel_docs.key_rows()
    assert sorted((r["table"], r["key"]) for r in rows) == sorted(
        (table, key) for table, keys in TABLES.items() for key in keys)
    by_key = {(r["table"], r["key"]): r for r in rows}
    for table, cls in (("device", params.Device), ("simulation", params.Simulation)):
        for f in dataclasses.fields(cls):
            row = by_key[(table, f.name)]
            spec = params.field_specs(cls).get(f.name)
            if spec is None:
                assert f"`{f.default}`" == row["default"]
            else:
                assert row["default"] == ("none" if f.default is None else f"{f.default:g}")
                assert row["unit"] == spec.unit and row["doc"] == spec.doc
                assert spec.describe_range().startswith(row["range"])
    assert all(r["doc"] for r in rows), [r["key"] for r in rows if not r["doc"]]


def test_a_changed_default_changes_the_table(monkeypatch):
    """The table follows the definitions: a new default in params.Device shows in it."""
    import flywheel_docs
    from flywheel_mj import params
    (inertia,) = [f for f in dataclasses.fields(params.Device) if f.name == "inertia"]
    before = flywheel_docs.keys_markdown()
    assert "| `inertia` | kg\u00a0m² | 0.18 |" in before
    monkeypatch.setattr(inertia, "default", 0.25)
    after = flywheel_docs.keys_markdown()
    assert "| `inertia` | kg\u00a0m² | 0.25 |" in after
    assert [a for a, b in zip(before.split("\n"), after.split("\n")) if a != b] == \
        [line for line in before.split("\n") if "`inertia`" in line]


def test_a_benchmark_record_carries_its_date_machine_and_versions(tmp_path):
    import bench_record
    import flywheel_docs
    path = bench_record.record("bench_x", "python scripts/bench_x.py", "ratio 0.9 (target >= 0.8)\n", 1.5,
                               directory=tmp_path)
    rec = json.loads(path.read_text(encoding="utf-8"))
    assert rec["machine"]["cores"] == os.cpu_count() and rec["machine"]["cpu"]
    assert rec["versions"]["flywheel-mj"] and re.match(r"\d{4}-\d\d-\d\d \d\d:\d\d UTC", rec["date"])
    text = flywheel_docs.bench_markdown([rec])
    assert rec["date"] in text and rec["machine"]["cpu"] in text and "ratio 0.9" in text
    assert f"flywheel-mj {rec['versions']['flywheel-mj']}" in text and "missed" not in text
    missed = json.loads(bench_record.record("bench_y", "python scripts/bench_y.py", "ratio 0.7\n", 1.0,
                                            directory=tmp_path, exit_code=1).read_text(encoding="utf-8"))
    assert "it exited 1: a target was missed" in flywheel_docs.bench_markdown([missed])


def test_validation_table_rows_come_from_the_report():
    import flywheel_docs
    row = dict(scenario="seed", integrator="rk4", input="held", events="locate", max_abs_omega=3.0e-12,
               max_rel_omega=1.3e-13, max_rel_kinetic=2.2e-13, balance_residual=2.3e-13, order=None,
               passed=False)
    text = flywheel_docs.validation_markdown({"rows": [row], "passed": False})
    assert text.startswith("Made from `flywheel-mj validate --quick --json`")   # no order: quick
    assert "0 rows passed, 1 failed." in text.splitlines()[0]
    full = flywheel_docs.validation_markdown({"rows": [{**row, "order": 4.01}], "passed": False})
    assert full.startswith("Made from the full `flywheel-mj validate --json`")
    assert "| seed | rk4 | held | locate | 3.000e-12 | 1.30e-13 | 2.20e-13 | 2.3e-13 | — | **FAILED** |" in text


def test_docstrings_read_as_restructured_text():
    import flywheel_docs
    plain = ["The torque −k·ω|ω| on `omega` (rad/s), *args and a name_ with", "more text."]
    rst = flywheel_docs.docstring_to_rst("function", plain)
    assert flywheel_docs._parses_cleanly(rst) and rst[0] != "::"
    assert "\\|ω\\|" in rst[0] and "`omega`" in rst[0] and "\\*args" in rst[0] and "name\\_" in rst[0]
    hopeless = ["A line", "    indented for no reason", "back"]
    assert flywheel_docs.docstring_to_rst("function", hopeless)[:2] == ["::", ""]


def test_the_local_link_check_finds_a_missing_page_and_anchor(tmp_path):
    import build_docs
    (tmp_path / "sub").mkdir()
    (tmp_path / "index.html").write_text(
        '<a href="sub/page.html#here">ok</a> <a href="https://mujoco.org">external</a> '
        '<img src="_images/wheel.png"> <a href="#top">self</a><h1 id="top">x</h1>', encoding="utf-8")
    (tmp_path / "sub" / "page.html").write_text('<p id="here"><a href="../index.html">up</a></p>',
                                                 encoding="utf-8")
    (tmp_path / "_images").mkdir()
    (tmp_path / "_images" / "wheel.png").write_bytes(b"png")
    assert build_docs.check_links(tmp_path) == []
    (tmp_path / "sub" / "page.html").write_text('<p><a href="../gone.html">up</a></p>', encoding="utf-8")
    assert build_docs.check_links(tmp_path) == [
        "index.html: no anchor 'sub/page.html#here'", "sub/page.html: broken link '../gone.html'"]
