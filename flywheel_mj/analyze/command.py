"""``flywheel-mj analyze``: the reps or strokes of a workout from a flywheel's impulse stream.

    flywheel-mj analyze IMPULSES --impulses-per-rev N --inertia I [--set drag=1e-4 ...]
                                 [--config device.toml] [--fit-losses] [--out DIR]

The phases come from the stream itself (`flywheel_mj.analyze.phases`). The loss law is the
device's (``--config``, ``--set damping=...,drag=...,friction=...``), or fitted over the
stream's free-running segments with ``--fit-losses`` (`flywheel_mj.fit.impulse_fit`; also
when no loss is given). A strap device (``mode = "strap"``) is analysed with its pulley
geometry (``strap_length``, ``pulley_radius``, ``strap_thickness``, ``wound_radius``,
``turnaround``); any other as an ergometer (drive, recovery, drag factor per recovery).

Writes DIR/reps.csv (one row per rep or stroke, SI units in the column names or in
summary.json's units), DIR/summary.json (the stream, the loss law and where it came from,
whether the impulse count could be checked, medians over the reps, every rep) and
DIR/analyze.png (ω(t) with the driven phases shaded; per-rep bars), all or nothing.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..params import ParameterError

#: Units of reps.csv's columns that do not carry theirs in the name.
UNITS = {"con_work": "J", "ecc_work": "J", "con_mean_power": "W", "con_peak_power": "W",
         "ecc_mean_power": "W", "ecc_peak_power": "W", "ecc_con_ratio": "1", "con_peak_force": "N",
         "ecc_peak_force": "N", "peak_handle_speed": "m/s", "rep_duration": "s", "range_of_motion": "m",
         "drag_factor": "N m s^2 x 1e6"}
#: Analysis steps shown by the progress bar.
STEPS = ("read", "losses", "phases", "write")
_LOSS_KEYS = ("damping", "drag", "friction")


def register(subparsers) -> None:
    p = subparsers.add_parser("analyze", help="reps or strokes of a workout from a flywheel's impulse stream: "
                              "phases, work and power per phase, drag factor per recovery",
                              description=__doc__.splitlines()[0])
    p.add_argument("data", metavar="IMPULSES", help="impulse stream: a file of intervals in s, one per line, "
                   "or a CSV with a t_impulse column")
    raw = p.add_mutually_exclusive_group(required=True)
    raw.add_argument("--impulses-per-rev", metavar="N", type=float, help="magnets (impulses) per revolution")
    raw.add_argument("--counts-per-rev", metavar="N", type=float, help="an encoder's counts per revolution")
    p.add_argument("--inertia", type=float, metavar="I", help="flywheel inertia, kg m^2 (or inertia in --config)")
    p.add_argument("--config", metavar="FILE.toml", help="device: loss law, mode, pulley geometry")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one device key (repeatable), e.g. --set drag=1e-4 --set mode=strap")
    p.add_argument("--fit-losses", action="store_true", help="fit the loss law over the stream's free-running "
                   "segments first (default when neither --config nor --set gives a loss)")
    p.add_argument("--out", metavar="DIR", default="out/analyze", help="output folder (default out/analyze/)")
    p.set_defaults(handler=run)


def _losses_given(args, tables) -> bool:
    return any(k in tables.get("device", {}) for k in _LOSS_KEYS)


def run(args: argparse.Namespace) -> int:
    from ..config import build_config, config_tables
    from ..fit.command import check_impulse_size
    from ..fit.impulses import count_check, load_impulses
    from ..outputs import staged_outputs, write_json
    from ..progress import bar
    from .phases import Losses, analyze
    tables = config_tables(args.config, args.set)
    if args.inertia is not None:
        tables["device"]["inertia"] = args.inertia
        if not (math.isfinite(args.inertia) and args.inertia > 0):
            raise ParameterError(f"--inertia must be > 0 kg m^2 (got {args.inertia:g})")
    elif "inertia" not in tables["device"]:
        raise ParameterError("analyze: give --inertia (kg m^2): the work and power scale with it")
    device = build_config(tables).device
    option = "--impulses-per-rev" if args.impulses_per_rev is not None else "--counts-per-rev"
    per_rev = args.impulses_per_rev if args.impulses_per_rev is not None else args.counts_per_rev
    check_impulse_size(args.data, "analysis")
    progress = bar(len(STEPS), "step", desc="analyze")

    def step(k):
        if progress is not None:
            progress(k, len(STEPS))
    imp = load_impulses(args.data, per_rev, option=option)
    step(1)
    fit_summary = None
    if args.fit_losses or not _losses_given(args, tables):
        from ..fit.impulse_fit import fit_impulses
        fitted = fit_impulses(imp, inertia=device.inertia, scatter=False)
        losses = Losses(**fitted.device_values())
        source = f"fitted over {len(fitted.segments)} free-running segments (law {fitted.comparison.chosen})"
        fit_summary = {"law": fitted.comparison.chosen, "verdict": fitted.comparison.verdict,
                       "drag_factor": fitted.as_dict()["drag_factor"]}
    else:
        losses = Losses(device.damping, device.drag, device.friction)
        source = "given (--config / --set)"
    step(2)
    geometry = device.geometry if device.mode == "strap" else None
    result = analyze(imp, inertia=device.inertia, losses=losses, geometry=geometry)
    step(3)
    summary: dict[str, Any] = {
        "kind": result.kind, "stream": imp.summary(), "count_check": count_check(imp),
        "inertia_kg_m2": device.inertia,
        "losses": {"damping_N_m_s": losses.damping, "drag_N_m_s2": losses.drag, "friction_N_m": losses.friction,
                   "source": source, **({"fit": fit_summary} if fit_summary else {})},
        "reps_found": len(result.rows), "median": medians(result.rows), "units": UNITS,
        "reps": result.rows}
    if geometry is not None:
        from .phases import turnaround_angle
        summary["geometry"] = {"strap_length_m": device.strap_length, "pulley_radius_m": device.pulley_radius,
                               "strap_thickness_m": device.strap_thickness, "turnaround": device.turnaround,
                               "turnaround_angle_rad": turnaround_angle(geometry)}
    out = Path(args.out)
    with staged_outputs(out) as stage:
        (stage / "reps.csv").write_text(csv_text(result.rows))
        write_json(stage / "summary.json", summary)
        save_figure(result, stage / "analyze.png", Path(args.data).name)
    step(4)
    print(table(result, summary))
    print(f"wrote {out}/reps.csv, summary.json, analyze.png")
    return 0


def medians(rows) -> dict:
    """Median of each numeric column over the reps (None where no rep has a value)."""
    out: dict[str, float | None] = {}
    for key in rows[0] if rows else ():
        if key in ("rep", "stroke", "t_start_s"):
            continue
        vals = np.array([r[key] for r in rows if r[key] is not None], float)
        vals = vals[np.isfinite(vals)]
        out[key] = float(np.median(vals)) if vals.size else None
    return out


def csv_text(rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    keys = list(rows[0])
    w.writerow(keys)
    for r in rows:
        w.writerow(["" if r[k] is None or (isinstance(r[k], float) and not math.isfinite(r[k])) else
                    (repr(float(r[k])) if isinstance(r[k], float) else r[k]) for k in keys])
    return buf.getvalue()


def table(result, summary) -> str:
    """The printed summary: reps found and the medians."""
    med = summary["median"]
    s = summary["stream"]
    head = (f"analyze {s['file']}: {s['impulses']} impulses over {s['duration_s']:.4g} s; "
            f"{summary['reps_found']} {'strokes' if result.kind == 'ergometer' else 'reps'}; losses "
            f"{summary['losses']['source']}")
    lines = [head, f"  {summary['count_check']}"]
    for k, v in med.items():
        if v is not None:
            lines.append(f"  median {k:<22} {v:>12.5g} {UNITS.get(k, '')}")
    return "\n".join(lines)


def save_figure(result, path: Path, name: str) -> Path:
    """analyze.png: ω(t) with the driven phases shaded and the reps numbered; per rep the
    work of each phase."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    sp = result.speed
    fig, axs = plt.subplots(2, 1, figsize=(10, 6.5), constrained_layout=True,
                            gridspec_kw={"height_ratios": [3, 2]})
    cut = np.flatnonzero(np.diff(sp.run)) + 1           # no line across a pause
    axs[0].plot(np.insert(sp.t, cut, np.nan), np.insert(sp.omega, cut, np.nan), color="k", lw=0.7,
                label="per-revolution speed")
    names = ("drive", "recovery") if result.kind == "ergometer" else ("concentric", "eccentric")
    spans = [[(sp.t[r.start], sp.t[r.peak] - sp.t[r.start]) for r in result.reps],
             [(sp.t[r.peak], sp.t[r.end] - sp.t[r.peak]) for r in result.reps]]
    for part, color, alpha, label in zip(spans, ("tab:orange", "tab:blue"), (0.25, 0.12), names):
        # one collection per phase kind (an artist per rep makes a long session slow to draw)
        axs[0].broken_barh(part, (0, 1), facecolors=color, alpha=alpha, lw=0, label=label,
                           transform=axs[0].get_xaxis_transform())
    axs[0].set_xlabel("t (s)")
    axs[0].set_ylabel("ω (rad/s)")
    axs[0].legend(loc="upper right", fontsize=8)  # "best" scans every point: slow on long streams
    keys = (("drive_work_J", "recovery_work_J") if result.kind == "ergometer" else ("con_work", "ecc_work"))
    n = np.arange(1, len(result.rows) + 1)
    width = max(1.0, 300.0 / max(len(n), 1))           # bar width in points, thinner for many reps
    for off, k, c in ((-0.2, keys[0], "tab:orange"), (0.2, keys[1], "tab:blue")):
        axs[1].vlines(n + off, 0.0, [r[k] for r in result.rows], colors=c, lw=min(width, 8.0), label=k)
    axs[1].set_xlabel("stroke" if result.kind == "ergometer" else "rep")
    axs[1].set_ylabel("work (J)")
    axs[1].legend(loc="upper right", fontsize=8)
    for ax in axs:
        ax.grid(alpha=0.3)
    fig.suptitle(f"{name}: {len(result.rows)} {'strokes' if result.kind == 'ergometer' else 'reps'}", fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
