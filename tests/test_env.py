"""The dm_control environment: dm_env contract, determinism, specs, accessors, physics, render."""

# flywheel_mj first: importing it sets MUJOCO_GL (a value already set is kept; else egl, then
# osmesa, whichever loads) before anything imports mujoco, so physics.render works offscreen.
import flywheel_mj  # noqa: F401  isort: skip

import pickle
import unittest

import mujoco
import numpy as np
import pytest
from dm_control.rl import control
from dm_env import test_utils

from flywheel_mj import env
from flywheel_mj.driver import simulate
from flywheel_mj.env import FlywheelPhysics, YoyoPhysics
from flywheel_mj.model import build_spec
from flywheel_mj.params import Device, ParameterError, Simulation

STRAP = Device(mode="strap")
#: A short strap (turnaround after ~0.2 s at full force), for episodes of a few dozen steps.
SHORT_STRAP = Device(mode="strap", strap_length=0.1)
RIGID_TASKS = [name for name, cls in env.TASKS.items() if cls.MODE == "rigid"]

#: Short protocols that pass through every phase and end an episode within ~50 steps.
SHORT = {
    "hold_speed": dict(environment_kwargs={"time_limit": 0.5}),
    "target_power": dict(reps=2, rep_duration=0.1, rest=0.05),
    "workout": dict(reps=2, concentric_duration=0.1, eccentric_duration=0.1, rest=0.05),
    "yoyo_workout": dict(device=SHORT_STRAP, environment_kwargs={"time_limit": 0.5}),
}


def short_env(task, *, random=0, **extra):
    kwargs = {**SHORT[task], **extra}
    return env.load(task, random=random, **kwargs)


def random_actions(environment, n, seed=0):
    spec = environment.action_spec()
    rng = np.random.RandomState(seed)
    return [rng.uniform(spec.minimum, spec.maximum) for _ in range(n)]


def _mixin_case(task, **extra):
    class Case(test_utils.EnvironmentTestMixin, unittest.TestCase):
        def make_object_under_test(self):
            return short_env(task, **extra)

        def make_action_sequence(self):  # long enough to end two episodes
            yield from random_actions(self.environment, 130, seed=1)

    Case.__name__ = Case.__qualname__ = f"Test{task.title().replace('_', '')}Mixin"
    return Case


TestHoldSpeedMixin = _mixin_case("hold_speed")
TestTargetPowerMixin = _mixin_case("target_power")
TestWorkoutMixin = _mixin_case("workout")
TestFlatWorkoutMixin = _mixin_case("workout", environment_kwargs={"flat_observation": True})
TestFlatWorkoutMixin.__name__ = "TestFlatWorkoutMixin"
TestYoyoWorkoutMixin = _mixin_case("yoyo_workout")
TestFlatYoyoWorkoutMixin = _mixin_case(
    "yoyo_workout", environment_kwargs={"time_limit": 0.5, "flat_observation": True})
TestFlatYoyoWorkoutMixin.__name__ = "TestFlatYoyoWorkoutMixin"


def rollout(environment, actions):
    """Observations and rewards of one episode under `actions` (repeating the last)."""
    step = environment.reset()
    obs, rewards, k = [step.observation], [], 0
    while not step.last():
        step = environment.step(actions[min(k, len(actions) - 1)])
        obs.append(step.observation)
        rewards.append(step.reward)
        k += 1
    return obs, np.array(rewards)


@pytest.mark.parametrize("task", list(env.TASKS))
def test_same_seed_gives_identical_episodes(task):
    a, b = short_env(task, random=42), short_env(task, random=42)
    actions = random_actions(a, 60, seed=3)
    obs_a, rew_a = rollout(a, actions)
    obs_b, rew_b = rollout(b, actions)
    np.testing.assert_array_equal(rew_a, rew_b)
    assert len(obs_a) == len(obs_b)
    for x, y in zip(obs_a, obs_b):
        for name in x:
            np.testing.assert_array_equal(x[name], y[name])


