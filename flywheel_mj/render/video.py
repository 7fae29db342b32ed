"""Writing a workout's video (MP4 H.264 yuv420p, or GIF) and reading videos back.

Both directions use the ffmpeg binary shipped by ``imageio-ffmpeg`` (no system ffmpeg
needed): writing through ``mediapy.VideoWriter``, reading by piping raw RGB out of ffmpeg
(``mediapy.read_video`` passes ``-vsync``, which this ffmpeg rejects).

Writing is atomic: frames go to a hidden temporary file in the destination folder,
renamed over the destination (``os.replace``) only once ffmpeg has finished; any
exception, KeyboardInterrupt included, deletes the temporary file and leaves the
destination as it was.
"""

from __future__ import annotations

import functools
import math
import os
import re
import subprocess
import queue
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import VideoError
from ..params import ParameterError, check_number
from .frames import camera_argument, check_fps, check_size, frame_times, iter_frames, model_for

FORMATS = {".mp4": "mp4", ".gif": "gif"}
CODECS = {"mp4": "h264", "gif": "gif"}
PRESETS = ("ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower",
           "veryslow")


def _default_mode() -> int:
    """File mode of a newly created file under the current umask (mkstemp makes 0600)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


@functools.lru_cache(maxsize=1)
def ffmpeg_exe() -> str:
    """Path of imageio-ffmpeg's ffmpeg binary."""
    import imageio_ffmpeg
    return imageio_ffmpeg.get_ffmpeg_exe()


def _mediapy():
    import mediapy
    mediapy.set_ffmpeg(ffmpeg_exe())
    return mediapy


def video_format(path, fmt: str | None = None) -> str:
    """"mp4" or "gif": `fmt` if given, else from the suffix of `path`.

    Raises:
      ParameterError: another suffix or format.
    """
    if fmt is None:
        fmt = FORMATS.get(Path(path).suffix.lower())
        if fmt is None:
            raise ParameterError(
                f"video path must end in .mp4 or .gif (got {Path(path).name!r})")
    if fmt not in CODECS:
        raise ParameterError(f"video format must be mp4 or gif (got {fmt!r})")
    return fmt


class _Encoder:
    """Overlay + pipe to ffmpeg on a worker thread, overlapping the next frame's rendering.

    (MuJoCo's render releases the GIL; measured gain about 10 % on 2 cores.) Frames are
    handed over as they are: ``Renderer.render`` returns a new array for every frame.
    """

    def __init__(self, writer, drawer, depth: int = 3):
        self.writer, self.drawer = writer, drawer
        self.queue: queue.Queue = queue.Queue(maxsize=depth)
        self.error: BaseException | None = None
        self.stop = False
        self.thread = threading.Thread(target=self._run, name="flywheel-mj-encoder", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            while not self.stop:
                item = self.queue.get()
                if item is None:
                    return
                k, frame = item
                self.writer.add_image(self.drawer.draw_into(frame, k) if self.drawer else frame)
        except BaseException as err:  # noqa: BLE001 (re-raised in the main thread)
            self.error = err

    def put(self, item) -> None:
        while True:
            if self.error is not None:
                raise VideoError(f"writing the video failed: {self.error}") from self.error
            try:
                self.queue.put(item, timeout=0.1)
                return
            except queue.Full:
                if not self.thread.is_alive() and self.error is None:
                    raise VideoError("the video encoder thread stopped") from None

    def finish(self) -> None:
        """Wait until every frame is written; re-raise the worker's error."""
        self.put(None)
        self.thread.join()
        if self.error is not None:
            raise VideoError(f"writing the video failed: {self.error}") from self.error

    def abort(self) -> None:
        """Stop the worker after its current frame, dropping the queued ones."""
        self.stop = True
        try:
            while True:
                self.queue.get_nowait()
        except queue.Empty:
            pass
        self.queue.put_nowait(None)
        self.thread.join(timeout=30)


def _temporary(path: Path, suffix: str) -> Path:
    folder = path.parent
    if not folder.is_dir():
        raise ParameterError(f"cannot write the video: folder {str(folder)!r} does not exist")
    if path.is_dir():
        raise ParameterError(f"cannot write the video: {str(path)!r} is a folder")
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=f".{path.stem}.", suffix=".part" + suffix)
    except OSError as err:
        raise ParameterError(
            f"cannot write the video: folder {str(folder)!r} is not writable "
            f"({err.strerror or err})") from None
    os.close(fd)
    return Path(name)


