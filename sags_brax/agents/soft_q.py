"""Discrete soft Q-learning (Haarnoja et al. 2017), the SAGS policy.

``V(s) = alpha * logsumexp(Q(s, .) / alpha)`` and ``pi(a | s) ∝ exp(Q(s, a) / alpha)``;
the TD target is ``r + gamma * V_target(s')`` (episodes are cut by length, never ended).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from sags_brax import envs
from sags_brax.networks import MLP, q_input, rate_update


def soft_value(q: jax.Array, alpha: float) -> jax.Array:
    """``V = alpha * logsumexp(Q / alpha)`` over the last (action) axis."""
    return alpha * jax.nn.logsumexp(q / alpha, axis=-1)


def policy_entropy(q: jax.Array, alpha: float) -> jax.Array:
    """Entropy (nats) of ``softmax(Q / alpha)``."""
    logp = jax.nn.log_softmax(q / alpha, axis=-1)
    return -jnp.sum(jnp.exp(logp) * logp, axis=-1)


def act(key: jax.Array, q: jax.Array, alpha: float, noise=None) -> jax.Array:
    """Sample an action index from ``softmax(Q / alpha)``; ``alpha = 0`` acts greedily.

    ``alpha`` is a Python float (static), so the greedy branch is chosen at trace time.
    ``noise``: Gumbel noise of ``q``'s shape drawn ahead (``SoftQLearner.noise``), in
    place of ``key``."""
    if alpha == 0:
        return jnp.argmax(q, axis=-1)
    return _sample(key, q / alpha, noise)


def _sample(key, logits, noise=None):
    """``jax.random.categorical(key, logits)`` over the last axis, or with ``noise`` (its
    ``jax.random.gumbel(key, logits.shape)``, drawn ahead) the same Gumbel-max draw."""
    if noise is None:
        return jax.random.categorical(key, logits, axis=-1)
    return jnp.argmax(noise + logits, axis=-1)


def td_loss(q_sa: jax.Array, reward: jax.Array, q_next_target: jax.Array, alpha: float,
            discount) -> jax.Array:
    """Mean squared soft Bellman error, ``(Q(s, a) - (r + gamma V_target(s')))^2``."""
    target = reward + discount * soft_value(q_next_target, alpha)
    return jnp.mean((q_sa - jax.lax.stop_gradient(target)) ** 2)


@struct.dataclass
class SoftQState:
    q: Any
    target: Any
    opt: Any
    steps: jax.Array  # int32: updates done (drives the hard target refresh)


class SoftQLearner:
    """Discrete soft Q-learning through the env's action table (``sags_brax.agents``).

    Q-network ``Q(obs, w, .)`` over the table's actions, AdamW, a hard target refresh every
    ``config.target_period`` updates; TD target ``r + gamma * V_target(s')``."""

    name = "soft_q"
    action_shape: tuple[int, ...] = ()
    action_dtype = jnp.int32

    def __init__(self, config, env):
        self.cfg = config
        self.table = envs.action_table(env)
        self.obs_size, self.n = env.observation_size, config.skills
        self.net = MLP(hidden=(config.hidden_size,) * config.hidden_layers,
                       out=self.table.shape[0])
        # AdamW at rate 1, scaled by ``hp["lr"]`` (``networks.rate_update``)
        self.tx = optax.adamw(1.0, weight_decay=config.weight_decay)

    def init(self, key: jax.Array, hp: dict) -> SoftQState:
        q = self.net.init(key, q_input(jnp.zeros((1, self.obs_size)), jnp.zeros((1, self.n))))
        return SoftQState(q=q, target=q, opt=self.tx.init(q), steps=jnp.zeros((), jnp.int32))

    def policy_params(self, state: SoftQState):
        return state.q

    def q_values(self, params, obs, w):
        return self.net.apply(params, q_input(obs, w))

    def noise(self, key: jax.Array, batch: int) -> jax.Array:
        """The random input of ``act`` for ``batch`` observations, drawn ahead (the
        trainer's collection draws a whole episode's at once): Gumbel noise over the
        actions, which ``jax.random.categorical`` draws from the same key."""
        return jax.random.gumbel(key, (batch, self.table.shape[0]))

    def act(self, params, obs, w, key, temperature, alpha=None, noise=None):
        """Sample from ``softmax(Q / temperature)``; ``temperature`` 0 acts greedily (it
        may be a traced scalar: one compiled rollout serves every temperature). ``alpha``
        (the training temperature) is unused here; the SAC learner needs it. ``noise``
        (``self.noise(key, batch)``) takes the place of ``key``: the same sample, the
        Gumbel-max draw that ``jax.random.categorical`` makes."""
        q = self.q_values(params, obs, w)
        if isinstance(temperature, (int, float)):
            idx = act(key, q, temperature, noise)
            ent = policy_entropy(q, temperature) if temperature > 0 else jnp.zeros(q.shape[:-1])
        else:
            t = jnp.asarray(temperature, jnp.float32)
            safe = jnp.where(t > 0, t, 1.0)
            idx = jnp.where(t > 0, _sample(key, q / safe, noise), jnp.argmax(q, axis=-1))
            ent = jnp.where(t > 0, policy_entropy(q, safe), 0.0)
        return self.table[idx], idx.astype(jnp.int32), ent

    def observe(self, state: SoftQState, obs) -> SoftQState:
        return state

    def update(self, state: SoftQState, batch, key: jax.Array, hp: dict):
        """One TD step at ``hp``'s ``lr`` and ``alpha`` (``Config.hyper()``, values possibly
        traced). ``key`` is unused: the soft-Q target needs no sample."""
        cfg = self.cfg
        alpha = hp["alpha"]
        w = batch.a * batch.c

        def loss_fn(p):
            q = self.net.apply(p, q_input(batch.obs, w))
            q_sa = jnp.take_along_axis(q, batch.action[:, None], axis=-1)[:, 0]
            q_next = self.net.apply(state.target, q_input(batch.next_obs, w))
            # an ended s' (batch.done) is terminal: no soft value after it
            return td_loss(q_sa, batch.reward, q_next, alpha,
                           cfg.discount ** batch.steps * (1.0 - batch.done)), q_sa.mean()

        (loss, q_mean), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.q)
        q, opt = rate_update(self.tx, hp["lr"], grads, state.opt, state.q)
        steps = state.steps + 1
        target = jax.lax.cond(steps % cfg.target_period == 0, lambda: q, lambda: state.target)
        return (SoftQState(q=q, target=target, opt=opt, steps=steps),
                {"q_loss": loss, "q_mean": q_mean})
