"""The four-panel workout figure: ω, τ (user and net), L, and K with P, against t."""

from __future__ import annotations

from pathlib import Path


from .trajectory import Trajectory


def workout_figure(traj: Trajectory, *, reference=None, title: str | None = None):
    """A matplotlib Figure of `traj`, rep windows shaded.

    `reference`: an optional object with arrays ``t`` and ``omega`` (e.g. the ODE
    solution) drawn dashed over ω.
    """
    from matplotlib.figure import Figure  # not pyplot: no backend, no global figure state
    fig = Figure(figsize=(9, 10), layout="constrained")
    axs = fig.subplots(4, 1, sharex=True)
    t = traj.t
    axs[0].plot(t, traj.omega, color="navy", label="MuJoCo")
    if reference is not None:
        axs[0].plot(reference.t, reference.omega, "--", color="orange", lw=1.2, label="ODE reference")
        axs[0].legend(loc="upper left")
    axs[0].set_ylabel("ω (rad/s)")
    axs[1].plot(t, traj.tau_user, color="gray", lw=1, label="τ_user")
    axs[1].plot(t, traj.tau_net, color="darkred", label="τ_net")
    axs[1].set_ylabel("torque (N m)")
    axs[1].legend(loc="upper right")
    axs[2].plot(t, traj.L, color="darkgreen")
    axs[2].set_ylabel("L (kg m²/s)")
    axs[3].plot(t, traj.K, color="purple", label="K (J)")
    axs[3].plot(t, traj.P, color="orange", alpha=0.85, label="P (W)")
    axs[3].set_ylabel("energy (J) / power (W)")
    axs[3].set_xlabel("t (s)")
    axs[3].legend(loc="upper left")
    windows = [(a, min(b, t[-1])) for a, b in traj.windows if a < t[-1]]
    for ax in axs:
        for a, b in windows:
            ax.axvspan(a, b, color="tab:blue", alpha=0.08, lw=0)
        ax.grid(alpha=0.3)
    for i, (a, b) in enumerate(windows):
        axs[0].text(0.5 * (a + b), 1.0, f"rep {i + 1}", transform=axs[0].get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=8, color="tab:blue")
    d = traj.device
    fig.suptitle(title or (f"flywheel: I = {d.inertia:g} kg m², b = {d.damping:g} N m s, "
                           f"τ_c = {d.friction:g} N m; {traj.sim.integrator}, dt = {traj.sim.dt:g} s"),
                 fontsize=10)
    axs[0].set_xlim(t[0], t[-1])
    return fig


def save_workout_figure(traj: Trajectory, path: str | Path, **kwargs) -> Path:
    """Save the four-panel figure as PNG at `path`."""
    workout_figure(traj, **kwargs).savefig(path, dpi=110)
    return Path(path)
