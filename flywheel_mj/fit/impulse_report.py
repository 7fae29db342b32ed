"""The printed table, the figure and the MuJoCo replay of an impulse fit (`ImpulseFit`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .laws import SYMBOL


def impulse_table(result) -> str:
    """The printed summary: stream, segments, estimates (k with its drag factor), laws, verdict."""
    imp, comp = result.impulses, result.comparison
    s = imp.summary()
    segs = result.segments
    kinds = {k: sum(1 for x in segs if x.kind == k) for k in ("recovery", "spin-down")}
    lines = [f"impulse fit of {imp.source}: {s['impulses']} impulses over {s['duration_s']:.4g} s, "
             f"{imp.per_rev} per revolution ({imp.option}); missed {s['missed']}, doubled {s['doubled']}, "
             f"pauses {s['pauses']}",
             f"  {s['count_check']}",
             f"  {len(segs)} unpowered segments ({kinds['recovery']} recoveries, {kinds['spin-down']} spin-downs), "
             f"{result.fit.residual.size} impulses, {min(x.omega_end for x in segs):.4g}.."
             f"{max(x.omega_start for x in segs):.4g} rad/s; inertia {result.inertia:g} kg m^2 (given)",
             f"  law: {comp.chosen}" + (f" ({comp.auto_reason})" if comp.auto_reason else "")]
    c = f"{result.fit.confidence:.0%}"
    lines.append(f"  {'parameter':<10} {'estimate':>13} {'± (' + c + ')':>11} {'relative':>9}   unit")
    for n, e in result.estimates.items():
        if e.identifiable:
            hw = 0.5 * (e.high - e.low)
            flag = " (widened)" if comp.widen > 1 else ""
            lines.append(f"  {n:<10} {e.value:>13.7g} {hw:>11.2e} {hw / abs(e.value):9.1e}   {e.unit}{flag}")
            if n == "drag":
                lines.append(f"  {'  factor':<10} {e.value * 1e6:>13.5g} {hw * 1e6:>11.2e} {'':9}   "
                             "drag factor k·1e6 (as rowing monitors show it)")
        else:
            lines.append(f"  {n:<10} {e.reason}")
    lines.append(f"  noise floor of the impulse times {comp.floor:.3g} s (from the data, no law)")
    lines.append(f"  {'law':<26} {'residual (s)':>12} {'/floor':>8} {'runs z':>7} {'ΔBIC':>9}  drag factor")
    best = comp.scores[comp.best].bic
    for law, sc in comp.scores.items():
        mark = "*" if law == comp.chosen else " "
        df = sc.fit.values.get("drag")
        lines.append(f" {mark}{law:<26} {sc.fit.rms:>12.4g} {sc.floor_ratio:>8.3g} {sc.runs_z:>7.1f} "
                     f"{sc.bic - best:>9.1f}  {'' if df is None else f'{df * 1e6:.5g}'}")
    for n, v in result.scatter.items():
        if "std" in v:
            corr = v.get("speed_correlation")
            lines.append(f"  per segment {SYMBOL[n]}: {v['mean']:.4g} ± {v['std']:.2g} (sd, {v['segments_identified']} "
                         f"of {v['segments_fitted']} segments; {v['relative_scatter']:.1%} scatter"
                         + (f"; correlation with the segment's speed r = {corr:.2f}" if corr is not None else "")
                         + ")")
    lines.append(f"  verdict: {comp.verdict}")
    return "\n".join(lines)


def save_impulse_figure(result, path: str | Path) -> Path:
    """fit.png: per-revolution speed with the segments and the chosen law over them; the
    timing residual; the per-segment estimates against the segment's mean speed."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from ..reference import coastdown
    imp, fit = result.impulses, result.fit
    tm, w, _ = imp.revolution_speed()
    fig, axs = plt.subplots(3, 1, figsize=(10, 9), constrained_layout=True,
                            gridspec_kw={"height_ratios": [3, 1.5, 1.5]})
    axs[0].plot(tm, w, "-", color="gray", lw=0.7, label="per-revolution speed (data)")
    dev = fit.device_values()
    curves_t, curves_w = [], []           # one line for all segments (NaN between them): one artist
    for k, s in enumerate(result.segments):
        tt = np.linspace(0.0, s.t_end - s.t_start, 60)
        _, om = coastdown(tt, inertia=fit.inertia, omega0=float(fit.omega0[k]), **dev)
        curves_t += [s.t_start + tt, [np.nan]]
        curves_w += [om, [np.nan]]
    if curves_t:
        axs[0].plot(np.concatenate(curves_t), np.concatenate(curves_w), color="tab:red", lw=1.2,
                    label=f"{fit.law} law")
    axs[0].set_ylabel("ω (rad/s)")
    axs[0].legend(loc="upper right", fontsize=8)  # "best" scans every point: slow on long streams
    axs[1].plot(fit.t, fit.residual * 1e3, ".", ms=1.5, color="tab:blue")
    axs[1].axhline(0.0, color="k", lw=0.8)
    axs[1].set_ylabel("timing residual (ms)")
    axs[1].set_xlabel("t (s)")
    names = [n for n, v in result.scatter.items() if "std" in v]
    for n in names:
        v = result.scatter[n]
        vals = np.array([np.nan if a is None else a for a in v["values"]], float)
        axs[2].plot(v["mean_speed_rad_s"], vals / v["mean"], "o", ms=3, label=f"{SYMBOL[n]} / {v['mean']:.3g}")
    axs[2].axhline(1.0, color="k", lw=0.8)
    axs[2].set_xlabel("segment mean speed (rad/s)")
    axs[2].set_ylabel("per-segment fit / mean")
    if names:
        axs[2].legend(fontsize=8)
    for ax in axs:
        ax.grid(alpha=0.3)
    parts = [f"{SYMBOL[n]} = {e.value:.5g} ± {(e.high - e.low) / 2:.2g} {e.unit}" if e.identifiable else
             f"{SYMBOL[n]}: refused" for n, e in result.estimates.items()]
    drag = result.estimates.get("drag")
    if drag is not None and drag.identifiable:
        parts.append(f"drag factor {drag.value * 1e6:.4g}")
    fig.suptitle(f"{Path(imp.source).name}: {result.comparison.chosen} law, " + ", ".join(parts), fontsize=9)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def replay(result, device, *, dt: float = 1e-3):
    """The longest segment replayed in MuJoCo from its fitted ω0 and θ0 with no input:
    (segment index, Trajectory)."""
    from ..driver import simulate
    from ..params import Simulation
    from ..profiles import zero_profile
    k = int(np.argmax([s.t_end - s.t_start for s in result.segments]))
    s, fit = result.segments[k], result.fit
    span = s.t_end - s.t_start
    sim = Simulation(dt=dt, t_end=max(dt * np.ceil(span / dt), 2 * dt), omega0=float(fit.omega0[k]),
                     theta0=float(fit.theta0[k]))
    return k, simulate(device, zero_profile(), sim)


