"""`flywheel-mj study ...`: studies over many runs.

``study strap`` (strap stiffness × damping), ``study sweep`` (any one or two numeric device or
workout keys over a grid, in MuJoCo) and ``study population`` (N virtual users drawn from the
[population] distributions, on the vectorized path or in MuJoCo). Each writes its files all or
nothing into --out and shows a progress bar with the time left on stderr.
"""

from __future__ import annotations

import csv
import math
import os
import sys
import time
from pathlib import Path

from ..params import ParameterError


def register(subparsers) -> None:
    study = subparsers.add_parser("study", help="studies over many runs")
    kinds = study.add_subparsers(dest="study", required=True, parser_class=type(study))
    strap = kinds.add_parser("strap", help="the same workout for a range of straps (strap mode)")
    strap.add_argument("--stiffness", default="1e2:1e6:13", metavar="START:STOP:N",
                       help="strap stiffness k, N/m, log-spaced (default 1e2:1e6:13)")
    strap.add_argument("--damping", default=None, metavar="START:STOP:N",
                       help="strap damping c, N s/m, linearly spaced or one value (default: the device's)")
    strap.add_argument("--config", metavar="FILE.toml")
    strap.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="assignments")
    strap.add_argument("--out", metavar="DIR", default="out/strap_study")
    strap.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    strap.set_defaults(handler=run_strap)

    sweep = kinds.add_parser("sweep", help="one or two numeric device/workout keys over a grid (MuJoCo)")
    sweep.add_argument("--vary", metavar="KEY=START:STOP:N", action="append", required=True,
                       help="a key and its N values, linearly spaced (repeat once for a 2-D grid), "
                            "e.g. inertia=0.05:0.3:26 or strap_thickness=0:0.002:5; a key of names "
                            "takes a list, turnaround=anchor,kink")
    _add_common(sweep, "out/sweep")
    sweep.set_defaults(handler=run_sweep_command)

    pop = kinds.add_parser("population", help="N virtual users drawn from the [population] distributions")
    pop.add_argument("--n", type=int, default=None, help="number of users (default: [population] n, 1000)")
    pop.add_argument("--seed", type=int, default=None, help="the population's seed (default: [population] seed, 0)")
    path = pop.add_mutually_exclusive_group()
    path.add_argument("--fast", dest="mujoco", action="store_false",
                      help="the vectorized exact held-input ODE (default), cross-checked against MuJoCo")
    path.add_argument("--mujoco", dest="mujoco", action="store_true",
                      help="every user in MuJoCo (banks of wheels stepped together)")
    _add_common(pop, "out/population")
    pop.set_defaults(handler=run_population_command, mujoco=False)


def _add_common(p, out: str) -> None:
    p.add_argument("--config", metavar="FILE.toml")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], dest="assignments")
    p.add_argument("--out", metavar="DIR", default=out, help=f"output folder (default {out}/)")
    p.add_argument("--workers", type=int, default=None, help="local processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on this dask.distributed scheduler (e.g. tcp://host:8786) instead of locally")


def _progress_bar(total: int, unit: str = "strap"):
    from ..progress import bar
    return bar(total, unit)


def run_strap(args) -> int:
    import numpy as np

    from ..config import load_config
    from ..errors import warn
    from ..outputs import check_writable_dir, staged_outputs
    from .ranges import parse_range
    from .strap import run_strap_study

    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers must be ≥ 1 (got {args.workers})")
    config = load_config(args.config, ["mode=strap", *args.assignments])
    stiffness = parse_range("stiffness", args.stiffness, log=True, positive=True)
    damping = (np.array([config.device.strap_damping]) if args.damping is None
               else parse_range("damping", args.damping))
    out = check_writable_dir(args.out)  # before the minutes of the study
    t0 = time.perf_counter()
    rows = run_strap_study(config.device, config.profile, config.sim, stiffness, damping,
                           workers=args.workers, progress=_progress_bar(len(stiffness) * len(damping)))
    elapsed = time.perf_counter() - t0
    with staged_outputs(out) as stage:
        _write_csv(rows, stage / "strap_study.csv")
        strap_figure(rows, stage / "strap_study.png")
    print(table(rows))
    for r in rows:
        if r.warning:
            warn(f"k = {r.stiffness:g} N/m, c = {r.damping:g} N s/m: {r.warning}")
    print(f"{len(rows)} straps in {elapsed:.1f} s; wrote {out}/strap_study.csv, strap_study.png")
    return 0


