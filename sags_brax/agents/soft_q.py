"""Discrete soft Q-learning (Haarnoja et al. 2017), the SAGS policy.

``V(s) = alpha * logsumexp(Q(s, .) / alpha)`` and ``pi(a | s) ∝ exp(Q(s, a) / alpha)``;
the TD target is ``r + gamma * V_target(s')`` (episodes are cut by length, never ended).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def soft_value(q: jax.Array, alpha: float) -> jax.Array:
    """``V = alpha * logsumexp(Q / alpha)`` over the last (action) axis."""
    return alpha * jax.nn.logsumexp(q / alpha, axis=-1)


def policy_entropy(q: jax.Array, alpha: float) -> jax.Array:
    """Entropy (nats) of ``softmax(Q / alpha)``."""
    logp = jax.nn.log_softmax(q / alpha, axis=-1)
    return -jnp.sum(jnp.exp(logp) * logp, axis=-1)


def act(key: jax.Array, q: jax.Array, alpha: float) -> jax.Array:
    """Sample an action index from ``softmax(Q / alpha)``; ``alpha = 0`` acts greedily.

    ``alpha`` is a Python float (static), so the greedy branch is chosen at trace time."""
    if alpha == 0:
        return jnp.argmax(q, axis=-1)
    return jax.random.categorical(key, q / alpha, axis=-1)


def td_loss(q_sa: jax.Array, reward: jax.Array, q_next_target: jax.Array, alpha: float,
            discount: float) -> jax.Array:
    """Mean squared soft Bellman error, ``(Q(s, a) - (r + gamma V_target(s')))^2``."""
    target = reward + discount * soft_value(q_next_target, alpha)
    return jnp.mean((q_sa - jax.lax.stop_gradient(target)) ** 2)
