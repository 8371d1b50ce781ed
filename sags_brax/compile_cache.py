"""JAX's persistent compilation cache, and ours of the training programs, on by default
for the command line.

A cold ``sags-brax train`` spends much of its time compiling (the training step, then
the eval's kernels); with the cache warm, a second run of the same shapes loads them from
disk. The cache lives in ``$SAGS_BRAX_CACHE`` or ``~/.cache/sags_brax/jax``;
``--no-compile-cache`` or ``SAGS_BRAX_COMPILE_CACHE=0`` turns it off.

JAX's cache is keyed by the lowered program, so a warm run still traces and lowers the
training step, its init and the eval's kernels (about 3.5 s of a 13 s Amoeba run):
``compiled`` keeps them as serialised executables (``jax.experimental.
serialize_executable``) in ``executables/`` beside it, keyed by what determines them:
the run's configs, the arguments' types and devices, the source of sags_brax and of the
env's classes, the versions of the libraries, JAX's numerics flags, ``XLA_FLAGS``, the
devices and the CPU. A program changed any other way (a monkeypatch of a function the
step calls) is not seen: for that, ``SAGS_BRAX_EXECUTABLES=0`` keeps JAX's cache and
drops ours, or delete the directory.

XLA logs three lines for each cached CPU program it loads (notes on host features that
do not matter here); ``sags_brax/__init__`` sets ``TF_CPP_MIN_LOG_LEVEL=3`` for the
``sags-brax`` command, before JAX loads, unless it is already set.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import inspect
import json
import os
import pickle
import threading

ENV_OFF = "SAGS_BRAX_COMPILE_CACHE"
ENV_DIR = "SAGS_BRAX_CACHE"
ENV_EXEC = "SAGS_BRAX_EXECUTABLES"  # 0: JAX's cache only, no executables of ours
KEEP_EXECUTABLES = 32  # the most recently used kept; older ones are deleted
_LIBS = ("jax", "jaxlib", "brax", "flax", "optax", "mujoco", "mujoco-mjx", "numpy")
_JAX_FLAGS = ("jax_enable_x64", "jax_default_matmul_precision", "jax_threefry_partitionable",
              "jax_default_prng_impl")
_exec_dir: str | None = None  # set by enable(); None: ``compiled`` only compiles
# XLA options for programs of pure-jnp envs that run briefly (a run's init, the eval's
# kernels; ``quick``): LLVM at -O1 instead of -O3 compiles them in 0.6 to 0.8 of the time
# (Amoeba's init 1.54 -> 0.98 s; a cold eval of an Amoeba agent 6.7 -> 5.5 s) and they run as
# fast (a warm eval 0.20-0.21 s either way), with bitwise the same results (init's state;
# every record of the evals of Amoeba runs at n = 2 and n = 8). Not for MJX envs: Ant's
# physics differed from the first step of an eval (planar's eval did not). Not for the
# training step either: its numbers change at -O1 or -O2 (LLVM vectorises it otherwise)
# and it runs long enough for -O3 to pay (docs/scale.md, "Brief programs at -O1").
QUICK = {"xla_backend_optimization_level": 1}


def cache_dir() -> str:
    return os.environ.get(ENV_DIR) or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "sags_brax", "jax")


def enable(path: str | None = None) -> str | None:
    """Point JAX's compilation cache at ``path`` (default ``cache_dir()``) and cache every
    program, however quick to compile (an eval makes dozens of small ones: caching them
    took a warm eval from 5.7 to 3.8 s), and keep ``compiled``'s executables in its
    ``executables/`` (unless ``SAGS_BRAX_EXECUTABLES=0``); returns the directory, or
    ``None`` when ``SAGS_BRAX_COMPILE_CACHE=0`` or the directory cannot be created."""
    if _off(ENV_OFF):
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
    global _exec_dir
    _exec_dir = None if _off(ENV_EXEC) else os.path.join(path, "executables")
    return path


def _off(var: str) -> bool:
    return os.environ.get(var, "1").strip().lower() in ("0", "false", "no", "off")


def disable_executables() -> None:
    """Stop keeping and loading the training programs (JAX's own cache is untouched)."""
    global _exec_dir
    _exec_dir = None


def _source_digest(files) -> str:
    h = hashlib.sha256()
    for f in sorted(set(files)):
        h.update(f.encode())
        with open(f, "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()


@functools.cache
def _package_source() -> str:
    """The digest of sags_brax's source (once a process: it does not change under it)."""
    root = os.path.dirname(os.path.abspath(__file__))
    return _source_digest(
        os.path.join(d, f) for d, _, fs in os.walk(root) for f in fs if f.endswith(".py"))


# Env backends whose programs are kept: pure jnp. A kept MJX program (Ant's training step)
# loaded and then crashed the process (SIGSEGV) on its first run here, so MJX envs stay
# with JAX's cache alone.
KEPT_BACKENDS = ("kinematic", "jnp")


def _chain(env) -> list:
    """``env`` and the envs it wraps (``_env`` as in ``SuiteEnv``, ``env`` as in Brax's)."""
    chain = []
    while env is not None and not isinstance(env, str) and len(chain) < 8:
        chain.append(env)
        env = getattr(env, "_env", None) or getattr(env, "env", None)
    return chain


def keeps(env) -> bool:
    """Whether ``compiled`` may keep and load programs of ``env``: its backend and those
    of the envs it wraps in ``KEPT_BACKENDS``."""
    return all(getattr(e, "backend", None) in KEPT_BACKENDS for e in _chain(env))


def quick(env) -> dict | None:
    """The compiler options for ``env``'s brief programs: ``QUICK`` for a pure-jnp env
    (``keeps``), else None (XLA's defaults)."""
    return QUICK if keeps(env) else None


def env_classes(env) -> tuple:
    """The classes whose source an env's programs are built from: its own and the wrapped
    envs'."""
    return tuple(type(e) for e in _chain(env))


def _class_files(classes) -> list[str]:
    files = []
    for c in classes:
        for k in type.mro(c):
            try:
                f = inspect.getsourcefile(k)
            except TypeError:  # a builtin
                continue
            if f and os.path.isfile(f):
                files.append(os.path.abspath(f))
    return files


@functools.cache
def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            return next((line for line in fh if line.startswith("flags")), "")
    except OSError:
        import platform

        return platform.processor() or platform.machine()


def placement(x) -> str:
    """The device an argument is on: a ``jax.Array``'s own (its sharding, if it spans
    several) or a ``jax.ShapeDtypeStruct``'s sharding, the default device for anything
    else (where jit puts a numpy array, and a compiled program takes it)."""
    import jax

    sharding = getattr(x, "sharding", None) \
        if isinstance(x, (jax.Array, jax.ShapeDtypeStruct)) else None
    if sharding is None:
        return f"device {jax.devices()[0].id}"
    devices = sharding.device_set
    return f"device {next(iter(devices)).id}" if len(devices) == 1 else str(x.sharding)


def _spread(leaves) -> bool:
    import jax

    return any(isinstance(x, jax.Array) and len(x.sharding.device_set) > 1 for x in leaves)


@functools.cache
def _versions() -> dict:
    """The libraries' versions (read once a process: installs do not change under it)."""
    import importlib.metadata as md

    versions = {}
    for lib in _LIBS:
        try:
            versions[lib] = md.version(lib)
        except md.PackageNotFoundError:
            versions[lib] = None
    return versions


def program_key(name: str, parts, args, classes=()) -> str:
    """The cache key of program ``name`` for ``args``: a digest of ``parts`` (what the
    caller's program is built from, JSON-able), the arguments' types, devices and tree,
    the source of sags_brax and of ``classes`` (and their bases), the libraries'
    versions, JAX's numerics flags, ``XLA_FLAGS``, the devices and the CPU."""
    import jax

    leaves, tree = jax.tree.flatten(args)
    doc = {"name": name, "parts": parts, "tree": str(tree),
           "args": [f"{jax.typeof(x)} {placement(x)}" for x in leaves], "versions": _versions(),
           "flags": {f: str(getattr(jax.config, f, None)) for f in _JAX_FLAGS},
           "xla_flags": os.environ.get("XLA_FLAGS", ""),
           "devices": [f"{d.platform}:{d.device_kind}" for d in jax.devices()],
           "cpu": _cpu(), "package": _package_source(),
           "classes": _source_digest(_class_files(classes))}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def compiled(fn, args, name: str, parts, classes=(), static=None, donate_argnums=(),
             key_args=None, keep=True, options=None):
    """``jax.jit(fn, donate_argnums=..., compiler_options=options)`` compiled for ``args``
    and the static arguments ``static`` (by name): a function of ``args`` alone. Loaded
    from the executables directory when ``program_key`` finds it there; else lowered,
    compiled and kept.
    ``args`` may be a function that returns them (called only to compile), with
    ``key_args`` what determines their types for the key (e.g. the init's arguments for
    the step, whose argument is the init's result).
    Without ``enable`` (or after ``disable_executables``), with ``keep`` False (an env
    that ``keeps`` refuses), or for arguments spread over several devices (kept to
    single-device programs), it is the jitted ``fn``.
    A file that cannot be read is compiled anew; one that cannot be written is skipped.

    The program is compiled under a name of its own key (``step_<key>``, where JAX's
    cache would have ``jit_step``): JAX's cache keys by the module, name included, so it
    holds this program only if this key was compiled before. An executable JAX's cache
    gives back does not serialise whole (it runs, but the copy would fail with "Function
    ... not found"), so when JAX's cache served it (its file of ours deleted) nothing is
    kept."""
    import jax

    static = static or {}
    jitted = jax.jit(fn, donate_argnums=donate_argnums, static_argnames=tuple(static),
                     compiler_options=options)
    if not keep or _exec_dir is None or _spread(
            jax.tree.leaves(args if key_args is None else key_args)):
        # compiled at the first call, as any jit
        return functools.partial(jitted, **static) if static else jitted
    from jax.experimental import serialize_executable

    key = program_key(name, {"parts": parts, "static": static, "options": options},
                      args if key_args is None else key_args, classes)
    path = os.path.join(_exec_dir, f"{name}-{key[:40]}.pkl")
    if os.path.exists(path):
        try:
            with open(path, "rb") as fh:
                payload, in_tree, out_tree, ids = pickle.load(fh)
            devices = {d.id: d for d in jax.devices()}
            program = serialize_executable.deserialize_and_load(
                payload, in_tree, out_tree, execution_devices=[devices[i] for i in ids])
            os.utime(path)  # most recently used
            return program
        except Exception:  # a truncated or foreign file: compile it again
            with contextlib.suppress(OSError):
                os.remove(path)

    @functools.wraps(fn)
    def named(*a, **k):
        return fn(*a, **k)

    named.__name__ = named.__qualname__ = f"{name.replace('-', '_')}_{key[:16]}"
    _listen()
    hits = getattr(_jax_cache_hits, "n", 0)
    args = args() if callable(args) else args
    program = jax.jit(named, donate_argnums=donate_argnums, static_argnames=tuple(static),
                      compiler_options=options).lower(*args, **static).compile()
    if getattr(_jax_cache_hits, "n", 0) > hits:
        return program  # from JAX's cache: runs, but would not load back from a copy
    try:
        from sags_brax.checkpoint import atomic_write

        # the devices it runs on (by default a loaded program would take all of them)
        ids = sorted({d.id for sh in jax.tree.leaves((program.input_shardings,
                                                       program.output_shardings))
                      for d in sh.device_set})
        atomic_write(path, pickle.dumps((*serialize_executable.serialize(program), ids)))
        _prune(_exec_dir)
    except Exception:  # a read-only or full disk, or a tree that does not pickle: no copy
        pass
    return program


_jax_cache_hits = threading.local()  # per thread: compiles run in several
_listening = threading.Lock()
_listener = None


def _listen() -> None:
    """Count JAX's persistent-cache hits per thread (``jax.monitoring`` calls listeners
    in the thread that compiles)."""
    global _listener
    with _listening:
        if _listener is not None:
            return
        import jax

        def on_event(event: str, **_):
            if event == "/jax/compilation_cache/cache_hits":
                _jax_cache_hits.n = getattr(_jax_cache_hits, "n", 0) + 1

        jax.monitoring.register_event_listener(on_event)
        _listener = on_event


def _prune(directory: str, keep: int = KEEP_EXECUTABLES) -> None:
    files = [os.path.join(directory, f) for f in os.listdir(directory) if f.endswith(".pkl")]
    for f in sorted(files, key=os.path.getmtime)[:-keep]:
        os.remove(f)
