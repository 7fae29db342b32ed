"""Rendering: frames, videos, the pixel check of the wheel angle, argument checks."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from flywheel_mj.render.gl import RenderUnavailable, require_backend, select_backend

select_backend()
try:
    BACKEND = require_backend()
except RenderUnavailable as err:  # pragma: no cover (depends on the machine)
    pytest.skip(f"no OpenGL backend for offscreen rendering: {err}", allow_module_level=True)

from flywheel_mj.driver import simulate  # noqa: E402
from flywheel_mj.model import compile_model  # noqa: E402
from flywheel_mj.params import ParameterError, Simulation  # noqa: E402
from flywheel_mj.profiles import PulseTrain, SinePulse, zero_profile  # noqa: E402
from flywheel_mj.render import (check_video, frame_times, probe_video, read_video,  # noqa: E402
                                render_frames, write_video)
from flywheel_mj.render.check import MarkerPlane, compare  # noqa: E402
from flywheel_mj.render.overlay import Overlay  # noqa: E402

SMALL = {"width": 160, "height": 120}


@pytest.fixture(scope="module")
def seed():
    return simulate()


@pytest.fixture(scope="module")
def seed_video(demo_run):
    """The seed clip as the package writes it: 640×480, 30 fps, MP4, with the overlay
    (`flywheel-mj demo`'s, written once per session)."""
    return demo_run[0] / "workout.mp4"


def test_frames_are_not_blank_and_follow_the_wheel(seed):
    frames = render_frames(seed, fps=2, **SMALL)
    assert frames.shape == (17, 120, 160, 3) and frames.dtype == np.uint8
    assert all(f.std() > 10 for f in frames)
    diffs = [np.abs(a.astype(int) - b).mean() for a, b in zip(frames[1:], frames[:-1])]
    assert min(diffs[2:]) > 0.1  # the wheel turns between every pair of frames after 1 s


def test_wheel_held_still_gives_identical_frames():
    still = simulate(profile=zero_profile(), sim=Simulation(t_end=1.0))
    frames = render_frames(still, fps=5, **SMALL)
    assert len(frames) == 6
    assert all(np.array_equal(f, frames[0]) for f in frames[1:])


def test_frame_count_and_times(seed):
    times = frame_times(seed, 7)
    assert len(times) == math.floor(8.0 * 7) + 1 and times[0] == 0.0
    assert times[-1] <= seed.t[-1]


def test_free_camera_and_other_cameras_render(seed):
    free = render_frames(seed, camera=None, fps=0.25, **SMALL)
    top = render_frames(seed, camera="top", fps=0.25, **SMALL)
    front = render_frames(seed, camera="front", fps=0.25, **SMALL)
    assert free.shape == top.shape == front.shape == (3, 120, 160, 3)
    assert not np.array_equal(free, front) and not np.array_equal(top, front)


def test_mp4_decodes_to_expected_count_size_and_duration(seed_video):
    frames, fps = read_video(seed_video)
    info = probe_video(seed_video)
    assert frames.shape == (241, 480, 640, 3)
    assert fps == pytest.approx(30.0)
    assert (info.codec, info.width, info.height) == ("h264", 640, 480)
    assert info.duration == pytest.approx(241 / 30, abs=1 / 30)
    mask = os.umask(0o022)
    os.umask(mask)
    assert os.stat(seed_video).st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's 0600


def test_angle_check_passes_for_the_seed_clip(seed, seed_video):
    result = check_video(seed_video, seed)
    print(result.summary())
    assert result.passed, result.summary()
    assert result.n_frames == 241 and result.n_missing == 0 and not result.ambiguous
    assert result.max_error_deg < 2.0 and result.rms_error_deg < 1.0


def test_angle_check_fails_against_another_workout(seed_video):
    other = simulate(profile=PulseTrain(SinePulse(1.6, 2.0), (0.0, 2.5, 5.0)))
    result = check_video(seed_video, other)
    assert not result.passed and result.max_error_deg > 10


def test_unwrap_ambiguity_is_reported_not_guessed():
    fps = 30.0
    t = np.arange(20) / fps
    theta = 120.0 * t  # 4 rad per frame: more than half a turn
    measured = (theta + math.pi) % (2 * math.pi) - math.pi
    result = compare(measured, theta, fps=fps)
    assert result.ambiguous and "AMBIGUOUS" in result.summary()
    assert result.max_error_deg < 1e-6
    slow = compare((0.3 * t + math.pi) % (2 * math.pi) - math.pi, 0.3 * t + 4 * math.pi, fps=fps)
    assert not slow.ambiguous and slow.passed  # whole turns of offset at t = 0 are aligned


def test_fast_spin_video_is_flagged_ambiguous(tmp_path):
    spin = simulate(profile=zero_profile(), sim=Simulation(t_end=0.4, omega0=150.0))
    path = write_video(spin, tmp_path / "spin.mp4", fps=10, progress=False, **SMALL)
    result = check_video(path, spin)
    assert result.ambiguous and "AMBIGUOUS" in result.summary()


def test_overlay_stays_clear_of_the_wheel(seed):
    model = compile_model()
    for width, height in ((640, 480), (320, 240), (1280, 720), (1920, 1080)):
        plane = MarkerPlane(model, seed, width=width, height=height)
        rows, cols = plane.window
        overlay = Overlay(seed, frame_times(seed, 30), width, height)
        for x0, y0, x1, y1 in overlay.boxes():
            assert x1 <= cols.start or x0 >= cols.stop or y1 <= rows.start or y0 >= rows.stop


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_interrupted_write_leaves_no_file(seed, tmp_path, error):
    calls = []

    def progress(done, total):
        calls.append(done)
        if done == 5:
            raise error("stop")

    with pytest.raises(error):
        write_video(seed, tmp_path / "cut.mp4", progress=progress, **SMALL)
    assert calls == [1, 2, 3, 4, 5]
    assert os.listdir(tmp_path) == []
    (tmp_path / "old.mp4").write_bytes(b"previous")
    with pytest.raises(error):
        write_video(seed, tmp_path / "old.mp4", progress=progress, **SMALL)
    assert os.listdir(tmp_path) == ["old.mp4"]
    assert (tmp_path / "old.mp4").read_bytes() == b"previous"


def test_gif(tmp_path):
    short = simulate(sim=Simulation(t_end=1.0))
    path = write_video(short, tmp_path / "clip.gif", fps=5, progress=False, **SMALL)
    frames, fps = read_video(path)
    assert frames.shape == (6, 120, 160, 3) and fps == pytest.approx(5.0)


@pytest.mark.parametrize("kwargs, words", [
    ({"camera": "side"}, ["camera", "front", "perspective", "top", "free"]),
    ({"width": 4000}, ["width", "1920"]),
    ({"height": 2000}, ["height", "1080"]),
    ({"width": 0}, ["width"]),
    ({"fps": 0}, ["fps"]),
    ({"fps": -5}, ["fps"]),
    ({"fps": float("nan")}, ["fps"]),
])
def test_bad_arguments_raise_parameter_error(seed, tmp_path, kwargs, words):
    with pytest.raises(ParameterError) as info:
        render_frames(seed, **kwargs)
    assert all(w in str(info.value) for w in words)
    with pytest.raises(ParameterError):
        write_video(seed, tmp_path / "x.mp4", progress=False, **kwargs)
    assert os.listdir(tmp_path) == []


def test_bad_destinations_raise_before_rendering(seed, tmp_path, monkeypatch):
    calls = []
    for path in (tmp_path / "missing" / "x.mp4", tmp_path / "x.avi"):
        with pytest.raises(ParameterError):
            write_video(seed, path, progress=lambda d, n: calls.append(d))
    with pytest.raises(ParameterError, match="even"):
        write_video(seed, tmp_path / "x.mp4", width=161, height=120, progress=False)
    locked = tmp_path / "locked"
    locked.mkdir()
    if os.geteuid() != 0:
        locked.chmod(0o500)
    else:  # root writes anywhere: make the temporary file fail as a read-only folder would
        import tempfile

        def refuse(*args, **kwargs):
            raise PermissionError(13, "Permission denied")
        monkeypatch.setattr(tempfile, "mkstemp", refuse)
    try:
        with pytest.raises(ParameterError, match="not writable"):
            write_video(seed, locked / "x.mp4", progress=lambda d, n: calls.append(d))
    finally:
        locked.chmod(0o700)
    assert calls == []


def test_rendering_works_when_mujoco_was_imported_first():
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    code = ("import mujoco\n"
            "from flywheel_mj.render.gl import select_backend; select_backend()\n"
            "from flywheel_mj.driver import simulate\n"
            "from flywheel_mj.params import Simulation\n"
            "from flywheel_mj.render import render_frames\n"
            "f = render_frames(simulate(sim=Simulation(t_end=0.1)), fps=10, width=32, height=24)\n"
            "assert f.shape == (2, 24, 32, 3) and f.std() > 1, f.std()\n")
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, run.stderr[-2000:]


def test_missing_backend_gives_one_line_with_what_to_install(monkeypatch):
    from flywheel_mj.render import gl

    class Broken:
        def __init__(self, width, height):
            raise RuntimeError("eglInitialize failed\nsecond line")

    monkeypatch.setattr(gl, "_verified", None)
    monkeypatch.setattr(gl, "context_class", lambda: (Broken, "egl"))
    with pytest.raises(RenderUnavailable) as info:
        gl.require_backend()
    message = str(info.value)
    assert "\n" not in message and "eglInitialize failed" in message
    assert "apt-get install" in message and "osmesa" in message


def test_strap_trajectory_handle_position_and_force_are_shown(seed):
    from types import SimpleNamespace
    t = np.linspace(0.0, 1.0, 1001)
    zero = np.zeros_like(t)

    def fake(x):
        return SimpleNamespace(t=t, theta=zero, omega=zero, tau_user=zero, P=zero, windows=(),
                               device=seed.device, x=np.full_like(t, x), force_user=zero + 50.0)
    near, far = (render_frames(fake(x), camera="top", fps=1, **SMALL) for x in (0.0, 0.3))
    assert np.array_equal(near[0], near[1]) and not np.array_equal(near[0], far[0])
    overlay = Overlay(fake(0.0), np.array([0.0]), 640, 480)
    assert any(line.startswith("F = 50.0 N") for line in overlay._lines(0))


def _strap_device(**keys):
    from flywheel_mj.params import Device
    return Device(mode="strap", strap_stiffness=2e5, strap_damping=500.0, **keys)


def _webbing_pixels(device, thetas):
    """Pixels of the strap's colour (orange: red well above blue, green above 0.4 red, which
    the steel, the paint and the red marker all fail) at each θ, seen from behind the wheel
    where the drum is in view, with the drawn strap itself (the tendon) hidden: what is left
    is the wound strap that `flywheel_mj.render.drum` draws."""
    import mujoco
    from types import SimpleNamespace

    from flywheel_mj.render.frames import Poser
    from flywheel_mj.render.gl import make_renderer
    model = compile_model(device)
    zero = np.zeros(2)
    poser = Poser(model, SimpleNamespace(device=device, x=zero, t=np.array([0.0, 1.0]), theta=zero))
    cam = mujoco.MjvCamera()
    cam.lookat[:], cam.distance, cam.azimuth, cam.elevation = [0.0, 0.06, 0.4], 0.6, -120.0, -15.0
    option = mujoco.MjvOption()
    option.flags[mujoco.mjtVisFlag.mjVIS_TENDON] = 0
    counts = []
    with make_renderer(model, width=160, height=120) as renderer:
        for theta in thetas:
            data = poser.set(float(theta), max(float(device.geometry.payout(theta)[0]), 0.0))
            renderer.update_scene(data, camera=cam, scene_option=option)
            poser.decorate(renderer.scene)
            r, g, b = (c.astype(int) for c in np.moveaxis(renderer.render(), 2, 0))
            counts.append(int(((r - b > 60) & (g > 0.4 * r)).sum()))
    return counts


def test_the_wound_roll_shrinks_as_the_strap_pays_out():
    """A strap that winds on itself: the roll drawn round the shaft has the radius R(w) of its
    last wound turn, so it covers fewer pixels as the pull unwinds it, and none once the
    anchor turns round the shaft (nothing wound); a plain drum draws no roll."""
    device = _strap_device(strap_thickness=0.01)
    te = device.geometry.theta_end
    full, half, arc = _webbing_pixels(device, (0.0, 0.5 * te, te + 0.5 * math.pi))
    assert full > half > 0 and arc == 0
    assert _webbing_pixels(_strap_device(), (0.0,)) == [0]


def test_the_cone_is_drawn_and_its_wound_part_follows_the_strap():
    """A conical drum narrowing from the anchor (r0 = 0.12 m) to the wound end (0.06 m): the
    strap covers the cone from the anchor's end up to the fraction w/θ_end of its length, so
    the orange part shrinks as the pull unwinds it and is gone over the anchor's half turn,
    while the cone itself (steel) is drawn in every pose."""
    device = _strap_device(wound_radius=0.06)
    te = device.geometry.theta_end
    full, half, arc = _webbing_pixels(device, (0.0, 0.5 * te, te + 0.5 * math.pi))
    assert full > half > 0 and arc == 0
