"""Estimates of what a run will need (memory, disk, time), checked before it starts.

Every run's footprint grows with its work: the trajectory and the ODE reference at every
step, the CSV, the video's frames. `check_run_size` estimates them from the run's
parameters (coefficients measured on this package, below) and refuses, with one line
giving the estimate and the limit, a run that would not fit in memory or on the disk. A
run predicted to take longer than `LONG_RUN_S` says so, with its estimate, before it
starts.

The memory limit is the smallest of: 80% of the memory the kernel reports available
(``MemAvailable``), the address space a ``resource.setrlimit(RLIMIT_AS)`` leaves this
process, and ``FLYWHEEL_MJ_MEMORY_LIMIT`` (bytes, e.g. ``4e9``) if set.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

from .errors import ParameterError, warn

#: Peak memory per simulated step of `simulate` + the ODE agreement + CSV + plot, bytes
#: (measured from the peak RSS at 1e5 and 4e5 steps: rigid 0.48 kB, strap 0.95 kB; twice that).
BYTES_PER_STEP = {"rigid": 1000, "strap": 2000}
#: Memory of the process before the run's arrays (Python, NumPy, MuJoCo, matplotlib), bytes.
BASE_BYTES = 300e6
#: The closed-form reference integrates work and dissipation with 8-point Gauss panels no
#: wider than the fastest time scale, 1/max(b/I, the pulse's frequency): bytes and seconds
#: per panel (measured 280 B and 7.7 µs at 2.4e7 panels, I = 1e-8 kg m²; rounded up).
BYTES_PER_PANEL = 512
SECONDS_PER_PANEL = 1e-5
#: CSV bytes per value (a repr'd float and its comma, rounded up).
CSV_BYTES_PER_VALUE = 24
#: Wall time per simulated step of `simulate`, s (RK4, events located, CSV and plot
#: included; measured 1.9e-5 rigid and 5.1e-5 strap between 1e5 and 4e5 steps, rounded up).
SECONDS_PER_STEP = {"rigid": 2e-5, "strap": 6e-5}
#: A run predicted to take longer than this says so before it starts, s.
LONG_RUN_S = 120.0


def memory_limit() -> float:
    """The bytes this process may still allocate (module docstring)."""
    limits = []
    try:
        with open("/proc/meminfo") as f:
            info = {line.split(":")[0]: line.split()[1] for line in f}
        limits.append(0.8 * float(info["MemAvailable"]) * 1024.0)
    except (OSError, KeyError, ValueError, IndexError):
        pass
    try:
        import resource
        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            limits.append(float(soft) - _address_space())
    except (ImportError, OSError, ValueError):
        pass
    env = os.environ.get("FLYWHEEL_MJ_MEMORY_LIMIT")
    if env:
        try:
            limits.append(float(env))
        except ValueError:
            raise ParameterError(f"FLYWHEEL_MJ_MEMORY_LIMIT must be a number of bytes (got {env!r})") from None
    return min(limits) if limits else math.inf


def _address_space() -> float:
    """This process's virtual size, bytes (what RLIMIT_AS counts)."""
    try:
        with open("/proc/self/statm") as f:
            return float(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return BASE_BYTES


def free_disk(path: Path) -> float:
    """Free bytes on the disk that holds `path` (or its nearest existing parent)."""
    path = Path(path).absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    try:
        return float(shutil.disk_usage(path).free)
    except OSError:
        return math.inf


def _gb(x: float) -> str:
    return f"{x / 1e9:.3g} GB"


def reference_panels(device, sim, profile) -> float:
    """Gauss panels the closed-form reference will integrate over (module constants)."""
    rate = device.damping / device.inertia
    pulse = getattr(profile, "pulse", None)
    duration = getattr(pulse, "duration", None)
    if duration:
        rate = max(rate, math.pi / duration)
    return sim.t_end * rate + sim.n_steps + 1


def estimate(config, *, video: dict | None = None) -> dict:
    """{memory, disk, seconds}: what `simulate` (and `render` with `video`) of `config`
    will need, bytes and s."""
    mode, n = config.device.mode, config.sim.n_steps
    memory = BASE_BYTES + BYTES_PER_STEP[mode] * (n + 1)
    seconds = SECONDS_PER_STEP[mode] * n
    if mode == "rigid":
        panels = reference_panels(config.device, config.sim, config.profile)
        memory += BYTES_PER_PANEL * panels
        seconds += SECONDS_PER_PANEL * panels
    columns = 17 if mode == "strap" else 11
    disk = CSV_BYTES_PER_VALUE * columns * (n + 1)
    if video is not None:
        frames = config.sim.t_end * float(video.get("fps", 30.0))
        pixels = int(video.get("width", 640)) * int(video.get("height", 480))
        disk += frames * pixels * 0.5      # an upper bound for H.264 or GIF at these sizes
        seconds += frames * 0.02
    return {"memory": memory, "disk": disk, "seconds": seconds}


def check_run_size(config, out_dir, *, video: dict | None = None) -> dict:
    """Refuse (ParameterError) a run that will not fit in memory or on the disk; warn
    before a long one. Returns the estimate."""
    need = estimate(config, video=video)
    limit = memory_limit()
    if need["memory"] > limit:
        raise ParameterError(
            f"this run needs about {_gb(need['memory'])} of memory ({config.sim.n_steps} steps"
            f"{_reference_note(config)}), more than the {_gb(limit)} available: shorten t_end, "
            "raise dt, or set FLYWHEEL_MJ_MEMORY_LIMIT")
    free = free_disk(Path(out_dir))
    if need["disk"] > free:
        raise ParameterError(f"--out: this run writes about {_gb(need['disk'])}, more than the "
                             f"{_gb(free)} free on the disk of {out_dir}")
    if need["seconds"] > LONG_RUN_S:
        warn(f"this run will take about {need['seconds'] / 60:.0f} min ({config.sim.n_steps} steps"
             f"{_reference_note(config)})")
    return need


def _reference_note(config) -> str:
    if config.device.mode != "rigid":
        return ""
    panels = reference_panels(config.device, config.sim, config.profile)
    if panels <= 10 * (config.sim.n_steps + 1):
        return ""
    rate = config.device.damping / config.device.inertia
    return (f"; the ODE reference resolves the decay rate b/I = {rate:.3g} 1/s with "
            f"{panels:.3g} quadrature panels")


#: Seconds per user-second of simulated time in `study population` (8 s per user measured
#: on 2 cores: fast path 4.8e-4 s, MuJoCo Euler 1.8e-3 s, RK4 5.7e-3 s per user; rounded up).
POPULATION_SECONDS_PER_SIM_SECOND = {"fast": 1e-4, "euler": 3e-4, "rk4": 1e-3}
#: Per run of a sweep, beyond its steps: the compile, the agreement and the metrics, s.
SWEEP_RUN_OVERHEAD_S = 0.2


def check_batch(runs: int, seconds_each: float, disk_each: float, out_dir, *,
                what: str, workers: int = 1) -> float:
    """A study of `runs` independent runs: refuse one whose output (disk_each bytes a run)
    will not fit on the disk of `out_dir`; warn, with the estimate, before one that will
    take longer than `LONG_RUN_S`. Returns the estimated wall time, s."""
    disk = runs * disk_each
    free = free_disk(Path(out_dir))
    if disk > free:
        raise ParameterError(f"{what}: {runs} runs write about {_gb(disk)}, more than the "
                             f"{_gb(free)} free on the disk of {out_dir}")
    seconds = runs * seconds_each / max(1, workers)
    if seconds > LONG_RUN_S:
        hours = seconds / 3600.0
        when = f"{hours:.1f} h" if hours >= 1 else f"{seconds / 60:.0f} min"
        warn(f"{what}: {runs} runs will take about {when} on {max(1, workers)} worker(s)")
    return seconds
