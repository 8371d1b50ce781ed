"""The MLP of every network here (Q-networks, actor, critics, the encoder L) and the
policy input ``[obs, w]``."""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


class MLP(nn.Module):
    """ELU hidden layers, linear output."""

    hidden: Sequence[int]
    out: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for h in self.hidden:
            x = nn.elu(nn.Dense(h)(x))
        return nn.Dense(self.out)(x)


def q_input(obs: jax.Array, w: jax.Array) -> jax.Array:
    """The policy sees the skill ``w = A * C`` concatenated to the observation (Sec. III-E)."""
    return jnp.concatenate([obs, w], axis=-1)
