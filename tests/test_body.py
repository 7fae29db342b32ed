"""The body on the device: IK accuracy, joint limits, inverse-dynamics statics, rendering."""

import numpy as np
import pytest

from flywheel_mj.params import Device, Simulation
from flywheel_mj.person import Person

DEVICE = Device(mode="strap", inertia=0.05, pulley_radius=0.015, strap_length=0.5, handle_mass=0.2,
                damping=0.01, friction=0.05, strap_stiffness=2e5, strap_damping=8000.0)


@pytest.fixture(scope="module")
def traj():
    from flywheel_mj.driver import simulate
    return simulate(DEVICE, Person(reps=1), Simulation(t_end=1.2))


@pytest.mark.parametrize("name", ["squat", "row", "knee_extension"])
def test_pose_follows_handle_feet_fixed_limits(traj, name):
    from flywheel_mj.body.pose import Poser
    from flywheel_mj.body.render import exercise_for
    ex = exercise_for(traj, name)
    poser, m = Poser(ex), ex.model
    xs = np.interp(np.arange(0, traj.t[-1], 1 / 30), traj.t, traj.x)
    hinge = (m.jnt_type == 3) & (m.jnt_limited == 1)
    lo, hi, adr = m.jnt_range[hinge, 0], m.jnt_range[hinge, 1], m.jnt_qposadr[hinge]
    for x in xs:
        q = poser.pose(x)
        err = poser.errors(q, x)
        # the IK converges to 1e-6 m (5 mm and 2 mm are what a clip needs): held to ten times
        # its tolerance (measured 1.4e-6 m and 8.1e-7 m)
        assert err.max() < 1e-5, (x, err)
        assert np.all(q[adr] >= lo - 1e-12) and np.all(q[adr] <= hi + 1e-12)


def test_the_knee_extension_pays_out_the_cam_s_arc(traj):
    """The lever's cam of radius R pays out R·Δφ of strap: the knees turn by x / R from the
    start of the range (the IK meets its targets to 1e-6 m on a 0.43 m shank: 1e-5 rad
    allows ten times that), the pelvis and the knees stay where they are, the ankles
    stay in the knees' sagittal planes."""
    import mujoco

    from flywheel_mj.body.pose import SWEEP, Poser
    from flywheel_mj.body.render import exercise_for
    ex = exercise_for(traj, "knee_extension")
    assert ex.cam_radius == pytest.approx(ex.x_top / SWEEP, rel=1e-15)
    poser, m = Poser(ex), ex.model
    d = mujoco.MjData(m)
    knee = [int(m.joint(j).qposadr[0]) for j in ("ltibiarx", "rtibiarx")]
    q0 = poser.pose(0.0)
    for x in np.linspace(0.0, ex.x_top, 7):
        q = poser.pose(float(x))
        # tibiarx is the knee's flexion: it falls as the knee extends
        assert np.allclose(q0[knee] - q[knee], x / ex.cam_radius, rtol=0, atol=1e-5), x
        assert np.allclose(q[:3], ex.pelvis, rtol=0, atol=1e-7)   # held by its task: 3.1e-9
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for sole, kn in (("lsole", "lknee"), ("rsole", "rknee")):
            # the ankles' circles in the knees' sagittal planes, to the IK's 1e-6 m (7.9e-8)
            assert abs(d.site_xpos[m.site(sole).id][1] - d.site_xpos[m.site(kn).id][1]) < 1e-6


@pytest.mark.parametrize("name", ["squat", "row", "knee_extension"])
def test_static_ground_reaction(traj, name):
    """Static pose, strap force T: the root residual = weight + the strap force's parts."""
    from flywheel_mj.body.loads import inverse
    from flywheel_mj.body.pose import Poser
    from flywheel_mj.body.render import exercise_for
    ex = exercise_for(traj, name)
    m = ex.model
    q = Poser(ex).pose(0.2)
    T = 1500.0
    zero = np.zeros(m.nv)
    _, res = inverse(ex, q, zero, zero, T)
    weight = float(m.body_subtreemass[0]) * 9.81
    import mujoco
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    if name == "squat":
        u = ex.centre - d.site_xpos[m.site("harness").id]
        u /= np.linalg.norm(u)
        pull = T * u
    elif name == "row":
        pull = T * np.array([-1.0, 0.0, 0.0])
    else:   # the lever's pad on each shin: T·R/(2ℓ) at the ankle, across the shank, backwards
        pull = np.zeros(3)
        for sole, kn in (("lsole", "lknee"), ("rsole", "rknee")):
            shank = d.site_xpos[m.site(sole).id] - d.site_xpos[m.site(kn).id]
            back = np.array([-shank[2], 0.0, shank[0]]) / np.linalg.norm(shank)   # −(ŷ × shank)/ℓ
            pull += 0.5 * T * ex.cam_radius / np.linalg.norm(shank) * back
    expected = np.array([0.0, 0.0, weight]) - pull
    # exact statics: round-off (measured 2e-16 relative)
    assert np.allclose(res[:3], expected, rtol=0, atol=1e-12 * np.linalg.norm(expected))


