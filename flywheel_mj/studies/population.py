"""Virtual populations: N users drawn from distributions, the same protocol on one device.

The ``[population]`` TOML table gives the distributions of [workout] keys (torque capacity
``amplitude``, fatigue ``fatigue_per_rep`` / ``fatigue_rate``, pacing ``rep_duration`` /
``rest``, noise ``noise_std`` ...) and the run's options::

    [population]
    seed = 0            # the population's seed (also --seed)
    n = 1000            # number of users (also --n)
    check_users = 4     # users re-run in MuJoCo's `simulate` in every run (cross-check)
    chunk = 1000        # users per task (results do not depend on the number of workers)
    amplitude = {dist = "normal", mean = 1.8, std = 0.25, min = 0.5, max = 3.0}   # N m
    rest = {dist = "uniform", low = 0.3, high = 0.7}                               # s

Distributions: ``constant`` (value), ``uniform`` (low < high), ``normal`` (mean, std ≥ 0),
``lognormal`` (median > 0, sigma ≥ 0), each with optional ``min`` / ``max`` (draws are
clipped to them). User i draws its values, in key order, then its noise seed, from
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(i,)))``: a user's numbers depend
on (seed, i) only, so results are identical whatever the number of workers. Users are
simulated with held input (each step's torque from the state and input at its start):
the input convention whose controls are known step by step, which the vectorized path
solves exactly and MuJoCo runs as one control per step.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from ..config import RunConfig
from ..workout import PERSON_NUMBERS, build_profile
from ..model import HINGE, USER_TORQUE, compile_model
from ..params import ParameterError, check_input_range, check_integer, check_number
from ..profiles import SEED_TORQUE
from ..metrics import REP_METRICS, SESSION_METRICS, BatchMetrics, metric_columns, metric_row
from .fast import BLOCK, InputBatch, drive_torque, run_batch
from .parallel import Summary, ordered_map

DISTRIBUTIONS = {"constant": ("value",), "uniform": ("low", "high"), "normal": ("mean", "std"),
                 "lognormal": ("median", "sigma")}
#: [workout] keys a population may draw (numbers; the protocol's structure stays shared).
DRAWABLE = ("amplitude", "rep_duration", "rest", "rise", "fall", "fatigue_per_rep", "fatigue_rate",
            "recovery_rate", "brake_amplitude", "brake_duration", "noise_std", "noise_lf_std",
            "noise_bandwidth", "omega_max",
            # the person's (drive = person)
            *PERSON_NUMBERS)
OPTIONS = {"seed": 0, "n": 1000, "check_users": 4, "chunk": 1000}
#: The population when the config has no [population] table: seed-like users.
DEFAULT_TABLE = {
    "amplitude": {"dist": "normal", "mean": SEED_TORQUE, "std": 0.25, "min": 0.5, "max": 3.0},
    "fatigue_per_rep": {"dist": "uniform", "low": 0.0, "high": 0.1},
    "rep_duration": {"dist": "normal", "mean": 2.0, "std": 0.1, "min": 1.7, "max": 2.2},
    "rest": {"dist": "normal", "mean": 0.5, "std": 0.1, "min": 0.2, "max": 0.7},
    "noise_std": {"dist": "lognormal", "median": 0.03, "sigma": 0.5, "max": 0.2},
}


@dataclass(frozen=True)
class Distribution:
    """One drawn key: kind, its parameters (in the unit of the key) and clipping bounds."""

    key: str
    kind: str
    params: tuple
    low: float = -math.inf
    high: float = math.inf

    @classmethod
    def parse(cls, key: str, spec) -> "Distribution":
        where = f"[population] {key}"
        if key not in DRAWABLE:
            raise ParameterError(f"{where}: not a key a population can draw (valid: {', '.join(DRAWABLE)})")
        if not isinstance(spec, dict) or spec.get("dist") not in DISTRIBUTIONS:
            raise ParameterError(f"{where} must be a table with dist = one of {', '.join(DISTRIBUTIONS)}")
        kind = spec["dist"]
        names = DISTRIBUTIONS[kind]
        extra = set(spec) - {"dist", "min", "max", *names}
        if extra or any(n not in spec for n in names):
            raise ParameterError(f"{where}: dist = {kind} takes {', '.join(names)} (and min, max)"
                                 + (f"; unknown {', '.join(sorted(extra))}" if extra else ""))
        params = tuple(check_number(f"{where}.{n}", spec[n]) for n in names)
        low = check_number(f"{where}.min", spec["min"]) if "min" in spec else -math.inf
        high = check_number(f"{where}.max", spec["max"]) if "max" in spec else math.inf
        bad = {"uniform": params[0] >= params[-1], "normal": params[-1] < 0,
               "lognormal": params[0] <= 0 or params[-1] < 0}.get(kind, False)
        if bad:
            rule = {"uniform": "low < high", "normal": "std ≥ 0", "lognormal": "median > 0, sigma ≥ 0"}[kind]
            raise ParameterError(f"{where}: invalid {kind} parameters {dict(zip(names, params))} (needs {rule})")
        if low > high:
            raise ParameterError(f"{where}: min must be ≤ max (got {low:g} > {high:g})")
        return cls(key, kind, params, low, high)

    def draw(self, rng: np.random.Generator) -> float:
        p = self.params
        if self.kind == "constant":
            x = p[0]
        elif self.kind == "uniform":
            x = rng.uniform(p[0], p[1])
        elif self.kind == "normal":
            x = rng.normal(p[0], p[1])
        else:
            x = p[0] * math.exp(p[1] * rng.standard_normal())
        return float(min(max(x, self.low), self.high))

    def describe(self) -> str:
        args = ", ".join(f"{n} = {v:g}" for n, v in zip(DISTRIBUTIONS[self.kind], self.params))
        bounds = "".join(f", {n} = {v:g}" for n, v in (("min", self.low), ("max", self.high)) if math.isfinite(v))
        return f"{self.kind}({args}{bounds})"


@dataclass(frozen=True)
class PopulationSpec:
    """The [population] table, validated."""

    distributions: tuple = ()
    seed: int = 0
    n: int = 1000
    check_users: int = 4
    chunk: int = 1000

    @classmethod
    def parse(cls, table: dict | None) -> "PopulationSpec":
        table = dict(DEFAULT_TABLE if table is None else table)
        options = {k: table.pop(k) for k in list(table) if k in OPTIONS}
        for key, value in options.items():
            low = 0 if key in ("seed", "check_users") else 1
            check_integer(f"[population] {key}", value, low)
        dists = tuple(Distribution.parse(k, table[k]) for k in sorted(table))
        return cls(dists, **{**OPTIONS, **options})

    def replace(self, **changes) -> "PopulationSpec":
        return dataclasses.replace(self, **changes)

    @property
    def keys(self) -> tuple:
        return tuple(d.key for d in self.distributions)

    @property
    def value_columns(self) -> tuple:
        """The per-user drawn values, as tabulated: the drawn keys, then noise_seed."""
        return (*self.keys, "noise_seed")


def user_values(spec: PopulationSpec, index: int) -> dict:
    """User `index`'s drawn values (key → number) and its noise_seed: from (seed, index) only."""
    rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(int(index),)))
    values = {d.key: d.draw(rng) for d in spec.distributions}
    values["noise_seed"] = int(rng.integers(2**31))
    return values


