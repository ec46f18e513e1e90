"""Headless videos of a run: offscreen MuJoCo frames, a trail, the reference, a HUD; MP4 or GIF.

Frames replay logged states (full qpos at the frame times), so a video shows
exactly the run whose numbers sit in summary.json. Rendering is offscreen
through MuJoCo's own GL context and renderer (EGL or OSMesa, see ``mjtrack.support._gl``),
the HUD drawn by MuJoCo's text overlay in the same GL pass; MP4 is H.264 in
yuv420p through imageio-ffmpeg, which ships its own ffmpeg binary; GIF goes
through Pillow. Files are written under a temporary name and renamed at the
end, so an interrupted render leaves no broken file.

The pipeline overlaps its two halves: the main thread draws frame k + 1 while a
writer thread feeds frame k to ffmpeg, which encodes in its own process. Frames
stay in OpenGL's bottom-up row order all the way (ffmpeg's ``vflip`` turns them
upright), so no frame is copied on the way.
"""

from __future__ import annotations

import functools
import os
import queue
import re
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from ..support import _signals
from ..errors import ConfigError, MjtrackError

FORMATS = (".mp4", ".gif")
TRAIL_COLOR = np.array([0.95, 0.55, 0.1, 1.0], dtype=np.float32)
CURVE_COLOR = np.array([0.2, 0.9, 0.3, 0.45], dtype=np.float32)
FPS_RANGE = (1.0, 240.0)
SPEED_RANGE = (1e-3, 1e6)
MAX_FRAMES = 200_000  # about 2 h of clip at 30 fps; every frame's qpos is kept in memory for the render
MAX_SEGMENTS = 80  # per polyline: each segment is a draw call (~20 us on llvmpipe); 80 still looks smooth
#: x264's speed preset. Measured side by side on 150 frames at 640x480 (two rounds): superfast is no
#: faster end to end (72-79 fps against 72-76) for 1.6-1.8x the bytes; ultrafast gains 10-25 %
#: (84-98 fps) for 2.3-3.3x the bytes. Drawing, not encoding, bounds the pipeline (README: Speed).
PRESET = "veryfast"


class RenderError(MjtrackError):
    """No offscreen GL context could be made."""


_PROBE = """
import mjtrack, mujoco
m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size="0.1"/></worldbody></mujoco>')
mujoco.Renderer(m, 16, 16).close()
"""


@functools.lru_cache(maxsize=1)
def gl_unavailable() -> str | None:
    """Why no offscreen GL context can be made here, or None if one can.

    The probe runs in a child process: some backends (glfw without a display)
    abort the whole process instead of raising.
    """
    from ..support._gl import invalid_message

    if invalid_message() is not None:
        return invalid_message()
    proc = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120)
    if proc.returncode == 0:
        return None
    last = (proc.stderr.strip().splitlines() or ["it exited with code %d" % proc.returncode])[-1]
    backend = os.environ.get("MUJOCO_GL", "unset")
    return (f"no offscreen OpenGL context (MUJOCO_GL={backend}): install Mesa's EGL (apt-get install libegl1 "
            f"libgl1-mesa-dri) or OSMesa (libosmesa6) and set MUJOCO_GL=egl or osmesa [{last[:160]}]")


def require_gl() -> None:
    """Raise RenderError, with what to install, unless offscreen rendering works."""
    reason = gl_unavailable()
    if reason is not None:
        raise RenderError(reason)


#: The largest frame side: an 8K frame (7680 x 4320); beyond, the offscreen buffer outgrows memory (a
#: 100000-pixel side asked for 30 GB and crashed the GL context).
MAX_SIDE = 7680