def check_video_options(model, *, fmt: str, camera, width, height, fps) -> tuple[int, int]:
    """Check a clip's camera, size (px) and frame rate (frames/s) against `model`, before
    anything is simulated or rendered; return (width, height).

    Raises:
      ParameterError: an unknown camera, a size beyond the offscreen buffer (or odd for
        MP4), an fps outside (0, 1000].
    """
    width, height = check_size(model, width, height)
    check_fps(fps)
    camera_argument(model, camera)
    if fmt == "mp4" and (width % 2 or height % 2):
        raise ParameterError(
            f"width and height must be even for MP4 (H.264 yuv420p; got {width}×{height})")
    return width, height


def write_video(traj, path, *, fmt: str | None = None, camera: str | None = "front",
                width: int = 640, height: int = 480, fps: float = 30, overlay: bool = True,
                curves: bool = True, progress: bool | Callable[[int, int], None] = True,
                crf: float | None = None, preset: str = "veryfast", model=None,
                body: str | None = None) -> Path:
    """Render `traj` and write it as a video; return the destination path.

    Args:
      traj: the `Trajectory` (its own samples are shown, nothing is re-simulated).
      path: destination, ``.mp4`` (H.264, yuv420p) or ``.gif``.
      fmt: "mp4" or "gif" to override the suffix.
      camera: model camera name (``front``, ``perspective``, ``top``) or None / "free".
      width, height: frame size, px (even for MP4; at most the model's offscreen buffer).
      fps: frames per second; frames at t = k/fps, k = 0..floor(t_end·fps).
      overlay: draw time, rep, ω, τ and P (`overlay.Overlay`); `curves` adds the ω(t), P(t)
        panel.
      progress: True: a bar on stderr for clips that take more than 1 s; False: none;
        a callable: called as progress(frames_done, n_frames) after each frame is
        rendered (an exception it raises aborts the write and leaves no file).
      crf: H.264 constant rate factor (lower is better); None: mediapy's default
        (qp 20 up to 640×480, qp 28 above).
      preset: x264 speed preset. "veryfast" takes 60 % of the CPU of x264's default
        "medium" (ffmpeg 0.58 s against 0.98 s for the seed clip, 202 kB against 194 kB,
        marker error 0.75° against 0.64° max), which matters when the encoder shares
        2 cores with the software rasterizer.
      model: the compiled model to render (default: `compile_model(traj.device)`).
      body: None / "none", or "row" / "squat": a person posed on the device
        (`flywheel_mj.body`, render only; its camera is ``body``).

    Raises:
      ParameterError: bad format, camera, size or fps, or a missing / unwritable folder
        (all checked before anything is rendered).
      RenderUnavailable: no OpenGL backend works.
    """
    path = Path(path)
    fmt = video_format(path, fmt)
    if body not in (None, "none") and model is None:
        from ..body.render import body_model, exercise_for
        model = body_model(exercise_for(traj, str(body)))
    model = model_for(traj, model)
    width, height = check_video_options(model, fmt=fmt, camera=camera, width=width,
                                        height=height, fps=fps)
    if not (isinstance(progress, bool) or callable(progress)):
        raise ParameterError(f"progress must be True, False or a callable (got {progress!r})")
    if preset not in PRESETS:
        raise ParameterError(f"preset must be one of {', '.join(PRESETS)} (got {preset!r})")
    if crf is not None:
        crf = check_number("crf", crf, 0.0, 51.0)
    frames = iter_frames(traj, camera=camera, width=width, height=height, fps=fps, model=model,
                         body=body)
    times = frame_times(traj, fps)
    drawer = None
    if overlay:
        from .overlay import Overlay
        drawer = Overlay(traj, times, width, height, curves=curves)
    tmp = _temporary(path, "." + fmt)
    if progress is True:
        from ..progress import bar as progress_bar
        progress = progress_bar(len(times), "frame", path.name) or False
    writer = encoder = None
    try:
        mediapy = _mediapy()
        options = ({"encoded_format": "yuv420p", "ffmpeg_args": ["-preset", preset]}
                   if fmt == "mp4" else {})
        writer = mediapy.VideoWriter(tmp, shape=(height, width), fps=float(fps),
                                     codec=CODECS[fmt], crf=crf, **options)
        writer.__enter__()
        encoder = _Encoder(writer, drawer)
        for k, frame in enumerate(frames):
            encoder.put((k, frame))
            if callable(progress):
                progress(k + 1, len(times))
        encoder.finish()
        encoder = None
        writer.close()
        writer = None
        os.chmod(tmp, _default_mode())
        os.replace(tmp, path)
    except BaseException:
        if encoder is not None:
            encoder.abort()
        if writer is not None:
            try:
                writer.close()
            except Exception:  # noqa: BLE001 (the original error matters)
                pass
        tmp.unlink(missing_ok=True)
        raise
    finally:
        frames.close()  # frees the GL context if the loop stopped early
    return path


