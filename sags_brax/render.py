"""Offscreen MuJoCo rendering of SAGS rollouts to video, host side.

Rendering never runs inside ``jit``: a rollout (jitted, in ``Agent``) records what the
camera needs, here the body's pose ``[x, y, th]`` per step (or the observation
``[x, y, cos th, sin th]``, converted), and this module films it afterwards: for each
frame, the pose goes into a ``mujoco.MjData`` as ``qpos``, ``mj_forward``, then
``mujoco.Renderer``. Amoeba has no physics model of its own and is filmed through the
planar body's model (``assets/planar_body.xml``). How each env is filmed is a ``Film``
in ``FILMS`` (a model and a ``pose -> qpos`` map): Brax's suite envs can be added there
with ``register_film``.

Markers are drawn into the scene: goals and waypoints as discs of the arrival radius (red
until reached, green after; waypoints joined by a thin line in their order), and the trail
of the path so far. Shadows are off (about 13x cheaper on llvmpipe).

Public API:

- ``render_frames(poses_list, goals, waypoints, ...) -> np.ndarray [F, H, W, 3]``
- ``render_poses(poses_list, out_path, goals, waypoints, ...) -> dict`` (writes a video)
- ``render_agent(agent, out_path, skills=..., random=..., goal=..., waypoints=...) -> dict``
- ``world_to_pixel(xy, camera, width, height)``: where a floor point lands in a frame.

The GL backend: ``MUJOCO_GL`` if the user set it, otherwise EGL then OSMesa (both serve
on a CPU machine through Mesa's llvmpipe). ``RenderError`` (a ``ValueError``) says which
backend failed and which Debian package provides it.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import sys
import time
import warnings
from pathlib import Path
from typing import Callable, Sequence

_USER_GL = os.environ.get("MUJOCO_GL", "").strip().lower()
# Effective only where mujoco is not imported yet; gl_backend() picks one at run time anyway.
os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

GL_BACKENDS = ("egl", "osmesa", "glfw")
GL_PACKAGES = {  # Debian packages that provide each MUJOCO_GL backend
    "egl": "libegl1 libgl1-mesa-dri",
    "osmesa": "libosmesa6",
    "glfw": "libglfw3 libgl1-mesa-dri (and a display)",
}
LAYOUTS = ("tile", "sequence")
CODECS = {".mp4": "h264", ".gif": "gif"}

GOAL_RGBA = (0.95, 0.05, 0.05, 1.0)
REACHED_RGBA = (0.1, 0.8, 0.1, 1.0)
TRAIL_RGBA = (0.05, 0.55, 0.55, 1.0)
ROUTE_RGBA = (0.6, 0.1, 0.6, 1.0)
EMPTY_TILE = 40  # grey level of an unused grid cell
MAX_TRAIL = 400  # segments drawn at most (longer trails are subsampled)


class RenderError(ValueError):
    """Rendering cannot run (no GL, unknown env or camera) or was asked something invalid."""


# --------------------------------------------------------------------------- GL backend

_GL: tuple[str, type] | None = None


def _set_pyopengl_platform(platform: str) -> None:
    """PyOpenGL fixes its platform at first import: switch it if a failed try set another."""
    cur = os.environ.get("PYOPENGL_PLATFORM", "")
    if cur and cur != platform:
        for name in list(sys.modules):
            if name == "OpenGL" or name.startswith(("OpenGL.", "mujoco.egl", "mujoco.osmesa")):
                del sys.modules[name]
    os.environ["PYOPENGL_PLATFORM"] = platform


def _context_class(name: str) -> type:
    """The ``GLContext`` class of MUJOCO_GL backend ``name`` (imports it; may raise)."""
    if name == "egl":
        _set_pyopengl_platform("egl")
        from mujoco.egl import GLContext
    elif name == "osmesa":
        _set_pyopengl_platform("osmesa")
        from mujoco.osmesa import GLContext
    elif name == "glfw":
        from mujoco.glfw import GLContext
    else:
        raise RenderError(f"MUJOCO_GL={name!r} is not a backend sags_brax can render with; "
                          f"allowed: {', '.join(GL_BACKENDS)}")
    return GLContext


def _short(e: BaseException) -> str:
    text = (str(e).strip().splitlines() or [type(e).__name__])[0]
    return text if len(text) <= 160 else text[:157] + "..."


def gl_backend() -> str:
    """Pick a working offscreen GL backend once per process and return its name.

    Tries ``MUJOCO_GL`` if the user set it, otherwise ``egl`` then ``osmesa``; makes a tiny
    context to be sure, and points ``mujoco.Renderer`` at it. Raises ``RenderError``
    naming each backend tried and the Debian package that provides it.
    """
    global _GL
    if _GL is not None:
        return _GL[0]
    if _USER_GL and _USER_GL not in GL_BACKENDS:
        raise RenderError(f"MUJOCO_GL={_USER_GL!r} is not a backend sags_brax can render "
                          f"with; allowed: {', '.join(GL_BACKENDS)}")
    failures = []
    for name in [_USER_GL] if _USER_GL else ["egl", "osmesa"]:
        try:
            cls = _context_class(name)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # GLFW reports failures as warnings
                ctx = cls(16, 16)
                try:
                    if not getattr(ctx, "_context", True):  # GLFW: no window (a NULL pointer)
                        raise RuntimeError("no GL context could be made (no display?)")
                    ctx.make_current()
                finally:
                    ctx.free()
        except Exception as e:  # any failure: this backend does not work
            failures.append(f"MUJOCO_GL={name} failed ({_short(e)}; Debian package: "
                            f"{GL_PACKAGES[name]})")
            continue
        from mujoco.rendering.classic import gl_context

        gl_context.GLContext = cls  # what mujoco.Renderer builds its context from
        mujoco.GLContext = cls
        os.environ["MUJOCO_GL"] = name
        _GL = (name, cls)
        return name
    raise RenderError("no OpenGL for offscreen rendering: " + "; ".join(failures)
                      + ". Install the package, or set MUJOCO_GL to a backend that works")


# --------------------------------------------------------------------------- films


@dataclasses.dataclass(frozen=True)
class Film:
    """How to film an env.

    ``model()`` builds its ``MjModel``; ``qpos(record)`` maps one recorded step (a row of
    what the rollout recorded) to that model's ``qpos``; ``record[:2]`` is the x, y the
    trail and the targets are drawn at. ``from_obs(obs [T, obs_size]) -> records [T, d]``
    turns an agent's observations into records (None: this env's observations do not
    determine its ``qpos``, so its rollouts must record ``pipeline_state.q`` themselves).
    ``cameras`` are the camera names offered (the first is the default).

    Amoeba and the planar body record poses ``[x, y, th]`` = the planar model's ``qpos``.
    A Brax suite env would be ``Film(model=lambda: env.sys.mj_model, qpos=lambda q: q,
    cameras=(...), from_obs=None)`` with rollouts that record ``state.pipeline_state.q``.
    """

    model: Callable[[], mujoco.MjModel]
    qpos: Callable[[np.ndarray], np.ndarray]
    cameras: tuple[str, ...]
    from_obs: Callable[[np.ndarray], np.ndarray] | None = None


def _planar_model() -> mujoco.MjModel:
    from sags_brax.envs.planar import load_mj_model

    return load_mj_model()


def _planar_qpos(pose: np.ndarray) -> np.ndarray:
    return np.asarray(pose[:3], np.float64)


def register_film(env_name: str, film: Film) -> None:
    """Say how to film ``env_name`` (e.g. a Brax suite env: its ``sys.mj_model`` and
    ``qpos = pipeline_state.q``, recorded by its rollout)."""
    FILMS[env_name] = film


def _film(env: str) -> Film:
    if env not in FILMS:
        raise RenderError(f"no film for env {env!r}: rendering knows {', '.join(sorted(FILMS))}"
                          " (add one with sags_brax.render.register_film)")
    return FILMS[env]


# --------------------------------------------------------------------------- inputs


def obs_to_pose(obs) -> np.ndarray:
    """``[..., 4]`` observations ``[x, y, cos th, sin th]`` -> poses ``[..., 3]``; poses
    ``[..., 3]`` pass through."""
    a = np.asarray(obs, np.float64)
    if a.shape[-1] == 3:
        return a
    if a.shape[-1] != 4:
        raise RenderError(f"a rollout must be poses [T, 3] or observations [T, 4], got shape "
                          f"{a.shape}")
    return np.stack([a[..., 0], a[..., 1], np.arctan2(a[..., 3], a[..., 2])], axis=-1)


_PLANAR_FILM = Film(model=_planar_model, qpos=_planar_qpos, cameras=("top", "angled"),
                    from_obs=obs_to_pose)
FILMS: dict[str, Film] = {"amoeba": _PLANAR_FILM, "planar": _PLANAR_FILM}


def check_points(points, what: str) -> np.ndarray:
    """``[k, 2]`` finite points in the arena [-1, 1]^2, else a one-line ``RenderError``."""
    from sags_brax.planning import check_points as check

    try:
        return check(points, what).astype(np.float64)
    except ValueError as e:
        raise RenderError(str(e)) from None


def check_skill(w, skills: int) -> np.ndarray:
    """A skill ``w = A * C`` with ``skills`` entries, L1-normalised (as the attention is)."""
    arr = np.asarray(w, np.float64).reshape(-1)
    if arr.shape[0] != skills:
        raise RenderError(f"skill {arr.tolist()} has {arr.shape[0]} entries; this agent has "
                          f"{skills} skills")
    if not np.all(np.isfinite(arr)):
        raise RenderError(f"skill {arr.tolist()} must be finite numbers")
    total = np.abs(arr).sum()
    if total == 0:
        raise RenderError("skill is all zeros: w = A * C needs some attention")
    return arr / total


def check_size(width: int, height: int, fps: float) -> None:
    """Even pixel sizes in [16, 4096] and a frame rate in (0, 240], else a RenderError."""
    for name, v in (("width", width), ("height", height)):
        if not isinstance(v, (int, np.integer)) or v < 16 or v > 4096 or v % 2:
            raise RenderError(f"{name} must be an even number of pixels in [16, 4096], got {v!r}")
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and 0 < fps <= 240):
        raise RenderError(f"fps must be in (0, 240], got {fps!r}")


@dataclasses.dataclass
class Clip:
    """One filmed rollout: poses ``[T, 3]``, optional targets ``[k, 2]`` (a goal is
    ``k = 1``; waypoints in order) and the arrival radius they are drawn with."""

    poses: np.ndarray
    targets: np.ndarray | None = None
    radius: float = 0.05
    label: str = ""

    def reached(self) -> np.ndarray:
        """First step each target was reached, as the planner counts (in order), or -1."""
        if self.targets is None:
            return np.zeros(0, np.int64)
        k, i = len(self.targets), 0
        out = -np.ones(k, np.int64)
        for t, p in enumerate(self.poses):
            if np.linalg.norm(p[:2] - self.targets[i]) < self.radius:
                if out[i] < 0:
                    out[i] = t
                if i == k - 1:
                    break
                i += 1
        return out


def _as_items(v, depth: int) -> list:
    """One ``depth``-D item (a goal: 1-D; a route: 2-D) or a list of them, as a list."""
    if v is None or (isinstance(v, (list, tuple)) and len(v) == 0):
        return []
    if not (isinstance(v, (list, tuple)) and any(x is None for x in v)):
        try:
            arr = np.asarray(v, np.float64)
        except (ValueError, TypeError):  # ragged: a list of items of different sizes
            arr = None
        if arr is not None and arr.ndim == depth:
            return [arr]
        if arr is not None and arr.ndim == depth + 1:
            return list(arr)
    return [None if x is None else np.asarray(x, np.float64) for x in v]


def _clips(poses_list, goals, waypoints, radius, env: str = "planar") -> list[Clip]:
    if not isinstance(poses_list, (list, tuple)):
        arr = np.asarray(poses_list)
        poses_list = [arr] if arr.ndim == 2 else list(arr)
    conv = _film(env).from_obs
    poses_list = [conv(p) if conv else np.asarray(p, np.float64) for p in poses_list]
    if not poses_list:
        raise RenderError("nothing to film: no rollouts given")
    for p in poses_list:
        if p.ndim != 2 or p.shape[0] < 1:
            raise RenderError(f"a rollout must be [T, 3] poses, got shape {p.shape}")
        if not np.all(np.isfinite(p)):
            raise RenderError("a rollout holds non-finite poses (NaN or inf)")
    n = len(poses_list)

    def per_clip(v, what, depth):
        # None, one item for every rollout, or a list with one (or None) per rollout
        if v is None:
            return [None] * n
        if not (isinstance(v, (list, tuple)) and any(x is None for x in v)):
            try:
                arr = np.asarray(v, np.float64)
            except (ValueError, TypeError):  # ragged: a list of items
                arr = None
            if arr is not None and arr.ndim == depth:
                return [arr] * n
        items = _as_items(v, depth)
        if len(items) != n:
            raise RenderError(f"{what}: {len(items)} given for {n} rollouts")
        return items

    gs = per_clip(goals, "goals", 1)
    ws = per_clip(waypoints, "waypoints", 2)
    out = []
    for p, g, w in zip(poses_list, gs, ws, strict=True):
        if g is not None and w is not None:
            raise RenderError("a rollout takes a goal or waypoints, not both")
        tgt = None
        if g is not None:
            tgt = check_points(g, "goal")
            if len(tgt) != 1:
                raise RenderError(f"a goal is one x,y pair, got {len(tgt)}")
        elif w is not None:
            tgt = check_points(w, "waypoint")
        out.append(Clip(p, tgt, float(radius)))
    return out


# --------------------------------------------------------------------------- drawing


def _add_geom(scene, gtype, size, pos, rgba, mat=None, emission=0.0):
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


def _add_line(scene, a, b, width_px: float, rgba, emission=0.0):
    """A line from ``a`` to ``b``, ``width_px`` pixels wide (lines are about 4x cheaper than
    capsules on llvmpipe)."""
    g = _add_geom(scene, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), rgba,
                  emission=emission)
    if g is not None:
        mujoco.mjv_connector(g, int(mujoco.mjtGeom.mjGEOM_LINE), width_px,
                             np.asarray(a, np.float64), np.asarray(b, np.float64))


def _decorate(scene, clip: Clip, t: int, reached: np.ndarray, trail: bool, px: float) -> None:
    """Markers for frame ``t`` of ``clip``: targets, the route between them, the trail
    (``px`` pixels wide)."""
    if clip.targets is not None:
        z = 0.0015
        for j in range(len(clip.targets) - 1):
            a, b = clip.targets[j], clip.targets[j + 1]
            _add_line(scene, [a[0], a[1], z], [b[0], b[1], z], max(1.0, px / 2), ROUTE_RGBA, 0.5)
        for j, p in enumerate(clip.targets):
            done = 0 <= reached[j] <= t
            _add_geom(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, [clip.radius, 0.0015, 0],
                      [p[0], p[1], z], REACHED_RGBA if done else GOAL_RGBA, emission=0.6)
    if trail and t > 0:
        idx = np.arange(t + 1)
        if t > MAX_TRAIL:
            idx = np.unique(np.linspace(0, t, MAX_TRAIL + 1).round().astype(int))
        pts = clip.poses[idx, :2]
        z = 0.004
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            if np.any(a != b):
                _add_line(scene, [a[0], a[1], z], [b[0], b[1], z], px, TRAIL_RGBA, 0.3)


def world_to_pixel(xy, camera: str = "top", width: int = 320, height: int = 240,
                   env: str = "planar", z: float = 0.0) -> tuple[float, float]:
    """``(row, col)`` in a ``height x width`` frame where the floor point ``(x, y, z)``
    appears through ``camera`` (a fixed camera of the env's film)."""
    film = _film(env)
    model = film.model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cid < 0:
        raise RenderError(f"unknown camera {camera!r}; allowed: {', '.join(film.cameras)}")
    rot = data.cam_xmat[cid].reshape(3, 3)  # columns: camera x (right), y (up), z (back)
    p = rot.T @ (np.array([xy[0], xy[1], z]) - data.cam_xpos[cid])
    f = (height / 2) / math.tan(math.radians(model.cam_fovy[cid]) / 2)
    return height / 2 - f * p[1] / -p[2], width / 2 + f * p[0] / -p[2]


# --------------------------------------------------------------------------- rendering


@dataclasses.dataclass
class _Stats:
    images: int = 0
    seconds: float = 0.0


def _grid(n: int, cols: int | None) -> tuple[int, int]:
    cols = int(cols) if cols else math.ceil(math.sqrt(n))
    if cols < 1:
        raise RenderError(f"cols must be at least 1, got {cols}")
    cols = min(cols, n)
    return math.ceil(n / cols), cols


def _frames(clips: list[Clip], env: str, width: int, height: int, camera: str | None,
            layout: str, cols: int | None, trail: bool, hold: int, stats: _Stats):
    """Yield the video's frames (uint8 ``[H, W, 3]``), timing the rendering in ``stats``."""
    if layout not in LAYOUTS:
        raise RenderError(f"unknown layout {layout!r}; allowed: {', '.join(LAYOUTS)}")
    film = _film(env)
    camera = camera or film.cameras[0]
    model = film.model()
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        raise RenderError(f"unknown camera {camera!r}; allowed: {', '.join(film.cameras)}")
    gl_backend()
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    model.vis.quality.shadowsize = 0
    data = mujoco.MjData(model)
    reached = [c.reached() for c in clips]
    max_geom = 2 * MAX_TRAIL + 100 + max(0 if c.targets is None else 2 * len(c.targets)
                                         for c in clips) + model.ngeom
    renderer = mujoco.Renderer(model, height, width, max_geom=max_geom)
    try:
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        px = max(2.0, height / 80)  # trail width in pixels

        def shot(clip, t, rch):
            t0 = time.perf_counter()
            t = min(t, len(clip.poses) - 1)
            data.qpos[:] = film.qpos(clip.poses[t])
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            _decorate(renderer.scene, clip, t, rch, trail, px)
            img = renderer.render()
            stats.seconds += time.perf_counter() - t0
            stats.images += 1
            return img

        if layout == "sequence":
            for clip, rch in zip(clips, reached, strict=True):
                n = len(clip.poses)
                for t in range(n):
                    img = shot(clip, t, rch)
                    yield img
                for _ in range(hold if len(clips) > 1 else 0):
                    yield img
        else:
            rows, ncols = _grid(len(clips), cols)
            frame = np.full((rows * height, ncols * width, 3), EMPTY_TILE, np.uint8)
            for t in range(max(len(c.poses) for c in clips)):
                for i, (clip, rch) in enumerate(zip(clips, reached, strict=True)):
                    r, c = divmod(i, ncols)
                    frame[r * height:(r + 1) * height, c * width:(c + 1) * width] = \
                        shot(clip, t, rch)
                for r in range(1, rows):  # a 2-pixel line between tiles
                    frame[r * height - 1:r * height + 1] = EMPTY_TILE
                for c in range(1, ncols):
                    frame[:, c * width - 1:c * width + 1] = EMPTY_TILE
                yield frame.copy()
    finally:
        renderer.close()


def render_frames(poses_list, goals=None, waypoints=None, *, env: str = "planar",
                  width: int = 320, height: int = 240, camera: str | None = None,
                  layout: str = "tile", cols: int | None = None, trail: bool = True,
                  radius: float = 0.05, hold: int = 10) -> np.ndarray:
    """Film rollouts and return the frames, ``uint8 [F, H, W, 3]``.

    Args:
      poses_list: one rollout or a list of them, each poses ``[T, 3]`` (x, y, th) or
        observations ``[T, 4]`` (x, y, cos th, sin th).
      goals: None, one x,y for every rollout, or one per rollout (None for none).
      waypoints: None, one ``[k, 2]`` route for every rollout, or one per rollout.
      env: whose film to use (``FILMS``); Amoeba is filmed through the planar body.
      width, height: pixels of one rollout's view (even numbers).
      camera: a camera of the film (planar: ``top`` (default), ``angled``).
      layout: ``tile``: rollouts side by side in a grid of ``cols`` columns (default
        about square), each ``width x height``; a finished one holds its last frame.
        ``sequence``: one after another, each holding its last frame ``hold`` frames.
      trail: draw the path so far. radius: the drawn size of goals and waypoints.
    """
    check_size(width, height, 1.0)
    clips = _clips(poses_list, goals, waypoints, radius, env)
    return np.stack(list(_frames(clips, env, width, height, camera, layout, cols, trail, hold,
                                 _Stats())))


def _atomic_video(out_path, frames, fps: float) -> tuple[Path, int, float]:
    """Write ``frames`` (an iterable) to ``out_path`` through a temp file in the same folder,
    renamed into place at the end; no half-written file is left on error."""
    import imageio_ffmpeg
    import mediapy

    out = Path(out_path)
    codec = CODECS.get(out.suffix.lower())
    if codec is None:
        raise RenderError(f"cannot write {str(out)!r}: the video must end in "
                          f"{' or '.join(CODECS)}")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.{os.getpid()}.tmp{out.suffix}")
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    n, t_write = 0, 0.0
    it = iter(frames)
    try:
        first = next(it)
        writer = mediapy.VideoWriter(tmp, shape=first.shape[:2], fps=fps, codec=codec)
        with warnings.catch_warnings():
            # JAX warns on any fork; ffmpeg is started by fork + exec at once, which is safe
            warnings.filterwarnings("ignore", r"os\.fork\(\) was called", RuntimeWarning)
            writer.__enter__()
        try:
            for img in itertools.chain([first], it):
                t0 = time.perf_counter()
                writer.add_image(img)
                t_write += time.perf_counter() - t0
                n += 1
        finally:
            writer.__exit__(None, None, None)
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out, n, t_write


def render_poses(poses_list, out_path, goals=None, waypoints=None, *, env: str = "planar",
                 width: int = 320, height: int = 240, fps: float = 20.0,
                 camera: str | None = None, layout: str = "tile", cols: int | None = None,
                 trail: bool = True, radius: float = 0.05, hold: int | None = None) -> dict:
    """Film rollouts (see ``render_frames`` for the arguments) into the video ``out_path``
    (``.mp4``: H.264; ``.gif``), written atomically. ``hold`` defaults to half a second.

    Returns ``dict(path, frames, fps_render, images, seconds_render, seconds_write,
    width, height, backend)``: ``fps_render`` is video frames rendered per second of
    rendering (a tiled frame counts once; ``images`` counts the tiles)."""
    check_size(width, height, fps)
    clips = _clips(poses_list, goals, waypoints, radius, env)
    hold = int(round(fps / 2)) if hold is None else int(hold)
    stats = _Stats()
    t0 = time.perf_counter()
    frames = _frames(clips, env, width, height, camera, layout, cols, trail, hold, stats)
    path, n, t_write = _atomic_video(out_path, frames, fps)
    total = time.perf_counter() - t0
    if layout == "tile":
        rows, ncols = _grid(len(clips), cols)
        size = (ncols * width, rows * height)
    else:
        size = (width, height)
    return {"path": str(path), "frames": n, "fps_render": n / max(stats.seconds, 1e-9),
            "images": stats.images, "seconds_render": stats.seconds,
            "seconds_write": t_write, "seconds_total": total, "width": size[0],
            "height": size[1], "backend": gl_backend()}


# --------------------------------------------------------------------------- agents


def check_request(agent, skills=None, random: int = 0, goal=None, waypoints=None,
                  steps: int = 200, alpha: float = 0.01, start=None, radius: float = 0.05,
                  rule: str = "direction"):
    """Validate what ``plan_clips`` is asked to film, before any work: ``(skills, goals,
    routes)`` as lists of arrays, or a one-line ``RenderError``."""
    film = _film(agent.config.env)
    if film.from_obs is None:
        raise RenderError(f"filming {agent.config.env!r} agents needs rollouts that record "
                          "qpos, which Agent.rollout does not yet")
    n = agent.skills
    ws = [check_skill(w, n) for w in _as_items(skills, 1)]
    goals = [check_points(g, "goal") for g in _as_items(goal, 1)]
    for g in goals:
        if len(g) != 1:
            raise RenderError(f"a goal is one x,y pair, got {len(g)}")
    routes = [check_points(w, "waypoint") for w in _as_items(waypoints, 2)]
    if not isinstance(random, (int, np.integer)) or random < 0:
        raise RenderError(f"random must be a whole number >= 0, got {random!r}")
    if not isinstance(steps, (int, np.integer)) or steps < 1:
        raise RenderError(f"steps must be at least 1, got {steps!r}")
    from sags_brax.planning import ATTENTION_RULES

    if rule not in ATTENTION_RULES:
        raise RenderError(f"unknown attention rule {rule!r}; allowed: "
                          f"{', '.join(ATTENTION_RULES)}")
    if not (isinstance(radius, (int, float)) and 0 < radius <= 2):
        raise RenderError(f"radius must be in (0, 2], got {radius!r}")
    if not (isinstance(alpha, (int, float)) and alpha >= 0):
        raise RenderError(f"alpha must be >= 0, got {alpha!r}")
    if not (ws or random or goals or routes):
        raise RenderError("nothing to film: give skills, random skills, a goal or waypoints")
    if start is not None:
        s = np.asarray(start, np.float64).reshape(-1)
        if s.shape[0] not in (2, 3):
            raise RenderError(f"start must be x,y or x,y,heading, got {list(s)}")
        check_points(s[:2], "start")
    return ws, goals, routes


def plan_clips(agent, skills=None, random: int = 0, goal=None, waypoints=None,
               steps: int = 200, alpha: float = 0.01, seed: int = 0, start=None,
               radius: float = 0.05, rule: str = "direction",
               stop_at_arrival: bool = True) -> list[Clip]:
    """Run the agent (its jitted rollouts) and record what the camera needs: one ``Clip``
    per given skill, then per random skill, per goal, per waypoint route.

    ``skills``: one ``w = A * C`` or a list (each L1-normalised); ``random``: how many
    random skills (``C`` uniform +-1, ``A`` by the agent's attention sampler); ``goal``: one
    x,y or a list; ``waypoints``: one ``[k, 2]`` route or a list. ``steps`` is the rollout
    length, or the planning budget for goals and waypoints; with ``stop_at_arrival`` a
    planned clip ends half a second (10 steps) after reaching its last target.
    """
    import jax

    from sags_brax.skills import sample_skills

    film = _film(agent.config.env)
    ws, goals, routes = check_request(agent, skills, random, goal, waypoints, steps, alpha,
                                      start, radius, rule)
    key = jax.random.PRNGKey(seed)
    k_rand, key = jax.random.split(key)
    if random:
        a, c = sample_skills(k_rand, int(random), agent.skills, agent.config.attention)
        ws += [np.asarray(x, np.float64) for x in np.asarray(a * c)]
    clips = []
    keys = jax.random.split(key, len(ws) + len(goals) + len(routes))
    for i, w in enumerate(ws):
        obs = agent.rollout(np.asarray(w, np.float32), steps, keys[i], alpha=alpha, start=start)
        label = "skill " + ",".join(f"{x:.3g}" for x in w)
        clips.append(Clip(film.from_obs(np.asarray(obs)), None, radius, label))
    for j, tgt in enumerate(goals + routes):
        obs, arrived = agent.follow(tgt, max_steps=steps, radius=radius,
                                    key=keys[len(ws) + j], alpha=alpha, rule=rule, start=start)
        clip = Clip(film.from_obs(np.asarray(obs)), tgt, radius)
        kind = "goal" if j < len(goals) else "waypoints"
        clip.label = f"{kind} " + " ".join(f"{x:.3g},{y:.3g}" for x, y in tgt)
        rch = clip.reached()
        if stop_at_arrival and rch[-1] >= 0:
            clip.poses = clip.poses[: rch[-1] + 11]
        clip.label += f" ({'arrived at step ' + str(rch[-1]) if rch[-1] >= 0 else 'missed'})"
        clips.append(clip)
    return clips


def render_agent(agent, out_path, skills=None, random: int = 0, goal=None, waypoints=None,
                 *, steps: int = 200, alpha: float = 0.01, seed: int = 0, start=None,
                 radius: float = 0.05, rule: str = "direction", stop_at_arrival: bool = True,
                 width: int = 320, height: int = 240, fps: float = 20.0,
                 camera: str | None = None, layout: str = "tile", cols: int | None = None,
                 trail: bool = True) -> dict:
    """Roll the agent out (``plan_clips``) and film it into ``out_path`` (``render_poses``).

    Example::

        agent = sags_brax.load("runs/a8")
        render_agent(agent, "clip.mp4", random=4, goal=[0.5, -0.3], layout="tile")

    Returns ``render_poses``'s dict plus ``clips``: one line describing each rollout, in
    tile order (row by row) or in sequence order.
    """
    env = agent.config.env
    film = _film(env)
    check_size(width, height, fps)
    if camera is not None and camera not in film.cameras:
        raise RenderError(f"unknown camera {camera!r}; allowed: {', '.join(film.cameras)}")
    if layout not in LAYOUTS:
        raise RenderError(f"unknown layout {layout!r}; allowed: {', '.join(LAYOUTS)}")
    if cols is not None:
        _grid(1, cols)
    check_request(agent, skills, random, goal, waypoints, steps, alpha, start, radius, rule)
    gl_backend()  # fail on missing GL before the rollouts compile
    clips = plan_clips(agent, skills, random, goal, waypoints, steps, alpha, seed, start,
                       radius, rule, stop_at_arrival)
    res = render_poses([c.poses for c in clips], out_path,
                       waypoints=[c.targets for c in clips], env=env, width=width,
                       height=height, fps=fps, camera=camera, layout=layout, cols=cols,
                       trail=trail, radius=radius)
    res["clips"] = [c.label for c in clips]
    return res


__all__: Sequence[str] = (
    "CODECS", "FILMS", "Film", "GL_PACKAGES", "LAYOUTS", "Clip", "RenderError", "gl_backend",
    "check_request", "obs_to_pose", "plan_clips", "register_film", "render_agent", "render_frames",
    "render_poses", "world_to_pixel",
)