@dataclass(frozen=True)
class VideoOptions:
    """What the user asked for; validated by ``from_args``."""

    path: Path
    fps: float = 30.0
    width: int = 640
    height: int = 480
    camera: str = "track"
    speed: float = 1.0

    @classmethod
    def from_args(cls, path, fps=30.0, size="640x480", camera="track", speed=1.0) -> "VideoOptions":
        path = Path(path)
        if path.suffix.lower() not in FORMATS:
            raise ConfigError("--video", f"expected a file ending in {' or '.join(FORMATS)}, got {path.name!r}")
        m = re.fullmatch(r"(\d+)x(\d+)", str(size))
        if not m or not all(16 <= int(x) <= MAX_SIDE and int(x) % 2 == 0 for x in m.groups()):
            raise ConfigError("--size", f"expected WIDTHxHEIGHT with even values from 16 to {MAX_SIDE} (e.g. 640x480), "
                                        f"got {size!r}")
        if not (isinstance(fps, (int, float)) and FPS_RANGE[0] <= fps <= FPS_RANGE[1]):
            raise ConfigError("--fps", f"expected a number in [{FPS_RANGE[0]:g}, {FPS_RANGE[1]:g}], got {fps!r}")
        if not (isinstance(speed, (int, float)) and SPEED_RANGE[0] <= speed <= SPEED_RANGE[1]):
            raise ConfigError("--speed", f"expected a playback speed-up in [{SPEED_RANGE[0]:g}, {SPEED_RANGE[1]:g}], "
                                         f"got {speed!r}")
        return cls(path, float(fps), int(m[1]), int(m[2]), camera, float(speed))

    def frame_every(self, dt: float) -> int:
        """Physics steps between frames: each frame covers speed / fps simulated seconds."""
        return max(1, round(self.speed / (self.fps * dt)))

    def check_length(self, duration: float, dt: float) -> int:
        """The number of frames a run of ``duration`` gives; refuses more than ``MAX_FRAMES`` (and a duration too
        long, or not a number, to count its steps: a handed-over log's last time may be 1e308 s)."""
        every, steps = self.frame_every(dt), float(duration) / dt  # a float: numpy would warn at an overflow
        n = int(round(steps)) // every + 1 if steps <= (MAX_FRAMES + 1) * every else None  # False for NaN too
        if n is None or n > MAX_FRAMES:
            many = n if n is not None else f"about {steps / every:.3g}"
            raise ConfigError("--speed", f"{duration:g} s at --fps {self.fps:g} and --speed {self.speed:g} makes {many} "
                                         f"frames, more than {MAX_FRAMES}; raise --speed or lower --fps")
        return n


def camera_names(model: mujoco.MjModel) -> list[str]:
    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]


def check_camera(model: mujoco.MjModel, name: str, key: str = "--camera") -> None:
    """``name`` if ``model`` has that camera, else a ConfigError naming ``key`` with the cameras it has."""
    names = camera_names(model)
    if not isinstance(name, str) or name not in names:
        raise ConfigError(key, f"expected one of {', '.join(names)}, got {name!r}")


def _polyline(scene: mujoco.MjvScene, points: np.ndarray, rgba: np.ndarray, width: float) -> None:
    """Append a polyline as capsule-free line connectors, within the scene's free geoms."""
    if len(points) < 2:
        return
    stride = max(1, int(np.ceil((len(points) - 1) / MAX_SEGMENTS)))
    pts = points[::stride]
    if not np.array_equal(pts[-1], points[-1]):
        pts = np.vstack((pts, points[-1]))
    for a, b in zip(pts[:-1], pts[1:]):
        if scene.ngeom >= scene.maxgeom:
            return  # never overrun the scene: drop the rest of the line rather than fail
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.zeros(9), rgba)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
        scene.ngeom += 1


#: MuJoCo's overlay font, by frame height: about 1/28 of the height, as the HUD has always been.
_FONT_SCALES = ((360, mujoco.mjtFontScale.mjFONTSCALE_100), (720, mujoco.mjtFontScale.mjFONTSCALE_150),
                (10**9, mujoco.mjtFontScale.mjFONTSCALE_200))
#: Below this height a frame has no room for the HUD.
HUD_MIN_HEIGHT = 96
#: Narrower frames get the compact HUD (``hud_text``).
HUD_FULL_WIDTH = 480


