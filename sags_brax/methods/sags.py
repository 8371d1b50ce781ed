"""SAGS (the paper): skills ``(A, C)``, reward eq. 15, encoder objective J_L (Sec. III-E),
planning by Algorithm 2. The functions themselves live in ``sags_brax.skills``,
``sags_brax.encoder`` and ``sags_brax.planning``."""

from __future__ import annotations

from sags_brax.encoder import encode, encoder_loss
from sags_brax.methods.base import Method
from sags_brax.planning import sags_plan
from sags_brax.skills import log_q, sags_reward, sample_skills


class SAGS(Method):
    name = "sags"

    def sample(self, key, batch: int, attention: str | None = None):
        """``(A, C)`` with ``A`` by ``attention`` (default ``config.attention``; Fig. 4 and
        the eval's coverage draw ``exp`` whatever the training used)."""
        return sample_skills(key, batch, self.n, attention or self.config.attention)

    def represent(self, params, feat):
        """``L(s) = latent_scale * MLP(features(s))``."""
        return encode(self.net, params, feat, self.config.latent_scale)

    def reward(self, out_t, out_t1, a, c, scale):
        return sags_reward(a, c, out_t, out_t1, scale, self.config.sigmoid_floor)

    def loss(self, params, f, f1, a, c, lambda_l):
        cfg = self.config
        return encoder_loss(self.represent(params, f1), self.represent(params, f), a, c,
                            lambda_l, cfg.sigmoid_floor, cfg.l2_penalty), {}

    def score(self, a, c, out_0, out_t):
        """Eq. 13 on the whole trajectory: ``log q(z | L(s_T) - L(s_0))``."""
        return log_q(a, c, out_t - out_0)

    def plan(self, target, now, rule: str):
        return sags_plan(target, now, rule)
