"""Batched, jitted rollouts, plans and latent fields for an ``Agent``.

Figures and metrics need many rollouts at once (64 random skills, 11 interpolation steps
for each of many skill pairs, a grid of encoder gradients). Each kernel here is one
``jax.jit`` of a ``jax.vmap`` over the batch, with the agent's parameters as arguments:
it compiles once per batch shape and static option (steps, alpha, rule), then runs at
device speed. Kernels are shared by all agents of the same structure (config but for
seed and iterations, env class and options), so a second seed's
agent compiles nothing new.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from sags_brax.planning import follow_waypoints, skill_rollout

_CACHE: dict = {}
_CACHE_SIZE = 8


class _Kernels:
    """The jitted kernels for every agent of one structure. ``ref`` is the first such
    agent: only its env, networks and action table are used (through ``policy``); the
    parameters always come in as arguments."""

    def __init__(self, ref):
        self.ref = ref

        def pol(qp, ep):
            return ref.policy(qp, ep)

        @functools.partial(jax.jit, static_argnames=("steps", "alpha"))
        def rollouts(qp, ep, w, keys, starts, steps, alpha):
            p = pol(qp, ep)
            return jax.vmap(lambda w_, k, s: skill_rollout(p, w_, steps, k, alpha, s))(
                w, keys, starts)

        @functools.partial(jax.jit, static_argnames=("max_steps", "alpha", "rule"))
        def plans(qp, ep, wps, keys, starts, radius, max_steps, alpha, rule):
            p = pol(qp, ep)
            return jax.vmap(lambda g, k, s: follow_waypoints(p, g, max_steps, radius, k, alpha,
                                                             rule, s))(wps, keys, starts)

        @jax.jit
        def field(qp, ep, pts):
            return latent_gradients(pol(qp, ep).latent_fn, pts, ref.env.observation_size)

        self.rollouts, self.plans, self.field = rollouts, plans, field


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
    k = _CACHE.get(key)
    if k is None or (key[0] == "agent" and k.ref is not agent):
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        k = _CACHE[key] = _Kernels(agent)
    return k


def _starts(start, batch: int) -> jnp.ndarray:
    if start is None:
        return jnp.zeros((batch, 3), jnp.float32)
    s = np.asarray(start, np.float32)
    if s.ndim == 1:
        s = np.broadcast_to(s, (batch, s.shape[0]))
    if s.shape[-1] == 2:
        s = np.concatenate([s, np.zeros((batch, 1), np.float32)], axis=-1)
    if s.shape != (batch, 3):
        raise ValueError(f"start must be x,y[,heading] or one per rollout, got shape {s.shape}")
    return jnp.asarray(s)


def rollouts(agent, w, steps: int, alpha: float, key=None, start=None) -> np.ndarray:
    """Roll out each skill of ``w`` ``[B, skills]`` for ``steps`` steps at temperature
    ``alpha`` (0: greedy) from ``start`` (default the origin, heading 0). Returns the
    observations as numpy, ``[B, steps + 1, obs_size]``."""
    w = jnp.asarray(w, jnp.float32)
    if w.ndim != 2 or w.shape[1] != agent.skills:
        raise ValueError(f"w must be [batch, {agent.skills}], got shape {tuple(w.shape)}")
    b = w.shape[0]
    key = jax.random.PRNGKey(0) if key is None else key
    out = kernels(agent).rollouts(agent.q_params, agent.enc_params, w, jax.random.split(key, b),
                                  _starts(start, b), steps=int(steps), alpha=float(alpha))
    return np.asarray(jax.device_get(out))


def plans(agent, waypoints, max_steps: int, alpha: float = 0.01, radius: float = 0.05,
          rule: str = "direction", key=None, start=None):
    """Closed-loop planning for each tour of ``waypoints`` ``[B, k, 2]`` (a goal: k = 1).
    Returns numpy ``(obs [B, max_steps + 1, obs_size], reached [B, k])``, reached = the
    first-arrival step of each waypoint or -1."""
    wps = jnp.asarray(waypoints, jnp.float32)
    if wps.ndim != 3 or wps.shape[-1] != 2:
        raise ValueError(f"waypoints must be [batch, k, 2], got shape {tuple(wps.shape)}")
    b = wps.shape[0]
    key = jax.random.PRNGKey(0) if key is None else key
    obs, reached = kernels(agent).plans(agent.q_params, agent.enc_params, wps,
                                        jax.random.split(key, b), _starts(start, b),
                                        float(radius), max_steps=int(max_steps),
                                        alpha=float(alpha), rule=rule)
    return np.asarray(jax.device_get(obs)), np.asarray(jax.device_get(reached))


def latent_gradients(latent_fn, xy, obs_size: int):
    """``L`` and its gradient with respect to (x, y) at points ``xy`` ``[P, 2]``, on the
    observations ``[x, y, 1, 0, 0, ...]`` (heading 0). ``latent_fn`` maps one observation
    ``[obs_size]`` to ``[n]``. Returns ``(latents [P, n], grads [P, n, 2])``."""
    base = jnp.zeros((obs_size,), jnp.float32)
    if obs_size > 2:
        base = base.at[2].set(1.0)

    def f(p):
        return latent_fn(base.at[:2].set(p))

    xy = jnp.asarray(xy, jnp.float32)
    return jax.vmap(f)(xy), jax.vmap(jax.jacfwd(f))(xy)


@functools.lru_cache(maxsize=None)
def _grid(grid: int, lim: float) -> np.ndarray:
    xs = np.linspace(-lim, lim, grid, dtype=np.float32)
    gx, gy = np.meshgrid(xs, xs)  # gx[r, c] = xs[c], gy[r, c] = xs[r]: image layout
    return np.stack([gx, gy], axis=-1)


def latent_field(agent, grid: int = 41, lim: float = 1.0):
    """The encoder over a ``grid x grid`` lattice of [-lim, lim]^2. Returns numpy
    ``(xy [G, G, 2], latents [G, G, n], grads [G, G, n, 2])`` with ``xy[r, c] =
    (xs[c], xs[r])`` (row = y), ready for ``imshow(origin="lower")``."""
    xy = _grid(int(grid), float(lim))
    lat, jac = kernels(agent).field(agent.q_params, agent.enc_params,
                                    jnp.asarray(xy.reshape(-1, 2)))
    g = int(grid)
    lat, jac = np.asarray(lat), np.asarray(jac)
    return xy, lat.reshape(g, g, -1), jac.reshape(g, g, lat.shape[-1], 2)
