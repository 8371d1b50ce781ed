"""METRA (Park et al. 2024) on the features the SAGS encoder sees.

- Prior: ``z`` uniform on the unit sphere of ``R^n`` (``n = config.skills``); the policy
  sees ``z`` (stored as ``a = |z|``, ``c = sign(z)``).
- Representation ``phi(s) = latent_scale * MLP(f(s))`` (the env's latent scale, as for the
  SAGS encoder: a step of the body should move ``phi`` by about 1).
- Reward: ``r = scale * (phi(s') - phi(s))^T z``.
- Objective: maximise ``E[(phi(s') - phi(s))^T z]`` subject to ``||phi(s') - phi(s)||_2 <= 1``
  through a dual variable ``lambda >= 0``:
  ``J_phi = -mean[(phi(s') - phi(s))^T z + lambda * min(eps, 1 - ||phi(s') - phi(s)||^2)]``
  with ``lambda`` held fixed, and ``lambda = exp(log_lambda)`` learned by gradient descent
  on ``J_lambda = log_lambda * mean[min(eps, 1 - ||phi(s') - phi(s)||^2)]`` (penalty held
  fixed: ``lambda`` grows while the constraint is violated). The paper's slack ``eps =
  1e-3`` and initial ``lambda = 30``. Both are minimised in one step of one optimiser (no
  weight decay on ``log_lambda``).
- Zero-shot goal reaching: ``z = (phi(g) - phi(s)) / ||phi(g) - phi(s)||``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import optax

from sags_brax.encoder import encode
from sags_brax.methods.base import Method

SLACK = 1e-3
LAMBDA_INIT = 30.0


def constraint_penalty(dphi: jax.Array, slack: float = SLACK) -> jax.Array:
    """``min(eps, 1 - ||dphi||_2^2)`` per transition (negative: the constraint is broken)."""
    return jnp.minimum(slack, 1.0 - jnp.sum(dphi * dphi, axis=-1))


def unit(v: jax.Array) -> jax.Array:
    return v / jnp.maximum(jnp.linalg.norm(v, axis=-1, keepdims=True), 1e-8)


class METRA(Method):
    name = "metra"

    def init(self, key, feature_size: int):
        return {"phi": super().init(key, feature_size),
                "log_lambda": jnp.asarray(math.log(LAMBDA_INIT), jnp.float32)}

    def optimizer(self, lr, weight_decay: float):
        def decayed(params):
            return {"phi": jax.tree.map(lambda _: True, params["phi"]), "log_lambda": False}

        return optax.adamw(lr, weight_decay=weight_decay, mask=decayed)

    def sample(self, key, batch: int, attention: str | None = None):  # attention: SAGS's
        z = unit(jax.random.normal(key, (batch, self.n)))
        return jnp.abs(z), jnp.where(z < 0, -1.0, 1.0)

    def represent(self, params, feat):
        return encode(self.net, params["phi"], feat, self.config.latent_scale)

    def reward(self, out_t, out_t1, a, c, scale):
        return scale * jnp.sum((out_t1 - out_t) * (a * c), axis=-1)

    def loss(self, params, f, f1, a, c, lambda_l):
        dphi = self.represent(params, f1) - self.represent(params, f)
        pen = constraint_penalty(dphi)
        lam = jnp.exp(params["log_lambda"])
        objective = jnp.sum(dphi * (a * c), axis=-1) + jax.lax.stop_gradient(lam) * pen
        dual = params["log_lambda"] * jax.lax.stop_gradient(jnp.mean(pen))
        aux = {"dual_lambda": lam, "constraint_violation": jnp.mean(pen < 0)}
        return -jnp.mean(objective) + dual, aux

    def plan(self, target, now, rule: str):
        return unit(target - now)
