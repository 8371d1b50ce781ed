"""What the three methods share: the representation network (an MLP on the features,
``config.hidden_layers`` x ``config.hidden_size``, ``n = config.skills`` outputs)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sags_brax.networks import MLP


class Method:
    name = "base"
    can_plan = True

    def __init__(self, config, env=None):  # env: the env it trains on (unused here)
        self.config = config
        self.n = config.skills
        self.net = MLP(hidden=(config.hidden_size,) * config.hidden_layers, out=config.skills)

    def init(self, key: jax.Array, feature_size: int):
        return self.net.init(key, jnp.zeros((1, feature_size)))

    def optimizer(self, lr, weight_decay: float):
        return optax.adamw(lr, weight_decay=weight_decay)

    def score(self, a, c, out_0, out_t):
        return None

    def basis_skills(self, n: int):
        """A finite set of skills ``[k, n]``: ``+e_i`` then ``-e_i`` for each dimension (one
        per latent direction: the skill-path figure); DIAYN's are all of its skills."""
        eye = np.eye(n, dtype=np.float32)
        return np.concatenate([eye, -eye])
