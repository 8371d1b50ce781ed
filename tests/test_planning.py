"""The planner's C and A against hand-computed values, and the closed loop on a
hand-built agent whose latent is the position itself."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sags_brax.envs import ACTION_TABLE
from sags_brax.envs.amoeba import Amoeba, amoeba_dynamics
from sags_brax.envs.spec import EvalProtocol
from sags_brax.errors import InputError
from sags_brax.planning import (
    Policy,
    check_request,
    check_value,
    follow_waypoints,
    plan_settings,
    plan_skill,
)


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
    with pytest.raises(ValueError, match="unknown attention rule 'bogus'"):
        plan_settings(EvalProtocol(), rule="bogus")  # checked where a plan is asked


def test_plan_settings_resolve_the_protocol_once_and_check_every_value():
    proto = EvalProtocol(radius=0.3, plan_alpha=0.2, rule="paper", on_arrival="stop",
                         approach=0.5)
    assert tuple(plan_settings(proto)) == (0.3, 0.2, "paper", "stop", 0.5)
    assert tuple(plan_settings(proto, radius=1, alpha=0, rule="argmax", on_arrival="plan",
                               approach=0)) == (1.0, 0.0, "argmax", "plan", 0.0)
    for kw, message in [(dict(radius=0.0), "radius 0.0 is out of range; allowed: a finite "
                         "number > 0"),
                        (dict(alpha=float("nan")), "alpha nan is out of range"),
                        (dict(alpha=True), "alpha True is out of range"),
                        (dict(approach=-1), "approach -1 is out of range"),
                        (dict(on_arrival="halt"), "unknown on_arrival 'halt'; allowed: plan, "
                         "stop")]:
        with pytest.raises(InputError, match=message):
            plan_settings(proto, **kw)
    with pytest.raises(InputError, match="steps 0 is out of range; allowed: an integer >= 1"):
        check_request(steps=0, alpha=0.1)
    check_request(steps=None, alpha=None)  # not given: nothing to check

    class FlagError(InputError):
        pass

    with pytest.raises(FlagError, match="--max-steps 2.5 is out of range"):
        check_value("steps", 2.5, "--max-steps", FlagError)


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


def test_on_arrival_stop_rests_after_the_last_waypoint_plan_goes_on():
    """Algorithm 2 ends on arrival (``stop``): from the arrival step on the body gets the
    rest action and holds its pose; ``plan`` (the default) keeps acting. A policy that
    always drives forward makes the two tell apart: on the x axis it arrives within 0.05
    of x = 0.3 at step 13 (x = 0.26), then either stops there or drives on to the wall."""
    env = Amoeba()
    pol = Policy(env, lambda obs, w, key, t: jnp.array([1.0, 0.0]), lambda f: f[..., :2])
    goal = jnp.array([[0.3, 0.0]])
    run = jax.jit(lambda stop: follow_waypoints(pol, goal, 100, 0.05, jax.random.PRNGKey(0),
                                                0.0, start=jnp.zeros(3), stop=stop))
    (rs, reached_s), (rp, reached_p) = run(jnp.bool_(True)), run(jnp.bool_(False))
    assert int(reached_s[0]) == int(reached_p[0]) == 13
    xs, xp = np.asarray(rs["pos"][:, 0]), np.asarray(rp["pos"][:, 0])
    np.testing.assert_allclose(xs[:14], 0.02 * np.arange(14), atol=1e-6)  # same way there
    np.testing.assert_allclose(xs[13:], 0.26, atol=1e-6)                # then at rest
    assert xp[-1] == pytest.approx(1.0)                                 # on to the wall
    # a tour stops only after its last waypoint
    tour = jnp.array([[0.1, 0.0], [0.3, 0.0]])
    rt, rr = follow_waypoints(pol, tour, 100, 0.05, jax.random.PRNGKey(0), 0.0,
                              start=jnp.zeros(3), stop=True)
    assert list(np.asarray(rr)) == [3, 13]
    np.testing.assert_allclose(np.asarray(rt["pos"][13:, 0]), 0.26, atol=1e-6)


def test_approach_rests_when_a_step_is_long_for_the_distance_left():
    """``approach`` g: rest whenever the last step moved more than g times the distance
    left. The always-forward policy on x moves 0.02 a step; with g = 0.4 it rests once
    within 0.05 of x = 0.3 (from x = 0.26 at step 13), then alternates a step and a rest:
    at 0.30 at step 17 instead of 15, where it rests again. g = 0 changes nothing."""
    env = Amoeba()
    pol = Policy(env, lambda obs, w, key, t: jnp.array([1.0, 0.0]), lambda f: f[..., :2])
    goal = jnp.array([[0.3, 0.0]])
    run = jax.jit(lambda g: follow_waypoints(pol, goal, 20, 0.005, jax.random.PRNGKey(0), 0.0,
                                             start=jnp.zeros(3), approach=g))
    (ra, reached_a), (r0, reached_0) = run(jnp.float32(0.4)), run(jnp.float32(0.0))
    assert int(reached_0[0]) == 15 and int(reached_a[0]) == 17
    np.testing.assert_allclose(np.asarray(r0["pos"][:, 0]), 0.02 * np.arange(21), atol=1e-6)
    x = 0.02 * np.array(list(range(14)) + [13, 14, 14, 15, 15, 16, 16])
    np.testing.assert_allclose(np.asarray(ra["pos"][:, 0]), x, atol=1e-6)
