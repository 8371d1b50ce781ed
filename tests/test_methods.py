"""The three methods (sags_brax.methods): rewards, representation losses, METRA's
constraint and dual update, DIAYN's log p(z) term, against hand-computed values; their
priors and planners; best-of-K; the config defaults they resolve."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sags_brax.config import Config, ConfigError
from sags_brax.methods import make_method
from sags_brax.methods.metra import LAMBDA_INIT, SLACK, constraint_penalty


@pytest.fixture(scope="session")
def method(tiny_config):
    """``method(name, **kw)``: the method ``name`` of a tiny config."""
    return lambda name, **kw: make_method(tiny_config(method=name, **kw))


def identity(m):
    """The method with its representation replaced by the identity on the features, so a
    test sets the representation's outputs by hand."""
    m.represent = lambda params, feat: feat
    return m


# --- DIAYN ---

def test_diayn_reward_is_log_q_minus_log_p(method):
    m = method("diayn", skills=2)
    logits = jnp.array([[0.0, math.log(3.0)]])  # q = (1/4, 3/4)
    a1, a0 = jnp.array([[0.0, 1.0]]), jnp.array([[1.0, 0.0]])
    ones = jnp.ones((1, 2))
    # log q(z | s') - log p(z) = log(3/4) + log 2 = log 1.5; the state s is not used
    r1 = m.reward(jnp.full((1, 2), 9.0), logits, a1, ones, 2.0)
    r0 = m.reward(jnp.zeros((1, 2)), logits, a0, ones, 1.0)
    np.testing.assert_allclose(r1, [2 * math.log(1.5)], rtol=1e-6)
    np.testing.assert_allclose(r0, [math.log(0.5)], rtol=1e-6)


def test_diayn_log_p_term_zeroes_a_uniform_discriminator(method):
    m = method("diayn", skills=4)
    a = jax.nn.one_hot(jnp.arange(4), 4)
    r = m.reward(jnp.zeros((4, 4)), jnp.zeros((4, 4)), a, jnp.ones((4, 4)), 1.0)
    np.testing.assert_allclose(r, np.zeros(4), atol=1e-6)  # log(1/4) + log 4


def test_diayn_loss_is_cross_entropy_on_the_next_state(method):
    m = identity(method("diayn", skills=2))
    f = jnp.full((2, 2), 5.0)  # s: ignored
    f1 = jnp.array([[0.0, math.log(3.0)], [0.0, 1.0]])  # q(1 | s') = 3/4; q(0 | s') = 1/(1+e)
    a = jnp.array([[0.0, 1.0], [1.0, 0.0]])
    loss, aux = m.loss(None, f, f1, a, jnp.ones_like(a), 1.0)
    want = -(math.log(0.75) - math.log(1.0 + math.e)) / 2
    assert float(loss) == pytest.approx(want, rel=1e-6)
    assert float(aux["disc_accuracy"]) == pytest.approx(0.5)  # the second is taken for 1


def test_diayn_prior_is_uniform_one_hot(method):
    m = method("diayn", skills=4)
    a, c = m.sample(jax.random.PRNGKey(0), 4000)
    assert np.all(np.asarray(c) == 1.0)
    assert np.all(np.asarray(a).sum(-1) == 1.0) and set(np.unique(a)) == {0.0, 1.0}
    freq = np.asarray(a).mean(0)
    np.testing.assert_allclose(freq, 0.25, atol=0.03)
    np.testing.assert_array_equal(m.basis_skills(4), np.eye(4))


# --- METRA ---

def test_metra_reward_is_dphi_dot_z(method):
    m = method("metra", skills=2)
    a, c = jnp.array([[0.6, 0.8]]), jnp.array([[1.0, -1.0]])  # z = (0.6, -0.8)
    r = m.reward(jnp.array([[1.0, 1.0]]), jnp.array([[2.0, 3.0]]), a, c, 2.0)
    np.testing.assert_allclose(r, [2.0 * (0.6 * 1.0 - 0.8 * 2.0)], rtol=1e-6)


def test_metra_constraint_penalty():
    d = jnp.array([[0.0, 0.0], [0.6, 0.8], [1.2, 1.6], [0.3, 0.4]])
    np.testing.assert_allclose(constraint_penalty(d), [SLACK, 0.0, -3.0, SLACK], atol=1e-6)


def metra_batch():
    f = jnp.zeros((2, 2))
    f1 = jnp.array([[0.6, 0.8], [1.2, 1.6]])  # ||dphi|| = 1 (on the bound), 2 (broken)
    a, c = jnp.array([[1.0, 0.0], [1.0, 0.0]]), jnp.ones((2, 2))  # z = (1, 0)
    return f, f1, a, c


def test_metra_loss_and_dual_gradient(method):
    m = identity(method("metra", skills=2))
    params = m.init(jax.random.PRNGKey(0), 2)
    assert float(jnp.exp(params["log_lambda"])) == pytest.approx(LAMBDA_INIT)
    f, f1, a, c = metra_batch()
    loss, aux = m.loss(params, f, f1, a, c, 1.0)
    # penalties (0, -3); objective (0.6 + 30 * 0, 1.2 + 30 * -3); dual log(30) * mean(pen)
    want = -(0.6 + (1.2 - 90.0)) / 2 + math.log(30.0) * (-1.5)
    assert float(loss) == pytest.approx(want, rel=1e-5)
    assert float(aux["dual_lambda"]) == pytest.approx(30.0, rel=1e-6)
    assert float(aux["constraint_violation"]) == pytest.approx(0.5)
    # lambda is held fixed in the objective: d loss / d log_lambda = mean(pen) only
    g = jax.grad(lambda p: m.loss(p, f, f1, a, c, 1.0)[0])(params)
    assert float(g["log_lambda"]) == pytest.approx(-1.5, rel=1e-6)