class FrameRenderer:
    """Draws frames of one vehicle scene from qpos, with the reference marker, curve, trail and HUD.

    MuJoCo's public rendering API (``GLContext``, ``MjrContext``, ``mjv_updateScene``,
    ``mjr_render``, ``mjr_overlay``, ``mjr_readPixels``) rather than ``mujoco.Renderer``, so the
    HUD is drawn in the same GL pass and the pixels are read into the caller's buffer.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, camera: str):
        check_camera(model, camera)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        model.vis.quality.offsamples = 0  # multisampling costs more than the whole frame on llvmpipe
        require_gl()
        self.width, self.height = width, height
        self._gl = mujoco.GLContext(model.vis.global_.offwidth, model.vis.global_.offheight)
        self._gl.make_current()
        font = next(scale for limit, scale in _FONT_SCALES if height < limit)
        self._con = mujoco.MjrContext(model, font)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self.scene = mujoco.MjvScene(model, maxgeom=model.ngeom + 2 * MAX_SEGMENTS + 200)
        # Shadows and reflections are the dearest passes on a CPU rasterizer (README: Speed).
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        self._opt, self._pert = mujoco.MjvOption(), mujoco.MjvPerturb()
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self.model, self.camera = model, camera
        self.data = mujoco.MjData(model)
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "reference")
        self._mocap = model.body_mocapid[bid] if bid >= 0 else -1
        self._marker_z = float(model.body_pos[bid][2]) if bid >= 0 else 0.0
        self._vehicle_body = int(model.jnt_bodyid[0])

    def lift(self, points: np.ndarray) -> np.ndarray:
        """3-D points for drawing: planar positions sit at the marker's height."""
        if points.shape[1] == 3:
            return points
        return np.column_stack((points, np.full(len(points), self._marker_z)))

    def render_gl(self, qpos: np.ndarray, p_d: np.ndarray, curve: np.ndarray, trail: np.ndarray,
                  hud: tuple[str, str] | None = None, out: np.ndarray | None = None) -> np.ndarray:
        """The frame in OpenGL's row order (bottom row first), into ``out`` if given.

        ``hud`` is MuJoCo's two overlay columns (labels, values), drawn top left.
        """
        d = self.data
        d.qpos[:] = qpos
        if self._mocap >= 0:
            d.mocap_pos[self._mocap] = self.lift(p_d[None])[0]
        mujoco.mj_forward(self.model, d)
        mujoco.mjv_updateScene(self.model, d, self._opt, self._pert, self._cam, mujoco.mjtCatBit.mjCAT_ALL,
                               self.scene)
        _polyline(self.scene, curve, CURVE_COLOR, 2.0)
        _polyline(self.scene, trail, TRAIL_COLOR, 3.0)
        self._gl.make_current()
        mujoco.mjr_render(self._rect, self.scene, self._con)
        if hud is not None:
            mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT, self._rect, hud[0],
                               hud[1], self._con)
        if out is None:
            out = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(out, None, self._rect, self._con)
        return out

    def body_position(self, qpos: np.ndarray) -> np.ndarray:
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.xpos[self._vehicle_body].copy()

    def close(self):
        self._con.free()
        self._gl.free()


def hud_text(title: str, t: float, err: float, compact: bool = False) -> tuple[str, str]:
    """The HUD's two columns: what is shown, and its value; ``compact`` (a narrow frame) drops the title,
    whose width set the HUD's: at 320 px a scenario's name took a third of the frame."""
    if compact:
        return "t\n|e|", f"{t:.1f} s\n{err:.3f} m"
    return f"{title}\nt\n|p - p_d|", f"\n{t:.2f} s\n{err:.3f} m"


class _Writer:
    """MP4 (H.264, yuv420p) or GIF, written in a marked temporary directory beside the target and moved
    into place on close (``files.place``: listed with its hash in the manifest beside it, so a later
    ``--force`` knows it); both also carry ``rundir.MARK`` in their metadata, a note for people.

    ``append`` takes frames in OpenGL's row order (bottom row first). For MP4 a writer thread hands
    them to ffmpeg, which flips them upright; ``append`` returns at once unless ``depth`` frames are
    already waiting, and the caller must not touch a frame's buffer until ``recycle`` gives it back.
    """

    def __init__(self, path: Path, fps: float, force: bool, size: tuple[int, int], depth: int = 3):
        from . import rundir

        self.path, self.force = path, force
        self.dir = rundir.make_temp(path)
        self.tmp = self.dir / path.name
        self.fps = fps
        self.gif = path.suffix.lower() == ".gif"
        self.count = 0
        self._frames = []
        self._free: queue.Queue = queue.Queue()  # buffers the writer is done with
        self._error: BaseException | None = None
        self._thread = None
        if not self.gif:
            import imageio_ffmpeg

            width, height = size
            # macro_block_size=2: keep the requested size exactly (yuv420p only needs even sides).
            self._encoder = imageio_ffmpeg.write_frames(
                str(self.tmp), (width, height), fps=fps, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
                quality=None, macro_block_size=2, ffmpeg_log_level="error",
                output_params=["-vf", "vflip", "-preset", PRESET, "-crf", "23", "-metadata", f"comment={rundir.MARK}"])
            self._encoder.send(None)  # starts ffmpeg
            self._queue: queue.Queue = queue.Queue(maxsize=depth)
            self._thread = threading.Thread(target=self._feed, name="mjtrack-encoder", daemon=True)
            self._thread.start()

    def _feed(self) -> None:
        try:
            while True:
                frame = self._queue.get()
                if frame is None:
                    return
                self._encoder.send(frame)  # a blocking pipe write: it releases the GIL
                self._free.put(frame)
        except BaseException as exc:  # handed to the main thread at its next append or close
            self._error = exc
            while self._queue.get() is not None:  # drain, so the main thread's puts never block
                pass

    def _check(self) -> None:
        if self._error is not None:
            first = (str(self._error).strip().splitlines() or [type(self._error).__name__])[0]
            raise MjtrackError(f"ffmpeg failed while encoding {self.path}: {first}")

    def append(self, frame: np.ndarray) -> None:
        self._check()
        if self.gif:
            self._frames.append(np.flipud(frame).copy())
            self._free.put(frame)
        else:
            self._queue.put(frame)
        self.count += 1

    def recycle(self) -> np.ndarray | None:
        """A buffer the writer has finished with, or None if none is free yet."""
        try:
            return self._free.get_nowait()
        except queue.Empty:
            return None

    def _stop(self) -> None:
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = None

    def close(self) -> None:
        from . import files, rundir

        if self.gif:
            from PIL import Image

            imgs = [Image.fromarray(f) for f in self._frames]
            imgs[0].save(self.tmp, format="GIF", save_all=True, append_images=imgs[1:],
                         duration=int(round(1000 / self.fps)), loop=0, comment=rundir.MARK.encode())
        else:
            self._stop()
            self._check()
            self._encoder.close()  # closes ffmpeg's input and waits for it to finish the file
        try:
            files.place(self.dir, self.path, replace=self.force and rundir.owned_file(self.path))
        except FileExistsError:
            kept = rundir.keep(self.tmp, self.path)
            rundir.discard(self.dir)
            raise rundir.OutputError(f"{self.path} appeared while rendering and was not replaced; the video is "
                                     f"in {kept}") from None
        rundir.discard(self.dir)

    def abort(self) -> None:
        from . import rundir

        if not self.gif:
            try:
                self._stop()
                self._encoder.close()
            except Exception:
                pass
        rundir.discard(self.dir)


