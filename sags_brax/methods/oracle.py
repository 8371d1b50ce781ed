"""Oracle rewards: probes of the learner on a fixed, known reward instead of a learnt one.

Registered as methods (``--method oracle_direction`` or ``oracle_forward``), so an oracle
run trains, logs, checkpoints, evaluates and films as any other run does; only the reward
differs, and nothing is learnt but the policy. The "representation" is the identity on
the position plane (the env's first two features, e.g. a suite torso's x, y; padded with
zeros to ``n``), its loss 0.

- ``oracle_direction``: ``r = (dp . w_2 / |w_2|) / dt``, the velocity along the skill's
  direction on the position plane (``w_2``: the first two entries of ``w = A * C``).
  That is SAGS's reward for an encoder fixed at the identity on x, y: an ideal encoder
  for coverage, so what is left is the skill-conditioned policy.
- ``oracle_forward``: ``r = dx / dt`` for every skill, Brax's forward reward without its
  survival and control terms: one task, what Brax's own SAC learns on Ant.

``dt`` is the env's control step (``env.dt``; 1 where the env has none), so the logged
``reward`` is a velocity in m/s. The reward is unscaled (``reward_scale`` 1 by default).
"""

from __future__ import annotations

import jax.numpy as jnp

from sags_brax.methods.sags import SAGS


class OracleDirection(SAGS):
    """The velocity along the skill's direction on the position plane."""

    name = "oracle_direction"

    def __init__(self, config, env=None):
        super().__init__(config, env)
        self.dt = float(getattr(env, "dt", 1.0))

    def init(self, key, feature_size: int):
        return {"z": jnp.zeros(())}  # nothing to learn; a leaf for the optimiser

    def represent(self, params, feat):
        p = feat[..., :2]
        pad = jnp.zeros(p.shape[:-1] + (max(self.n - p.shape[-1], 0),), p.dtype)
        return jnp.concatenate([p, pad], -1)[..., : self.n]

    def reward(self, out_t, out_t1, a, c, scale):
        v = (out_t1 - out_t)[..., :2] / self.dt
        w = jnp.broadcast_to((a * c)[..., :2], v.shape)
        return scale * jnp.sum(v * w, -1) / (jnp.linalg.norm(w, axis=-1) + 1e-8)

    def loss(self, params, f, f1, a, c, lambda_l):
        return 0.0 * params["z"], {}


class OracleForward(OracleDirection):
    """The velocity along +x, whatever the skill."""

    name = "oracle_forward"

    def reward(self, out_t, out_t1, a, c, scale):
        v = (out_t1[..., 0] - out_t[..., 0]) / self.dt
        return scale * jnp.broadcast_to(v, jnp.broadcast_shapes(v.shape, a.shape[:-1]))
