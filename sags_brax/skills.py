"""Skills z = (A, C), the SAGS reward (eq. 15) and the trajectory score log q(z | dl).

Sign convention (docs/amoeba.md, "Choices where the paper is silent or inconsistent"):
the latent step is ``dl = L(s_{t+1}) - L(s_t)``; the paper's eq. 14/15 print
``L(s_t) - L(s_{t+1})``, a typo.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

LOG2 = math.log(2.0)


def sample_skills(key: jax.Array, batch: int, n: int, attention: str = "exp"):
    """Sample ``batch`` skills: ``C_i`` uniform in {-1, +1}; ``A_i`` ~ Exp(1) or U(0, 1),
    then L1-normalised (Sec. III-E). Returns ``(A, C)``, each ``[batch, n]``."""
    kc, ka = jax.random.split(key)
    c = jnp.where(jax.random.bernoulli(kc, 0.5, (batch, n)), 1.0, -1.0)
    if attention == "exp":
        a = jax.random.exponential(ka, (batch, n))
    elif attention == "uniform":
        a = jax.random.uniform(ka, (batch, n))
    else:
        raise ValueError(f"attention must be 'exp' or 'uniform', got {attention!r}")
    a = a / jnp.maximum(jnp.sum(a, axis=-1, keepdims=True), 1e-12)
    return a, c


def split_skill(w: jax.Array):
    """``(A, C)`` from a skill vector ``w = A * C`` (what the policy sees) for L1-normalised
    attention: ``A = |w| / ||w||_1``,
    ``C = sign(w)`` (a zero entry counts as +1; its attention is 0 anyway)."""
    a = jnp.abs(w)
    a = a / jnp.maximum(jnp.sum(a, axis=-1, keepdims=True), 1e-12)
    c = jnp.where(w < 0, -1.0, 1.0)
    return a, c


def clamped_log_sigmoid(x: jax.Array, floor: float = 0.0) -> jax.Array:
    """``log(max(sigmoid(x), floor))``; ``floor = 0`` is the plain ``log_sigmoid``."""
    y = jax.nn.log_sigmoid(x)
    if floor > 0:
        y = jnp.maximum(y, math.log(floor))
    return y


def log_q(a: jax.Array, c: jax.Array, dl: jax.Array, floor: float = 0.0) -> jax.Array:
    """Eq. 13: ``log q(z | dl) = A . log sigmoid(C * dl) + log 2`` (sum over the last axis)."""
    return jnp.sum(a * clamped_log_sigmoid(c * dl, floor), axis=-1) + LOG2


def sags_reward(a, c, l_t, l_t1, scale: float = 1.0, floor: float = 0.0) -> jax.Array:
    """Eq. 15 with ``dl = L(s_{t+1}) - L(s_t)``:
    ``r_t = scale * (A . log sigmoid(C * dl) + log 2)``."""
    return scale * log_q(a, c, l_t1 - l_t, floor)
