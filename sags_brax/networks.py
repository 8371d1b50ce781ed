"""The two MLPs: the soft Q-network Q(s, w, .) and the state encoder L(features(s))."""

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


def features(obs: jax.Array, kind: str) -> jax.Array:
    """What the encoder sees: ``xy`` = the first two observation entries (x, y position;
    for Amoeba and the planar body), ``obs`` = the whole observation."""
    if kind == "xy":
        return obs[..., :2]
    if kind == "obs":
        return obs
    raise ValueError(f"encoder_features must be 'xy' or 'obs', got {kind!r}")


def q_input(obs: jax.Array, w: jax.Array) -> jax.Array:
    """The policy sees the skill ``w = A * C`` concatenated to the observation (Sec. III-E)."""
    return jnp.concatenate([obs, w], axis=-1)
