"""Zero-shot motion planning (Algorithm 2, Sec. III-F) and skill rollouts.

Each step of closed-loop planning: ``dl = L(target) - L(s_t)``, ``C = sign(dl)`` and an
attention ``A`` by one of three rules, then act with ``w = A * C``:

- ``direction``: ``A = |dl| / ||dl||_1``, the rule the original code used (default);
- ``paper``: eq. 17, ``A = log sigmoid(C * dl) / ||log sigmoid(C * dl)||_1``, taken in
  magnitude so that A is a valid attention (non-negative, sums to 1): as printed, every
  entry is negative and would flip ``w``. It weighs dimensions with small ``|dl|`` most;
- ``argmax``: one-hot at the largest ``log sigmoid(C * dl)``, i.e. the largest ``|dl|``
  (the exact maximiser of ``A . log sigmoid(C * dl)`` over the simplex).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from sags_brax.agents import soft_q
from sags_brax.networks import q_input

ATTENTION_RULES = ("direction", "paper", "argmax")


def check_points(points, what: str) -> np.ndarray:
    """``[k, 2]`` finite x, y points inside the arena [-1, 1]^2, else a one-line
    ``ValueError`` naming the bad point and what is allowed."""
    arr = np.asarray(points, np.float32)
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise ValueError(f"{what} must be x,y pairs, got an array of shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite numbers, got {arr.tolist()}")
    bad = np.abs(arr) > 1.0
    if bad.any():
        p = arr[np.argwhere(bad)[0][0]].tolist()
        raise ValueError(f"{what} {p} is outside the arena; allowed: x and y in [-1, 1]")
    return arr


def plan_skill(dl: jax.Array, rule: str = "direction"):
    """``(A, C)`` for a desired latent step ``dl`` (last axis = skills)."""
    c = jnp.where(dl < 0, -1.0, 1.0)
    if rule == "direction":
        mag = jnp.abs(dl)
    elif rule == "paper":
        mag = jnp.abs(jax.nn.log_sigmoid(c * dl))
    elif rule == "argmax":
        mag = jax.nn.one_hot(jnp.argmax(jax.nn.log_sigmoid(c * dl), axis=-1), dl.shape[-1])
    else:
        raise ValueError(f"unknown attention rule {rule!r}; allowed: {', '.join(ATTENTION_RULES)}")
    total = jnp.sum(mag, axis=-1, keepdims=True)
    n = dl.shape[-1]
    a = jnp.where(total > 0, mag / jnp.where(total > 0, total, 1.0), 1.0 / n)
    return a, c


class Policy:
    """What a rollout needs: the env, the action table, the Q-net and the encoder.

    ``q_fn(obs, w) -> Q values`` and ``latent_fn(obs) -> L(s)`` close over parameters.
    """

    def __init__(self, env, table, q_fn, latent_fn):
        self.env, self.table, self.q_fn, self.latent_fn = env, table, q_fn, latent_fn


def _start(env, key, start):
    state = env.reset(key)
    if start is None:
        return state
    return env.reset_at(key, start)


def skill_rollout(pol: Policy, w, steps: int, key, alpha: float, start=None):
    """Roll out the fixed skill ``w = A * C`` for ``steps`` steps: observations
    ``[steps + 1, obs_size]``. ``start`` is an optional pose ``[x, y, th]``."""
    k0, key = jax.random.split(key)
    state = _start(pol.env, k0, start)

    def body(state, k):
        idx = soft_q.act(k, pol.q_fn(state.obs, w), alpha)
        return pol.env.step(state, pol.table[idx]), state.obs

    last, obs = jax.lax.scan(body, state, jax.random.split(key, steps))
    return jnp.concatenate([obs, last.obs[None]], axis=0)


def goal_obs(obs: jax.Array, goal_xy: jax.Array) -> jax.Array:
    """The observation of the target: the current one with x, y set to the goal."""
    return obs.at[..., :2].set(goal_xy)


def follow_waypoints(pol: Policy, waypoints, max_steps: int, radius: float, key,
                     alpha: float = 0.01, rule: str = "direction", start=None):
    """Closed-loop planning along ``waypoints`` ``[k, 2]`` (a goal is ``k = 1``).

    The target switches to the next waypoint once within ``radius`` of the current one.
    Returns ``(obs [max_steps + 1, obs_size], reached [k] first-arrival step or -1)``.
    """
    k = waypoints.shape[0]
    k0, key = jax.random.split(key)
    state = _start(pol.env, k0, start)

    def body(carry, kk):
        state, i, reached, t = carry
        obs = state.obs
        dist = jnp.linalg.norm(obs[:2] - waypoints[i])
        hit = dist < radius
        reached = jnp.where(hit & (reached[i] < 0), reached.at[i].set(t), reached)
        i = jnp.where(hit, jnp.minimum(i + 1, k - 1), i)
        target = waypoints[i]
        dl = pol.latent_fn(goal_obs(obs, target)) - pol.latent_fn(obs)
        a, c = plan_skill(dl, rule)
        idx = soft_q.act(kk, pol.q_fn(obs, a * c), alpha)
        return (pol.env.step(state, pol.table[idx]), i, reached, t + 1), obs

    init = (state, jnp.zeros((), jnp.int32), -jnp.ones((k,), jnp.int32), jnp.zeros((), jnp.int32))
    (last, i, reached, t), obs = jax.lax.scan(body, init, jax.random.split(key, max_steps))
    obs = jnp.concatenate([obs, last.obs[None]], axis=0)
    # the last observation may arrive too
    dist = jnp.linalg.norm(last.obs[:2] - waypoints[i])
    reached = jnp.where((dist < radius) & (reached[i] < 0), reached.at[i].set(t), reached)
    return obs, reached


def make_policy(env, table, nets, q_params, enc_params, config) -> Policy:
    from sags_brax.encoder import encode

    def q_fn(obs, w):
        return nets.q.apply(q_params, q_input(obs, w))

    def latent_fn(obs):
        return encode(nets.encoder, enc_params, obs, config.encoder_features, config.latent_scale)

    return Policy(env, table, q_fn, latent_fn)
