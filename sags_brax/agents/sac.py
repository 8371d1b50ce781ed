"""Continuous soft Q-learning in its soft actor-critic form (Haarnoja et al. 2018), the
SAGS policy for continuous action spaces (Brax's suite).

- Policy ``pi(a | obs, w)``: tanh-Gaussian, ``a = tanh(u)``, ``u ~ N(mu, sigma)``, with
  ``log pi(a) = log N(u) - sum log(1 - tanh(u)^2)``.
- Twin soft Q-functions ``Q_k(obs, w, a)`` with Polyak-averaged targets
  (``target <- tau * online + (1 - tau) * target`` each update).
- Critic loss: ``sum_k (Q_k(s, a) - y)^2 / 2`` with
  ``y = r + gamma * (1 - done) * (min_k Q_k_target(s', a') - alpha * log pi(a' | s'))``,
  ``a' ~ pi(s')``; ``done`` is 1 where ``s'`` has ended (a suite body's fall with
  ``end_on_flip``, or Brax's termination: ``Batch.done``) and 0 for an episode cut by
  its length, which bootstraps. With ``config.n_step`` the transition spans ``m`` env
  steps (``Batch.steps``: n, fewer at an end or a cut), ``r`` is their discounted sum
  (``EpisodeBuffer.gather``) and ``gamma`` is ``gamma^m``; the entropy bonus is taken at
  ``s'`` only, as in the usual n-step SAC.
- Critics: MLPs, with ``config.critic_norm`` a layer norm before each hidden ELU.
- Actor loss: ``alpha * log pi(a | s) - min_k Q_k(s, a)``, ``a ~ pi(s)`` reparameterised.
- Temperature: fixed at ``config.alpha`` (the paper's), or with ``config.alpha_mode =
  "tuned"`` learned to a target entropy (``config.target_entropy``, default
  ``-action_size``) by the loss ``-log alpha * (log pi + target_entropy)``.
- Where episodes can end, the actor's and the temperature's losses are means over the
  steps of episodes still going (``Batch.alive``): a frozen state after an end has a flat
  Q, so its policy would drift to the widest entropy there and, counted in the mean,
  hold the temperature's target while the live states' policy stays far below it (the
  Ant measured 1.3 nats at ended states, -4.7 at live ones: docs/suite.md).
- Optional observation normalisation (``config.obs_norm``): running mean and std of the
  collected observations (Brax's ``running_statistics``), applied to actor and critics.

Acting at ``temperature``: ``0`` takes the mean action ``tanh(mu)``; otherwise the noise
is ``sigma * sqrt(min(temperature / config.alpha, 1))``, so the training temperature
samples the policy itself and a small one acts nearly deterministically.
"""

from __future__ import annotations

import math
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from brax.training.acme import running_statistics
from flax import struct

from sags_brax.networks import MLP, q_input, rate_update

LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


class Critics(nn.Module):
    """Twin Q-functions ``Q_k(obs, w, a)``, stacked: output ``[..., 2]``."""

    hidden: tuple[int, ...]
    norm: bool = False  # layer norm in each (config.critic_norm)

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        qs = [MLP(hidden=self.hidden, out=1, norm=self.norm, name=f"q{k}")(x)[..., 0]
              for k in range(2)]
        return jnp.stack(qs, axis=-1)


@struct.dataclass
class SACState:
    actor: Any
    critic: Any
    target: Any
    log_alpha: jax.Array
    actor_opt: Any
    critic_opt: Any
    alpha_opt: Any
    obs_stats: Any
    steps: jax.Array


def _mean(x: jax.Array, weight: jax.Array) -> jax.Array:
    """The mean of ``x`` over the entries of weight 1 (0 if there are none)."""
    weight = jnp.broadcast_to(weight, x.shape)  # a Batch's default: a scalar
    return jnp.sum(x * weight) / jnp.maximum(jnp.sum(weight), 1.0)