def test_the_lever_turns_each_knee_by_half_the_cam_s_torque(traj):
    """Static, in any pose: the strap's T on the cam (radius R) adds T·R/2 to each knee's
    extension torque against it, whatever the pose and the supports' split (the bench's
    edge pushes at the knee joint itself, with no arm about it); round-off of a 1e3 N m
    sum: 1e-9 relative."""
    from flywheel_mj.body.loads import inverse
    from flywheel_mj.body.pose import Poser
    from flywheel_mj.body.render import exercise_for
    ex = exercise_for(traj, "knee_extension")
    m, poser = ex.model, Poser(ex)
    zero = np.zeros(m.nv)
    dofs = [int(m.joint(j).dofadr[0]) for j in ("ltibiarx", "rtibiarx")]
    for x in (0.0, 0.3 * ex.x_top, ex.x_top):
        q = poser.pose(x)
        base, _ = inverse(ex, q, zero, zero, 0.0)
        for T in (500.0, 2000.0):
            tau, _ = inverse(ex, q, zero, zero, T)
            # the knee flexes with tibiarx > 0: the pad pushes it to flex, so the muscles'
            # torque is an extending one, −T·R/2 along tibiarx
            # round-off of a difference of ~1e3 N m sums (measured 5.7e-12 relative)
            assert np.allclose(tau[dofs] - base[dofs], -0.5 * T * ex.cam_radius, rtol=1e-10, atol=0), (x, T)


def test_render_body_differs_and_moves(traj):
    from flywheel_mj.render.frames import render_frames
    from flywheel_mj.body.render import body_model, exercise_for
    ex = exercise_for(traj, "squat")
    model = body_model(ex)
    # the same scene and camera without the body (its geoms made invisible), and with it posed
    hidden = body_model(ex)
    for g in range(hidden.ngeom):
        if hidden.body(hidden.geom_bodyid[g]).name.startswith("body-"):
            hidden.geom_rgba[g, 3] = 0.0
    plain = render_frames(traj, camera="body", width=80, height=60, fps=2, model=hidden)
    body = render_frames(traj, camera="body", width=80, height=60, fps=2, model=model, body="squat")
    assert np.abs(body.astype(int) - plain.astype(int)).sum() > 0
    # the body's pixels (where the two differ) move with the handle: their mean height changes
    x = np.interp(np.arange(len(body)) / 2, traj.t, traj.x)
    rows = []
    for a, b in zip(body, plain):
        mask = np.abs(a.astype(int) - b.astype(int)).sum(axis=2) > 30
        rows.append(np.nonzero(mask)[0].min())   # the top of the head, px from the top
    lo, hi = int(np.argmin(x)), int(np.argmax(x))
    assert rows[hi] < rows[lo] - 2   # higher in the image when the handle is out (standing)


def test_bad_body_one_line():
    from flywheel_mj.body.pose import check_exercise
    from flywheel_mj.errors import ParameterError
    with pytest.raises(ParameterError, match="body must be one of"):
        check_exercise("deadlift")


