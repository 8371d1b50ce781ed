"""Batched rollouts, plans and latent fields for an ``Agent``, as numpy records.

Figures and metrics need many rollouts at once (64 random skills, 11 interpolation steps
for each of many skill pairs, a grid of encoder gradients). Each call here runs one of the
agent's kernels (``programs.eval_kernels``: a jitted ``vmap`` over the batch, shared by
every agent of the same structure, so a second seed's agent compiles nothing new) with
settings its caller checked (``planning.check_request`` and ``plan_settings``, at the
public entry points); only the starts and the batch's shape are checked here.

Rollouts return records (``sags_brax.planning``): dicts of numpy arrays ``obs``, ``feat``
(the encoder's features), ``pos`` (the position plane of ``env.spec``) and, for envs that
can be filmed, ``qpos``, each ``[B, steps + 1, ...]``.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from sags_brax.errors import InputError
from sags_brax.programs import eval_kernels


def check_start(spec, start, batch: int = 1) -> np.ndarray:
    """Starts ``[batch, start_size]`` for ``env.reset_at`` from ``start`` (None: the spec's
    default, the origin): one for all or one per rollout, a start of only the position
    entries padded with zeros; finite, and inside the arena where it is a point of the
    position plane. Else a one-line ``InputError``. The one check of a start: the rollouts
    and plans here, and the videos before they compile (``render.check_request``)."""
    size = spec.start_size
    if start is None:  # numpy: an eager jnp.zeros is a program to compile
        return np.zeros((batch, size), np.float32)
    s = np.asarray(start, np.float32)
    if s.ndim == 1:
        s = np.broadcast_to(s, (batch, s.shape[0]))
    in_plane = spec.start_names[:spec.position_size] == spec.position_names
    if s.ndim == 2 and s.shape[-1] == spec.position_size < size and in_plane:
        s = np.concatenate([s, np.zeros((batch, size - s.shape[-1]), np.float32)], axis=-1)
    if s.shape != (batch, size):
        other = f" or {','.join(spec.position_names)}" if in_plane and \
            spec.position_size < size else ""
        raise InputError(f"start must be {','.join(spec.start_names)}{other} (or one per "
                         f"rollout), got {np.asarray(start).tolist()}")
    if not np.all(np.isfinite(s)):
        raise InputError(f"start must be finite numbers, got {s.tolist()}")
    if in_plane:  # a start in the plane
        spec.check_points(s[:, :spec.position_size], "start")
    return s


def _starts(agent, start, batch: int) -> np.ndarray | jax.Array:
    s = check_start(agent.env.spec, start, batch)
    return s if start is None else jnp.asarray(s)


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
    out = eval_kernels(agent).rollouts(agent.policy_params, agent.enc_params, w,
                                  key, _starts(agent, start, b),
                                  jnp.float32(alpha), jnp.bool_(random), steps=int(steps))
    return _host(out)


def plans(agent, waypoints, max_steps: int, settings, key=None, start=None,
          random: bool = False):
    """Closed-loop planning for each tour of ``waypoints`` ``[B, k, P]`` (a goal: k = 1)
    with ``settings`` (``planning.PlanSettings``, as ``planning.plan_settings`` resolved
    and checked them). Returns numpy ``(records, reached [B, k])``, reached = the
    first-arrival step of each waypoint or -1. ``random``: uniformly random actions
    instead (the chance level). One compiled kernel for either ``on_arrival``."""
    wps = jnp.asarray(waypoints, jnp.float32)
    key = jax.random.PRNGKey(0) if key is None else key
    recs, reached = eval_kernels(agent).plans(
        agent.policy_params, agent.enc_params, wps, key, _starts(agent, start, wps.shape[0]),
        jnp.float32(settings.radius), jnp.float32(settings.alpha), jnp.bool_(random),
        jnp.bool_(settings.on_arrival == "stop"), jnp.float32(settings.approach),
        max_steps=int(max_steps), rule=settings.rule)
    return _host(recs), np.asarray(jax.device_get(reached))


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
    unit = spec.feature_unit  # features hold the position in this unit (reacher: its reach)
    lat, jac = eval_kernels(agent).field(agent.policy_params, agent.enc_params,
                                         jnp.asarray(xy.reshape(-1, 2) / unit))
    g = int(grid)
    lat, jac = np.asarray(lat), np.asarray(jac) / unit
    return xy, lat.reshape(g, g, -1), jac.reshape(g, g, lat.shape[-1], 2)