def _write_csv(rows, path: Path) -> None:
    names = list(rows[0].as_dict())
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for r in rows:
            w.writerow([r.as_dict()[n] for n in names])


def table(rows) -> str:
    head = (f"{'k N/m':>9} {'c N s/m':>8} {'ζ':>6} {'ω_d rad/s':>10} {'measured':>10} {'peak T N':>9} "
            f"{'D_strap J':>9} {'E_wheel J':>9} {'peak ω':>7} {'Δω rigid':>9} {'con P W':>8} "
            f"{'ecc P W':>8} {'dt s':>8}")
    lines = [head]
    for r in rows:
        lines.append(f"{r.stiffness:>9.3g} {r.damping:>8.3g} {r.damping_ratio:>6.3f} "
                     f"{r.damped_frequency:>10.2f} {r.measured_frequency:>10.2f} {r.peak_tension:>9.1f} "
                     f"{r.strap_dissipated:>9.4f} {r.wheel_energy:>9.4f} {r.peak_omega:>7.3f} "
                     f"{r.rigid_difference:>9.2e} {r.concentric_power:>8.3f} {r.eccentric_power:>8.3f} "
                     f"{r.dt:>8.2g}{'' if r.converged else ' (not converged)'}")
    return "\n".join(lines)


def strap_figure(rows, path: Path) -> None:
    """Six panels against strap stiffness, one line per strap damping."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axs = plt.subplots(3, 2, figsize=(11, 10), sharex=True, constrained_layout=True)
    for c in sorted({r.damping for r in rows}):
        sel = [r for r in rows if r.damping == c]
        k = np.array([r.stiffness for r in sel])
        def get(name, sel=sel):
            return np.array([getattr(r, name) for r in sel], dtype=float)
        label = f"c = {c:g} N s/m"
        axs[0, 0].plot(k, get("peak_tension"), "o-", label=label)
        axs[0, 1].plot(k, get("damped_frequency"), "-", label=f"closed form, {label}")
        axs[0, 1].plot(k, get("measured_frequency"), "x", ms=8, label=f"measured (pluck), {label}")
        axs[1, 0].plot(k, get("strap_dissipated"), "o-", label=f"lost in the strap, {label}")
        axs[1, 0].plot(k, get("wheel_energy"), "s--", label=f"delivered to the wheel, {label}")
        axs[1, 1].plot(k, get("peak_omega"), "o-", label=label)
        axs[2, 0].plot(k, get("rigid_difference"), "o-", label=label)
        axs[2, 1].plot(k, get("concentric_power"), "o-", label=f"concentric, {label}")
        axs[2, 1].plot(k, get("eccentric_power"), "s--", label=f"eccentric, {label}")
        bad = [r.stiffness for r in sel if r.warning]
        for ax in axs.flat:
            for kb in bad:
                ax.axvline(kb, color="red", alpha=0.15, lw=6)
    axs[0, 0].set_ylabel("peak tension (N)")
    axs[0, 1].set_ylabel("ringing frequency (rad/s)")
    axs[0, 1].set_yscale("log")
    axs[1, 0].set_ylabel("energy (J)")
    axs[1, 1].set_ylabel("peak ω (rad/s)")
    axs[2, 0].set_ylabel("max |ω − ω_rigid| before turnaround (rad/s)")
    axs[2, 0].set_yscale("log")
    axs[2, 1].set_ylabel("mean power per rep (W)")
    for ax in axs.flat:
        ax.set_xscale("log")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    for ax in axs[2]:
        ax.set_xlabel("strap stiffness k (N/m)")
    fig.suptitle("strap study (red bands: dt had to shrink for that strap)", fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run_sweep_command(args) -> int:
    from ..outputs import staged_outputs, write_json
    from .parallel import check_workers
    from .sweep import parse_vary, run_sweep, sweep_figure, trends, value_json

    if args.workers is not None:
        check_workers(args.workers)
    axes = [parse_vary(item) for item in args.vary]
    points = math.prod(len(v) for _, v in axes)
    from ..budget import SWEEP_RUN_OVERHEAD_S, check_batch, estimate
    from ..config import load_config
    base = estimate(load_config(args.config, args.assignments))
    check_batch(points, base["seconds"] + SWEEP_RUN_OVERHEAD_S, 30 * 24, args.out, what="sweep",
                workers=args.workers or os.cpu_count() or 1)
    t0 = time.perf_counter()
    result = run_sweep(args.config, args.assignments, axes, workers=args.workers, scheduler=args.scheduler,
                       progress=_progress_bar(points, "run"))
    elapsed = time.perf_counter() - t0
    found = trends(result)
    out = Path(args.out)
    with staged_outputs(out) as stage:
        _write_table(stage / "sweep.csv", result.keys, result.grid, result.columns, result.rows)
        sweep_figure(result, stage / "sweep.png")
        write_json(stage / "sweep.json", {"keys": list(result.keys),
                                          "values": [list(map(value_json, v)) for v in result.axes],
                                          "config": args.config, "set": args.assignments, "trends": found})
    head = " ".join(f"{k:>12}" for k in result.keys)
    col = {n: j for j, n in enumerate(result.columns)}
    if "ecc_con_ratio" in col:  # people
        shown = ("work_per_rep", "ecc_work_per_rep", "ecc_con_ratio", "con_peak_power", "peak_handle_speed")
        print(f"{head} " + " ".join(f"{n:>17}" for n in shown))
        for values, row in zip(result.grid, result.rows):
            print(" ".join(f"{_cell(v):>12}" for v in values) + " " + " ".join(f"{row[col[n]]:>17.4g}" for n in shown))
        for name in shown:
            if name in found:
                print(f"trend along {result.keys[0]}: {name} {found[name]}")
        print(f"{len(result.rows)} runs in {elapsed:.1f} s; wrote {out}/sweep.csv, sweep.png, sweep.json")
        return 0
    print(f"{head} {'peak ω rad/s':>12} {'E_peak J':>9} {'work J':>9} {'rep1 P W':>9} {'rep1 P̄ W':>9}")
    for values, row in zip(result.grid, result.rows):
        print(" ".join(f"{_cell(v):>12}" for v in values) + f" {row[col['peak_omega']]:>12.4f} "
              f"{row[col['peak_energy']]:>9.3f} {row[col['work']]:>9.3f} {row[col['rep1_peak_power']]:>9.3f} "
              f"{row[col['rep1_mean_power']]:>9.3f}")
    for name in ("peak_omega", "peak_energy", "work", "rep1_peak_power", "rep1_mean_power", "rep1_energy"):
        if name in found:
            print(f"trend along {result.keys[0]}: {name} {found[name]}")
    print(f"{len(result.rows)} runs in {elapsed:.1f} s; wrote {out}/sweep.csv, sweep.png, sweep.json")
    return 0


def run_population_command(args) -> int:
    from ..outputs import staged_outputs, write_json
    from .parallel import check_workers
    from .population import load_population, run_population

    if args.workers is not None:
        check_workers(args.workers)
    config, spec = load_population(args.config, args.assignments)
    for name, low in (("n", 1), ("seed", 0)):
        value = getattr(args, name)
        if value is not None:
            if value < low:
                raise ParameterError(f"--{name} must be ≥ {low} (got {value})")
            spec = spec.replace(**{name: value})
    out = Path(args.out)
    from ..budget import POPULATION_SECONDS_PER_SIM_SECOND, check_batch
    path = "fast" if not args.mujoco else config.sim.integrator
    per_user = POPULATION_SECONDS_PER_SIM_SECOND.get(path, POPULATION_SECONDS_PER_SIM_SECOND["rk4"])
    if config.workout.get("drive") == "person":  # each person is a strap-mode simulate
        from ..budget import estimate
        per_user = estimate(config)["seconds"] / config.sim.t_end
    columns = len(spec.value_columns) + 6 + 4 * len(config.profile.windows())
    check_batch(spec.n, per_user * config.sim.t_end, 24 * (columns + 1), out, what="population",
                workers=1 if not args.mujoco else (args.workers or os.cpu_count() or 1))
    t0 = time.perf_counter()
    with staged_outputs(out) as stage, open(stage / "population.csv", "w", newline="") as table:
        writer = csv.writer(table)

        def rows(start, values, metrics, columns):
            if start == 0:
                writer.writerow(["user", *spec.value_columns, *columns])
            for i, (v, m) in enumerate(zip(values, metrics)):
                writer.writerow([start + i, *(repr(float(x)) for x in v[:-1]), int(v[-1]),
                                 *(repr(float(x)) for x in m)])

        result = run_population(config, spec, mujoco=args.mujoco, workers=args.workers, scheduler=args.scheduler,
                                on_rows=rows, progress=_progress_bar(spec.n, "user"))
        elapsed = time.perf_counter() - t0
        table.close()
        summary = result.summary.as_dict()
        write_json(stage / "population_summary.json", {
            "n": spec.n, "seed": spec.seed, "path": result.path, "seconds": elapsed,
            "distributions": {d.key: d.describe() for d in spec.distributions},
            "parameters": result.config.as_dict(),
            "metrics": summary, "cross_check": result.check})
        population_figure(result, stage / "population.png")
    people = config.workout.get("drive") == "person"
    names = (("work_per_rep", "ecc_work_per_rep", "ecc_con_ratio", "con_peak_power", "peak_handle_speed",
              "reps_completed") if people else ("work", "peak_power", "mean_power", "peak_omega", "peak_energy"))
    for name in names:
        s = summary[name]
        print(f"{name:>12}: mean {s['mean']:.4g} ± {s['std']:.3g} (p5 {s['p5']:.4g}, p50 {s['p50']:.4g}, "
              f"p95 {s['p95']:.4g})")
    check = result.check
    if check["users"]:
        print(f"cross-check, {len(check['users'])} users in MuJoCo simulate ({check['integrator']}, held input): "
              f"largest |Δω| {check['max_omega_difference']:.3g} rad/s (tolerance "
              f"{min(u['tolerance'] for u in check['users']):.3g}+), largest metric difference "
              f"{check['max_run_metric_difference']:.3g} relative")
    print(f"{spec.n} users ({result.path}) in {elapsed:.1f} s ({spec.n / elapsed:.0f} users/s); wrote {out}/"
          f"population.csv, population_summary.json, population.png")
    if not check["passed"]:
        print("flywheel-mj: the vectorized path and MuJoCo disagree beyond the tolerance "
              "(see cross_check in population_summary.json)", file=sys.stderr)
        return 1
    return 0


def _cell(value) -> str:
    """A swept value in the printed table: a name as it is, a number to 5 digits."""
    return value if isinstance(value, str) else f"{value:.5g}"


def _write_table(path: Path, keys, grid, columns, rows) -> None:
    from .sweep import value_text
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([*keys, *columns])
        for values, row in zip(grid, rows):
            w.writerow([*(value_text(v) for v in values), *(repr(float(x)) for x in row)])


def population_figure(result, path: Path) -> None:
    """Histograms of the population's session metrics and of the first and last rep's peak power."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    s, cols = result.summary, {n: j for j, n in enumerate(result.columns)}
    import re
    reps = sorted({int(found.group(1)) for n in cols
                   if (found := re.match(r"rep(\d+)_", n)) and s.count[cols[n]] > 0})
    panels = [("work", "session work (J)"), ("peak_power", "peak power (W)"), ("mean_power", "mean power (W)"),
              ("peak_omega", "peak ω (rad/s)"), ("peak_energy", "stored energy ½Iω²_peak (J)")]
    if "ecc_con_ratio" in cols:  # a population of people
        panels = [("work_per_rep", "concentric work per rep (J)"), ("ecc_work_per_rep", "eccentric work per rep (J)"),
                  ("ecc_con_ratio", "ecc:con peak power"), ("con_peak_power", "concentric peak power (W)"),
                  ("peak_handle_speed", "peak handle speed (m/s)")]
    fig, axs = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
    for ax, (name, label) in zip(axs.flat, panels + [(None, "peak power per rep (W)")]):
        names = [name] if name else [f"rep{r}_peak_power" for r in (reps[0], reps[-1])] if reps else []
        for n in (n for n in names if s.count[cols[n]] > 0):
            counts, edges = s.histogram(cols[n])
            ax.stairs(counts, edges, fill=True, alpha=0.5, label=n if name is None else None)
            ax.axvline(s.quantile(cols[n], 0.5), color="k", lw=0.8)
        ax.set_xlabel(label)
        ax.set_ylabel("users")
        if name is None and names:
            ax.legend(fontsize=8)
    fig.suptitle(f"population of {result.n} users ({result.path} path); vertical lines: medians")
    fig.savefig(path, dpi=80)
    plt.close(fig)
