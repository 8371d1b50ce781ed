"""The MLP of every network here (Q-networks, actor, critics, the encoder L), the
policy input ``[obs, w]``, and the optimiser step at a traced learning rate (sweeps)."""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax


def elu(x: jax.Array) -> jax.Array:
    """ELU, ``x`` for ``x > 0`` else ``exp(x) - 1``, written with ``exp`` where
    ``jax.nn.elu`` uses ``expm1``: XLA's CPU backend vectorises ``exp`` but not ``expm1``,
    and at the networks' shapes the ELU cost up to a sixth of a training iteration
    (``benchmarks/bench_activation.py``). The two differ by at most about 1e-7 (``exp(x) - 1``
    rounds where ``expm1`` does not, near 0), far below anything the learners resolve."""
    return jnp.where(x > 0, x, jnp.exp(jnp.where(x > 0, 0.0, x)) - 1.0)


class MLP(nn.Module):
    """ELU hidden layers (``elu``, looked up when traced), linear output; with ``norm``
    a layer norm before each ELU."""

    hidden: Sequence[int]
    out: int
    norm: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for h in self.hidden:
            x = nn.Dense(h)(x)
            x = elu(nn.LayerNorm()(x) if self.norm else x)
        return nn.Dense(self.out)(x)


def q_input(obs: jax.Array, w: jax.Array) -> jax.Array:
    """The policy sees the skill ``w = A * C`` concatenated to the observation (Sec. III-E)."""
    return jnp.concatenate([obs, w], axis=-1)


def rate_update(tx, rate, grads, opt, params):
    """One step of ``tx``, an optax optimiser built at learning rate 1, at ``rate`` (a
    value, traced in a sweep): ``(new params, new opt state)``. The same result as the
    optimiser built at ``rate``, since the rate is the last, linear step of Adam and AdamW
    in optax (and the same optimiser state)."""
    upd, opt = tx.update(grads, opt, params)
    return optax.apply_updates(params, jax.tree.map(lambda u: u * rate, upd)), opt