def user_profile(workout: dict, spec: PopulationSpec, index: int):
    """(values, profile) of user `index`: the base [workout] with the user's draws."""
    values = user_values(spec, index)
    try:
        unit = "N" if workout.get("drive") == "person" else "N m"  # the person pulls the handle
        return values, build_profile({**workout, **values}, unit=unit)
    except ParameterError as err:
        drawn = ", ".join(f"{k} = {v:g}" for k, v in values.items() if k != "noise_seed")
        raise ParameterError(f"population: user {index} ({drawn}) is invalid: {err}") from None


def disagreement_tolerance(device, sim, *, tau_max: float, omega_peak: float, reversals: int) -> float:
    """Largest |ω_fast − ω_MuJoCo| (rad/s) the derivation allows for one user (held input).

    - With the fixed step (``events = "off"``), each reversal through ω = 0 inside a step:
      MuJoCo's friction keeps opposing the old direction for the whole step where the
      exact solution flips it at the stop time t*, a difference ≤ 2τ_c·h/I, carried on (and
      damped) afterwards; one more for a start; and 1e-9·ω_peak for the friction
      constraint's softness near ω = 0. With the events located (the default) MuJoCo stops
      the wheel at t* as the exact step does, and slips with the full τ_c elsewhere: none
      of these, only the round-off of the run's n steps, 4·n·ε·ω_peak (measured with RK4:
      1.5e-13 to 3e-12 rad/s on the seed users, where the fixed-step terms allowed 2e-4).
    - One-stage integrators (euler, implicitfast, discrete) replace e^{−z} and φ1(−z),
      z = bh/I, by 1/(1 + z): per step ≈ ω·z²/2 + h·|a|·z/2, summed over the run:
      (z/2)·(b·t_end/I·ω_peak + t_end·(τ_max + τ_c)/I). RK4's error on this linear step,
      z⁵/120, is negligible.
    """
    I, b, tc, h = device.inertia, device.damping, device.friction, sim.dt
    if sim.events == "locate":
        tol = 4.0 * sim.n_steps * float(np.finfo(float).eps) * max(omega_peak, 1.0)
    else:
        tol = (1 + reversals) * 2.0 * tc * h / I + 1e-9 * max(omega_peak, 1.0)
    if sim.integrator != "rk4":
        z = b * h / I
        tol += 0.5 * z * (b * sim.t_end / I * omega_peak + sim.t_end * (tau_max + tc) / I)
    return tol


