"""JAX's persistent compilation cache, on by default for the command line.

A cold ``sags-brax train`` spends much of its time compiling (the training step, then
the eval's kernels); with the cache warm, a second run of the same shapes loads them from
disk. The cache lives in ``$SAGS_BRAX_CACHE`` or ``~/.cache/sags_brax/jax``;
``--no-compile-cache`` or ``SAGS_BRAX_COMPILE_CACHE=0`` turns it off.

XLA logs three lines for each cached CPU program it loads (notes on host features that
do not matter here); ``sags_brax/__init__`` sets ``TF_CPP_MIN_LOG_LEVEL=3`` for the
``sags-brax`` command, before JAX loads, unless it is already set.
"""

from __future__ import annotations

import os

ENV_OFF = "SAGS_BRAX_COMPILE_CACHE"
ENV_DIR = "SAGS_BRAX_CACHE"


def cache_dir() -> str:
    return os.environ.get(ENV_DIR) or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "sags_brax", "jax")


def enable(path: str | None = None) -> str | None:
    """Point JAX's compilation cache at ``path`` (default ``cache_dir()``) and cache every
    program, however quick to compile (an eval makes dozens of small ones: caching them
    took a warm eval from 5.7 to 3.8 s); returns the directory, or ``None`` when
    ``SAGS_BRAX_COMPILE_CACHE=0`` or the directory cannot be created."""
    if os.environ.get(ENV_OFF, "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    import jax

    path = path or cache_dir()
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None  # a read-only home: run without the cache
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path