def test_render_with_a_body_writes_the_joint_loads(tmp_path, capsys):
    """`render --set body=squat`: the clip, the per-rep joint loads in summary.json and the
    printed table, and their figure; one completed rep at 5 fps, 160×120."""
    import json

    from flywheel_mj.cli import main
    out = tmp_path / "out"
    sets = ["mode=strap", "drive=person", "inertia=0.05", "pulley_radius=0.015", "strap_length=0.5",
            "handle_mass=0.2", "strap_stiffness=2e5", "strap_damping=8000", "reps=1", "t_end=1.5",
            "body=squat"]
    argv = ["render", "--width", "160", "--height", "120", "--fps", "5", "--out", str(out)]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    (rep,) = summary["joint_loads"]["reps"]
    assert rep["knee_mean_torque"] > 0 and rep["mean_grf"] > 700.0  # at least the body's weight
    assert (out / "joint_loads.png").is_file() and "joint_loads.png" in summary["files"]
    assert "knee peak / mean (N m)" in capsys.readouterr().out


@pytest.mark.parametrize("sets,needle", [(["body=bench"], "body must be one of none, knee_extension, row, squat"),
                                         (["body=squat"], "needs mode = strap")])
def test_bad_body_is_one_line_exit_2(tmp_path, capsys, sets, needle):
    from flywheel_mj.cli import main
    argv = ["render", "--out", str(tmp_path / "o")]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and not (tmp_path / "o").exists()


def test_the_clip_draws_the_persons_exercise():
    """With drive = person and no body key the clip poses the exercise (squat, row, knee
    extension; the bare force: none); a body that contradicts the exercise is refused."""
    from flywheel_mj.config import load_config
    from flywheel_mj.params import ParameterError
    from flywheel_mj.workout import clip_body
    base = ["mode=strap", "drive=person"]
    assert clip_body(load_config(None, base).workout) == "squat"
    assert clip_body(load_config(None, [*base, "exercise=row"]).workout) == "row"
    assert clip_body(load_config(None, [*base, "exercise=knee_extension"]).workout) == "knee_extension"
    assert clip_body(load_config(None, [*base, "exercise=none"]).workout) == "none"
    assert clip_body(load_config(None, [*base, "body=none"]).workout) == "none"
    assert clip_body(load_config(None, ["mode=strap", "body=row"]).workout) == "row"
    with pytest.raises(ParameterError, match="body = row but the person's exercise is squat"):
        load_config(None, [*base, "body=row"])


def test_the_knee_extension_clip_swings_the_feet_up(traj):
    """The body's pixels (where the clip differs from the same scene with the body hidden)
    reach lower when the knees are flexed (x = 0) than when they are extended (x_top)."""
    from flywheel_mj.body.render import body_model, exercise_for
    from flywheel_mj.render.frames import render_frames
    ex = exercise_for(traj, "knee_extension")
    hidden = body_model(ex)
    for g in range(hidden.ngeom):
        if hidden.body(hidden.geom_bodyid[g]).name.startswith("body-"):
            hidden.geom_rgba[g, 3] = 0.0
    plain = render_frames(traj, camera="body", width=160, height=120, fps=5, model=hidden)
    body = render_frames(traj, camera="body", width=160, height=120, fps=5, model=body_model(ex),
                         body="knee_extension")
    x = np.interp(np.arange(len(body)) / 5, traj.t, traj.x)
    bottom = [np.nonzero(np.abs(a.astype(int) - b.astype(int)).sum(axis=2) > 30)[0].max()
              for a, b in zip(body, plain)]
    lo, hi = int(np.argmin(x)), int(np.argmax(x))
    # px from the top: the feet higher when extended (measured 14 px at 160×120, x from 0
    # to 0.475 m of the 0.56 m range)
    assert bottom[hi] < bottom[lo] - 5


def test_a_body_that_cannot_follow_the_run_is_warned_of(traj):
    """A range the legs cannot give (a 1.5 m squat) is said in one warning, with the miss;
    the run's own range (0.56 m) is followed by every exercise to the IK's 1e-6 m (1e-5
    allows the continuation's last steps), silently."""
    import warnings

    from flywheel_mj.body.humanoid import Body
    from flywheel_mj.body.pose import REACH_TOLERANCE, Exercise, check_reach
    from flywheel_mj.errors import FlywheelWarning
    with pytest.warns(FlywheelWarning, match=r"body = squat cannot follow this run's handle: at x = 0 m "
                                             r"the pose misses its targets by \d+ mm"):
        assert check_reach(Exercise("squat", traj.device, Body(), 1.5)) > REACH_TOLERANCE
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in ("squat", "row", "knee_extension"):
            assert check_reach(Exercise(name, traj.device, Body(), float(np.max(traj.x)))) < 1e-5
