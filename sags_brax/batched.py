"""Batched, jitted rollouts, plans and latent fields for an ``Agent``.

Figures and metrics need many rollouts at once (64 random skills, 11 interpolation steps
for each of many skill pairs, a grid of encoder gradients). Each kernel here is one
``jax.jit`` of a ``jax.vmap`` over the batch, with the agent's parameters as arguments:
it compiles once per batch shape and static option (steps, rule; the temperature, the
radius and the random-action flag are arguments), for a pure-jnp env at LLVM -O1
(``compile_cache.quick``: quicker to compile, as fast to run, the same bits), then runs
at device speed.

Rollouts return records (``sags_brax.planning``): dicts of numpy arrays ``obs``, ``feat``
(the encoder's features), ``pos`` (the position plane of ``env.spec``) and, for envs that
can be filmed, ``qpos``, each ``[B, steps + 1, ...]``. Kernels are shared by all agents of
the same structure (config but for seed and iterations, env class and options), so a
second seed's agent compiles nothing new; with the command line's cache on, a pure-jnp
env's rollouts and plans go through ``compile_cache.compiled``, so that a warm process
loads them compiled.
"""

from __future__ import annotations

import collections
import functools
import threading

import jax
import jax.numpy as jnp
import numpy as np

from sags_brax import compile_cache
from sags_brax.errors import InputError
from sags_brax.planning import ON_ARRIVAL, follow_waypoints, skill_rollout

_CACHE: dict = {}
_CACHE_SIZE = 8
_LOCK = threading.RLock()


class _Kernels:
    """The jitted kernels for every agent of one structure. ``ref`` is the first such
    agent: only its env and networks are used (through ``policy``); the parameters always
    come in as arguments."""

    def __init__(self, ref, structure=None):
        self.ref = ref
        self.traces = collections.Counter()  # traces per kernel (tracing MJX is slow)
        keep = structure is not None and compile_cache.keeps(ref.env)
        self._parts = _parts(structure) if keep else None  # None: plain jit
        self._programs: dict = {}

        def pol(pp, ep):
            return ref.policy(pp, ep)

        # the key is split into one per rollout inside the program: eagerly, each split
        # is a program to compile (docs/scale.md, "The eval's random draws as one program")
        def rollouts(pp, ep, w, key, starts, alpha, random, steps):
            self.traces["rollouts"] += 1
            p = pol(pp, ep)
            return jax.vmap(lambda w_, k, s: skill_rollout(p, w_, steps, k, alpha, s, random))(
                w, jax.random.split(key, w.shape[0]), starts)

        def plans(pp, ep, wps, key, starts, radius, alpha, random, stop, max_steps, rule):
            self.traces["plans"] += 1
            p = pol(pp, ep)
            return jax.vmap(lambda g, k, s: follow_waypoints(p, g, max_steps, radius, k, alpha,
                                                             rule, s, random, stop))(
                wps, jax.random.split(key, wps.shape[0]), starts)

        self._options = compile_cache.quick(ref.env)  # -O1 for a pure-jnp env
        quick = functools.partial(jax.jit, compiler_options=self._options)

        @quick
        def field(pp, ep, pts):
            return latent_gradients(pol(pp, ep).latent_fn, pts, field_base(ref.env.spec))

        @quick
        def encode(ep, feat):
            return pol(None, ep).latent_fn(feat)

        if self._parts is None:
            self.rollouts = quick(rollouts, static_argnames=("steps",))
            self.plans = quick(plans, static_argnames=("max_steps", "rule"))
        else:
            self.rollouts = functools.partial(self._call, "rollouts", rollouts)
            self.plans = functools.partial(self._call, "plans", plans)
        self.field, self.encode = field, encode

    def _call(self, name, fn, *args, **static):
        """``fn(*args, **static)`` through its program compiled for these shapes and
        statics, which warm runs load (``compile_cache.compiled``)."""
        shapes = tuple((a.shape, a.dtype, getattr(a, "weak_type", False),
                        compile_cache.placement(a)) for a in jax.tree.leaves(args))
        key = (name, tuple(sorted(static.items())), jax.tree.structure(args), shapes)
        program = self._programs.get(key)
        if program is None:
            with _LOCK:  # threads evaluating agents at once (a sweep) compile it once
                program = self._programs.get(key)
                if program is None:
                    program = compile_cache.compiled(
                        fn, args, f"eval-{name}", self._parts,
                        (*compile_cache.env_classes(self.ref.env), type(self.ref)),
                        static=static, options=self._options)
                    self._programs[key] = program
        return program(*args)


