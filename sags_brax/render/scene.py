"""What a frame shows besides the body: cameras, markers and the trail; ``world_to_pixel``.

Cameras: an arena spec (``render.track`` False) is filmed through the model's own fixed
cameras (the planar body's ``top`` and ``angled`` frame [-1, 1]^2). A tracking spec (the
Brax suite) is filmed through a free camera whose ``lookat`` follows the root body (the
torso: x, y and height) each frame, at a distance set by the body's size: ``track`` looks
down at 30 degrees, ``side`` from the side; both look along +y, so +x is to the right.

Markers are drawn into the scene as decor geoms: goals and waypoints as discs of the
arrival radius on the floor (red until reached, green after; waypoints joined by a thin
line in their order), and the trail of the path so far.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from sags_brax.render.common import RenderError, allowed_cameras, resolve

GOAL_RGBA = (0.95, 0.05, 0.05, 1.0)
REACHED_RGBA = (0.1, 0.8, 0.1, 1.0)
TRAIL_RGBA = (0.05, 0.55, 0.55, 1.0)
ROUTE_RGBA = (0.6, 0.1, 0.6, 1.0)
MAX_TRAIL = 400  # segments drawn at most (longer trails are subsampled)
# Free cameras of tracking specs and of specs that frame a point (``RenderSpec.frame``):
# (azimuth, elevation) in degrees.
TRACK_VIEWS = {"track": (90.0, -30.0), "side": (90.0, -8.0), "top": (90.0, -90.0),
               "angled": (90.0, -50.0)}
TRACK_DISTANCE = 4.0  # camera distance in body sizes (ant: about 4.8, humanoid 5.2)


class View:
    """How one camera of ``spec`` sees ``model``: a fixed camera of the model, or (tracking
    specs) a free camera following the root body. ``camera(data)`` is what
    ``mujoco.Renderer.update_scene`` takes; ``pose(data)`` its ``(pos, forward, up,
    fovy)``."""

    def __init__(self, model: mujoco.MjModel, spec, name: str | None):
        rs = spec.render
        name = name or rs.cameras[0]
        if name not in rs.cameras:
            raise RenderError(f"unknown camera {name!r}; allowed: {allowed_cameras(spec)}")
        self.model, self.name = model, name
        self.free = (rs.track or rs.frame is not None) and name in TRACK_VIEWS
        if self.free:
            self.root = int(model.jnt_bodyid[0]) if model.njnt else min(1, model.nbody - 1)
            self.azimuth, self.elevation = TRACK_VIEWS[name]
            self.distance = TRACK_DISTANCE * body_size(model, self.root)
            self.lookat = None if rs.track else np.asarray(rs.frame[:3], np.float64)
            if not rs.track:
                self.distance = float(rs.frame[3])
            self._cam = mujoco.MjvCamera()
            self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            self._cam.azimuth, self._cam.elevation = self.azimuth, self.elevation
            self._cam.distance = self.distance
        else:
            self.cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
            if self.cid < 0:
                raise RenderError(f"camera {name!r} of {spec.name} is not in its model")

    def camera(self, data: mujoco.MjData):
        if not self.free:
            return self.name
        self._cam.lookat[:] = self._lookat(data)
        return self._cam

    def _lookat(self, data: mujoco.MjData) -> np.ndarray:
        return np.array(data.xpos[self.root]) if self.lookat is None else self.lookat

    def pose(self, data: mujoco.MjData):
        if not self.free:
            rot = data.cam_xmat[self.cid].reshape(3, 3)  # columns: right, up, back
            return (np.array(data.cam_xpos[self.cid]), -rot[:, 2], rot[:, 1],
                    float(self.model.cam_fovy[self.cid]))
        a, e = math.radians(self.azimuth), math.radians(self.elevation)
        fwd = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        up = np.array([-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)])
        pos = self._lookat(data) - self.distance * fwd
        return pos, fwd, up, float(self.model.vis.global_.fovy)


def body_size(model: mujoco.MjModel, root: int) -> float:
    """How far the body reaches from its root at ``qpos0`` (geoms of bodies other than the
    world, with their bounding radius), at least 0.5."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    own = model.geom_bodyid > 0
    if not own.any():
        return 0.5
    reach = np.linalg.norm(data.geom_xpos[own] - data.xpos[root], axis=1) + model.geom_rbound[own]
    return float(max(0.5, reach.max()))


