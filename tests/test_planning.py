"""The planner's C and A against hand-computed values, and the closed loop on a
hand-built agent whose latent is the position itself."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sags_brax.envs import ACTION_TABLE
from sags_brax.envs.amoeba import Amoeba, amoeba_dynamics
from sags_brax.planning import Policy, follow_waypoints, plan_skill


def lsig(x):
    return -math.log1p(math.exp(-x))


def test_plan_skill_rules_by_hand():
    dl = jnp.array([0.3, -0.1, 0.0, -0.6])
    a, c = plan_skill(dl, "direction")
    np.testing.assert_array_equal(c, [1, -1, 1, -1])
    np.testing.assert_allclose(a, [0.3, 0.1, 0.0, 0.6], rtol=1e-6)  # |dl| / ||dl||_1 = /1.0
    a, _ = plan_skill(dl, "paper")
    m = np.array([-lsig(0.3), -lsig(0.1), -lsig(0.0), -lsig(0.6)])
    np.testing.assert_allclose(a, m / m.sum(), rtol=1e-5)
    a, _ = plan_skill(dl, "argmax")
    np.testing.assert_array_equal(a, [0, 0, 0, 1])
    a, c = plan_skill(jnp.zeros(3), "direction")  # at the target: uniform, never NaN
    np.testing.assert_allclose(a, 1 / 3)
    with pytest.raises(ValueError, match="unknown attention rule"):
        plan_skill(dl, "bogus")


def oracle_policy():
    """L(s) = (x, y); Q(s, w, a) = w . (displacement of action a): follows w exactly."""
    env = Amoeba()
    table = jnp.asarray(ACTION_TABLE)

    def q_fn(obs, w):
        pose = jnp.array([obs[0], obs[1], jnp.arctan2(obs[3], obs[2])])
        nxt = jax.vmap(lambda a: amoeba_dynamics(pose, a))(table)
        return 100.0 * (nxt[:, :2] - pose[:2]) @ w[:2]

    def act(obs, w, key, temperature):  # greedy on Q
        return table[jnp.argmax(q_fn(obs, w))]

    return Policy(env, act, lambda feat: feat[..., :2])


@pytest.mark.parametrize("rule", ["direction", "paper", "argmax"])
def test_closed_loop_reaches_goal_with_oracle(rule):
    pol = oracle_policy()
    goal = jnp.array([[0.5, -0.3]])
    recs, reached = jax.jit(lambda k: follow_waypoints(pol, goal, 400, 0.05, k, 0.0, rule,
                                                       jnp.zeros(3)))(jax.random.PRNGKey(0))
    obs = recs["obs"]
    assert obs.shape == (401, 4) and recs["pos"].shape == (401, 2)
    assert int(reached[0]) >= 0
    assert np.linalg.norm(obs[-1, :2] - goal[0]) < 0.05  # and it stays there
    if rule == "direction":
        # turn towards the goal (heading -31 deg: ~3 turn steps) then a straight line
        assert int(reached[0]) <= 3 + math.ceil((0.583 - 0.05) / 0.02) + 3


def test_waypoints_switch_in_order():
    pol = oracle_policy()
    wps = jnp.array([[0.3, 0.0], [0.3, 0.3], [-0.2, 0.3]])
    recs, reached = follow_waypoints(pol, wps, 300, 0.05, jax.random.PRNGKey(0), 0.0,
                                     start=jnp.zeros(3))
    obs = recs["obs"]
    r = np.asarray(reached)
    assert (r >= 0).all() and r[0] < r[1] < r[2]
    for i, t in enumerate(r):
        assert np.linalg.norm(obs[t, :2] - wps[i]) < 0.05