def reversals(omega: np.ndarray) -> int:
    """Number of sign changes of ω (rad/s, 1-D), through zero or across it."""
    s = np.sign(omega)
    s = s[s != 0]
    return int(np.count_nonzero(s[1:] != s[:-1]))


_OPTIONS = ("timestep", "integrator", "noslip_iterations", "noslip_tolerance", "iterations", "tolerance",
            "ls_iterations", "ls_tolerance", "solver", "cone", "jacobian", "impratio", "disableflags",
            "enableflags", "gravity")


@functools.lru_cache(maxsize=4)
def bank_model(device, size: int):
    """A MuJoCo model of `size` independent copies of the device's wheel (one per user).

    Each copy takes its body, hinge (damping, frictionloss and its solref/solimp,
    armature), inertia, actuator range and the options from the compiled device model, so
    a user in the bank follows the same equations as in `simulate`; MuJoCo's constraint
    islands would solve each wheel's friction on its own (disabled: see below). One `mj_step`
    advances every user: the cost of a step is shared, where one model per user pays it
    for each. Cached per process.
    """
    import mujoco

    src = compile_model(device)
    hinge, body, act = src.joint(HINGE), src.body("wheel"), src.actuator(USER_TORQUE)
    dof = int(hinge.dofadr[0])
    spec = mujoco.MjSpec()
    for name in _OPTIONS:
        setattr(spec.option, name, getattr(src.opt, name))
    for k in range(size):
        b = spec.worldbody.add_body(name=f"wheel{k}", mass=body.mass[0], ipos=body.ipos, iquat=body.iquat,
                                    inertia=body.inertia, explicitinertial=True)
        j = b.add_joint(name=f"hinge{k}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=hinge.axis,
                        armature=src.dof_armature[dof], frictionloss=src.dof_frictionloss[dof],
                        solref_friction=src.dof_solref[dof], solimp_friction=src.dof_solimp[dof])
        j.damping[0] = src.dof_damping[dof]
        a = spec.add_actuator(name=f"torque{k}", target=f"hinge{k}", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              ctrlrange=src.actuator_ctrlrange[act.id], ctrllimited=1)
        a.gear[0] = src.actuator_gear[act.id, 0]
    model = spec.compile()
    # One constraint problem for the bank instead of one island per wheel: the wheels'
    # friction rows are independent either way (the same solution, `test_population`
    # checks a bank user against `simulate`), and MuJoCo's per-island bookkeeping costs
    # more than the solve here (measured: 0.95 → 0.40 µs per user-step, Euler, 1000 users).
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ISLAND
    return model


def run_bank(batch, device, sim, metrics) -> None:
    """`fast.run_batch`'s loop in MuJoCo: every user of `batch` in one bank model, one
    `mj_step` per time step (held input: ctrl from the input and ω at the step's start)."""
    import mujoco

    from ..driver import SimulationDiverged, captured_warnings, check_warnings, configure

    model = copy.copy(bank_model(device, batch.n))
    configure(model, sim)
    data = mujoco.MjData(model)
    n, h, step = sim.n_steps, sim.dt, mujoco.mj_step
    w = data.qvel.copy()
    for ka in range(0, n, BLOCK):
        kb = min(ka + BLOCK, n)
        u = batch(np.arange(ka, kb + 1) * h)
        check_input_range(u, float(model.actuator_ctrlrange[0, 0]), float(model.actuator_ctrlrange[0, 1]), "N m")
        omega, tau = np.empty_like(u), np.empty_like(u)
        omega[0] = w
        with captured_warnings():
            for j in range(kb - ka):
                tau[j] = data.ctrl[:] = drive_torque(u[j], w, batch.omega_max)
                step(model, data)
                omega[j + 1] = w = data.qvel.copy()
        tau[-1] = drive_torque(u[-1], w, batch.omega_max)
        metrics.update(ka, tau, omega)
    try:
        check_warnings(data)
    except SimulationDiverged as err:
        raise SimulationDiverged(f"{err} in a bank of {batch.n} users") from None
    if not np.all(np.isfinite(w)):
        raise SimulationDiverged(f"the state became non-finite in a bank of {batch.n} users "
                                 f"(dt = {sim.dt:g} s may be too large)")


