"""Time of `flywheel-mj fit --impulses-per-rev` and `flywheel-mj analyze` on whole sessions.

Streams: a synthetic 2000 m-like session of ~63,000 impulses made by the package, and the
same session at a quarter and a half of its strokes (the time should scale with the length)
(`flywheel_mj.analyze.synthetic.rowing_session`: 234 strokes, 6 magnets with spacing
error, 20 µs jitter, two missed and two doubled impulses; the issue's
Concept2_RowErg_Session_2000meters.csv is not among the stored recordings), and the
largest real recording in --data. Each command runs in a fresh process (imports
included, as a user runs it); reported: wall time, CPU time (user + system of the child),
both over the stream's duration, and the impulses. With --old DIR (a checkout of the
package before the vectorized fit, e.g. the main branch) the same fit runs from there,
side by side, on the streams of at most --old-max impulses (the old fit took ~7 min on
the 20,856-impulse recording, 5 min on 63,000).

    python scripts/bench_fit.py [--data ../shared/data/rowing-recordings] [--old /work/main]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MAGNETS = (0.0, 0.01, -0.008, 0.004, 0.012, -0.005)


def synthetic_stream(path: Path, strokes: int = 234) -> tuple[int, float, float]:
    """Write the synthetic session's intervals; (impulses per rev, inertia, duration s)."""
    from flywheel_mj.analyze.synthetic import impulse_times, rowing_session
    s = rowing_session(strokes, torque=5.0, seed=1)
    scale = strokes / 234
    t = impulse_times(s.t, s.theta, s.omega, 6, magnets=MAGNETS, jitter=2e-5, seed=2,
                      missed=(int(1000 * scale), int(30000 * scale)), doubled=(int(5000 * scale), int(40000 * scale)))
    np.savetxt(path, np.diff(t), fmt="%.9f")
    return 6, s.inertia, float(t[-1] - t[0])


def timed(argv, pythonpath: str | None = None) -> tuple[float, float, int]:
    """(wall s, CPU s of the child, exit code) of one command in a fresh process."""
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    rc = subprocess.run([sys.executable, "-m", "flywheel_mj", *argv], env=env, cwd=tempfile.gettempdir(),
                        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE).returncode
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, rc


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT.parents[1] / "shared/data/rowing-recordings"))
    parser.add_argument("--old", metavar="DIR", help="a checkout of the package to time side by side")
    parser.add_argument("--old-max", type=int, default=30000, help="largest stream the old fit runs on")
    args = parser.parse_args(argv)
    from flywheel_mj.fit.impulses import read_impulse_times
    tmp = Path(tempfile.mkdtemp(prefix="bench_fit_"))
    streams = []
    for strokes in (234 // 4, 234 // 2, 234):          # the same session at 1/4, 1/2 and full length
        path = tmp / f"synthetic_{strokes}_strokes.csv"
        n, inertia, span = synthetic_stream(path, strokes)
        streams.append((f"synthetic session, {strokes} strokes", path, n, inertia, span))
    constants = {"Theoretical_Simulation_Systematic_Noise.csv": (6, 0.1001), "Merach_R50_510m.csv": (1, 0.105),
                 "Oartec_Slider.csv": (3, 0.1057), "RX800.csv": (4, 0.180)}
    real = [Path(args.data) / f for f in constants if (Path(args.data) / f).is_file()]
    if real:
        big = max(real, key=lambda p: p.stat().st_size)
        t, _ = read_impulse_times(big)
        streams.append((big.name, big, *constants[big.name], float(t[-1])))
    print("| stream | impulses | duration (s) | command | wall (s) | CPU (s) | wall / duration | "
          "CPU / duration | CPU per impulse (µs) | old fit: wall (s) | old CPU (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, p, n, inertia, span in streams:
        count = sum(1 for _ in open(p))
        base = [str(p), "--impulses-per-rev", str(n), "--inertia", str(inertia)]
        for cmd in ("fit", "analyze"):
            wall, cpu, rc = timed([cmd, *base, "--out", str(tmp / f"{cmd}_{p.stem}")])
            old = ""
            if cmd == "fit" and args.old and count <= args.old_max:
                ow, oc, orc = timed([cmd, *base, "--out", str(tmp / f"old_{p.stem}")], pythonpath=args.old)
                old = f"{ow:.1f} | {oc:.1f}" if orc == 0 else f"exit {orc} |"
            elif cmd == "fit":
                old = "not run (too long) |"
            else:
                old = "— | —"
            status = "" if rc == 0 else f" (exit {rc})"
            print(f"| {name} | {count} | {span:.1f} | {cmd}{status} | {wall:.2f} | {cpu:.2f} | {wall / span:.4f} | "
                  f"{cpu / span:.4f} | {cpu / count * 1e6:.0f} | {old} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
