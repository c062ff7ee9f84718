"""Off-screen video of a physics run, with its kinematic reference as a ghost.

The frame is MuJoCo's own rendering of the scene (walls, obstacles, the arm)
seen from above, framed from the scene's bounds, plus: the target (a red
marker), the end-effector's trace so far, and the kinematic reference's bodies
drawn translucent beside the physics ones, so that a deviation shows.

OpenGL comes from EGL (default without a display; Mesa renders it on a CPU),
else OSMesa; with neither, ``RenderError`` says what is missing. The ffmpeg
binary comes from the imageio-ffmpeg package.
"""

from __future__ import annotations

import importlib
import math
import os
from pathlib import Path

import mujoco
import numpy as np

from lyapmj import physics
from lyapmj.errors import ArgumentError, RenderError

__all__ = ["RenderError", "View", "check", "gl_context", "video"]

GHOST_ALPHA = 0.3
_EYE = np.eye(3).ravel()
TRACE_POINTS = 200          # the trace is drawn as at most this many segments


def _backend(name):
    """MuJoCo's GLContext class of one backend (imported on demand: each needs
    its own system library)."""
    return importlib.import_module(f"mujoco.{name}").GLContext


def gl_context(width, height):
    """An off-screen OpenGL context: MUJOCO_GL if set, else EGL, then OSMesa."""
    wanted = os.environ.get("MUJOCO_GL", "").lower()
    order = [b for b in (wanted, "egl", "osmesa") if b in ("egl", "osmesa")]
    errors = []
    for backend in dict.fromkeys(order):
        try:
            ctx = _backend(backend)(width, height)
            ctx.make_current()
            return ctx, backend
        except Exception as e:  # noqa: BLE001 -- any failure means: try the next backend
            errors.append(f"{backend}: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")
    raise RenderError("video", "no off-screen OpenGL (" + "; ".join(errors)
                      + "); install Mesa's EGL (libegl1) or OSMesa (libosmesa6)")


def check():
    """Raise RenderError unless an off-screen context and ffmpeg are available."""
    _ffmpeg()
    ctx, _ = gl_context(16, 16)
    ctx.free()


def _ffmpeg():
    try:
        import imageio_ffmpeg
        import mediapy
    except ImportError as e:
        raise RenderError("video", f"needs mediapy and imageio-ffmpeg: {e}") from None
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    return mediapy


def _camera(m, scene, q0, width, height):
    """A top-down free camera that frames every static geom and the arm's reach."""
    shapes = physics.shapes_2d(scene, scene.qpos_of(q0)[0])
    pts = []
    for s in shapes:
        if s["kind"] == "box":
            pts += [s["center"] - s["half"], s["center"] + s["half"]]
        elif s["kind"] == "circle":
            pts += [s["center"] - s["radius"], s["center"] + s["radius"]]
        else:
            pts += list(s["ends"])
    reach = scene.scenario.robot.positions(np.asarray(q0)[None])[0]
    pts = np.vstack([np.array(pts), reach])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = [*(lo + hi) / 2, 0.0]
    cam.azimuth, cam.elevation = 90.0, -90.0
    half_h = math.radians(m.vis.global_.fovy) / 2
    extent = max((hi[1] - lo[1]) / 2, (hi[0] - lo[0]) / 2 * height / width)
    cam.distance = 1.08 * extent / math.tan(half_h)
    return cam


def _add_geom(scn, kind, size, pos, rgba, mat=None):
    if scn.ngeom >= scn.maxgeom:
        return
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float),
                        np.eye(3).ravel() if mat is None else mat, np.asarray(rgba, np.float32))
    scn.ngeom += 1
    return g


def _segment(scn, a, b, width, rgba):
    if scn.ngeom >= scn.maxgeom:
        return
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), _EYE, np.asarray(rgba, np.float32))
    # a line, not a capsule: hundreds of tessellated capsules cost more than the scene
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, np.asarray(a, float), np.asarray(b, float))
    scn.ngeom += 1


# 15 frames a second: drawing a frame on a CPU (Mesa's llvmpipe) and encoding
# it are what a video costs (benchmarks/bench.py measures it against the run);
# --fps 30 for smoother motion at twice that.
FPS = 15