def project(pose, point, width: int, height: int) -> tuple[float, float]:
    """``(row, col)`` where the world ``point`` appears in a ``height x width`` image seen
    from camera ``pose`` (``View.pose``)."""
    pos, fwd, up, fovy = pose
    d = np.asarray(point, np.float64) - pos
    right = np.cross(fwd, up)
    depth = float(d @ fwd)
    f = (height / 2) / math.tan(math.radians(fovy) / 2)
    return height / 2 - f * float(d @ up) / depth, width / 2 + f * float(d @ right) / depth


def on_floor(points) -> np.ndarray:
    """Points of the position plane ``[..., P]`` as floor x, y ``[..., 2]`` (a 1-D plane,
    e.g. halfcheetah's x, has y = 0)."""
    a = np.asarray(points, np.float64)
    if a.shape[-1] == 1:
        a = np.concatenate([a, np.zeros_like(a)], axis=-1)
    return a[..., :2]


def world_to_pixel(xy, camera: str = "top", width: int = 320, height: int = 240, *,
                   env, z: float = 0.0, qpos=None) -> tuple[float, float]:
    """``(row, col)`` in a ``height x width`` frame where the floor point ``(x, y, z)``
    appears through ``camera`` of ``env`` (a name, spec or env), the body at ``qpos``
    (default the model's ``qpos0``; a tracking camera follows it). ``xy`` of a 1-D
    position plane is ``x`` (y = 0)."""
    spec, _ = resolve(env)
    model = spec.render.model()
    view = View(model, spec, camera)
    data = mujoco.MjData(model)
    if qpos is not None:
        data.qpos[:] = np.asarray(qpos, np.float64)
    mujoco.mj_forward(model, data)
    p = on_floor(np.atleast_1d(np.asarray(xy, np.float64)))
    return project(view.pose(data), [p[0], p[1], z], width, height)


# --------------------------------------------------------------------------- markers


def add_geom(scene, gtype, size, pos, rgba, mat=None, emission=0.0):
    if scene.ngeom >= scene.maxgeom:
        return None
    g = scene.geoms[scene.ngeom]
    mat = np.eye(3).ravel() if mat is None else np.asarray(mat, np.float64).ravel()
    mujoco.mjv_initGeom(g, int(gtype), np.asarray(size, np.float64),
                        np.asarray(pos, np.float64), mat, np.asarray(rgba, np.float32))
    g.emission = emission
    g.category = mujoco.mjtCatBit.mjCAT_DECOR
    scene.ngeom += 1
    return g


def add_line(scene, a, b, width_px: float, rgba, emission=0.0):
    """A line from ``a`` to ``b``, ``width_px`` pixels wide (lines are about 4x cheaper than
    capsules on llvmpipe)."""
    g = add_geom(scene, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), rgba,
                 emission=emission)
    if g is not None:
        mujoco.mjv_connector(g, int(mujoco.mjtGeom.mjGEOM_LINE), width_px,
                             np.asarray(a, np.float64), np.asarray(b, np.float64))


def marker_geoms(clips) -> int:
    """Scene geoms the markers of ``clips`` need at most."""
    return 2 * MAX_TRAIL + 100 + max(0 if c.targets is None else 2 * len(c.targets)
                                     for c in clips)


def decorate(scene, clip, t: int, reached: np.ndarray, trail: bool, px: float) -> None:
    """Markers for frame ``t`` of ``clip`` (its floor positions ``clip.pos [T, 2]``,
    ``clip.targets [k, 2]``): targets, the route between them, the trail (``px`` pixels
    wide)."""
    if clip.targets is not None:
        z = 0.0015
        for j in range(len(clip.targets) - 1):
            a, b = clip.targets[j], clip.targets[j + 1]
            add_line(scene, [a[0], a[1], z], [b[0], b[1], z], max(1.0, px / 2), ROUTE_RGBA, 0.5)
        for j, p in enumerate(clip.targets):
            done = 0 <= reached[j] <= t
            add_geom(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, [clip.radius, 0.0015, 0],
                     [p[0], p[1], z], REACHED_RGBA if done else GOAL_RGBA, emission=0.6)
    if trail and t > 0:
        idx = np.arange(t + 1)
        if t > MAX_TRAIL:
            idx = np.unique(np.linspace(0, t, MAX_TRAIL + 1).round().astype(int))
        pts = clip.pos[idx]
        z = 0.004
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            if np.any(a != b):
                add_line(scene, [a[0], a[1], z], [b[0], b[1], z], px, TRAIL_RGBA, 0.3)
