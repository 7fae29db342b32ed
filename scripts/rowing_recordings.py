"""The drag factor of real rowing-machine recordings, fitted, against OpenRowingMonitor's.

Reads the impulse recordings in ../shared/data/rowing-recordings/ (their README gives each
machine's inertia, impulses per revolution and the drag factor that OpenRowingMonitor's
engine reports), fits each with `flywheel_mj.fit.impulse_fit.fit_impulses` (all six laws,
`auto` choosing), and prints a Markdown table: our drag factor k·1e6 with its interval
under the law auto picks and under the quadratic law alone (the engine's own model),
the engine's value, the law, the residual against the noise floor. Writes
out/rowing_recordings/table.md and summary.json.

    python scripts/rowing_recordings.py [--data ../shared/data/rowing-recordings] [--out out/rowing_recordings]
"""

from __future__ import annotations

import argparse
import sys
import json
import time
from pathlib import Path

from flywheel_mj.fit.impulse_fit import fit_impulses
from flywheel_mj.fit.impulses import load_impulses

#: file → (impulses per revolution, inertia kg m², the engine's drag factor), from the data's README
RECORDINGS = {
    "Theoretical_Simulation_Systematic_Noise.csv": (6, 0.1001, 119.92),
    "Merach_R50_510m.csv": (1, 0.105, 123.26),
    "Oartec_Slider.csv": (3, 0.1057, 171.66),
    "RX800.csv": (4, 0.180, 493.81),
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(Path(__file__).resolve().parents[2] / "shared/data/rowing-recordings"))
    parser.add_argument("--out", default="out/rowing_recordings")
    args = parser.parse_args(argv)
    missing = [name for name in RECORDINGS if not (Path(args.data) / name).is_file()]
    if missing:
        print(f"rowing_recordings: --data {args.data} lacks {', '.join(missing)} (give the folder "
              "of the recordings, e.g. --data ../shared/data/rowing-recordings)", file=sys.stderr)
        return 2
    rows, summary = [], {}
    for name, (per_rev, inertia, engine) in RECORDINGS.items():
        t0 = time.perf_counter()
        res = fit_impulses(load_impulses(Path(args.data) / name, per_rev), inertia=inertia, scatter=False)
        comp = res.comparison
        drag = res.estimates.get("drag")
        ours = (f"{drag.value * 1e6:.2f} ± {(drag.high - drag.value) * 1e6:.2g}" if drag is not None
                and drag.identifiable else "—")
        quad = comp.scores["quadratic"].fit.estimates["drag"]
        quad_txt = f"{quad.value * 1e6:.2f} ± {(quad.high - quad.value) * 1e6:.2g}"
        sc = comp.scores[comp.chosen]
        others = ", ".join(f"{n} = {e.value:.3g} {e.unit}" for n, e in res.estimates.items()
                           if n != "drag" and e.identifiable) or "—"
        rows.append(f"| `{name}` | {len(res.segments)} | {engine:.2f} | {ours} | {quad_txt} | {comp.chosen} | "
                    f"{others} | {sc.fit.rms * 1e6:.3g} µs = {sc.floor_ratio:.3g}× floor | {sc.runs_z:.0f} |")
        summary[name] = {"engine_drag_factor": engine, "seconds": time.perf_counter() - t0, **res.as_dict()}
        print(f"{name}: {comp.chosen}, {ours} ({time.perf_counter() - t0:.1f} s); {comp.verdict}", flush=True)
    head = ("| recording | segments | engine's drag factor | ours (law auto picks, 95%) | ours, quadratic law "
            "alone | law auto picks | its other terms | residual (RMS, vs noise floor) | runs z |\n"
            "|---|---|---|---|---|---|---|---|---|")
    table = head + "\n" + "\n".join(rows)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(table + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