def test_different_seeds_give_different_starts():
    starts = {float(env.load("hold_speed", random=s).reset().observation["wheel_velocity"][0])
              for s in range(5)}
    assert len(starts) == 5


@pytest.mark.parametrize("task", list(env.TASKS))
@pytest.mark.parametrize("flat", [False, True])
def test_observations_match_their_specs_and_are_finite(task, flat):
    environment = short_env(task, environment_kwargs={**SHORT[task].get("environment_kwargs", {}),
                                                      "flat_observation": flat})
    spec = environment.observation_spec()
    spec_bound = environment.action_spec()
    extreme = [spec_bound.maximum, spec_bound.minimum] * 40  # the hardest inputs in range
    obs, rewards = rollout(environment, extreme)
    for o in obs:
        assert list(o) == list(spec)
        for name, value in o.items():
            spec[name].validate(value)  # shape and dtype
            assert value.dtype == np.float64 and np.all(np.isfinite(value)), name
    assert np.all(np.isfinite(rewards)) and np.all((rewards >= 0) & (rewards <= 1))


@pytest.mark.parametrize("task", RIGID_TASKS)
def test_action_is_the_user_torque_within_its_range(task):
    environment = env.load(task, max_torque=7.5)
    spec = environment.action_spec()
    assert spec.shape == (1,) and spec.name == "user_torque"
    np.testing.assert_array_equal(spec.minimum, [-7.5])
    np.testing.assert_array_equal(spec.maximum, [7.5])
    environment.reset()
    environment.step([100.0])  # clipped to the spec
    assert environment.physics.user_torque() == 7.5


def test_timesteps_and_time_limit():
    environment = env.load("hold_speed", environment_kwargs={"time_limit": 0.3})
    assert environment.physics.timestep() == pytest.approx(1e-3)
    assert environment.control_timestep() == pytest.approx(0.01)
    _, rewards = rollout(environment, [[0.0]])
    assert len(rewards) == 30
    assert environment.physics.data.time == pytest.approx(0.3)
    assert env.load("workout").task.default_time_limit() == pytest.approx(15.0)


def test_accessors_agree_with_raw_mujoco_data():
    device = Device(inertia=0.25, damping=0.05, friction=0.03)
    environment = env.load("hold_speed", device=device, random=5)
    environment.reset()
    for _ in range(7):
        environment.step([3.0])
    physics = environment.physics
    m, d = physics.model.ptr, physics.data.ptr
    dof, qadr = m.joint("hinge").dofadr[0], m.joint("hinge").qposadr[0]
    tau = d.actuator_force[m.actuator("user_torque").id]
    assert physics.omega() == d.qvel[dof]
    assert physics.theta() == d.qpos[qadr]
    assert physics.user_torque() == tau == 3.0
    assert physics.power() == pytest.approx(tau * d.qvel[dof], rel=1e-15)
    assert physics.wheel_inertia() == pytest.approx(device.inertia, rel=1e-12)
    assert physics.kinetic_energy() == pytest.approx(0.5 * device.inertia * d.qvel[dof] ** 2, rel=1e-12)
    assert physics.strap_tension() == 0.0 and physics.handle_position() == 0.0  # rigid mode


def test_strap_accessors_read_the_strap_plugin_sensors():
    """In a strap-mode model at rest on the home side, T = max(0, k·s + c·ṡ) with s = x (the
    strap is just taut at home) and ṡ = v: the accessors read the plugin's sensors."""
    device = STRAP
    physics = FlywheelPhysics.from_device(device)
    for x, v in [(0.01, 0.1), (0.002, -0.3), (-0.01, 0.0)]:
        with physics.reset_context():
            physics.named.data.qpos["handle_slide"] = x
            physics.named.data.qvel["handle_slide"] = v
        expected = max(0.0, device.strap_stiffness * x + device.strap_damping * v)
        assert physics.strap_stretch() == x and physics.strap_stretch_rate() == v
        assert physics.strap_tension() == pytest.approx(expected, rel=1e-15, abs=0.0)
        assert physics.strap_torque() == pytest.approx(device.pulley_radius * expected, rel=1e-15)