def save_replay_figure(result, device, path: str | Path) -> dict:
    """replay.png: the longest segment's data against its MuJoCo replay and the ODE; returns
    the replay's numbers (segment, its span, MuJoCo's largest deviation from the data)."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from ..reference import coastdown
    k, traj = replay(result, device)
    s, fit, imp = result.segments[k], result.fit, result.impulses
    tm, w, _ = imp.revolution_speed()
    sel = (tm >= s.t_start) & (tm <= s.t_end)
    rows = np.arange(s.start, s.stop)
    tau = imp.t[rows] - s.t_start
    angle = imp.angle[rows] + fit.magnet_offsets[imp.magnet[rows]]   # the wheel's angle
    th_mj = np.interp(tau, traj.t, traj.theta)
    dev = {n: getattr(device, n) for n in ("damping", "drag", "friction")}
    th_ode, _ = coastdown(tau, inertia=device.inertia, omega0=float(fit.omega0[k]),
                          theta0=float(fit.theta0[k]), **dev)
    fig, axs = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True, constrained_layout=True,
                            gridspec_kw={"height_ratios": [3, 1.5]})
    axs[0].plot(tm[sel] - s.t_start, w[sel], ".", ms=3, color="gray", label="data (per revolution)")
    axs[0].plot(traj.t, traj.omega, color="tab:red", lw=1.2, label="MuJoCo replay of the fit")
    axs[0].set_ylabel("ω (rad/s)")
    axs[0].legend(loc="upper right", fontsize=8)  # "best" scans every point: slow on long streams
    axs[1].plot(tau, th_mj - angle, ".", ms=2, color="tab:red", label="MuJoCo − data")
    axs[1].plot(tau, th_ode - angle, "-", lw=0.8, color="k", label="ODE − data")
    axs[1].set_ylabel("θ error (rad)")
    axs[1].set_xlabel(f"t − {s.t_start:.4g} s")
    axs[1].legend(loc="best", fontsize=8)
    for ax in axs:
        ax.grid(alpha=0.3)
    fig.suptitle(f"{Path(imp.source).name}: {s.kind} {s.t_start:.4g}..{s.t_end:.4g} s replayed in MuJoCo "
                 f"(dt = {traj.dt:g} s, {fit.law} law)", fontsize=9)
    fig.savefig(Path(path), dpi=110)
    plt.close(fig)
    return {"segment": k, "t_start_s": s.t_start, "t_end_s": s.t_end, "dt_s": traj.dt,
            "max_theta_error_mujoco_rad": float(np.max(np.abs(th_mj - angle))),
            "max_theta_error_ode_rad": float(np.max(np.abs(th_ode - angle))),
            "max_mujoco_minus_ode_rad": float(np.max(np.abs(th_mj - th_ode)))}
