"""A replay buffer of whole episodes, with rewards relabelled in place.

Written here rather than taken from ``brax.training.replay_buffers``: SAGS relabels every
stored reward with the current encoder each iteration, which needs the whole buffer as
arrays of episodes (``L`` is computed once per stored state, T + 1 per episode, instead of
twice per transition), while Brax's queues flatten transitions and only expose sampling.

Each episode keeps the policy's observations and the encoder's features (``env.spec``'s
``features``: for the suite they come from the physics state, not the observation), the
skill ``(A, C)``, the actions (indices into an action table, or continuous vectors) and
the SAGS rewards, and where an episode has ended (a suite body's fall or Brax's
termination: the trainer's ``end_on_flip`` / ``end_unhealthy`` / ``terminate``), so that
the learner bootstraps no value past an end.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from flax import struct


class Batch(NamedTuple):
    """Transitions ``s_t -> s_{t+1}`` under skill ``(a, c)``."""

    obs: jax.Array
    next_obs: jax.Array
    feat: jax.Array
    next_feat: jax.Array
    a: jax.Array
    c: jax.Array
    action: jax.Array
    reward: jax.Array
    done: jax.Array | float = 0.0   # 1 where s_{t+1} has ended: no value after it
    alive: jax.Array | float = 1.0  # 0 where s_t had ended already: a frozen step
    steps: jax.Array | float = 1.0  # the env steps from s_t to s_{t+1} (``gather``'s n)


@struct.dataclass
class EpisodeBuffer:
    obs: jax.Array      # [capacity, T + 1, obs_size]
    feat: jax.Array     # [capacity, T + 1, feature_size]
    a: jax.Array        # [capacity, n] attention
    c: jax.Array        # [capacity, n] conditions
    action: jax.Array   # [capacity, T, *action_shape] (int32 indices or float vectors)
    reward: jax.Array   # [capacity, T] SAGS reward (stored at collection or relabelled)
    ended: jax.Array    # [capacity, T + 1] 1 where the episode has ended by that state
    size: jax.Array     # int32: episodes filled
    ptr: jax.Array      # int32: next slot to write

    @staticmethod
    def create(capacity: int, steps: int, obs_size: int, feature_size: int, n: int,
               action_shape: tuple[int, ...] = (), action_dtype=jnp.int32) -> EpisodeBuffer:
        return EpisodeBuffer(
            obs=jnp.zeros((capacity, steps + 1, obs_size), jnp.float32),
            feat=jnp.zeros((capacity, steps + 1, feature_size), jnp.float32),
            a=jnp.zeros((capacity, n), jnp.float32),
            c=jnp.zeros((capacity, n), jnp.float32),
            action=jnp.zeros((capacity, steps) + tuple(action_shape), action_dtype),
            reward=jnp.zeros((capacity, steps), jnp.float32),
            ended=jnp.zeros((capacity, steps + 1), jnp.float32),
            size=jnp.zeros((), jnp.int32),
            ptr=jnp.zeros((), jnp.int32),
        )

    @property
    def capacity(self) -> int:
        return self.obs.shape[0]

    def slots(self, k: int) -> jax.Array:
        """The ``k`` slots the next ``insert`` of ``k`` episodes writes."""
        return (self.ptr + jnp.arange(k)) % self.capacity

    def insert(self, obs, feat, a, c, action, reward, ended=None) -> EpisodeBuffer:
        """Write a batch of episodes at the ring pointer, overwriting the oldest
        (``ended`` ``[k, T + 1]``: none has ended where left out)."""
        k = obs.shape[0]
        idx = self.slots(k)
        return self.replace(
            obs=self.obs.at[idx].set(obs),
            feat=self.feat.at[idx].set(feat),
            a=self.a.at[idx].set(a),
            c=self.c.at[idx].set(c),
            action=self.action.at[idx].set(action),
            reward=self.reward.at[idx].set(reward),
            ended=self.ended.at[idx].set(0.0 if ended is None else ended),
            size=jnp.minimum(self.size + k, self.capacity),
            ptr=(self.ptr + k) % self.capacity,
        )

    def sample_indices(self, key: jax.Array, shape: tuple[int, ...]):
        """Uniform ``(episode, step)`` indices of stored transitions, of ``shape`` each.
        Drawing all of an iteration's indices at once keeps the RNG out of the update loop."""
        ke, kt = jax.random.split(key)
        e = jax.random.randint(ke, shape, 0, self.size)
        t = jax.random.randint(kt, shape, 0, self.action.shape[1])
        return e, t

    def gather(self, e: jax.Array, t: jax.Array, n: int = 1, discount: float = 1.0) -> Batch:
        """The transitions at indices ``(e, t)``; with ``n`` > 1 the n-step ones: from
        ``s_t`` to ``s_{t+m}``, ``m`` the ``n`` steps or fewer where the episode ends
        (``ended``) or is cut (its last state) first, the reward ``sum_k discount^k
        r_{t+k}`` over those ``m`` steps, ``steps`` = ``m``."""
        if n == 1:
            return Batch(self.obs[e, t], self.obs[e, t + 1], self.feat[e, t],
                         self.feat[e, t + 1], self.a[e], self.c[e], self.action[e, t],
                         self.reward[e, t], self.ended[e, t + 1], 1.0 - self.ended[e, t])
        T = self.action.shape[1]
        idx = t[..., None] + jnp.arange(n)                      # [..., n] the steps
        inside = (idx < T).astype(jnp.float32)
        idx = jnp.minimum(idx, T - 1)
        ends = self.ended[e[..., None], idx + 1] * inside       # an end at s_{t+k+1}
        # step k counts while no end came before it: inside, and no end at s_{t+1..t+k}
        counts = inside * jnp.cumprod(1.0 - jnp.pad(ends[..., :-1], [(0, 0)] * t.ndim
                                                    + [(1, 0)]), axis=-1)
        m = counts.sum(-1).astype(jnp.int32)
        weights = counts * discount ** jnp.arange(n, dtype=jnp.float32)
        reward = jnp.sum(weights * self.reward[e[..., None], idx], axis=-1)
        return Batch(self.obs[e, t], self.obs[e, t + m], self.feat[e, t], self.feat[e, t + m],
                     self.a[e], self.c[e], self.action[e, t], reward, self.ended[e, t + m],
                     1.0 - self.ended[e, t], m.astype(jnp.float32))

    def sample(self, key: jax.Array, batch: int) -> Batch:
        """``batch`` uniform transitions (see ``gather``)."""
        return self.gather(*self.sample_indices(key, (batch,)))
