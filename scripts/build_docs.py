"""Build the documentation site and check it: ``python scripts/build_docs.py [--out DIR]``.

Sphinx builds docs/ into DIR (default docs/_build/html) with warnings as errors, every
warning reported (``-W --keep-going``) and every cross-reference checked (``-n``). Then every
local link of the built pages (``href``, ``src``) is checked to name a file of the site and, for
``#anchor``, an id in that file: Sphinx's own ``linkcheck`` needs the network, and this does not.
The validation table is made from ``flywheel-mj validate --quick --json``, run here first
(about a minute on 2 cores); ``--validation FILE`` reuses such a JSON file instead.

Exit 0 when the build and the links are clean; 1 with one line per problem otherwise.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


class _Links(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.links: list[str] = []
        self.ids: set[str] = set()

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name == "id" and value:
                self.ids.add(value)
            if name == "name" and tag == "a" and value:
                self.ids.add(value)
            if name in ("href", "src") and value:
                self.links.append(value)


def check_links(site: Path) -> list[str]:
    """Every local link of every page of `site`: its file exists and its anchor is an id there."""
    pages: dict[Path, _Links] = {}
    for page in site.rglob("*.html"):
        parser = _Links()
        parser.feed(page.read_text(encoding="utf-8"))
        pages[page.resolve()] = parser
    problems = []
    for page, parser in sorted(pages.items()):
        for link in parser.links:
            parts = urlsplit(link)
            if parts.scheme or parts.netloc or link.startswith(("mailto:", "data:", "javascript:")):
                continue
            target = page if not parts.path else (page.parent / unquote(parts.path)).resolve()
            if target.is_dir():
                target = target / "index.html"
            if not target.exists():
                problems.append(f"{page.relative_to(site.resolve())}: broken link {link!r}")
                continue
            if parts.fragment and target.suffix == ".html":
                ids = pages[target].ids if target in pages else set()
                if unquote(parts.fragment) not in ids:
                    problems.append(f"{page.relative_to(site.resolve())}: no anchor {link!r}")
    return problems


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DOCS / "_build" / "html", help="output folder")
    ap.add_argument("--validation", type=Path, help="a `flywheel-mj validate --json` file to reuse")
    args = ap.parse_args(argv)
    start = time.perf_counter()
    env = dict(os.environ, MPLBACKEND="Agg")
    with tempfile.TemporaryDirectory() as tmp:
        report = args.validation
        if report is None:
            report = Path(tmp) / "validation.json"
            run = subprocess.run([sys.executable, "-m", "flywheel_mj", "validate", "--quick", "--json",
                                  str(report)], stdout=subprocess.DEVNULL, env=env)
            if not report.exists():
                print(f"build_docs: flywheel-mj validate wrote no report (exit {run.returncode})")
                return 1
        env["FLYWHEEL_MJ_DOCS_VALIDATION"] = str(report.resolve())
        validated = time.perf_counter()
        build = subprocess.run([sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-n",
                                "-q", "-E", str(DOCS), str(args.out)], env=env)
    built = time.perf_counter()
    problems = [] if build.returncode else check_links(args.out)
    for line in problems:
        print(line)
    print(f"build_docs: validate {validated - start:.1f} s, sphinx {built - validated:.1f} s, "
          f"{len(problems)} broken local links; site in {args.out}")
    return 1 if build.returncode or problems else 0


if __name__ == "__main__":
    sys.exit(main())