class View:
    """An off-screen view of a scene from above, as the videos show it:
    framed from the scene's bounds at ``q0`` (or following the robot on an
    open floor), no shadows, reflections or skybox. ``frame(d, decorate)``
    renders MjData ``d`` (its kinematics computed) with ``decorate(view)``
    adding geoms to ``view.scn`` first. The video and the Gymnasium
    environment's rgb_array both draw through it."""

    def __init__(self, scene, q0, width=640, height=480, extra_geoms=16):
        m = self.model = scene.model
        self.scene, self.width, self.height = scene, width, height
        m.vis.global_.offwidth, m.vis.global_.offheight = max(width, m.vis.global_.offwidth), \
            max(height, m.vis.global_.offheight)
        # No multisampling, coarser tessellation: on a CPU (Mesa llvmpipe) these
        # multiply the cost of a frame and do not change what it shows from above.
        m.vis.quality.offsamples = 0
        m.vis.quality.numslices, m.vis.quality.numstacks = 16, 4
        self.ctx, self.backend = gl_context(width, height)
        try:
            self.con = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.con)
            self.scn = mujoco.MjvScene(m, maxgeom=2 * m.ngeom + extra_geoms)
            # The picture needs no shadows, reflections or skybox; each costs more
            # than the rest of the frame.
            for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                         mujoco.mjtRndFlag.mjRND_SKYBOX):
                self.scn.flags[flag] = 0
            self.opt, self.pert = mujoco.MjvOption(), mujoco.MjvPerturb()
            self.cam = _camera(m, scene, q0, width, height)
            # On an open floor (no static obstacle to frame: the wheeled platforms)
            # the camera follows the robot, centred on its points.
            self.follows = not any(sh["static"] and sh["collides"]
                                   for sh in physics.shapes_2d(scene, scene.qpos_of(q0)[0]))
            if self.follows:
                self.cam.distance *= 2.5          # the floor around the robot shows how it moves
            self.viewport = mujoco.MjrRect(0, 0, width, height)
            self._rgb = np.empty((height, width, 3), np.uint8)
        except BaseException:
            self.ctx.free()
            raise

    def frame(self, d, decorate=None, centre=None, text=()) -> np.ndarray:
        """The picture (height, width, 3) of ``d``; ``centre``: where a
        following camera looks; ``text``: (corner, left column, right
        column) overlays in MuJoCo's own font, corner an mjtGridPos."""
        if self.follows and centre is not None:
            self.cam.lookat[:2] = centre
        self.ctx.make_current()            # another view (a second environment) may have drawn since
        mujoco.mjv_updateScene(self.model, d, self.opt, self.pert, self.cam, mujoco.mjtCatBit.mjCAT_ALL, self.scn)
        if decorate is not None:
            decorate(self)
        mujoco.mjr_render(self.viewport, self.scn, self.con)
        for corner, left, right in text:
            mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, corner, self.viewport, left, right, self.con)
        mujoco.mjr_readPixels(self._rgb, None, self.viewport, self.con)
        return np.flipud(self._rgb)

    def close(self):
        # The GL objects go with their own context current: freed later (when
        # Python collects the view) they would be freed in whichever context
        # is current then, and take another view's framebuffer with them.
        self.ctx.make_current()
        self.con.free()
        self.ctx.free()


def verdict_caption(m: dict) -> str:
    """A run's verdicts as the video shows them over its last second: the
    terminal's marks, three a line, so that the column stays clear of the
    title on a small frame."""
    from lyapmj.output.report import summary_line
    marks = summary_line(m).split()[3:]
    return "verdicts\n" + "\n".join(" ".join(marks[i:i + 3]) for i in range(0, len(marks), 3))


def video(res, out: Path, *, width=640, height=480, fps=FPS, speedup=1.0) -> dict:
    """Write the physics run of ``res`` to ``out`` (an .mp4). Returns counts and
    timings. The kinematic reference, when present, is the ghost."""
    if not (width > 0 and height > 0 and fps > 0 and speedup > 0):
        raise ArgumentError("video", "width, height, fps and speed-up must be > 0")
    ph = res.trajectories.get("physics")
    if ph is None:
        raise ArgumentError("video", "the run has no physics trajectory")
    mediapy = _ffmpeg()
    view = View(res.scene, ph.q[0], width, height, extra_geoms=TRACE_POINTS + 16)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        poster = out.with_name(out.stem + "-poster.png")
        frames, image = _write_frames(res, view, mediapy, out, fps, speedup)
        # the last frame beside the video, for the report and anyone who does not play it
        mediapy.write_image(poster.with_name(f".{poster.name}"), image, fmt="png")
        os.replace(poster.with_name(f".{poster.name}"), poster)
        return {"path": str(out), "poster": str(poster), "frames": frames, "width": width, "height": height,
                "fps": fps, "speedup": speedup, "backend": view.backend}
    finally:
        view.close()


