"""Benchmark of the simulation path, all figures measured in one run (not a test).

(a) the seed workout in-process for each integrator and input mode, against the
    tutorial's NumPy explicit-Euler loop (a ratio to report, not a target);
(b) the fast path's steps/s (events = off: one rollout call) against bare
    `mujoco.rollout` of the same model and controls (target ≥ 0.8);
(c) the whole seed-workout `simulate` command in-process, parameters to written CSV
    (target < 0.1 s held input, < 0.3 s continuous-input RK4), the compiled model reused;
(d) strap-mode `simulate` (the strap and the inputs as engine plugins) against the
    version it replaces, whose strap and stage-time input were Python callbacks
    (`mjcb_passive`, `mjcb_control`): that version is checked out of git (`--baseline`,
    default the last commit before the plugins) into a temporary folder, and both run the
    same timing script in a fresh process each, one after the other (goal: >= 2.5x);
(e) the cost of event location: `simulate` with events = locate against events = off, on
    the seed workout, the stick-slip workout and the seed strap workout, side by side in
    one process (goal: <= 1.2x);
(f) the reference ODE alone: the seed workout by each method of `reference.solve`, and the
    seed strap workout by `reference.solve_strap`, fast (matrix exponentials on the linear
    pieces) and plain (DOP853 throughout) (these were once timed assertions in the tests;
    speed is reported here instead);
(g) the strap workout's cost, side by side in one process, for each input mode: the strap
    `simulate` against the rigid one (goal <= 1.2x), events = locate against off on the
    strap (goal <= 1.2x), and the strap `simulate` with its ODE agreement against the
    MuJoCo run alone (goal <= 2x); and where the located run's time goes: its
    `mujoco.rollout` chunks, their event scans and the event stepper's grid steps.

Usage: python scripts/bench_sim.py [--repeat N] [--baseline REV] [--only a,b,c,d,e,f,g]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from flywheel_mj.cli import main as cli_main
from flywheel_mj.config import load_config
from flywheel_mj.driver import CONTROL_SPEC, Layout, configure, initial_state, simulate
from flywheel_mj.model import compile_model
from flywheel_mj.params import INPUT_MODES, INTEGRATORS, Device, Simulation
from flywheel_mj.profiles import seed_workout
from flywheel_mj.reference import tutorial_euler


def best_of(fn, repeat: int) -> float:
    fn()  # warm-up (compiles and caches the model)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bare_rollout_seconds(integrator: str, repeat: int) -> float:
    sim = Simulation(integrator=integrator, input="held")
    model = compile_model(Device())
    configure(model, sim)
    data = mujoco.MjData(model)
    init = initial_state(model)
    n = sim.n_steps
    ctrl = np.zeros((1, n, model.nu + model.nuserdata))
    ctrl[0, :, Layout.of(model).user_torque] = seed_workout()(np.arange(n) * sim.dt)
    state = np.empty((1, n, init.size))
    sens = np.empty((1, n, model.nsensordata))
    return best_of(lambda: rollout.rollout([model], [data], init[None], ctrl, nstep=n,
                                           control_spec=CONTROL_SPEC, skip_checks=True,
                                           state=state, sensordata=sens), repeat)


#: The commit before the engine plugins: strap and stage-time input as Python callbacks.
CALLBACK_BASELINE = "cfc2c9d"

#: Run in a fresh process for each version: best-of-N wall time of strap-mode `simulate`
#: (the seed strap workout: three 2 s sine pulls of 15 N) per integrator and input mode.
STRAP_TIMING = textwrap.dedent("""
    import json, sys, time
    import flywheel_mj
    from flywheel_mj import Device, Simulation, simulate
    from flywheel_mj.profiles import PulseTrain, SinePulse
    repeat = int(sys.argv[1])
    device, pulls = Device(mode="strap"), PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0))
    out = {"package": flywheel_mj.__file__}
    located = "events" in Simulation.__dataclass_fields__
    for integrator, mode in (("rk4", "continuous"), ("rk4", "held"), ("euler", "held")):
        for events in (("off", "locate") if located else ("off",)):
            extra = {"events": events} if located else {}
            sim = Simulation(integrator=integrator, input=mode, **extra)
            simulate(device, pulls, sim)
            best = min(_timed(lambda: simulate(device, pulls, sim)) for _ in range(repeat))
            out[f"{integrator} {mode} {events}"] = best
    print(json.dumps(out))