def _structure(agent):
    """What the kernels depend on: the agent's class, its config but for seed and run
    length, and the env's class and simple options. Agents that agree here share compiled
    kernels."""
    env = agent.env
    opts = tuple(sorted((k, v) for k, v in vars(env).items()
                        if isinstance(v, (bool, int, float, str))))
    return (type(agent), agent.config.replace(seed=0, iterations=1), type(env), opts)


def kernels(agent) -> _Kernels:
    """The (cached) kernels for ``agent``; one compile serves all agents of a structure."""
    try:
        key = _structure(agent)
        hash(key)
    except TypeError:  # an env with unhashable options: no sharing
        key = ("agent", id(agent))
    with _LOCK:
        k = _CACHE.get(key)
        if k is None or (key[0] == "agent" and k.ref is not agent):
            if len(_CACHE) >= _CACHE_SIZE:
                _CACHE.pop(next(iter(_CACHE)))
            k = _CACHE[key] = _Kernels(agent, None if key[0] == "agent" else key)
        return k


def _parts(structure) -> dict:
    """What an eval program is built from, for ``compile_cache.program_key``."""
    agent_cls, config, env_cls, opts = structure
    return {"agent": agent_cls.__qualname__, "config": config.to_dict(),
            "env": f"{env_cls.__module__}.{env_cls.__qualname__}", "opts": list(opts)}