def _write_frames(res, view, mediapy, out, fps, speedup):
    """The frames of the physics run, one per 1/fps of video (speedup/fps of run
    time: only the frames written are rendered), to a temporary file renamed
    to ``out``; how many, and the last."""
    s, scene, ph = res.scenario, res.scene, res.trajectories["physics"]
    times = np.arange(ph.t[0], ph.t[-1] + 1e-12, speedup / fps)
    k_phys = np.searchsorted(ph.t, times).clip(0, len(ph.t) - 1)
    ghost = _ghost(scene, res.trajectories.get("kinematic"), times)
    decorate = _decorator(scene.model, s, ghost, s.robot.positions(ph.q)[:, s.robot.point_names.index(
        s.controlled_point)], np.unique(np.linspace(0, len(ph.t) - 1, TRACE_POINTS).astype(int)))
    title, key, verdict = _captions(res, ghost is not None)
    centre = s.robot.positions(ph.q).mean(axis=1)
    qpos, d = scene.qpos_along(ph), mujoco.MjData(scene.model)
    G = mujoco.mjtGridPos
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix}")
    with mediapy.VideoWriter(tmp, shape=(view.height, view.width), fps=fps) as writer:
        for f, k in enumerate(k_phys):
            d.qpos[:] = qpos[k]
            mujoco.mj_kinematics(scene.model, d)
            text = [(G.mjGRID_TOPLEFT, f"{title}\nt = {ph.t[k]:.2f}", ""), (G.mjGRID_BOTTOMLEFT, *key)]
            if verdict is not None and times[f] >= times[-1] - speedup * 1.0:   # the verdicts over the last second
                text.append((G.mjGRID_TOPRIGHT, verdict, ""))
            image = view.frame(d, decorate(f, k), centre[k], text)
            writer.add_image(image)
    os.replace(tmp, out)
    return len(k_phys), image


def _ghost(scene, ref, times):
    """The kinematic reference's qpos at the video's times, or None."""
    return None if ref is None else scene.qpos_of(np.stack(
        [np.interp(times, ref.t, ref.q[:, i]) for i in range(ref.q.shape[1])], axis=1))


def _captions(res, ghost: bool):
    """Each frame says what it shows: the run, a key, and the verdicts."""
    s = res.scenario
    key = ("key", "blue: the physics body\n" + ("green ghost: the kinematic reference\n" if ghost else "")
           + "red: the target\nblack: the end-effector's trace")
    m_phys = res.metrics.get("physics")
    return f"{s.name} / {s.variant} / physics", key, None if m_phys is None else verdict_caption(m_phys)


def _decorator(m, s, ghost, ee_path, trace_idx):
    """decorate(f, k): what frame f (physics sample k) draws over the body: the
    reference's ghost, the target, the end-effector's trace so far."""
    dg = mujoco.MjData(m)

    def decorate(f, k):
        def add(v):
            scn = v.scn
            if ghost is not None:
                n0 = scn.ngeom
                dg.qpos[:] = ghost[f]
                mujoco.mj_kinematics(m, dg)
                mujoco.mjv_addGeoms(m, dg, v.opt, v.pert, mujoco.mjtCatBit.mjCAT_DYNAMIC, scn)
                for g in scn.geoms[n0:scn.ngeom]:
                    g.rgba[:3] = 0.2, 0.8, 0.3
                    g.rgba[3] = GHOST_ALPHA
            mark_target(scn, s.target)
            past = trace_idx[trace_idx <= k]
            pts = np.vstack([ee_path[past], ee_path[k:k + 1]])
            for a, b in zip(pts[:-1], pts[1:]):
                if np.any(a != b):
                    _segment(scn, [*a, Z_MARKS], [*b, Z_MARKS], 2.0, [0.05, 0.05, 0.05, 1])
        return add
    return decorate


Z_MARKS = 0.31                      # marks just above the walls (0.3 high); the circles' domes rise only over the circles


def mark_target(scn, target):
    """The target as a red marker."""
    _add_geom(scn, mujoco.mjtGeom.mjGEOM_SPHERE, [0.08, 0, 0], [*target, Z_MARKS], [0.9, 0.1, 0.1, 1])