def test_constant_torque_follows_the_closed_form():
    """ω(t) = ω∞ + (ω0 − ω∞)·exp(−b t/I), ω∞ = (τ − τ_c)/b, while the wheel slips forward."""
    device, tau = Device(), 2.0
    environment = env.load("hold_speed", device=device, random=11,
                           environment_kwargs={"time_limit": 2.0})
    step = environment.reset()
    omega0 = float(step.observation["wheel_velocity"][0])
    times, omegas = [], []
    while not step.last():
        step = environment.step([tau])
        times.append(environment.physics.data.time)
        omegas.append(environment.physics.omega())
    b, inertia = device.damping, device.inertia
    w_inf = (tau - device.friction) / b
    expected = w_inf + (omega0 - w_inf) * np.exp(-b * np.array(times) / inertia)
    # RK4 (h = 1 ms) on an exponential of rate b/I: (b·h/I)⁵/120 per step, nothing; what is
    # left is the round-off of 2000 steps, at most 2000·ε = 4.4e-13 relative (measured 4.8e-14)
    np.testing.assert_allclose(omegas, expected, rtol=1e-11)


def test_target_power_rewards_rep_ends_and_accounts_the_work():
    environment = env.load("target_power", reps=2, rep_duration=0.5, rest=0.2, random=0)
    step = environment.reset()
    physics = environment.physics
    theta_start = physics.theta()
    rewards, means = [], []
    while not step.last():
        step = environment.step([2.0])
        rewards.append(step.reward)
        means.append(float(step.observation["rep_mean_power"][0]))
        if len(rewards) == 50:  # the first rep's last control step
            exact = 2.0 * (physics.theta() - theta_start) / 0.5  # τ·Δθ / T, W
            assert means[-1] == pytest.approx(exact, rel=1e-12)
        if 50 < len(rewards) <= 70:  # rest: the action is ignored, torque 0
            assert physics.user_torque() == 0.0
    nonzero = [k + 1 for k, r in enumerate(rewards) if r > 0]
    assert set(nonzero) <= {50, 120} and len(rewards) == 140


def test_workout_phases_and_eccentric_reference():
    environment = env.load("workout", reps=1, concentric_duration=0.5, eccentric_duration=0.5,
                           rest=0.2, random=0)
    step = environment.reset()
    seen = []
    while not step.last():
        phase = env.PHASES[int(np.argmax(step.observation["phase"]))]
        action = 8.0 if phase == "concentric" else -8.0
        step = environment.step([action])
        seen.append((phase, environment.physics.user_torque(),
                     float(step.observation["reference_velocity"][0])))
    kinds = [p for p, _, _ in seen]
    assert kinds == ["concentric"] * 50 + ["eccentric"] * 50 + ["rest"] * 20
    assert all(t == 0.0 for p, t, _ in seen if p == "rest")
    refs = [r for p, _, r in seen[50:99]]
    assert refs[0] > 0 and np.all(np.diff(refs) < 0)  # a linear stop toward 0


def test_unknown_task_option_or_kwarg_lists_the_valid_ones():
    with pytest.raises(ParameterError, match="valid tasks: hold_speed, target_power, workout, yoyo_workout"):
        env.load("sprint")
    with pytest.raises(ParameterError, match=r"unknown option\(s\) speed .*valid options: .*target_speed"):
        env.load("hold_speed", speed=3.0)
    with pytest.raises(ParameterError, match="valid: time_limit, control_timestep, flat_observation"):
        env.load("hold_speed", environment_kwargs={"n_sub_steps": 3})
    with pytest.raises(ParameterError, match="target_power must be finite and in"):
        env.load("target_power", target_power=-5.0)
    with pytest.raises(ParameterError, match="multiple of the physics timestep"):
        env.load("hold_speed", environment_kwargs={"control_timestep": 0.0015})
    with pytest.raises(ParameterError, match="reps must be an integer"):
        env.load("workout", reps=0)


