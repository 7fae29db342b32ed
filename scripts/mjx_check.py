"""Can the device run under MJX on this machine? Measured, not assumed (not a test).

Needs ``mujoco-mjx`` and ``jax`` (not dependencies of flywheel-mj: ``pip install
mujoco-mjx jax``). Reports:

1. what `mujoco.mjx.put_model` says of the device as shipped (plugins);
2. the plugin-free rigid variant (`flywheel_mj.mjx_variant`): the seed workout, 8 s at
   dt = 1 ms, RK4, the torque held over each step, in MJX (float64, ``lax.scan`` over
   ``mjx.step``) against plain MuJoCo on the same variant, and the variant against
   `simulate` of the full device (held input);
3. the wall time of both, after JIT compilation.

Usage: python scripts/mjx_check.py
"""

from __future__ import annotations

import time

import mujoco
import numpy as np


def main() -> None:
    try:
        import jax
        import jax.numpy as jp
        from mujoco import mjx
    except ImportError as err:
        raise SystemExit(f"mjx_check: needs mujoco-mjx and jax ({err}); pip install mujoco-mjx jax") from None
    jax.config.update("jax_enable_x64", True)
    import importlib.metadata as md

    from flywheel_mj import Device, Simulation, simulate
    from flywheel_mj.model import compile_model
    from flywheel_mj.mjx_variant import mjx_model
    from flywheel_mj.profiles import seed_workout

    print(f"mujoco {mujoco.__version__}, mujoco-mjx {md.version('mujoco-mjx')}, jax {jax.__version__}")
    try:
        mjx.put_model(compile_model(Device()))
        print("1. the device as shipped: mjx.put_model accepted it")
    except Exception as err:  # noqa: BLE001 - the message is the finding
        print(f"1. the device as shipped: mjx.put_model: {type(err).__name__}: {err}")

    device, sim = Device(), Simulation(input="held")
    m = mjx_model(device)
    m.opt.timestep = sim.dt
    dof, act = int(m.joint("hinge").dofadr[0]), int(m.actuator("user_torque").id)
    tau = seed_workout()(np.arange(sim.n_steps) * sim.dt)

    def plain():
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        out = np.empty(sim.n_steps)
        for k, u in enumerate(tau):
            d.ctrl[act] = u
            mujoco.mj_step(m, d)
            out[k] = d.qvel[dof]
        return out

    t0 = time.perf_counter()
    w_plain = plain()
    t_plain = time.perf_counter() - t0
    w_full = simulate(device, seed_workout(), sim).omega[1:]

    mx = mjx.put_model(m)
    dx0 = mjx.make_data(mx)

    def body(dx, u):
        dx_in = dx.replace(ctrl=dx.ctrl.at[act].set(u))
        dx = mjx.step(mx, dx_in)
        # mjx.step returns some integer fields as int64 where make_data made int32 (x64
        # mode), which lax.scan rejects: cast the carry back to its input types.
        dx = jax.tree.map(lambda new, old: new.astype(old.dtype), dx, dx_in)
        return dx, dx.qvel[dof]

    run = jax.jit(lambda d0, us: jax.lax.scan(body, d0, us)[1])
    us = jp.asarray(tau)
    t0 = time.perf_counter()
    jax.block_until_ready(run(dx0, us))
    t_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    w_mjx = np.asarray(jax.block_until_ready(run(dx0, us)))
    t_mjx = time.perf_counter() - t0
    scale = np.max(np.abs(w_full))
    print("2. the rigid variant (no plugins, no no-slip pass, motors), seed workout, held input:")
    print(f"   MJX (float64) vs plain MuJoCo on the variant: max|dw| = {np.max(np.abs(w_mjx - w_plain)):.2e} rad/s")
    print(f"   the variant vs simulate of the full device:    max|dw| = {np.max(np.abs(w_plain - w_full)):.2e} rad/s"
          f" (max|w| = {scale:.4f} rad/s)")
    print(f"3. wall time: plain mj_step loop {t_plain:.3f} s, MJX scan {t_mjx:.3f} s "
          f"(after {t_compile:.1f} s of compilation): MJX / plain = {t_mjx / t_plain:.1f}")


if __name__ == "__main__":
    main()
