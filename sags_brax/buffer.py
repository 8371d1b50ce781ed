"""A replay buffer of whole episodes, with rewards relabelled in place.

Written here rather than taken from ``brax.training.replay_buffers``: SAGS relabels every
stored reward with the current encoder each iteration, which needs the whole buffer as
arrays of episodes (``L`` is computed once per stored state, T + 1 per episode, instead of
twice per transition), while Brax's queues flatten transitions and only expose sampling.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class EpisodeBuffer:
    obs: jax.Array      # [capacity, T + 1, obs_size]
    a: jax.Array        # [capacity, n] attention
    c: jax.Array        # [capacity, n] conditions
    action: jax.Array   # [capacity, T] int32 action indices
    reward: jax.Array   # [capacity, T] SAGS reward (stored at collection or relabelled)
    size: jax.Array     # int32: episodes filled
    ptr: jax.Array      # int32: next slot to write

    @staticmethod
    def create(capacity: int, steps: int, obs_size: int, n: int) -> EpisodeBuffer:
        return EpisodeBuffer(
            obs=jnp.zeros((capacity, steps + 1, obs_size), jnp.float32),
            a=jnp.zeros((capacity, n), jnp.float32),
            c=jnp.zeros((capacity, n), jnp.float32),
            action=jnp.zeros((capacity, steps), jnp.int32),
            reward=jnp.zeros((capacity, steps), jnp.float32),
            size=jnp.zeros((), jnp.int32),
            ptr=jnp.zeros((), jnp.int32),
        )

    @property
    def capacity(self) -> int:
        return self.obs.shape[0]

    def insert(self, obs, a, c, action, reward) -> EpisodeBuffer:
        """Write a batch of episodes at the ring pointer, overwriting the oldest."""
        k = obs.shape[0]
        idx = (self.ptr + jnp.arange(k)) % self.capacity
        return self.replace(
            obs=self.obs.at[idx].set(obs),
            a=self.a.at[idx].set(a),
            c=self.c.at[idx].set(c),
            action=self.action.at[idx].set(action),
            reward=self.reward.at[idx].set(reward),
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

    def gather(self, e: jax.Array, t: jax.Array):
        """Transitions at indices ``(e, t)``: ``(obs_t, obs_t1, a, c, action, reward)``."""
        return (self.obs[e, t], self.obs[e, t + 1], self.a[e], self.c[e],
                self.action[e, t], self.reward[e, t])

    def sample(self, key: jax.Array, batch: int):
        """``batch`` uniform transitions (see ``gather``)."""
        return self.gather(*self.sample_indices(key, (batch,)))