def _starts(agent, start, batch: int) -> np.ndarray | jax.Array:
    """Starts ``[batch, start_size]`` for ``env.reset_at``: the spec's default (zeros: the
    origin, heading 0) or ``start``, one for all or one per rollout; a start of only the
    position entries is padded with zeros."""
    spec = agent.env.spec
    size = spec.start_size
    if start is None:  # numpy: an eager jnp.zeros is a program to compile
        return np.zeros((batch, size), np.float32)
    s = np.asarray(start, np.float32)
    if s.ndim == 1:
        s = np.broadcast_to(s, (batch, s.shape[0]))
    if s.ndim == 2 and s.shape[-1] == spec.position_size < size:
        s = np.concatenate([s, np.zeros((batch, size - s.shape[-1]), np.float32)], axis=-1)
    if s.shape != (batch, size):
        raise InputError(f"start must be {','.join(spec.start_names)} (or one per rollout), "
                         f"got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise InputError(f"start must be finite numbers, got {s.tolist()}")
    spec.check_points(s[:, :spec.position_size], "start")
    return jnp.asarray(s)


def _host(tree) -> dict:
    return {k: np.asarray(v) for k, v in jax.device_get(tree).items()}


def rollouts(agent, w, steps: int, alpha: float, key=None, start=None,
             random: bool = False) -> dict:
    """Roll out each skill of ``w`` ``[B, skills]`` for ``steps`` steps at temperature
    ``alpha`` (0: greedy) from ``start`` (default the spec's: the origin). Returns the
    records as numpy, each ``[B, steps + 1, ...]``. ``random``: uniformly random actions
    instead (``w`` then only sets the batch size)."""
    w = jnp.asarray(w, jnp.float32)
    if w.ndim != 2 or w.shape[1] != agent.skills:
        raise InputError(f"w must be [batch, {agent.skills}], got shape {tuple(w.shape)}")
    b = w.shape[0]
    key = jax.random.PRNGKey(0) if key is None else key
    out = kernels(agent).rollouts(agent.policy_params, agent.enc_params, w,
                                  key, _starts(agent, start, b),
                                  jnp.float32(alpha), jnp.bool_(random), steps=int(steps))
    return _host(out)


def plans(agent, waypoints, max_steps: int, alpha: float = 0.01, radius: float = 0.05,
          rule: str = "direction", key=None, start=None, random: bool = False,
          on_arrival: str = "plan"):
    """Closed-loop planning for each tour of ``waypoints`` ``[B, k, P]`` (a goal: k = 1).
    Returns numpy ``(records, reached [B, k])``, reached = the first-arrival step of each
    waypoint or -1. ``random``: uniformly random actions instead (the chance level).
    ``on_arrival`` (``ON_ARRIVAL``): after the last waypoint, ``plan`` on to it or
    ``stop`` (the env's rest action while within the radius: Algorithm 2's ``while not
    arrived``), one compiled kernel for both."""
    if on_arrival not in ON_ARRIVAL:
        raise InputError(f"unknown on_arrival {on_arrival!r}; allowed: {', '.join(ON_ARRIVAL)}")
    wps = jnp.asarray(waypoints, jnp.float32)
    p = agent.env.spec.position_size
    if wps.ndim != 3 or wps.shape[-1] != p:
        raise InputError(f"waypoints must be [batch, k, {p}], got shape {tuple(wps.shape)}")
    b = wps.shape[0]
    key = jax.random.PRNGKey(0) if key is None else key
    recs, reached = kernels(agent).plans(agent.policy_params, agent.enc_params, wps,
                                         key, _starts(agent, start, b),
                                         jnp.float32(radius), jnp.float32(alpha),
                                         jnp.bool_(random), jnp.bool_(on_arrival == "stop"),
                                         max_steps=int(max_steps), rule=rule)
    return _host(recs), np.asarray(jax.device_get(reached))


def field_base(spec) -> jnp.ndarray:
    """The features a latent field is drawn on, with x, y then set per point: zeros (at
    rest), with ``cos th = 1`` (heading 0) for the arena bodies' ``obs`` features."""
    base = jnp.zeros((spec.feature_size,), jnp.float32)
    if spec.feature_names[2:3] == ("cos th",):
        base = base.at[2].set(1.0)
    return base


def latent_gradients(latent_fn, xy, base):
    """``L`` and its gradient with respect to the first two features (x, y) at points
    ``xy`` ``[P, 2]``, on the features ``base`` with x, y set (``field_base``).
    ``latent_fn`` maps one feature vector to ``[n]``. Returns
    ``(latents [P, n], grads [P, n, 2])``."""
    def f(p):
        return latent_fn(base.at[:2].set(p))

    xy = jnp.asarray(xy, jnp.float32)
    return jax.vmap(f)(xy), jax.vmap(jax.jacfwd(f))(xy)


@functools.lru_cache(maxsize=None)
def _grid(grid: int, lim: float) -> np.ndarray:
    xs = np.linspace(-lim, lim, grid, dtype=np.float32)
    gx, gy = np.meshgrid(xs, xs)  # gx[r, c] = xs[c], gy[r, c] = xs[r]: image layout
    return np.stack([gx, gy], axis=-1)


def extent(spec) -> float:
    """Half the side of the square a field or figure shows: the arena's (bounded envs) or
    twice the farthest goal distance (unbounded)."""
    if spec.bounds is not None:
        return float(max(max(abs(v) for v in b) for b in spec.bounds))
    return 2.0 * float(spec.protocol.goal_distance[1]) if spec.protocol.goal_distance else 10.0


def latent_field(agent, grid: int = 41, lim: float | None = None):
    """The encoder over a ``grid x grid`` lattice of [-lim, lim]^2 of the first two
    features (default ``lim``: ``extent(spec)``). Returns numpy ``(xy [G, G, 2], latents
    [G, G, n], grads [G, G, n, 2])`` with ``xy[r, c] = (xs[c], xs[r])`` (row = y), ready for
    ``imshow(origin="lower")``."""
    spec = agent.env.spec
    if spec.goal_dims != (0, 1):
        raise InputError(f"a latent field is drawn over a 2-D position; {spec.name} with "
                         f"features {spec.feature!r} has none")
    xy = _grid(int(grid), extent(spec) if lim is None else float(lim))
    lat, jac = kernels(agent).field(agent.policy_params, agent.enc_params,
                                    jnp.asarray(xy.reshape(-1, 2)))
    g = int(grid)
    lat, jac = np.asarray(lat), np.asarray(jac)
    return xy, lat.reshape(g, g, -1), jac.reshape(g, g, lat.shape[-1], 2)
