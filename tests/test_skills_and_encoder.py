"""The SAGS reward (eq. 15), log q (eq. 13) and J_L against hand-computed values."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sags_brax.encoder import encoder_loss
from sags_brax.skills import log_q, sags_reward, sample_skills, split_skill


def lsig(x):
    return -math.log1p(math.exp(-x))


def test_reward_by_hand():
    a = jnp.array([0.25, 0.75])
    c = jnp.array([1.0, -1.0])
    l_t = jnp.array([0.1, 0.2])
    l_t1 = jnp.array([0.6, -0.3])   # dl = (0.5, -0.5): both with their condition
    want = 0.25 * lsig(0.5) + 0.75 * lsig(0.5) + math.log(2)
    np.testing.assert_allclose(sags_reward(a, c, l_t, l_t1), want, rtol=1e-6)
    np.testing.assert_allclose(sags_reward(a, c, l_t, l_t1, scale=100.0), 100 * want, rtol=1e-6)
    # reversed step: against both conditions
    np.testing.assert_allclose(sags_reward(a, c, l_t1, l_t), lsig(-0.5) + math.log(2),
                               rtol=1e-6)
    # a standing step scores exactly 0 (the log 2 bias centres the reward)
    assert float(sags_reward(a, c, l_t, l_t)) == pytest.approx(0.0, abs=1e-7)


def test_sigmoid_floor_clamps():
    a, c = jnp.array([1.0]), jnp.array([1.0])
    dl = jnp.array([-20.0])
    np.testing.assert_allclose(log_q(a, c, dl, floor=1e-3), math.log(1e-3) + math.log(2),
                               rtol=1e-6)
    np.testing.assert_allclose(log_q(a, c, dl), lsig(-20.0) + math.log(2), rtol=1e-5)


def test_sample_skills():
    for att in ("exp", "uniform"):
        a, c = sample_skills(jax.random.PRNGKey(0), 4096, 8, att)
        np.testing.assert_allclose(a.sum(-1), 1.0, rtol=1e-5)
        assert (a >= 0).all() and set(np.unique(c)) == {-1.0, 1.0}
        assert abs(float(c.mean())) < 0.03
    a_exp, _ = sample_skills(jax.random.PRNGKey(1), 4096, 8, "exp")
    a_uni, _ = sample_skills(jax.random.PRNGKey(1), 4096, 8, "uniform")
    # Exp(1) concentrates attention on fewer skills than U(0, 1)
    assert float((a_exp.max(-1)).mean()) > float((a_uni.max(-1)).mean())
    a2, c2 = split_skill(a_exp[:5] * c[:5])
    np.testing.assert_allclose(a2, a_exp[:5], rtol=1e-6)


def test_encoder_loss_by_hand():
    a = jnp.array([[0.5, 0.5]])
    c = jnp.array([[1.0, 1.0]])
    l_t = jnp.array([[0.0, 0.0]])
    l_t1 = jnp.array([[0.3, 0.4]])   # ||dl|| = 0.5
    lam = 2.0
    want = -(0.5 * lsig(0.3) + 0.5 * lsig(0.4) - lam * 0.5)
    np.testing.assert_allclose(encoder_loss(l_t1, l_t, a, c, lam), want, rtol=1e-5)


def test_encoder_gradient_only_through_next_latent():
    a = jnp.array([[0.2, 0.8]])
    c = jnp.array([[1.0, -1.0]])
    l_t = jnp.array([[0.1, 0.3]])
    l_t1 = jnp.array([[0.4, -0.1]])
    lam = 1.0
    g_t1, g_t = jax.grad(encoder_loss, argnums=(0, 1))(l_t1, l_t, a, c, lam)
    np.testing.assert_array_equal(g_t, 0.0)
    dl = np.array([0.3, -0.4])
    sig_neg = 1 / (1 + np.exp(np.array([1.0, -1.0]) * dl))   # sigmoid(-C dl)
    want = -(np.array([0.2, 0.8]) * np.array([1.0, -1.0]) * sig_neg - lam * dl / 0.5)
    np.testing.assert_allclose(g_t1[0], want, rtol=1e-5)

    # Through a shared encoder: only the L(s_{t+1}) path carries gradient.
    def f(w):
        return encoder_loss(w * l_t1, w * l_t, a, c, lam)

    h = 1e-3
    numeric_next_only = (encoder_loss((1 + h) * l_t1, l_t, a, c, lam)
                         - encoder_loss((1 - h) * l_t1, l_t, a, c, lam)) / (2 * h)
    np.testing.assert_allclose(jax.grad(f)(1.0), numeric_next_only, rtol=1e-3)


def test_encoder_loss_is_least_at_no_step_above_half_the_attention_norm():
    """J_L's bound (docs/suite.md, "Why SAGS's reward fades"): for one transition, any
    latent step scores below no step when lambda_L > ||A||_2 / 2; below the bound a step
    along the skill scores above it."""
    a = jnp.array([[0.8, 0.2]])
    c = jnp.array([[1.0, -1.0]])
    bound = float(jnp.linalg.norm(a)) / 2                        # 0.412
    best = a * c / jnp.linalg.norm(a)                            # the steepest direction
    dirs = jnp.concatenate([best, jnp.array([[1.0, 0.0], [0.6, -0.8], [-1.0, 0.0]])])
    lengths = jnp.array([1e-3, 0.1, 0.5, 1.0, 3.0, 10.0])
    dl = (lengths[:, None, None] * dirs[None]).reshape(-1, 2)
    zero = jnp.zeros((1, 2))
    for lam, least_at_zero in ((bound * 1.02, True), (bound * 0.8, False)):
        at_zero = encoder_loss(zero, zero, a, c, lam)
        loss = jax.vmap(lambda d, lam=lam: encoder_loss(d[None], zero, a, c, lam))(dl)
        assert bool(jnp.all(loss > at_zero)) is least_at_zero, lam