@dataclass(frozen=True)
class ChunkTask:
    """Users start .. stop − 1 of the population, for one worker."""

    config: RunConfig   #: rigid mode, held input (or people: strap mode)
    spec: PopulationSpec
    start: int
    stop: int
    mujoco: bool = False


#: Per-user columns of a population of people (drive = person): the session, then the means
#: over the user's completed reps after the first (which starts from rest).
PERSON_COLUMNS = ("work", "mean_power", "reps_completed", "work_per_rep", "ecc_work_per_rep",
                  "ecc_con_ratio", "con_peak_power", "ecc_peak_power", "peak_handle_speed")


def person_row(traj) -> np.ndarray:
    """`PERSON_COLUMNS` of one person's run."""
    from ..metrics import person_means, session_metrics
    m = session_metrics(traj)
    mean = person_means(m, ("con_work", "ecc_work", "ecc_con_ratio", "con_peak_power",
                               "ecc_peak_power", "peak_handle_speed"), first_rep=False)
    return np.array([m.work, m.mean_power, traj.meta["reps_completed"], mean["con_work"],
                     mean["ecc_work"], mean["ecc_con_ratio"], mean["con_peak_power"],
                     mean["ecc_peak_power"], mean["peak_handle_speed"]])


def run_person_chunk(task: "ChunkTask") -> tuple[np.ndarray, np.ndarray]:
    """The task's people, each in MuJoCo's `simulate` (the person is a closed loop in the
    input plugin: there is no vectorized path for it)."""
    from ..driver import simulate
    cfg = task.config
    keys = task.spec.value_columns
    values, rows = [], []
    for i in range(task.start, task.stop):
        drawn, person = user_profile(cfg.workout, task.spec, i)
        values.append([drawn[k] for k in keys])
        # (the model of the device with this person's body on the handle: compiled once per
        # body mass, `compile_model`'s cache)
        rows.append(person_row(simulate(cfg.device, person, cfg.sim)))
    return np.array(values, dtype=float), np.array(rows)


def run_chunk(task: ChunkTask) -> tuple[np.ndarray, np.ndarray]:
    """(drawn values (m, keys + noise_seed), metrics (m, columns)) of the task's users."""
    if task.config.workout.get("drive") == "person":
        return run_person_chunk(task)
    cfg = task.config
    drawn = [user_profile(cfg.workout, task.spec, i) for i in range(task.start, task.stop)]
    batch = InputBatch.from_profiles([p for _, p in drawn], cfg.sim.t_end)
    metrics = BatchMetrics(batch.windows(), cfg.sim, cfg.device.inertia)
    (run_bank if task.mujoco else run_batch)(batch, cfg.device, cfg.sim, metrics)
    keys = task.spec.value_columns
    return np.array([[v[k] for k in keys] for v, _ in drawn], dtype=float), metrics.result()


def check_indices(n: int, count: int) -> list[int]:
    """`count` users spread evenly over 0 .. n − 1 (first and last included)."""
    return sorted({int(round(x)) for x in np.linspace(0, n - 1, min(count, n))}) if count else []


