"""The continuous SAGS learner (soft actor-critic) against probes with known answers."""

import math
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sags_brax.agents.sac import SACLearner, tanh_log_prob
from sags_brax.buffer import Batch
from sags_brax.config import Config


def test_tanh_log_prob_by_hand():
    u, mean, std = 0.5, 0.2, 0.5
    log_n = -0.5 * ((u - mean) / std) ** 2 - math.log(std) - 0.5 * math.log(2 * math.pi)
    want = log_n - math.log(1 - math.tanh(u) ** 2)
    got = tanh_log_prob(jnp.array([u]), jnp.array([mean]), jnp.log(jnp.array([std])))
    np.testing.assert_allclose(float(got), want, rtol=1e-5)
    # two dimensions sum
    got2 = tanh_log_prob(jnp.array([u, u]), jnp.array([mean, mean]),
                         jnp.log(jnp.array([std, std])))
    np.testing.assert_allclose(float(got2), 2 * want, rtol=1e-5)


M, C = 0.3, 10.0  # the bandit's best action and curvature: r(a) = -C (a - M)^2


def _bandit(alpha_mode="fixed", target_entropy=None, updates=3000, critic_norm=False):
    """A one-step continuous bandit (discount 0): r(a) = -C (a - M)^2. Its soft-optimal
    policy is pi(a) ∝ exp(r(a) / alpha), a Gaussian of mean M and variance alpha / (2 C)
    (well inside (-1, 1), so tanh squashing barely matters); Q(a) = r(a)."""
    cfg = Config(skills=1, discount=0.0, alpha=0.1, lr=3e-3, hidden_layers=2, hidden_size=64,
                 agent="sac",
                 alpha_mode=alpha_mode, target_entropy=target_entropy, tau=0.05,
                 critic_norm=critic_norm)
    env = SimpleNamespace(observation_size=1, action_size=1)
    learner = SACLearner(cfg, env)
    state = learner.init(jax.random.PRNGKey(0), cfg.hyper())
    B = 256

    def one(st, k):
        ka, ku = jax.random.split(k)
        act = jax.random.uniform(ka, (B, 1), minval=-1.0, maxval=1.0)
        ones = jnp.ones((B, 1))
        batch = Batch(obs=ones, next_obs=ones, feat=ones, next_feat=ones, a=ones, c=ones,
                      action=act, reward=-C * (act[:, 0] - M) ** 2)
        return learner.update(st, batch, ku, cfg.hyper())

    state, metrics = jax.jit(lambda s: jax.lax.scan(one, s, jax.random.split(
        jax.random.PRNGKey(1), updates)))(state)
    return learner, state, metrics


def test_sac_learns_the_soft_optimal_bandit_policy():
    learner, state, _ = _bandit()
    params = learner.policy_params(state)
    obs, w = jnp.ones((4000, 1)), jnp.ones((4000, 1))
    a, _, _ = learner.act(params, obs, w, jax.random.PRNGKey(2), 0.1)  # training temperature
    a = np.asarray(a[:, 0])
    want_std = math.sqrt(0.1 / (2 * C))  # 0.0707
    assert abs(a.mean() - M) < 0.03, a.mean()
    assert abs(a.std() - want_std) < 0.25 * want_std, (a.std(), want_std)
    # the critic: Q(a) = r(a) near the optimum
    for x in (0.1, 0.3, 0.5):
        q = learner._q(state.critic, state.obs_stats, obs[:1], w[:1], jnp.array([[x]]))
        np.testing.assert_allclose(np.asarray(q[0]), -C * (x - M) ** 2, atol=0.05)
    # temperature 0 acts deterministically at the mean
    a0, _, ent0 = learner.act(params, obs[:3], w[:3], jax.random.PRNGKey(3), 0.0)
    assert np.allclose(np.asarray(a0), np.asarray(a0)[0]) and abs(float(a0[0, 0]) - M) < 0.03
    assert float(jnp.abs(ent0).max()) == 0.0


def test_layer_normed_critics_learn_the_bandit_too():
    """``critic_norm``: each critic has a LayerNorm per hidden layer (none without it) and
    still fits Q(a) = r(a); the discrete learner, which has no critics, refuses it."""
    learner, state, _ = _bandit(critic_norm=True)
    q0 = state.critic["params"]["q0"]
    assert sorted(k for k in q0 if k.startswith("LayerNorm")) == ["LayerNorm_0",
                                                                   "LayerNorm_1"]
    obs, w = jnp.ones((1, 1)), jnp.ones((1, 1))
    for x in (0.1, 0.3, 0.5):
        q = learner._q(state.critic, state.obs_stats, obs, w, jnp.array([[x]]))
        np.testing.assert_allclose(np.asarray(q[0]), -C * (x - M) ** 2, atol=0.05)
    plain, _, _ = _bandit(updates=1)
    assert not any(k.startswith("LayerNorm") for k in plain.critic_net.init(
        jax.random.PRNGKey(0), jnp.ones((1, 3)))["params"]["q0"])
    with pytest.raises(Exception, match="critic_norm: the soft-Q learner of amoeba"):
        Config(env="amoeba", critic_norm=True)