def test_render_returns_a_frame_that_changes_as_the_wheel_turns():
    environment = env.load("hold_speed", random=0)
    environment.reset()
    try:
        first = environment.physics.render(height=120, width=160, camera_id="front")
    except Exception as err:  # no offscreen GL context on this machine
        pytest.skip(f"no offscreen OpenGL ({type(err).__name__}: {err}); set MUJOCO_GL=egl or osmesa")
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8
    assert first.std() > 5.0 and len(np.unique(first.reshape(-1, 3), axis=0)) > 50  # not blank
    for _ in range(15):
        environment.step([10.0])
    later = environment.physics.render(height=120, width=160, camera_id="front")
    assert np.abs(later.astype(int) - first.astype(int)).sum() > 0  # the marker moved


# -- the strap-mode task: yoyo_workout ------------------------------------------------------

def yoyo_episode(environment, policy):
    """Run an episode with `policy(step) -> force`; per step: (phase before, force, Δx, step)."""
    step = environment.reset()
    physics, rows = environment.physics, []
    while not step.last():
        phase = env.STRAP_PHASES[int(np.argmax(step.observation["phase"]))]
        force, x0 = policy(step), physics.handle_position()
        step = environment.step([force])
        rows.append((phase, physics.user_force(), physics.handle_position() - x0, step))
    return rows


