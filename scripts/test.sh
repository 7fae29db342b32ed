#!/usr/bin/env bash
# The project's test command: the suite against what a user installs.
#
# Builds the wheel from the checkout's tracked files (`pip wheel --no-deps`), installs it
# with the test, notebook, dask and docs extras into a fresh venv, and runs there ruff and
# mypy on the installed package, pytest on the checkout's tests/ and then the documentation
# build (scripts/build_docs.py: Sphinx with warnings as errors, the site's local links
# checked, into the temporary folder; its validation table from the suite's own full
# `validate` report), all from a folder outside the checkout, so that
# `flywheel_mj` (in the tests and in every process they start) is the venv's installed copy,
# never the checkout's folder. FLYWHEEL_MJ_TEST_INSTALLED=1 tells tests/test_wheel.py to
# compare that install with `git ls-files flywheel_mj models plugin` and to check that the
# package is not imported from the checkout.
#
#   bash scripts/test.sh pytest [PYTEST ARGS...]   e.g. bash scripts/test.sh pytest tests/test_wheel.py -x
#
# The first argument names what runs in the wheel's venv: pytest, the only runner. With
# arguments after it only pytest runs, with those arguments (no docs build). Paths among
# them are taken relative to the checkout. PYTHON selects the interpreter that builds the wheel
# and the venv (default: python, else python3).
set -euo pipefail
if [[ "${1:-}" != "pytest" ]]; then
    echo "usage: bash scripts/test.sh pytest [PYTEST ARGS...] (the suite, against the installed wheel)" >&2
    exit 2
fi
shift
root="$(cd "$(dirname "$0")/.." && pwd)"
python="${PYTHON:-$(command -v python || command -v python3)}"
work="$(mktemp -d "${TMPDIR:-/tmp}/flywheel-mj-test.XXXXXX")"
trap 'rm -rf "$work"' EXIT

echo "== building the wheel from the checkout's tracked files"
# A copy of what a clone holds (with the uncommitted edits): a build in the checkout would
# leave a build/ folder whose stale modules (of files removed since) go into the next wheel.
"$python" -c '
import shutil, subprocess, sys
from pathlib import Path
root, dest = Path(sys.argv[1]), Path(sys.argv[2])
names = subprocess.run(["git", "ls-files", "-z"], cwd=root, check=True, capture_output=True).stdout
for name in filter(None, names.decode().split("\0")):
    if (root / name).is_file():
        (dest / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / name, dest / name)
' "$root" "$work/src"
"$python" -m pip wheel --no-deps -qq -w "$work/dist" "$work/src"
wheel="$(ls "$work"/dist/flywheel_mj-*.whl)"
echo "   $(basename "$wheel")"

echo "== installing it with the test extras into a fresh venv"
"$python" -m venv "$work/venv"
venv="$work/venv/bin"
# (once more after a failure: pip's cache is shared with other installs on the machine)
"$venv/python" -m pip install -qq "${wheel}[test,notebook,dask,docs]" \
    || "$venv/python" -m pip install -q "${wheel}[test,notebook,dask,docs]"
mkdir "$work/run"
cd "$work/run"   # no checkout on sys.path: not as the current folder, not as `python -m`'s
site="$("$venv/python" -c 'import pathlib, flywheel_mj; print(pathlib.Path(flywheel_mj.__file__).parent.parent)')"
case "$site/" in
    "$root"/*) echo "error: flywheel_mj resolves to the checkout ($site)" >&2; exit 1 ;;
esac

echo "== ruff on the checkout, ruff and mypy on the installed package ($site/flywheel_mj)"
(cd "$root" && "$venv/ruff" check --no-cache)
(cd "$site" && "$venv/ruff" check --no-cache --config "$root/pyproject.toml" flywheel_mj)
"$venv/mypy" --config-file "$root/pyproject.toml" --cache-dir "$work/mypy-cache" -p flywheel_mj

echo "== pytest on the checkout's tests against the install"
args=() paths=0
for arg in "$@"; do
    if [[ "$arg" == tests* ]]; then arg="$root/$arg"; paths=1; fi
    args+=("$arg")
done
[[ $paths == 1 ]] || args+=("$root/tests")
FLYWHEEL_MJ_TEST_INSTALLED=1 FLYWHEEL_MJ_KEEP_VALIDATION="$work/validation.json" "$venv/pytest" --rootdir "$root" -c "$root/pyproject.toml" \
    -p no:cacheprovider "${args[@]}"

if [[ $# == 0 ]]; then
    echo "== the documentation site, built with warnings as errors, its local links checked"
    # the full report of the suite's validation run (tests/test_cli.py keeps it), not a second run
    reuse=()
    [[ -f "$work/validation.json" ]] && reuse=(--validation "$work/validation.json")
    "$venv/python" "$root/scripts/build_docs.py" --out "$work/site" "${reuse[@]}"
fi
