"""Filming clips: each frame's ``qpos`` into an ``MjData``, ``mj_forward``, the markers,
``mujoco.Renderer``; several clips tiled in a grid or one after another.

Rendering never runs inside ``jit``: a rollout (jitted, in ``Agent``) records ``qpos``
(``env.spec.render.qpos``) and this films it afterwards on the host. Shadows and
reflections are off (about 13x cheaper on llvmpipe).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time

import mujoco
import numpy as np

from sags_brax.render import scene
from sags_brax.render.clips import Clip, make_clips
from sags_brax.render.common import RenderError, check_layout, check_size, resolve
from sags_brax.render.gl import gl_backend

EMPTY_TILE = 40  # grey level of an unused grid cell


@dataclasses.dataclass
class Stats:
    images: int = 0
    seconds: float = 0.0


def grid(n: int, cols: int | None) -> tuple[int, int]:
    cols = int(cols) if cols else math.ceil(math.sqrt(n))
    if cols < 1:
        raise RenderError(f"cols must be at least 1, got {cols}")
    cols = min(cols, n)
    return math.ceil(n / cols), cols


def film_model(spec) -> mujoco.MjModel:
    """A copy of the spec's model (its visual settings are changed for filming)."""
    return copy.deepcopy(spec.render.model())


def frame_stream(clips: list[Clip], env, width: int, height: int, camera: str | None,
                 layout: str, cols: int | None, trail: bool, hold: int, stats: Stats,
                 model: mujoco.MjModel | None = None):
    """Yield the video's frames (uint8 ``[H, W, 3]``) of ``clips`` filmed as ``env`` (a
    name, spec or env) films, timing the rendering in ``stats`` (the layout as the caller
    checked it)."""
    spec, _ = resolve(env)
    model = film_model(spec) if model is None else model
    view = scene.View(model, spec, camera)
    gl_backend()
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    model.vis.quality.shadowsize = 0
    data = mujoco.MjData(model)
    reached = [c.reached() for c in clips]
    renderer = mujoco.Renderer(model, height, width,
                               max_geom=scene.marker_geoms(clips) + model.ngeom)
    try:
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        px = max(2.0, height / 80)  # trail width in pixels

        def shot(clip, t, rch):
            t0 = time.perf_counter()
            t = min(t, len(clip) - 1)
            data.qpos[:] = clip.qpos[t]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=view.camera(data))
            scene.decorate(renderer.scene, clip, t, rch, trail, px)
            img = renderer.render()
            stats.seconds += time.perf_counter() - t0
            stats.images += 1
            return img

        if layout == "sequence":
            for clip, rch in zip(clips, reached, strict=True):
                for t in range(len(clip)):
                    img = shot(clip, t, rch)
                    yield img
                for _ in range(hold if len(clips) > 1 else 0):
                    yield img
        else:
            rows, ncols = grid(len(clips), cols)
            frame = np.full((rows * height, ncols * width, 3), EMPTY_TILE, np.uint8)
            for t in range(max(len(c) for c in clips)):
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


def prepare(rollouts, goals, waypoints, env, radius, camera, layout, cols):
    """Check a filming request before any rendering: ``(spec, env or None, model, clips)``."""
    spec, obj = resolve(env)
    check_layout(layout)
    model = film_model(spec)
    scene.View(model, spec, camera)  # an unknown camera fails here
    radius = spec.protocol.radius if radius is None else radius
    clips = make_clips(rollouts, goals, waypoints, radius, spec, model.nq)
    if cols is not None:
        grid(1, cols)
    return spec, obj, model, clips


def render_frames(rollouts, goals=None, waypoints=None, *, env, width: int = 320,
                  height: int = 240, camera: str | None = None, layout: str = "tile",
                  cols: int | None = None, trail: bool = True, radius: float | None = None,
                  hold: int = 10) -> np.ndarray:
    """Film rollouts and return the frames, ``uint8 [F, H, W, 3]``.

    Args:
      rollouts: one rollout or a list of them, each the model's ``qpos [T, nq]`` (Amoeba
        and planar: poses ``[x, y, th]``) or a rollout's records (``agent.rollout``: a dict
        with ``qpos`` and ``pos``).
      goals: None, one point of the position plane for every rollout, or one per rollout
        (None for none). waypoints: None, one ``[k, P]`` route for every rollout, or one
        per rollout.
      env: who is filmed: an env name (``sags_brax.make(name)``), its ``TaskSpec`` or the
        env; Amoeba is filmed through the planar body's model.
      width, height: pixels of one rollout's view (even numbers).
      camera: one of ``spec.render.cameras`` (default the first: ``top`` for the arena
        bodies, ``track`` for the suite).
      layout: ``tile``: rollouts side by side in a grid of ``cols`` columns (default
        about square), each ``width x height``; a finished one holds its last frame.
        ``sequence``: one after another, each holding its last frame ``hold`` frames.
      trail: draw the path so far. radius: the drawn size of goals and waypoints (default
        the spec's arrival radius).
    """
    check_size(width, height, 1.0)
    spec, _, model, clips = prepare(rollouts, goals, waypoints, env, radius, camera, layout,
                                    cols)
    return np.stack(list(frame_stream(clips, spec, width, height, camera, layout, cols, trail,
                                      hold, Stats(), model)))
