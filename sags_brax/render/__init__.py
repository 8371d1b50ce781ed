"""Offscreen MuJoCo rendering of SAGS rollouts to video, host side.

Rendering never runs inside ``jit``: a rollout (jitted, in ``Agent``) records what the
camera needs, the model's ``qpos`` per step (``env.spec.render.qpos``) and the position
(``records["pos"]``), and this package films it afterwards: for each frame, ``qpos`` goes
into a ``mujoco.MjData``, ``mj_forward``, then ``mujoco.Renderer``. How an env is filmed
is its spec's ``render`` (``sags_brax.envs.spec.RenderSpec``): its ``MjModel`` (Amoeba
is filmed through the planar body's model), its cameras, and whether the camera tracks
the body (the Brax suite) or frames the fixed arena (Amoeba, planar).

Modules: ``gl`` (the GL backend), ``scene`` (cameras, markers, trail,
``world_to_pixel``), ``clips`` (``Clip`` and input checks), ``frames`` (filming clips),
``video`` (frames to a file, atomically), ``agent`` (running an agent and filming it).

Public API:

- ``render_frames(rollouts, goals, waypoints, env=...) -> np.ndarray [F, H, W, 3]``
- ``render_poses(rollouts, out_path, goals, waypoints, env=...) -> dict`` (a video)
- ``render_agent(agent, out_path, skills=..., random=..., goal=..., waypoints=...) -> dict``
- ``world_to_pixel(xy, camera, width, height, env=..., qpos=...)``: where a floor point
  lands in a frame.

``env`` is an env name, a ``TaskSpec`` or an env. The GL backend: ``MUJOCO_GL`` if the
user set it, otherwise EGL then OSMesa. ``RenderError`` (an ``InputError``) says which
backend failed and which Debian package provides it, or what input was bad.
"""

# ruff: noqa: I001  (gl first: it reads MUJOCO_GL before anything else can set it)
from __future__ import annotations

from typing import Sequence

from sags_brax.render.gl import GL_BACKENDS, GL_PACKAGES, gl_backend
from sags_brax.render.common import LAYOUTS, RenderError, check_size, default_fps, resolve
from sags_brax.render.scene import View, world_to_pixel
from sags_brax.render.clips import Clip, check_points, check_skill, make_clips
from sags_brax.render.frames import Stats, film_model, frame_stream, render_frames
from sags_brax.render.video import CODECS, film_clips, render_poses, write_video
from sags_brax.render.agent import check_request, plan_clips, render_agent

__all__: Sequence[str] = (
    "CODECS", "GL_BACKENDS", "GL_PACKAGES", "LAYOUTS", "Clip", "RenderError", "View",
    "Stats", "check_points", "check_request", "check_size", "check_skill", "default_fps",
    "film_clips", "film_model", "frame_stream", "make_clips",
    "gl_backend", "plan_clips", "render_agent", "render_frames", "render_poses", "resolve",
    "world_to_pixel", "write_video",
)