def tanh_log_prob(u: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """``log pi(tanh(u))`` of the tanh-Gaussian, summed over action dimensions:
    ``log N(u; mu, sigma) - sum log(1 - tanh(u)^2)``, the correction computed stably as
    ``2 (log 2 - u - softplus(-2u))``."""
    z = (u - mean) * jnp.exp(-log_std)
    log_n = -0.5 * z * z - log_std - 0.5 * math.log(2 * math.pi)
    log_det = 2.0 * (math.log(2.0) - u - jax.nn.softplus(-2.0 * u))
    return jnp.sum(log_n - log_det, axis=-1)


class SACLearner:
    """The continuous SAGS learner (``sags_brax.agents``)."""

    name = "sac"
    action_dtype = jnp.float32

    def __init__(self, config, env):
        self.cfg = config
        self.obs_size, self.n = env.observation_size, config.skills
        self.act_size = env.action_size
        self.action_shape = (self.act_size,)
        hidden = (config.hidden_size,) * config.hidden_layers
        self.actor_net = MLP(hidden=hidden, out=2 * self.act_size)
        self.critic_net = Critics(hidden=hidden, norm=config.critic_norm)
        self.tx = optax.adam(1.0)  # actor, critics and temperature: scaled by hp["lr"]
        self.tuned = config.alpha_mode == "tuned"
        self.ends = config.episodes_end
        self.target_entropy = (-float(self.act_size) if config.target_entropy is None
                               else float(config.target_entropy))

    # -- parameters --
    def init(self, key: jax.Array, hp: dict) -> SACState:
        ka, kc = jax.random.split(key)
        x = q_input(jnp.zeros((1, self.obs_size)), jnp.zeros((1, self.n)))
        actor = self.actor_net.init(ka, x)
        critic = self.critic_net.init(kc, jnp.concatenate([x, jnp.zeros((1, self.act_size))],
                                                          -1))
        log_alpha = jnp.log(jnp.asarray(hp["alpha"], jnp.float32))
        return SACState(actor=actor, critic=critic, target=critic, log_alpha=log_alpha,
                        actor_opt=self.tx.init(actor), critic_opt=self.tx.init(critic),
                        alpha_opt=self.tx.init(log_alpha),
                        obs_stats=running_statistics.init_state(
                            jnp.zeros((self.obs_size,), jnp.float32),
                            # a strong f32 (Brax's default 0.0 is weak-typed, and a
                            # restored or host copy is not: every eval kernel would be
                            # traced again for the untrained row or a loaded run)
                            std_eps=jnp.float32(0.0)),
                        steps=jnp.zeros((), jnp.int32))

    def policy_params(self, state: SACState):
        return {"actor": state.actor, "obs_stats": state.obs_stats}

    def _norm(self, stats, obs):
        if not self.cfg.obs_norm:
            return obs
        return running_statistics.normalize(obs, stats)

    def _dist(self, actor, stats, obs, w):
        out = self.actor_net.apply(actor, q_input(self._norm(stats, obs), w))
        mean, log_std = jnp.split(out, 2, axis=-1)
        return mean, jnp.clip(log_std, LOG_STD_MIN, LOG_STD_MAX)

    def _sample(self, actor, stats, obs, w, key):
        mean, log_std = self._dist(actor, stats, obs, w)
        u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
        return jnp.tanh(u), tanh_log_prob(u, mean, log_std)

    def _q(self, critic, stats, obs, w, action):
        return self.critic_net.apply(critic, jnp.concatenate(
            [q_input(self._norm(stats, obs), w), action], -1))

    # -- acting --
    def noise(self, key: jax.Array, batch: int) -> jax.Array:
        """The random input of ``act`` for ``batch`` observations, drawn ahead (the
        trainer's collection draws a whole episode's at once): standard normal noise."""
        return jax.random.normal(key, (batch, self.act_size))

    def act(self, params, obs, w, key, temperature, alpha=None, noise=None):
        """Sample with the noise scaled by ``sqrt(min(temperature / alpha, 1))``;
        ``temperature`` 0 takes ``tanh(mu)`` (it may be a traced scalar). ``alpha`` is the
        training temperature (default ``config.alpha``; a sweep member's own). ``noise``
        (``self.noise(key, batch)``) takes the place of ``key``: the same sample."""
        mean, log_std = self._dist(params["actor"], params["obs_stats"], obs, w)
        t = jnp.asarray(temperature, jnp.float32)
        ref = self.cfg.alpha if alpha is None else alpha
        scale = jnp.sqrt(jnp.clip(t / ref, 0.0, 1.0))
        eps = jax.random.normal(key, mean.shape) if noise is None else noise
        u = mean + scale * jnp.exp(log_std) * eps
        a = jnp.tanh(u)
        # entropy estimate of the acting distribution: -log pi(a) at the sample
        ent = -tanh_log_prob(u, mean, log_std + jnp.log(jnp.maximum(scale, 1e-6)))
        return a, a, jnp.where(scale > 0, ent, 0.0)

    def observe(self, state: SACState, obs) -> SACState:
        if not self.cfg.obs_norm:
            return state
        stats = running_statistics.update(state.obs_stats, obs.reshape(-1, self.obs_size))
        return state.replace(obs_stats=stats)

    # -- learning --
    def update(self, state: SACState, batch, key: jax.Array, hp: dict):
        """One critic, actor and (if tuned) temperature step at ``hp["lr"]``
        (``Config.hyper()``, values possibly traced; the temperature is in the state)."""
        cfg = self.cfg
        w = batch.a * batch.c
        stats = state.obs_stats
        alpha = jnp.exp(state.log_alpha)
        k_next, k_pi = jax.random.split(key)

        a_next, logp_next = self._sample(state.actor, stats, batch.next_obs, w, k_next)
        q_next = jnp.min(self._q(state.target, stats, batch.next_obs, w, a_next), axis=-1)
        # an ended s' (batch.done) is terminal: no value and no entropy after it
        # (with config.n_step, batch.steps env steps on: the n-step return's bootstrap)
        y = jax.lax.stop_gradient(batch.reward + cfg.discount ** batch.steps
                                  * (1.0 - batch.done) * (q_next - alpha * logp_next))
        # the policy and temperature learn where the episode goes on (batch.alive)
        mean = _mean if self.ends else (lambda x, _: jnp.mean(x))

        def critic_loss(p):
            q = self._q(p, stats, batch.obs, w, batch.action)
            return 0.5 * jnp.mean(jnp.sum((q - y[:, None]) ** 2, axis=-1)), q.mean()

        (c_loss, q_mean), g = jax.value_and_grad(critic_loss, has_aux=True)(state.critic)
        critic, critic_opt = rate_update(self.tx, hp["lr"], g, state.critic_opt,
                                         state.critic)

        def actor_loss(p):
            a, logp = self._sample(p, stats, batch.obs, w, k_pi)
            q = jnp.min(self._q(critic, stats, batch.obs, w, a), axis=-1)
            return mean(alpha * logp - q, batch.alive), logp

        (a_loss, logp), g = jax.value_and_grad(actor_loss, has_aux=True)(state.actor)
        actor, actor_opt = rate_update(self.tx, hp["lr"], g, state.actor_opt, state.actor)

        log_alpha, alpha_opt = state.log_alpha, state.alpha_opt
        if self.tuned:
            ent_gap = mean(jax.lax.stop_gradient(logp + self.target_entropy), batch.alive)
            g = -ent_gap  # d/d log_alpha of -log_alpha * (log pi + target_entropy)
            log_alpha, alpha_opt = rate_update(self.tx, hp["lr"], g, alpha_opt, log_alpha)

        target = optax.incremental_update(critic, state.target, cfg.tau)
        new = SACState(actor=actor, critic=critic, target=target, log_alpha=log_alpha,
                       actor_opt=actor_opt, critic_opt=critic_opt, alpha_opt=alpha_opt,
                       obs_stats=stats, steps=state.steps + 1)
        return new, {"q_loss": c_loss, "q_mean": q_mean, "actor_loss": a_loss,
                     "alpha": jnp.exp(log_alpha), "policy_entropy": -mean(logp, batch.alive)}
