"""How fast `flywheel-mj simulate` answers: the whole process against a bare
``python -c "import mujoco, numpy"``, side by side in one run, best of N fresh processes each.

Prints the wall times and their ratio (goal: simulate ≤ 3× the bare import), then where the
simulate process's time goes: the imports by top-level package (from ``python -X
importtime``) and the rest (the run, the ODE agreement, the files).

    python scripts/bench_latency.py [--repeat N]
"""

from __future__ import annotations

import argparse
import collections
import os
import shutil
import subprocess
import sys
import tempfile
import time


def _best(argv: list[str], repeat: int, cwd: str) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(argv, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        best = min(best, time.perf_counter() - t0)
    return best


def _imports(argv: list[str], cwd: str) -> dict[str, float]:
    """Import time (s) by package: each module's own time, summed over its top package."""
    proc = subprocess.run([sys.executable, "-X", "importtime", *argv], cwd=cwd, check=True,
                          capture_output=True, text=True)
    totals: dict[str, float] = collections.Counter()
    for line in proc.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        own, _, name = (part.strip() for part in line.split("|"))
        own = own.removeprefix("import time:").strip()
        if own.isdigit():
            totals[name.split(".")[0]] += int(own) * 1e-6
    return totals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="fresh processes per command (default 5)")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat must be an integer ≥ 1")
    command = shutil.which("flywheel-mj")
    tool = [command] if command else [sys.executable, "-m", "flywheel_mj"]
    with tempfile.TemporaryDirectory() as work:
        out = os.path.join(work, "out")
        runs = {
            'python -c "import mujoco, numpy"': [sys.executable, "-c", "import mujoco, numpy"],
            "flywheel-mj simulate": [*tool, "simulate", "--out", out],
            "flywheel-mj simulate --plot": [*tool, "simulate", "--plot", "--out", out],
        }
        times = {name: _best(argv, args.repeat, work) for name, argv in runs.items()}
        bare = times['python -c "import mujoco, numpy"']
        print(f"best of {args.repeat} fresh processes, seed workout (8 s at dt = 1 ms, RK4):")
        for name, t in times.items():
            print(f"  {name:<34} {t:6.3f} s   {t / bare:5.2f} x the bare import")
        imports = _imports(["-m", "flywheel_mj", "simulate", "--out", out], work)
    total = times["flywheel-mj simulate"]
    print("where `flywheel-mj simulate` spends its time (imports by package, -X importtime):")
    for name, t in sorted(imports.items(), key=lambda kv: -kv[1])[:8]:
        print(f"  import {name:<27} {t:6.3f} s")
    print(f"  interpreter start, the run, the ODE agreement, the files: "
          f"{total - sum(imports.values()):6.3f} s")


if __name__ == "__main__":
    main()
