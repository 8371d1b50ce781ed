"""The offscreen GL backend: ``MUJOCO_GL`` if the user set it, otherwise EGL then OSMesa
(both serve on a CPU machine through Mesa's llvmpipe), picked once per process."""

from __future__ import annotations

import os
import sys
import warnings

_USER_GL = os.environ.get("MUJOCO_GL", "").strip().lower()
# Effective only where mujoco is not imported yet; gl_backend() picks one at run time anyway.
os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402

from sags_brax.render.common import RenderError  # noqa: E402

GL_BACKENDS = ("egl", "osmesa", "glfw")
GL_PACKAGES = {  # Debian packages that provide each MUJOCO_GL backend
    "egl": "libegl1 libgl1-mesa-dri",
    "osmesa": "libosmesa6",
    "glfw": "libglfw3 libgl1-mesa-dri (and a display)",
}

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
