"""Frames to a video file (``.mp4``: H.264; ``.gif``), written atomically: through a temp
file in the same folder, renamed into place at the end, so an error leaves no
half-written file."""

from __future__ import annotations

import itertools
import os
import time
import warnings
from pathlib import Path

from sags_brax.render.common import RenderError, check_size, default_fps
from sags_brax.render.frames import Stats, frame_stream, grid, prepare
from sags_brax.render.gl import gl_backend

CODECS = {".mp4": "h264", ".gif": "gif"}


def check_suffix(out_path) -> str:
    """The codec of ``out_path``'s suffix, else a ``RenderError``."""
    codec = CODECS.get(Path(out_path).suffix.lower())
    if codec is None:
        raise RenderError(f"cannot write {str(out_path)!r}: the video must end in "
                          f"{' or '.join(CODECS)}")
    return codec


def write_video(out_path, frames, fps: float) -> tuple[Path, int, float]:
    """Write ``frames`` (an iterable of uint8 ``[H, W, 3]``) to ``out_path`` atomically.
    Returns ``(path, frames written, seconds spent encoding)``."""
    import imageio_ffmpeg  # heavy (ffmpeg), loaded to write a video
    import mediapy

    out = Path(out_path)
    codec = check_suffix(out)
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


def render_poses(rollouts, out_path, goals=None, waypoints=None, *, env,
                 width: int = 320, height: int = 240, fps: float | None = None,
                 camera: str | None = None, layout: str = "tile", cols: int | None = None,
                 trail: bool = True, radius: float | None = None,
                 hold: int | None = None) -> dict:
    """Film rollouts (see ``render_frames`` for the arguments) into the video ``out_path``
    (``.mp4``: H.264; ``.gif``), written atomically. ``fps`` defaults to real time, one
    frame per control step (``1 / env.dt``; 20 for Amoeba); ``hold`` to half a second.

    Returns ``dict(path, frames, fps, fps_render, images, seconds_render, seconds_write,
    seconds_total, width, height, backend)``: ``fps_render`` is video frames rendered per
    second of rendering (a tiled frame counts once; ``images`` counts the tiles)."""
    check_size(width, height, 1.0 if fps is None else fps)
    check_suffix(out_path)
    spec, obj, model, clips = prepare(rollouts, goals, waypoints, env, radius, camera,
                                      layout, cols)
    fps = default_fps(obj) if fps is None else fps
    return film_clips(clips, out_path, spec, width=width, height=height, fps=fps,
                      camera=camera, layout=layout, cols=cols, trail=trail, hold=hold,
                      model=model)


def film_clips(clips, out_path, env, *, width: int, height: int, fps: float,
               camera: str | None, layout: str, cols: int | None, trail: bool,
               hold: int | None = None, model=None) -> dict:
    """Film ``clips`` (``sags_brax.render.Clip``) as ``env`` (name, spec or env) films into
    ``out_path``; ``render_poses``'s dict. The sizes, frame rate, layout and file name as
    the public entry points (``render_poses``, ``render_agent``) checked them."""
    hold = int(round(fps / 2)) if hold is None else int(hold)
    stats = Stats()
    t0 = time.perf_counter()
    frames = frame_stream(clips, env, width, height, camera, layout, cols, trail, hold, stats,
                          model)
    path, n, t_write = write_video(out_path, frames, fps)
    total = time.perf_counter() - t0
    if layout == "tile":
        rows, ncols = grid(len(clips), cols)
        size = (ncols * width, rows * height)
    else:
        size = (width, height)
    return {"path": str(path), "frames": n, "fps": fps,
            "fps_render": n / max(stats.seconds, 1e-9), "images": stats.images,
            "seconds_render": stats.seconds, "seconds_write": t_write, "seconds_total": total,
            "width": size[0], "height": size[1], "backend": gl_backend()}
