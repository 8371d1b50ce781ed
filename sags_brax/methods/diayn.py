"""DIAYN (Eysenbach et al. 2019) on the features the SAGS encoder sees.

- Prior: ``z`` categorical over ``K = config.skills`` skills, ``p(z) = 1 / K``; the policy
  sees the one-hot ``z`` (stored as ``a = one_hot(z)``, ``c = 1``).
- Discriminator ``q(z | f(s))``: a softmax over the representation MLP's ``K`` logits.
- Reward: ``r = scale * (log q(z | f(s')) - log p(z)) = scale * (log q(z | f(s')) + log K)``.
- Discriminator objective: cross-entropy, ``-mean log q(z | f(s'))``.
- No planner: the eval's goal row is best-of-K (run every skill, keep the one that ends
  nearest the goal).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from sags_brax.methods.base import Method


class DIAYN(Method):
    name = "diayn"
    can_plan = False

    def sample(self, key, batch: int, attention: str | None = None):  # attention: SAGS's
        z = jax.random.randint(key, (batch,), 0, self.n)
        a = jax.nn.one_hot(z, self.n)
        return a, jnp.ones_like(a)

    def represent(self, params, feat):
        """The discriminator's logits over the ``K`` skills."""
        return self.net.apply(params, feat)

    def log_q(self, logits, a):
        """``log q(z | f(s))`` for one-hot ``a``."""
        return jnp.sum(a * jax.nn.log_softmax(logits, axis=-1), axis=-1)

    def reward(self, out_t, out_t1, a, c, scale):
        return scale * (self.log_q(out_t1, a) + math.log(self.n))

    def loss(self, params, f, f1, a, c, lambda_l):
        logits = self.represent(params, f1)
        acc = jnp.mean(jnp.argmax(logits, -1) == jnp.argmax(a, -1))
        return -jnp.mean(self.log_q(logits, a)), {"disc_accuracy": acc}

    def score(self, a, c, out_0, out_t):
        """``log q(z | f(s_T)) - log p(z)`` at the end of the trajectory."""
        return self.log_q(out_t, a) + math.log(self.n)

    def basis_skills(self, n: int):
        return np.eye(n, dtype=np.float32)

    def plan(self, target, now, rule: str):
        """No planner (``can_plan`` is False; ``Agent.follow`` refuses). The planning kernel
        still traces this under its random-action flag (the eval's chance row), which
        selects the random action: the zero skill returned here is never acted on."""
        return jnp.zeros_like(target)
