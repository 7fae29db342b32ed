"""docs/profiles.png: one small plot per realistic-user profile (flywheel_mj.effort).

Per-rep fatigue, the fatigue state f(t), braking after each pull, seeded noise, a measured
CSV profile and the force-velocity drive, each built from [workout] keys with
`flywheel_mj.workout.build_profile` exactly as `--set` and the TOML config build them.

    python scripts/plot_profiles.py [OUT.png]     # default docs/profiles.png (< 300 kB)
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
matplotlib.rcParams["axes.titlesize"] = 9
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flywheel_mj.workout import build_profile  # noqa: E402
from flywheel_mj.driver import simulate  # noqa: E402
from flywheel_mj.params import Device, Simulation  # noqa: E402

SEED = dict(profile="sine", amplitude=1.8, rep_duration=2.0, reps=3, rest=0.5)
T = np.arange(0, 8.0, 1e-3)


def main(out: Path) -> None:
    fig, axs = plt.subplots(2, 3, figsize=(13, 6.5), constrained_layout=True)
    ax = axs[0, 0]
    ax.plot(T, build_profile(SEED)(T), color="0.6", label="no fatigue")
    ax.plot(T, build_profile(dict(SEED, fatigue_per_rep=0.15))(T), label="fatigue_per_rep = 0.15")
    ax.set_title("per-rep fatigue: τ0·(1 − p)^rep")

    ax = axs[0, 1]
    state = build_profile(dict(SEED, reps=4, rest=1.0, fatigue_rate=0.3, recovery_rate=0.2))
    t = np.arange(0, 12.0, 1e-3)
    ax.plot(t, state(t), label="τ = τ0·(1 − f)")
    twin = ax.twinx()
    twin.plot(t, state.fatigue(t), "r--", lw=1, label="f(t)")
    twin.set_ylabel("fatigue f", color="r")
    ax.set_title("fatigue state: rate 0.3/s working, recovery 0.2/s resting")

    ax = axs[0, 2]
    dev, sim = Device(), Simulation(t_end=8.0)
    brake = build_profile(dict(SEED, rest=1.0, brake_amplitude=0.8, brake_duration=0.8))
    coast = build_profile(dict(SEED, rest=1.0))
    ax.plot(T, brake(T), label="τ with braking (0.8 N m, 0.8 s)")
    twin = ax.twinx()
    twin.plot(sim.times, simulate(dev, coast, sim).omega, color="0.6", lw=1, label="ω coasting")
    twin.plot(sim.times, simulate(dev, brake, sim).omega, "g", lw=1, label="ω braking")
    twin.set_ylabel("ω (rad/s)")
    twin.legend(fontsize=7, loc="lower right")
    ax.set_title("braking after each pull")

    ax = axs[1, 0]
    for seed, style in ((1, "-"), (2, "-")):
        noisy = build_profile(dict(SEED, reps=1, noise_std=0.1, noise_lf_std=0.2, noise_bandwidth=1.0,
                                   noise_seed=seed))
        ax.plot(T[:2500], noisy(T[:2500]), style, lw=0.8, label=f"noise_seed = {seed}")
    ax.plot(T[:2500], build_profile(dict(SEED, reps=1))(T[:2500]), "k--", lw=1, label="without noise")
    ax.set_title("noise: white 0.1 N m + low-frequency 0.2 N m (≤ 1 Hz)")

    ax = axs[1, 1]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "pull.csv"
        ts = np.linspace(0, 3.0, 13)
        vals = np.clip(2.2 * np.sin(np.pi * ts / 2.4) * np.exp(-0.4 * ts), 0, None)
        path.write_text("t [s], tau [N m]\n" + "".join(f"{a:.3f}, {b:.4f}\n" for a, b in zip(ts, vals)))
        measured = build_profile({"profile": "csv", "profile_file": str(path)})
    ax.plot(T[:3500], measured(T[:3500]), label="interpolated τ(t)")
    ax.plot(ts, vals, "o", ms=4, label="CSV rows")
    ax.set_title("measured profile (CSV: t [s], tau [N m])")

    ax = axs[1, 2]
    fv = build_profile(dict(SEED, drive="force_velocity", omega_max=25.0))
    traj = simulate(dev, fv, sim)
    ax.plot(sim.times, fv.base(sim.times), color="0.6", label="u(t): torque at ω = 0")
    ax.plot(sim.times, traj.tau_user, label="τ = u·(1 − ω/ω_max)")
    twin = ax.twinx()
    twin.plot(sim.times, traj.omega, "g", lw=1)
    twin.set_ylabel("ω (rad/s)", color="g")
    ax.set_title("force-velocity drive, ω_max = 25 rad/s")

    for ax in axs.flat:
        ax.set_xlabel("t (s)")
        ax.set_ylabel("user torque (N m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.savefig(out, dpi=72)
    plt.close(fig)
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} kB)")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "docs" / "profiles.png")