def test_metra_dual_step_raises_lambda_without_weight_decay(method):
    m = identity(method("metra", skills=2, weight_decay=0.5))
    params = m.init(jax.random.PRNGKey(0), 2)
    tx = m.optimizer(0.1, 0.5)
    g = jax.grad(lambda p: m.loss(p, *metra_batch(), 1.0)[0])(params)
    upd, _ = tx.update(g, tx.init(params), params)
    new = jax.tree.map(lambda p, u: p + u, params, upd)
    # Adam's first step moves by lr against the gradient's sign: log lambda + 0.1, and no
    # decay (with it: another -0.1 * 0.5 * log 30)
    assert float(new["log_lambda"]) == pytest.approx(math.log(30.0) + 0.1, abs=1e-5)
    # phi has no gradient here (identity representation), so only its weight decay moves it
    w = params["phi"]["params"]["Dense_0"]["kernel"]
    np.testing.assert_allclose(new["phi"]["params"]["Dense_0"]["kernel"], w * (1 - 0.05),
                               rtol=1e-5)


def test_metra_prior_and_planner(method):
    m = method("metra", skills=3)
    a, c = m.sample(jax.random.PRNGKey(1), 500)
    z = np.asarray(a * c)
    np.testing.assert_allclose(np.linalg.norm(z, axis=-1), 1.0, rtol=1e-5)
    assert np.all(np.asarray(a) >= 0) and abs(z.mean()) < 0.05
    w = m.plan(jnp.array([4.0, 4.0, 0.0]), jnp.array([1.0, 0.0, 0.0]), "direction")
    np.testing.assert_allclose(w, [0.6, 0.8, 0.0], rtol=1e-6)


# --- SAGS through the interface ---

def test_sags_method_is_the_paper_reward_and_planner(method):
    from sags_brax.planning import plan_skill
    from sags_brax.skills import log_q

    m = method("sags", skills=2)
    a, c = jnp.array([[0.25, 0.75]]), jnp.array([[1.0, -1.0]])
    lt, lt1 = jnp.array([[0.0, 0.0]]), jnp.array([[0.5, -2.0]])
    want = 100.0 * (0.25 * math.log(1 / (1 + math.exp(-0.5)))
                    + 0.75 * math.log(1 / (1 + math.exp(-2.0))) + math.log(2.0))
    np.testing.assert_allclose(m.reward(lt, lt1, a, c, 100.0), [want], rtol=1e-5)
    np.testing.assert_allclose(m.score(a, c, lt, lt1), log_q(a, c, lt1 - lt), rtol=1e-6)
    pa, pc = plan_skill(lt1 - lt)
    np.testing.assert_allclose(m.plan(lt1, lt, "direction"), pa * pc)


# --- config ---

def test_method_defaults_resolve_and_follow_replace():
    s, d, t = Config(), Config(method="diayn"), Config(method="metra")
    assert (s.reward_scale, s.encoder_lr) == (100.0, 3e-6)
    assert (d.reward_scale, d.encoder_lr) == (1.0, 3e-4)
    assert (t.reward_scale, t.encoder_lr) == (1.0, 1e-4)
    assert s.replace(method="metra").encoder_lr == 1e-4
    assert Config(encoder_lr=1e-5).replace(method="diayn").encoder_lr == 1e-5  # set: kept
    assert d.replace(method="sags").reward_scale == 100.0
    assert Config.for_env("ant", method="diayn").encoder_lr == 3e-4
    with pytest.raises(ConfigError, match=r"method: 'dads' is not allowed; allowed: sags, "
                       r"diayn, metra"):
        Config(method="dads")


# --- best of K ---

def test_best_of_k_keeps_the_skill_ending_nearest(monkeypatch, method):
    from sags_brax import batched, evaluation
    from sags_brax.envs.spec import EvalProtocol

    # two skills' paths (K = 2): along +x to (1, 0), along +y to (0, 1), in 4 steps
    t = np.linspace(0, 1, 5)[:, None]
    paths = np.stack([np.hstack([t, 0 * t]), np.hstack([0 * t, t])])
    monkeypatch.setattr(batched, "rollouts", lambda agent, ws, steps, alpha, key, start: {
        "pos": paths[: len(ws)]})

    diayn = method("diayn", skills=2)
    from sags_brax.agent import Agent as RealAgent

    class Agent:  # the real choice of the nearest skill over the fake rollouts
        skills = 2
        method = diayn
        nearest_skills = RealAgent.nearest_skills

    goals = np.array([[0.9, 0.1], [0.0, 0.5], [-1.0, -1.0]])
    p = EvalProtocol(radius=0.2, goal_steps=4)
    res = evaluation.best_of_k(Agent(), goals, p, jax.random.PRNGKey(0))
    # goal 0: skill x, within 0.2 from step 3 ((0.75, 0): 0.180 away), ends 0.141 away;
    # goal 1: skill y (ends 0.5 away, x 1.118) passes (0, 0.5) at step 2; goal 2: both end
    # sqrt(5) away, the first (x) is kept, never within 0.2: a miss counts goal_steps
    assert res["goal_hit"] == pytest.approx(2 / 3)
    assert res["goal_end"] == pytest.approx(1 / 3)
    assert res["goal_steps"] == pytest.approx((3 + 2 + 4) / 3)
    assert res["goal_dist"] == pytest.approx((math.hypot(0.1, 0.1) + 0.5 + math.sqrt(5)) / 3)
    assert res["goal_rule"] == "best_of_k" and res["waypoint_done"] is None
