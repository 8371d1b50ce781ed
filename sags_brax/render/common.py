"""What every part of rendering shares: ``RenderError``, size checks, and which env (its
``TaskSpec``) is being filmed."""

from __future__ import annotations

import functools
import math

import numpy as np

from sags_brax.envs import make
from sags_brax.envs.spec import TaskSpec
from sags_brax.errors import InputError

LAYOUTS = ("tile", "sequence")
DEFAULT_FPS = 20.0  # an env without a control step (Amoeba): 20 frames/s


class RenderError(InputError):
    """Rendering cannot run (no GL, unknown env or camera) or was asked something invalid."""


def check_size(width: int, height: int, fps: float) -> None:
    """Even pixel sizes in [16, 4096] and a frame rate in (0, 240], else a RenderError."""
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 16 <= v <= 4096 \
                or v % 2:
            raise RenderError(f"{name} must be an even number of pixels in [16, 4096], got {v!r}")
    if isinstance(fps, bool) or not (isinstance(fps, (int, float, np.floating))
                                     and math.isfinite(fps) and 0 < fps <= 240):
        raise RenderError(f"fps must be in (0, 240], got {fps!r}")


def check_layout(layout: str) -> None:
    if layout not in LAYOUTS:
        raise RenderError(f"unknown layout {layout!r}; allowed: {', '.join(LAYOUTS)}")


@functools.lru_cache(maxsize=8)
def _made(name: str):
    try:
        return make(name)
    except InputError as e:
        raise RenderError(str(e)) from None


def resolve(env):
    """``(spec, env or None)`` of what to film: an env name (``sags_brax.make(name)``,
    built once per process), a ``TaskSpec``, or an env (anything with ``.spec``). A spec
    without ``render`` is a ``RenderError``."""
    if isinstance(env, str):
        obj = _made(env)
        spec = obj.spec
    elif isinstance(env, TaskSpec):
        obj, spec = None, env
    elif isinstance(getattr(env, "spec", None), TaskSpec):
        obj, spec = env, env.spec
    else:
        raise RenderError(f"env must be an env name, a TaskSpec or an env, got {env!r}")
    if spec.render is None:
        raise RenderError(f"{spec.name} cannot be filmed: its spec has no render (a MuJoCo "
                          "model and a qpos map)")
    return spec, obj


def default_fps(env=None) -> float:
    """Real time: one video frame per control step, ``1 / env.dt`` (20 for an env without
    ``dt``, such as Amoeba, or when only a spec is known), capped at 240."""
    dt = getattr(env, "dt", None)
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        return DEFAULT_FPS
    if not (math.isfinite(dt) and dt > 0):
        return DEFAULT_FPS
    return min(round(1.0 / dt, 3), 240.0)


def allowed_cameras(spec) -> str:
    return ", ".join(spec.render.cameras)