def cross_check(config, spec: PopulationSpec, indices, run_rows: dict) -> dict:
    """The sampled users in MuJoCo's `simulate` (held input, the config's integrator)
    against the vectorized path (ω at every sample) and against the run's own rows."""
    from ..driver import simulate
    from ..metrics import session_metrics

    if not indices:
        return {"users": [], "passed": True}
    dev, sim = config.device, config.sim
    profiles = [user_profile(config.workout, spec, i)[1] for i in indices]
    batch = InputBatch.from_profiles(profiles, sim.t_end)
    metrics = BatchMetrics(batch.windows(), sim, dev.inertia)
    omega = run_batch(batch, dev, sim, metrics, keep_omega=True)
    fast_rows, reps = metrics.result(), batch.starts.shape[0]
    tau_max = np.max(np.abs(batch(sim.times)), axis=0)
    users = []
    for j, (index, profile) in enumerate(zip(indices, profiles)):
        traj = simulate(dev, profile, sim)
        ref = metric_row(session_metrics(traj), reps)
        tol = disagreement_tolerance(dev, sim, tau_max=float(tau_max[j]), reversals=reversals(omega[:, j]),
                                     omega_peak=float(np.max(np.abs(omega[:, j]))))
        diff = float(np.max(np.abs(omega[:, j] - traj.omega)))
        users.append({"user": index, "omega_difference": diff, "tolerance": tol, "passed": diff <= tol,
                      "fast_metric_difference": _relative(fast_rows[j], ref),
                      "run_metric_difference": _relative(run_rows[index], ref)})
    return {"users": users, "integrator": sim.integrator, "input": sim.input,
            "max_omega_difference": max(u["omega_difference"] for u in users),
            "max_fast_metric_difference": max(u["fast_metric_difference"] for u in users),
            "max_run_metric_difference": max(u["run_metric_difference"] for u in users),
            "passed": all(u["passed"] for u in users)}


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    both = np.isfinite(a) & np.isfinite(b)
    if np.any(np.isfinite(a) != np.isfinite(b)):
        return float("inf")
    return float(np.max(np.abs(a[both] - b[both]) / np.maximum(np.abs(b[both]), 1e-6), initial=0.0))


@dataclass
class PopulationResult:
    n: int
    config: RunConfig      #: the RunConfig the users ran with (held input)
    columns: tuple         #: metric columns
    summary: Summary
    check: dict
    path: str


def run_population(config, spec: PopulationSpec, *, mujoco: bool = False, workers: int | None = None,
                   scheduler: str | None = None, on_rows=None, progress=None) -> PopulationResult:
    """Simulate spec.n users in chunks of spec.chunk; `on_rows(start, values, metrics, columns)`
    gets each chunk in order with the metric column names (e.g. to stream a CSV),
    `progress(done, total)` after each.
    Results depend on (config, spec) only: not on workers nor scheduler."""
    people = config.workout.get("drive") == "person"
    if config.device.mode != "rigid" and not people:
        raise ParameterError("study population is for the rigid mode (mode = rigid), or for "
                             "people (drive = person, mode = strap)")
    if not people:
        config = dataclasses.replace(config, sim=config.sim.replace(input="held"))
    if config.workout.get("profile") == "csv" and "amplitude" in spec.keys:
        raise ParameterError("[population] amplitude: profile = csv takes its torque from the file")
    user_profile(config.workout, spec, 0)  # bad parameters fail here, before any worker starts
    tasks = [ChunkTask(config, spec, a, min(a + spec.chunk, spec.n), mujoco)
             for a in range(0, spec.n, spec.chunk)]
    sample = check_indices(spec.n, spec.check_users)
    kept, summary, columns = {}, None, ()
    for task, (values, rows) in zip(tasks, ordered_map(run_chunk, tasks, workers=workers, scheduler=scheduler)):
        if summary is None:
            columns = PERSON_COLUMNS if people else metric_columns(
                (rows.shape[1] - len(SESSION_METRICS)) // len(REP_METRICS))
            summary = Summary(columns)
        summary.add(rows)
        kept.update({i: rows[i - task.start] for i in sample if task.start <= i < task.stop})
        if on_rows is not None:
            on_rows(task.start, values, rows, columns)
        if progress is not None:
            progress(task.stop, spec.n)
    assert summary is not None  # n ≥ 1: at least one task ran
    if people:  # every person ran in MuJoCo's simulate: nothing to cross-check
        check = {"users": [], "passed": True, "integrator": config.sim.integrator,
                 "max_omega_difference": 0.0, "max_run_metric_difference": 0.0,
                 "note": "drive = person: every user ran in MuJoCo's simulate"}
        return PopulationResult(spec.n, config, columns, summary, check, "mujoco people")
    check = cross_check(config, spec, sample, kept)
    return PopulationResult(spec.n, config, columns, summary, check,
                            "mujoco" if mujoco else "fast")


def load_population(path=None, assignments=()) -> tuple:
    """(RunConfig, PopulationSpec) from a TOML file with [device], [workout], [simulation]
    and [population] tables, then ``--set`` assignments (which reach the first three)."""
    from ..config import build_config, config_tables

    tables = config_tables(path, assignments, extra=("population",))
    population = tables.pop("population", None)
    return build_config(tables), PopulationSpec.parse(population)
