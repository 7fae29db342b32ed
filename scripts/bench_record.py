"""Record a benchmark's report for the speed page: ``python scripts/bench_record.py SCRIPT [ARGS...]``.

Runs ``python SCRIPT ARGS...`` (its report still prints as it runs) and writes what it printed,
with the date, the machine (cores, CPU model, platform, Python) and the versions of
flywheel-mj, mujoco and numpy, to ``docs/bench/NAME.json`` (NAME: the script's name without
``.py``). The docs build turns each such file into a section of the speed page
(`docs/_ext/flywheel_docs.py`), so the page shows the figures of the last recorded run, never
figures copied by hand. A script may also call `record` itself with its report.

Exit code: the script's. A bench script exits 1 when a target is missed: that run is recorded
too, with its exit code, since a missed target is a measurement; a script that fails otherwise
(exit 2 or more, or killed) leaves nothing recorded.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import sys
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

BENCH_DIR = Path(__file__).resolve().parents[1] / "docs" / "bench"


def cpu_model() -> str:
    """The CPU's model name (Linux /proc/cpuinfo), else what `platform` says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict:
    return {"cores": os.cpu_count(), "cpu": cpu_model(), "platform": platform.platform(terse=True),
            "python": platform.python_version()}


def versions() -> dict:
    found = {}
    for name in ("flywheel-mj", "mujoco", "numpy"):
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = "not installed"
    return found


def record(name: str, command: str, output: str, seconds: float, directory: Path = BENCH_DIR,
           exit_code: int = 0) -> Path:
    """Write one benchmark report as docs/bench/NAME.json; return its path."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{name}.json"
    data = {"command": command, "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": machine(), "versions": versions(), "seconds": seconds, "exit_code": exit_code,
            "output": output}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path


def main(argv: list[str]) -> int:
    if not argv or not argv[0].endswith(".py"):
        print("usage: python scripts/bench_record.py SCRIPT.py [ARGS...]", file=sys.stderr)
        return 2
    script = Path(argv[0])
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, str(script), *argv[1:]], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    lines = []
    for line in proc.stdout:
        sys.stdout.write(line)
        lines.append(line)
    code = proc.wait()
    if code not in (0, 1):
        print(f"bench_record: {script} exited {code}; nothing recorded", file=sys.stderr)
        return code
    command = " ".join(["python", script.as_posix(), *argv[1:]])
    path = record(script.stem, command, "".join(lines), time.perf_counter() - start, exit_code=code)
    print(f"bench_record: wrote {path}" + (" (the script reports a missed target: exit 1)" if code else ""))
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