def frame_times(duration: float, opts: VideoOptions, dt: float) -> np.ndarray:
    """Simulated times of the frames: every ``frame_every`` steps from 0 to the end. Their count is checked here,
    on the ``duration`` the frames are cut from (``render``: the log's last time, not its scenario's duration)."""
    opts.check_length(duration, dt)
    k = opts.frame_every(dt)
    return np.arange(0, int(round(duration / dt)) + 1, k) * dt


def write_video(model: mujoco.MjModel, frames: np.ndarray, dim: int, opts: VideoOptions, title: str,
                curve: np.ndarray, progress=None, force: bool = False) -> Path:
    """Render logged states to ``opts.path``.

    Parameters
    ----------
    model : mujoco.MjModel
        The vehicle scene.
    frames : ndarray
        Rows (t, p_d (dim), |p - p_d|, qpos), one per frame.
    curve : ndarray (k, dim)
        The whole reference, drawn faintly.
    progress : callable, optional
        Called once per frame written.
    force : bool
        Replace an existing file at ``opts.path`` if mjtrack wrote it (it carries the mark).
    """
    if len(frames) == 0:
        raise ConfigError("--video", "the run has no frames to render")
    fr = FrameRenderer(model, opts.width, opts.height, opts.camera)
    writer = _Writer(opts.path, opts.fps, force, (opts.width, opts.height))
    try:
        curve3 = fr.lift(curve)
        trail = np.array([fr.body_position(row[dim + 2:]) for row in frames])
        with _signals.deferred():  # a signal ends the render between frames, never inside GL or ffmpeg
            for i, row in enumerate(frames):
                t, p_d, err, qpos = row[0], row[1:1 + dim], row[1 + dim], row[dim + 2:]
                hud = hud_text(title, t, err, opts.width < HUD_FULL_WIDTH) if opts.height >= HUD_MIN_HEIGHT else None
                # The writer gives each buffer back once ffmpeg has it, so a few frames are in flight.
                writer.append(fr.render_gl(qpos, p_d, curve3, trail[: i + 1], hud, out=writer.recycle()))
                if progress is not None:
                    progress(1)
                _signals.check()
            writer.close()
    except BaseException:
        writer.abort()
        raise
    finally:
        fr.close()
    return opts.path


def reference_curve(setup, samples: int = 800) -> np.ndarray:
    """The whole reference p_d over the run, for drawing."""
    return setup.reference.table(np.linspace(0.0, setup.duration, samples))[:, 0]


def frame_rows(columns: list[str], data: np.ndarray, dim: int) -> np.ndarray:
    """Frame rows (``logformat.FRAME``: t, p_d, |p - p_d|, qpos) rebuilt from a log, for a run saved without
    frames.npy."""
    from ..support.geometry import norms
    from ..support.logformat import frame_layout

    axes = "xyz"[:dim]
    qcols = [c for c in columns if c.startswith("qpos_")]
    out = np.empty((len(data), frame_layout(dim, len(qcols))["qpos"][1]))
    blocks = {"t": data[:, [0]], "p_d": data[:, [columns.index(f"{a}_d") for a in axes]],
              "err": norms(data[:, [columns.index(f"e_{a}") for a in axes]])[:, None],
              "qpos": data[:, [columns.index(c) for c in qcols]]}
    for block, (start, stop) in frame_layout(dim, len(qcols)).items():
        out[:, start:stop] = blocks[block]
    return out