""").replace("import json, sys, time", "import json, sys, time\n"
             "def _timed(fn):\n    t0 = time.perf_counter(); fn(); return time.perf_counter() - t0")


def strap_timings(repeat: int, pythonpath: str | None) -> dict:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    out = subprocess.run([sys.executable, "-W", "ignore", "-c", STRAP_TIMING, str(repeat)],
                         capture_output=True, text=True, check=True, env=env,
                         cwd=pythonpath or None).stdout
    return json.loads(out.strip().splitlines()[-1])


def checkout(rev: str, folder: Path) -> bool:
    """The package at git revision `rev` into `folder`, its models where it looks for them."""
    repo = Path(__file__).resolve().parents[1]
    archive = subprocess.run(["git", "-C", str(repo), "archive", rev], capture_output=True)
    if archive.returncode != 0:
        return False
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive.stdout, check=True)
    shutil.copytree(folder / "models", folder / "flywheel_mj" / "models", dirs_exist_ok=True)
    (folder / "flywheel_mj" / "models" / "__init__.py").touch()
    return True


def bench_strap(repeat: int, baseline: str) -> None:
    print(f"(d) strap-mode simulate, seed strap workout, best of {repeat}, a fresh process each")
    with tempfile.TemporaryDirectory() as tmp:
        if not checkout(baseline, Path(tmp)):
            print(f"    (skipped: git revision {baseline} is not available here)")
            return
        old = strap_timings(repeat, tmp)
        new = strap_timings(repeat, None)
    print("    the same fixed-step physics (events = off), then the plugins with events located:")
    for case in ("rk4 continuous", "rk4 held", "euler held"):
        a, b, c = old[f"{case} off"], new[f"{case} off"], new[f"{case} locate"]
        print(f"    {case:<15}: callbacks ({baseline}) {a * 1e3:7.1f} ms, plugins {b * 1e3:7.1f} ms, "
              f"ratio {a / b:.2f} x; plugins + events located {c * 1e3:7.1f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--baseline", default=CALLBACK_BASELINE,
                        help=f"git revision of the callback version for (d) (default {CALLBACK_BASELINE})")
    parser.add_argument("--only", default="a,b,c,d,e,f,g", help="sections to run (default a,b,c,d,e,f,g)")
    args = parser.parse_args()
    sections = set(args.only.split(","))
    device, profile = Device(), seed_workout()
    steps = Simulation().n_steps
    if sections & {"a", "b", "c"}:
        bench_rigid(device, profile, steps, args.repeat)
    if "d" in sections:
        bench_strap(args.repeat, args.baseline)
    if "e" in sections:
        bench_events(args.repeat)
    if "f" in sections:
        bench_reference(args.repeat)
    if "g" in sections:
        bench_strap_cost(args.repeat)


def bench_strap_cost(repeat: int) -> None:
    from flywheel_mj.agreement import agreement
    from flywheel_mj.profiles import PulseTrain, SinePulse
    print(f"(g) the strap workout's cost, best of {repeat}, in-process, side by side")
    strap_dev, pulls = Device(mode="strap"), PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0))
    rigid_dev, workout = Device(), seed_workout()
    strap_model, rigid_model = compile_model(strap_dev), compile_model(rigid_dev)
    for mode in INPUT_MODES:
        sim = Simulation(input=mode)
        rigid = best_of(lambda sim=sim: simulate(rigid_dev, workout, sim, model=rigid_model), repeat)
        alone = best_of(lambda sim=sim: simulate(strap_dev, pulls, sim, model=strap_model), repeat)
        off = best_of(lambda sim=sim: simulate(strap_dev, pulls, sim.replace(events="off"),
                                               model=strap_model), repeat)
        traj = simulate(strap_dev, pulls, sim, model=strap_model)
        ref = best_of(lambda traj=traj: agreement(traj, pulls), max(1, repeat // 2))
        print(f"    {mode:<10}: rigid {rigid * 1e3:7.1f} ms, strap {alone * 1e3:7.1f} ms "
              f"(strap/rigid {alone / rigid:.2f}, goal <= 1.2); strap events off {off * 1e3:7.1f} ms "
              f"(locate/off {alone / off:.2f}, goal <= 1.2); its ODE agreement {ref * 1e3:7.1f} ms "
              f"(strap + agreement / strap {(alone + ref) / alone:.2f}, goal <= 2)")
        parts = locate_parts(strap_dev, pulls, sim, strap_model, repeat)
        print(f"    {'':<10}  where locate's time goes (its fastest run): mujoco.rollout "
              f"{parts['rollout'] * 1e3:.1f} ms in {parts['rollout_n']} chunks, their event scans "
              f"{parts['scan'] * 1e3:.1f} ms, the event stepper {parts['step'] * 1e3:.1f} ms for "
              f"{parts['step_n']} grid steps ({parts['events']} events)")


def locate_parts(device, profile, sim, model, repeat: int) -> dict:
    """The seconds that a strap `simulate` with events located spends in `mujoco.rollout`,
    in the chunks' event scans and in the event stepper, from its fastest of `repeat` runs
    (each part timed by wrapping its function for the run, then restored)."""
    from flywheel_mj import driver, events
    parts: dict = {}
    wrapped = [(driver, "_rollout_chunk", "rollout"), (events.EventStepper, "scan", "scan"),
               (events.EventStepper, "step", "step")]
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in wrapped]

    def timed(fn, key):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                parts[key] = parts.get(key, 0.0) + time.perf_counter() - t0
                parts[key + "_n"] = parts.get(key + "_n", 0) + 1
        return wrapper

    best: dict | None = None
    try:
        for owner, name, key in wrapped:
            setattr(owner, name, timed(getattr(owner, name), key))
        for _ in range(repeat):
            parts.clear()
            t0 = time.perf_counter()
            traj = simulate(device, profile, sim, model=model)
            total = time.perf_counter() - t0
            if best is None or total < best["total"]:
                best = dict(parts, total=total, events=len(traj.meta["located_events"]))
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)
    assert best is not None
    return best


def bench_reference(repeat: int) -> None:
    from flywheel_mj.profiles import PulseTrain, SinePulse
    from flywheel_mj.reference import solve, solve_strap
    from flywheel_mj.reference.stickslip import METHODS
    print(f"(f) the reference ODE, 8 s at 1 ms output, best of {repeat}")
    t = Simulation().times
    for method in METHODS:
        s = best_of(lambda m=method: solve(Device(), seed_workout(), t, method=m), repeat)
        print(f"    solve, seed workout, method {method:<11}: {s * 1e3:7.1f} ms")
    pulls = PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0))
    for mode in INPUT_MODES:
        for fast in (True, False):
            s = best_of(lambda m=mode, f=fast: solve_strap(Device(mode="strap"), pulls, t, input=m,
                                                            dt=1e-3, fast=f), max(1, repeat // 2))
            print(f"    solve_strap, seed strap workout, {mode:<10} {'fast' if fast else 'plain'}: "
                  f"{s * 1e3:7.1f} ms")


def bench_events(repeat: int) -> None:
    from flywheel_mj.profiles import PulseTrain, SinePulse
    print(f"(e) event location: events = locate against off, best of {repeat}, in-process")
    cases = [("seed workout", Device(), seed_workout(), Simulation()),
             ("stick-slip workout", Device(friction=0.1), PulseTrain(SinePulse(0.3, 2.0), (0.0, 4.5, 9.0)),
              Simulation(t_end=12.0)),
             ("strap workout", Device(mode="strap"), PulseTrain(SinePulse(15.0, 2.0), (0.0, 2.5, 5.0)),
              Simulation())]
    for label, device, profile, sim in cases:
        for mode in ("continuous", "held"):
            runs = {}
            for events in ("off", "locate"):
                s_ = sim.replace(input=mode, events=events)
                runs[events] = best_of(lambda s_=s_, d=device, p=profile: simulate(d, p, s_), repeat)
            n = len(simulate(device, profile, sim.replace(input=mode)).meta["located_events"])
            print(f"    {label:<19} {mode:<10}: off {runs['off'] * 1e3:7.1f} ms, locate "
                  f"{runs['locate'] * 1e3:7.1f} ms ({n:2d} events), ratio "
                  f"{runs['locate'] / runs['off']:.2f} (goal <= 1.2)")


def bench_rigid(device, profile, steps: int, repeat: int) -> None:
    class args:  # noqa: N801 - the sections below read args.repeat
        pass
    args.repeat = repeat
    print("(a) seed workout in-process, best of", args.repeat)
    t_tut = best_of(lambda: tutorial_euler(device, profile, dt=1e-3, t_end=8.0), args.repeat)
    print(f"    tutorial NumPy Euler loop: {t_tut * 1e3:8.2f} ms")
    for integrator in INTEGRATORS:
        for mode in INPUT_MODES:
            sim = Simulation(integrator=integrator, input=mode)
            t = best_of(lambda sim=sim: simulate(device, profile, sim), args.repeat)
            print(f"    {integrator:<12} {mode:<10}: {t * 1e3:8.2f} ms = {t / t_tut:5.2f} x tutorial")

    print("(b) fast path against bare mujoco.rollout (same model, same controls)")
    for integrator in ("euler", "rk4"):
        sim = Simulation(integrator=integrator, input="held", events="off")  # one rollout call
        t_fast = best_of(lambda sim=sim: simulate(device, profile, sim), args.repeat)
        t_bare = bare_rollout_seconds(integrator, args.repeat)
        print(f"    {integrator:<6}: package {steps / t_fast / 1e6:.3f} M steps/s, bare rollout "
              f"{steps / t_bare / 1e6:.3f} M steps/s, ratio {t_bare / t_fast:.2f} (target >= 0.8)")

    print("(c) seed-workout simulate in-process: parameters -> trajectory.csv written")
    with tempfile.TemporaryDirectory() as tmp:
        csv_path = Path(tmp) / "trajectory.csv"
        for label, sets, target in [("rk4 held", ["input=held"], 0.1),
                                    ("euler held", ["input=held", "integrator=euler"], 0.1),
                                    ("rk4 continuous", [], 0.3)]:
            def to_csv(sets=sets):
                config = load_config(None, sets)
                simulate(config.device, config.profile, config.sim).to_csv(csv_path)
            t = best_of(to_csv, args.repeat)
            print(f"    {label:<15}: {t:.3f} s (target < {target} s)")
        print("    the whole `flywheel-mj simulate` (also the ODE agreement, summary.json, workout.png):")
        for label, sets in [("rk4 held", ["input=held"]), ("rk4 continuous", [])]:
            argv = ["simulate", "--out", str(Path(tmp) / "run")] + [a for s_ in sets for a in ("--set", s_)]
            with contextlib.redirect_stdout(io.StringIO()):
                t = best_of(lambda argv=argv: cli_main(argv), 3)
            print(f"    {label:<15}: {t:.3f} s")

if __name__ == "__main__":
    main()