@dataclass(frozen=True)
class VideoInfo:
    """What ffmpeg reports about a video's first video stream."""

    width: int          #: px
    height: int         #: px
    fps: float          #: frames/s (average rate)
    duration: float     #: container duration, s (nan if not reported)
    codec: str
    rates: tuple = ()   #: the rates ffmpeg prints, frames/s: average ("fps"), base ("tbr")


def probe_video(path) -> VideoInfo:
    """Size, frame rate, duration and codec of a video, parsed from ffmpeg's stderr.

    Raises:
      ParameterError: no such file, or no video stream that ffmpeg can read.
    """
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"no video file at {str(path)!r}")
    run = subprocess.run([ffmpeg_exe(), "-hide_banner", "-nostdin", "-i", str(path)],
                         capture_output=True, text=True, errors="replace")
    text = run.stderr
    stream = re.search(r"Stream #\S+.*?: Video: (\w+).*", text)
    if stream is None:
        first = text.strip().splitlines()[-1] if text.strip() else "no output"
        raise ParameterError(f"ffmpeg finds no video stream in {str(path)!r}: {first}")
    line = stream.group(0)
    size = re.search(r",\s*(\d+)x(\d+)[\s,\[]", line + " ")
    rates = [float(m.group(1)) * (1000.0 if m.group(2) else 1.0)
             for m in (re.search(rf"([\d.]+)(k?) {unit}\b", line) for unit in ("fps", "tbr")) if m]
    dur = re.search(r"Duration: (\d+):(\d+):([\d.]+)", text)
    duration = (int(dur.group(1)) * 3600 + int(dur.group(2)) * 60 + float(dur.group(3))
                if dur else float("nan"))
    if size is None:
        raise ParameterError(f"ffmpeg reports no frame size for {str(path)!r}")
    return VideoInfo(int(size.group(1)), int(size.group(2)), rates[0] if rates else float("nan"),
                     duration, stream.group(1), tuple(rates))


def iter_video(path, info: VideoInfo | None = None):
    """Decode a video frame by frame: yields (height, width, 3) uint8 RGB arrays.

    Every stored frame is yielded once (``-fps_mode passthrough``: no frames are
    duplicated or dropped to reach a constant rate). Memory: one frame at a time.

    Raises:
      ParameterError: see `probe_video`.
      RuntimeError: ffmpeg failed while decoding.
    """
    info = probe_video(path) if info is None else info
    cmd = [ffmpeg_exe(), "-v", "error", "-nostdin", "-i", str(path), "-map", "0:v:0",
           "-fps_mode", "passthrough", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"]
    frame_bytes = info.width * info.height * 3
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
        assert proc.stdout is not None and proc.stderr is not None   # both are pipes
        try:
            while True:
                data = proc.stdout.read(frame_bytes)
                if len(data) < frame_bytes:
                    break
                yield np.frombuffer(data, dtype=np.uint8).reshape(info.height, info.width, 3)
        finally:
            if proc.poll() is None:
                proc.kill()
        err = proc.stderr.read().decode(errors="replace").strip().splitlines()
        if proc.wait() != 0 or data:
            raise VideoError(f"ffmpeg could not decode {str(path)!r}: "
                               f"{err[-1] if err else 'truncated output'}")


def frame_rate(info: VideoInfo, n_frames: int) -> float:
    """The video's frame rate, frames/s: of the rates ffmpeg prints, the one closest to
    n_frames / duration (GIF stores delays in centiseconds and ffmpeg's average is then
    off: 16.67 for a 15 fps GIF, whose base rate ``tbr`` is 15)."""
    if len(info.rates) > 1 and math.isfinite(info.duration) and info.duration > 0:
        return min(info.rates, key=lambda r: abs(r - n_frames / info.duration))
    return info.fps


def read_video(path) -> tuple[np.ndarray, float]:
    """Decode a whole video: ((n, height, width, 3) uint8 RGB array, fps in frames/s).

    See `iter_video` (every stored frame once) and `frame_rate`.
    """
    info = probe_video(path)
    frames = list(iter_video(path, info))
    stack = (np.stack(frames) if frames
             else np.empty((0, info.height, info.width, 3), dtype=np.uint8))
    return stack, frame_rate(info, len(frames))