def test_yoyo_action_is_the_handle_force_within_its_range():
    environment = env.load("yoyo_workout", max_force=25.0)
    spec = environment.action_spec()
    assert spec.shape == (1,) and spec.name == "user_force"
    np.testing.assert_array_equal(spec.minimum, [-25.0])
    np.testing.assert_array_equal(spec.maximum, [25.0])
    assert env.load("yoyo_workout").action_spec().maximum[0] == 60.0  # default
    environment.reset()
    environment.step([100.0])  # clipped to the spec
    assert environment.physics.user_force() == 25.0
    assert environment.physics.user_torque() == 0.0


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_yoyo_env_is_simulate_in_strap_mode_with_held_input(integrator):
    """A fixed force sequence: the env's states equal `simulate`'s (strap mode, held input,
    same dt and integrator) at every control step, to round-off (measured: bit for bit).

    The sequence pulls through the anchor's half turn (both joins), brakes harder than it
    pulled (a yo-yo braked with the pulling force comes back fully wound: the episode would
    end on the housing), and ends with a random phase; measured, the strap stays 7 cm out."""
    rng = np.random.RandomState(7)
    forces = np.concatenate([np.full(45, 45.0), rng.uniform(50.0, 60.0, 35), rng.uniform(-20.0, 60.0, 20)])
    n, h, sub = len(forces), 1e-3, 10

    def env_states():
        environment = env.load("yoyo_workout", random=0, start_payout=0.0, integrator=integrator,
                               environment_kwargs={"time_limit": n * 0.01})
        physics = environment.physics
        step, states = environment.reset(), []
        for k in range(n + 1):
            states.append([physics.theta(), physics.omega(), physics.handle_position(),
                           physics.handle_velocity(), physics.strap_tension()])
            if step.last():
                break
            step = environment.step([forces[k]])
        return np.array(states)

    def profile(t):  # the held force of each control step, at the physics steps' times
        return forces[np.minimum(np.rint(np.asarray(t) / h).astype(int) // sub, n - 1)]

    ours = env_states()
    assert len(ours) == n + 1  # the whole sequence, no early termination
    # the environment steps the model as it is: MuJoCo's fixed step (events = off)
    traj = simulate(STRAP, profile, Simulation(dt=h, t_end=n * 0.01, input="held", events="off",
                                               integrator=integrator))
    idx = np.arange(n + 1) * sub
    theirs = np.column_stack([traj.theta[idx], traj.omega[idx], traj.x[idx], traj.v[idx],
                              traj.tension[idx]])
    assert traj.theta.max() > STRAP.turnaround_angle + np.pi  # through the anchor's half turn
    np.testing.assert_array_equal(ours, theirs)


def test_yoyo_accessors_follow_the_strap_geometry():
    """Through the anchor's half turn: (p, p′) = `PulleyGeometry.payout(θ)`, ṗ = p′·ω,
    s = x − p, ṡ = v − p′·ω, T = max(0, k·s + c·ṡ), torque p′·T, power F·v, the side
    −sign(p′), at every control step. The plugin evaluates the same law in C: p to a few
    ulps of L, p′ = r0·cos u to a few ulps of r0 (libm's cos against numpy's)."""
    environment = env.load("yoyo_workout", random=3)
    environment.reset()
    physics, sides = environment.physics, set()
    k_s, c_s, length, r0 = STRAP.strap_stiffness, STRAP.strap_damping, STRAP.strap_length, STRAP.pulley_radius
    geometry, eps = STRAP.geometry, np.finfo(float).eps
    for k in range(80):  # through the half turn and into the eccentric phase
        environment.step([60.0 if k < 42 else 45.0])
        theta, omega = physics.theta(), physics.omega()
        x, v = physics.handle_position(), physics.handle_velocity()
        p, p1, _ = (float(a) for a in geometry.payout(theta))
        sigma = -1.0 if p1 > 0.0 else 1.0
        s, sdot = x - p, v - p1 * omega
        assert physics.strap_side() == sigma
        assert physics.strap_lever_arm() == pytest.approx(p1, rel=0, abs=4 * eps * r0)
        assert physics.paid_out() == pytest.approx(p, rel=0, abs=8 * eps * length)
        assert physics.paid_out_rate() == pytest.approx(p1 * omega, rel=0, abs=4 * eps * r0 * abs(omega))
        assert physics.strap_stretch() == pytest.approx(s, rel=0, abs=16 * eps * length)
        assert physics.strap_stretch_rate() == pytest.approx(sdot, rel=1e-13, abs=1e-13)
        # k·s + c·ṡ from the bounds above: k·16εL + c·1e-13 and 1e-13 relative (measured: equal)
        assert physics.strap_tension() == pytest.approx(max(0.0, k_s * s + c_s * sdot), rel=1e-13,
                                                        abs=k_s * 16 * eps * length + c_s * 1e-13)
        assert physics.strap_torque() == pytest.approx(physics.strap_lever_arm() * physics.strap_tension(),
                                                       rel=1e-15, abs=0)
        assert physics.power() == physics.user_force() * v
        sides.add(sigma)
    assert sides == {-1.0, 1.0}


def test_yoyo_phases_rewards_and_reps():
    """Full force throughout: concentric up to the turnaround, eccentric while the wheel
    rewinds the strap, and the rep ends when the wheel stops; rewards follow the formulas."""
    environment = env.load("yoyo_workout", random=0, reps=2, concentric_power=40.0,
                           eccentric_ratio=0.9)
    task, physics = environment.task, environment.physics
    rows = yoyo_episode(environment, lambda step: 60.0)
    kinds = [r[0] for r in rows]
    n_con = kinds.index("eccentric")
    n_ecc = kinds.index("concentric", n_con) - n_con
    # 60 N on the effective mass m + I/r0² = 12.7 kg pays out L = 0.4 m in √(2L·12.7/60) =
    # 0.41 s; the anchor's half turn (π rad at ~16 rad/s) adds ~0.1 s before p′ turns
    # negative: ~51 steps out, ~46 back (the same law braking at 60 N, less the losses)
    assert 45 < n_con < 57 and 35 < n_ecc < 57
    assert kinds[:n_con] == ["concentric"] * n_con
    assert kinds[n_con:n_con + n_ecc] == ["eccentric"] * n_ecc
    # Two reps done → terminal with discount 1; reps_left counts down.
    last = rows[-1][3]
    assert last.discount == 1.0 and len(task.completed_reps) == 2
    assert last.observation["reps_left"][0] == 0.0
    assert rows[n_con + n_ecc][3].observation["reps_left"][0] == 1.0
    # The second rep pays out with the wheel turning the other way; the third would again.
    start = n_con + n_ecc
    second = rows[start:kinds.index("eccentric", start)]
    assert all(r[3].observation["wheel_velocity"][0] < 0 for r in second)
    assert physics.omega() > 0 and physics.paid_out() > 0
    # Rewards, recomputed from the held force and the handle's displacement.
    tol = env.tasks.tol
    con_work = con_time = 0.0
    for k, (kind, force, dx, step) in enumerate(rows[:n_con + n_ecc]):
        power = force * dx / 0.01
        if kind == "concentric":
            con_work, con_time = con_work + force * dx, con_time + 0.01
            expected = tol(power - 40.0, 4.0, 20.0)
        else:
            expected = tol(-power - 0.9 * con_work / con_time, 4.0, 20.0)
        assert step.reward == pytest.approx(expected, rel=1e-12, abs=1e-14), k   # 8.5e-14, 3e-15
    assert task.completed_reps[0][0] == pytest.approx(con_work / con_time, rel=1e-12)
    rewards = np.array([r[3].reward for r in rows])
    assert rewards[:n_con].max() > 0.9 and rewards[n_con:n_con + n_ecc].max() > 0.5


def test_a_power_tracking_controller_completes_the_yoyo_workout():
    """F = P*/v while the strap pays out, F = ρ·P̄_c/|v| while it rewinds (|v| ≥ 5 cm/s):
    three reps, no overrun, mean reward > 0.7 in each phase (measured 0.85 and 0.84)."""
    environment = env.load("yoyo_workout", random=0)
    rows = yoyo_episode(environment, lambda step: (
        30.0 / max(step.observation["handle_velocity"][0], 0.05) if step.observation["phase"][0]
        else step.observation["rep_concentric_power"][0] / max(-step.observation["handle_velocity"][0], 0.05)))
    assert rows[-1][3].discount == 1.0 and len(environment.task.completed_reps) == 3
    for kind in env.STRAP_PHASES:
        assert np.mean([r[3].reward for r in rows if r[0] == kind]) > 0.7
    for concentric, braking in environment.task.completed_reps:
        assert 0.8 < braking / concentric < 1.0  # the ratio falls short where v → 0


def test_yoyo_strap_overrun_terminates_with_discount_zero():
    """Too little braking: the wheel is still rewinding when the strap is fully wound."""
    environment = env.load("yoyo_workout", random=0)
    rows = yoyo_episode(environment, lambda step: 60.0 if step.observation["phase"][1] == 0.0
                        and step.observation["paid_out"][0] < 0.3 else 5.0)
    last = rows[-1][3]
    assert last.step_type == 2 and last.discount == 0.0 and last.reward == 0.0
    assert environment.physics.paid_out() < 0.0 and environment.physics.paid_out_rate() < 0.0
    assert environment.physics.data.time < 2.0


def test_no_callback_is_installed_by_the_environments():
    """The strap is an engine plugin: stepping, resetting and compiling leave MuJoCo's
    global callbacks empty, and a rigid environment stepped after a strap one follows its
    own physics only."""
    environment = env.load("yoyo_workout", random=0)
    physics = environment.physics
    environment.reset()
    for _ in range(5):
        environment.step([30.0])
        assert mujoco.get_mjcb_passive() is None and mujoco.get_mjcb_control() is None
    with physics.reset_context():
        physics.named.data.qvel["hinge"] = 1.0
    build_spec(STRAP).compile()
    # An exception inside MuJoCo's step (a velocity beyond mjMAXVAL → dm_control's PhysicsError).
    physics.data.qvel[0] = 1e11
    with pytest.raises(control.PhysicsError):
        environment.step([10.0])
    assert mujoco.get_mjcb_passive() is None and mujoco.get_mjcb_control() is None
    rigid = env.load("hold_speed", random=1)
    a = [rigid.reset()] + [rigid.step([2.0]) for _ in range(5)]
    rigid_again = env.load("hold_speed", random=1)
    b = [rigid_again.reset()] + [rigid_again.step([2.0]) for _ in range(5)]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.observation["wheel_velocity"], y.observation["wheel_velocity"])


def test_yoyo_physics_copy_and_pickle_keep_the_strap():
    environment = env.load("yoyo_workout", random=0)
    environment.reset()
    for _ in range(20):
        environment.step([60.0])
    physics = environment.physics
    for other in (physics.copy(), pickle.loads(pickle.dumps(physics))):
        assert other.pulley_radius() == physics.pulley_radius() == STRAP.pulley_radius
        assert other.strap_tension() == physics.strap_tension() > 0.0
        other.step(10)
    physics.step(10)
    assert other.omega() == physics.omega() and other.handle_position() == physics.handle_position()


def test_yoyo_bad_options():
    with pytest.raises(ParameterError, match=r"unknown option\(s\) max_torque .*valid options: .*max_force"):
        env.load("yoyo_workout", max_torque=5.0)
    with pytest.raises(ParameterError, match="needs a strap-mode device"):
        env.load("yoyo_workout", device=Device())
    with pytest.raises(ParameterError, match="start_payout = 0.5 m must be below"):
        env.load("yoyo_workout", start_payout=0.5)
    with pytest.raises(ParameterError, match="max_force must be finite and in"):
        env.load("yoyo_workout", max_force=0.0)
    with pytest.raises(ParameterError, match="reps must be an integer"):
        env.load("yoyo_workout", reps=1.5)
    with pytest.raises(ParameterError, match="strap mode only"):
        YoyoPhysics.from_device(Device())


def test_yoyo_render_draws_the_handle_moving():
    environment = env.load("yoyo_workout", random=0)
    environment.reset()
    try:
        first = environment.physics.render(height=120, width=160, camera_id="perspective")
    except Exception as err:  # no offscreen GL context on this machine
        pytest.skip(f"no offscreen OpenGL ({type(err).__name__}: {err}); set MUJOCO_GL=egl or osmesa")
    assert mujoco.get_mjcb_passive() is None
    for _ in range(30):
        environment.step([60.0])
    later = environment.physics.render(height=120, width=160, camera_id="perspective")
    assert first.shape == later.shape == (120, 160, 3)
    assert np.abs(later.astype(int) - first.astype(int)).sum() > 0


@pytest.mark.parametrize("extra", [{}, {"strap_thickness": 0.004}, {"wound_radius": 0.06}])
def test_yoyo_starts_taut_on_any_drum(extra):
    """The start pays out p₀ on the first wound side with the strap taut: x₀ = p(θ₀) to
    round-off, θ₀ the winding law's own inverse (on a strap that builds up or a cone the
    strap leaves the drum at R_w ≠ r0 near home, so θ₀ = p₀/r0 would start it off taut)."""
    device = Device(mode="strap", **extra)
    environment = env.load("yoyo_workout", random=5, start_payout=0.2, device=device)
    environment.reset()
    physics = environment.physics
    assert physics.geometry() == device.geometry
    p0 = physics.handle_position()
    assert 0.0 < p0 < 0.2
    assert physics.paid_out() == pytest.approx(p0, rel=0, abs=8 * np.finfo(float).eps * device.strap_length)
    assert physics.strap_stretch() == pytest.approx(0.0, abs=8 * np.finfo(float).eps * device.strap_length)
