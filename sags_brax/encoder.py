"""The state encoder L and its loss J_L (Sec. III-E); the network is built by the method
(``sags_brax.methods``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sags_brax.networks import MLP
from sags_brax.skills import clamped_log_sigmoid


def encode(net: MLP, params, feat: jax.Array, scale: float) -> jax.Array:
    """``L(s) = scale * MLP(features(s))``: the static latent scale (Sec. III-E). ``feat``
    are the env's ``spec.features(state)`` (``sags_brax.envs.spec``)."""
    return scale * net.apply(params, feat)


def encoder_loss(l_t1, l_t, a, c, lambda_l: float, floor: float = 0.0, l2: str = "norm"):
    """J_L on a batch of transitions, with ``dl = L(s_{t+1}) - L(s_t)``:

    ``J_L = -mean[ A . log sigmoid(C * dl) - lambda_L * ||dl||_2 ]``.

    Gradient flows only through ``L(s_{t+1})``: ``L(s_t)`` is wrapped in ``stop_gradient``
    here, so a caller may pass the live encoder output for both (the paper found this
    crucial). ``l2="squared"`` uses ``lambda_L * ||dl||_2^2`` instead (an experiment; in
    the README's comparison it collapsed the latent). The paper prints
    ``L(s_{t+1}) - L(s_1)`` inside the sigmoid: a typo.
    """
    dl = l_t1 - jax.lax.stop_gradient(l_t)
    score = jnp.sum(a * clamped_log_sigmoid(c * dl, floor), axis=-1)
    sq = jnp.sum(dl * dl, axis=-1)
    if l2 == "norm":
        pen = jnp.sqrt(sq + 1e-12)
    elif l2 == "squared":
        pen = sq
    else:
        raise ValueError(f"l2 must be 'norm' or 'squared', got {l2!r}")
    return -jnp.mean(score - lambda_l * pen)
