"""Soft Q-learning against a probe MDP with a known answer."""

import math

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

from sags_brax.agents import soft_q


def test_soft_value_and_entropy_by_hand():
    q = jnp.array([1.0, 2.0, 0.0])
    alpha = 0.5
    v = alpha * math.log(sum(math.exp(x / alpha) for x in (1.0, 2.0, 0.0)))
    np.testing.assert_allclose(soft_q.soft_value(q, alpha), v, rtol=1e-6)
    p = np.exp(np.array([1.0, 2.0, 0.0]) / alpha)
    p /= p.sum()
    np.testing.assert_allclose(soft_q.policy_entropy(q, alpha), -(p * np.log(p)).sum(),
                               rtol=1e-5)
    assert int(soft_q.act(jax.random.PRNGKey(0), q, 0.0)) == 1


def test_act_samples_the_boltzmann_policy():
    q = jnp.array([0.0, math.log(3.0)])  # at alpha 1: probabilities 1/4, 3/4
    a = jax.vmap(lambda k: soft_q.act(k, q, 1.0))(jax.random.split(jax.random.PRNGKey(0),
                                                                   20000))
    assert abs(float(a.mean()) - 0.75) < 0.01


def solve_soft_q(r, p_next, alpha, gamma, iters=2000):
    """Soft value iteration on a tabular MDP: Q = r + gamma * P V, V = alpha lse(Q / alpha)."""
    q = np.zeros_like(r)
    for _ in range(iters):
        v = alpha * np.log(np.exp(q / alpha).sum(-1))
        q = r + gamma * p_next @ v
    return q


def test_td_learning_recovers_probe_soft_q_values():
    # Probe: 3 states on a ring, 2 actions. Action 0 stays (+1 reward in state 0 only),
    # action 1 moves to the next state (reward 0). Known soft Q from value iteration.
    n_s, alpha, gamma = 3, 0.5, 0.75
    r = np.zeros((n_s, 2))
    r[0, 0] = 1.0
    nxt = np.array([[s, (s + 1) % n_s] for s in range(n_s)])
    p_next = np.zeros((n_s, 2, n_s))
    for s in range(n_s):
        for a in range(2):
            p_next[s, a, nxt[s, a]] = 1.0
    q_star = solve_soft_q(r, p_next, alpha, gamma)

    net = nn.Dense(2)  # one-hot states: a linear layer is a table
    params = net.init(jax.random.PRNGKey(0), jnp.zeros((1, n_s)))
    target = params
    tx = optax.adam(3e-2)
    opt = tx.init(params)
    eye = jnp.eye(n_s)
    s_all = jnp.repeat(jnp.arange(n_s), 2)
    a_all = jnp.tile(jnp.arange(2), n_s)
    rew = jnp.asarray(r)[s_all, a_all]
    s_next = jnp.asarray(nxt)[s_all, a_all]

    @jax.jit
    def update(params, target, opt):
        def loss(p):
            q = net.apply(p, eye[s_all])[jnp.arange(len(a_all)), a_all]
            return soft_q.td_loss(q, rew, net.apply(target, eye[s_next]), alpha, gamma)

        g = jax.grad(loss)(params)
        u, opt = tx.update(g, opt)
        return optax.apply_updates(params, u), opt

    for i in range(3000):
        params, opt = update(params, target, opt)
        if i % 50 == 49:
            target = params  # periodic hard refresh
    q = np.asarray(net.apply(params, eye))
    np.testing.assert_allclose(q, q_star, atol=0.05)
    # and the answer is not trivial: staying in state 0 is worth much more than leaving
    assert q_star[0, 0] - q_star[0, 1] > 0.5


def test_noise_drawn_ahead_gives_the_keys_actions(assert_noise_drawn_ahead_acts_as_the_key):
    """The trainer's collection draws each step's Gumbel noise ahead (``learner.noise``);
    acting on it gives the actions, entropies and stored indices of acting on the key."""

    from sags_brax import envs
    from sags_brax.config import Config

    env = envs.make("amoeba")
    cfg = Config(skills=2, hidden_layers=1, hidden_size=16)
    learner = soft_q.SoftQLearner(cfg, env)
    params = learner.policy_params(learner.init(jax.random.PRNGKey(0), cfg.hyper()))
    obs = jax.random.normal(jax.random.PRNGKey(1), (64, env.observation_size))
    w = jax.random.normal(jax.random.PRNGKey(2), (64, 2))
    noise, ahead = assert_noise_drawn_ahead_acts_as_the_key(
        learner, params, obs, w, (0.0, 0.3, jnp.float32(0.3), jnp.float32(0.0), 5.0))
    assert noise.shape == (64, learner.table.shape[0])
    # and the samples do depend on the noise at a temperature > 0
    other = learner.act(params, obs, w, None, 5.0, noise=learner.noise(jax.random.PRNGKey(4), 64))
    assert not np.array_equal(np.asarray(other[1]), np.asarray(ahead[1]))