def test_tuned_temperature_reaches_the_target_entropy():
    # entropy of the optimal Gaussian is 0.5 log(2 pi e alpha / (2C)): the tuned alpha
    # must move until the policy's entropy is the target (-1.5 nats: alpha about 0.058).
    learner, state, metrics = _bandit("tuned", target_entropy=-1.5, updates=4000)
    ent = float(np.mean(np.asarray(metrics["policy_entropy"])[-500:]))
    assert abs(ent - (-1.5)) < 0.25, ent
    alpha = float(metrics["alpha"][-1])
    want_alpha = 2 * C * math.exp(2 * -1.5) / (2 * math.pi * math.e)
    assert 0.5 * want_alpha < alpha < 2.0 * want_alpha, (alpha, want_alpha)


def test_noise_drawn_ahead_gives_the_keys_actions(assert_noise_drawn_ahead_acts_as_the_key):
    """The trainer's collection draws each step's noise ahead (``learner.noise``); acting
    on it gives the actions and entropies of acting on the key."""

    cfg = Config(skills=2, alpha=0.1, hidden_layers=1, hidden_size=16)
    learner = SACLearner(cfg, SimpleNamespace(observation_size=3, action_size=2))
    params = learner.policy_params(learner.init(jax.random.PRNGKey(0), cfg.hyper()))
    obs = jax.random.normal(jax.random.PRNGKey(1), (16, 3))
    w = jax.random.normal(jax.random.PRNGKey(2), (16, 2))
    noise, ahead = assert_noise_drawn_ahead_acts_as_the_key(
        learner, params, obs, w, (0.0, 0.05, jnp.float32(0.1), 0.1))
    assert noise.shape == (16, 2)
    other = learner.act(params, obs, w, None, 0.1, noise=learner.noise(jax.random.PRNGKey(4), 16))
    assert not np.allclose(np.asarray(other[0]), np.asarray(ahead[0]))


def _constant_batch(B, done, alive, reward=1.0, steps=1.0):
    ones = jnp.ones((B, 1))
    return Batch(obs=ones, next_obs=ones, feat=ones, next_feat=ones, a=ones, c=ones,
                 action=jnp.zeros((B, 1)), reward=jnp.full((B,), reward),
                 done=jnp.full((B,), done), alive=jnp.full((B,), alive),
                 steps=jnp.full((B,), steps))


def test_an_ended_next_state_is_terminal_and_a_cut_one_bootstraps():
    """``y = r + gamma^steps (1 - done) (Q' - alpha log pi')``: reward 1 for ever at
    discount 0.5 is worth 2; with every next state ended it is worth the reward alone, 1;
    a return of 1 every 2 steps (``steps`` 2, n-step) is worth 1 / (1 - 0.25) = 4/3."""
    cfg = Config(skills=1, discount=0.5, alpha=1e-6, lr=3e-3, hidden_layers=1,
                 hidden_size=32, tau=0.1, terminate=True)
    learner = SACLearner(cfg, SimpleNamespace(observation_size=1, action_size=1))
    for done, steps, want in ((1.0, 1.0, 1.0), (0.0, 1.0, 2.0), (0.0, 2.0, 4 / 3)):
        state = learner.init(jax.random.PRNGKey(0), cfg.hyper())
        state, m = jax.jit(lambda s, b: jax.lax.scan(
            lambda st, k: learner.update(st, b, k, cfg.hyper()), s,
            jax.random.split(jax.random.PRNGKey(1), 1500)))(
                state, _constant_batch(64, done, 1.0, steps=steps))
        assert float(m["q_mean"][-1]) == pytest.approx(want, abs=0.05), (done, steps)


def test_the_temperature_and_policy_learn_only_where_the_episode_goes_on():
    """Where episodes can end, frozen steps after an end (``alive`` 0) carry no weight in
    the actor's and the temperature's losses: with none alive both stay as they are."""
    cfg = Config(skills=1, alpha=0.1, lr=3e-3, hidden_layers=1, hidden_size=32,
                 alpha_mode="tuned", target_entropy=0.0, terminate=True)
    learner = SACLearner(cfg, SimpleNamespace(observation_size=1, action_size=1))
    s0 = learner.init(jax.random.PRNGKey(0), cfg.hyper())
    frozen, _ = learner.update(s0, _constant_batch(64, 1.0, 0.0, 0.0), jax.random.PRNGKey(1),
                               cfg.hyper())
    assert float(frozen.log_alpha) == float(s0.log_alpha)
    same = jax.tree.map(lambda x, y: bool(jnp.all(x == y)), frozen.actor, s0.actor)
    assert all(jax.tree.leaves(same))
    live, _ = learner.update(s0, _constant_batch(64, 0.0, 1.0, 0.0), jax.random.PRNGKey(1),
                             cfg.hyper())
    assert float(live.log_alpha) != float(s0.log_alpha)  # the same step, alive: it moves
