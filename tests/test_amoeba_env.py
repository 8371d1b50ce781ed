"""Amoeba against its spec, step by step, and against Brax's API."""

import math

import brax.envs
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sags_brax
from sags_brax.envs import ACTION_TABLE
from sags_brax.envs.amoeba import Amoeba


def reference_step(x, y, th, move, turn):
    """The spec in plain Python: turn first, then move, then clip."""
    th = th + turn * math.pi / 20
    th = math.atan2(math.sin(th), math.cos(th))
    x = min(1.0, max(-1.0, x + move * 0.02 * math.cos(th)))
    y = min(1.0, max(-1.0, y + move * 0.02 * math.sin(th)))
    return x, y, th


def test_reset_is_origin_heading_zero():
    s = Amoeba().reset(jax.random.PRNGKey(0))
    np.testing.assert_allclose(s.obs, [0, 0, 1, 0])
    assert float(s.reward) == 0 and float(s.done) == 0


def test_steps_match_spec_over_random_actions():
    env = Amoeba()
    step = jax.jit(env.step)
    s = env.reset(jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    x = y = th = 0.0
    for _ in range(300):
        move, turn = rng.uniform(-1, 1, 2)
        s = step(s, jnp.array([move, turn]))
        x, y, th = reference_step(x, y, th, move, turn)
        np.testing.assert_allclose(s.obs, [x, y, math.cos(th), math.sin(th)], atol=2e-5)
        assert float(s.reward) == 0 and float(s.done) == 0


def test_turn_then_move_by_hand():
    env = Amoeba()
    s = env.reset(jax.random.PRNGKey(0))
    s = env.step(s, jnp.array([1.0, 1.0]))  # turn pi/20 first, then move 0.02 that way
    np.testing.assert_allclose(
        s.obs[:2], [0.02 * math.cos(math.pi / 20), 0.02 * math.sin(math.pi / 20)], atol=1e-7)
    s = env.step(s, jnp.array([-1.0, 0.0]))  # backwards along the same heading
    np.testing.assert_allclose(s.obs[:2], [0, 0], atol=1e-7)


def test_walls_clip_position():
    env = Amoeba()
    s = env.reset(jax.random.PRNGKey(0))
    for _ in range(80):
        s = env.step(s, jnp.array([1.0, 0.0]))
    np.testing.assert_allclose(s.obs[:2], [1.0, 0.0], atol=1e-6)


def test_action_table_is_the_3x3_grid():
    assert ACTION_TABLE.shape == (9, 2)
    assert {tuple(a) for a in ACTION_TABLE} == {(m, t) for m in (-1, 0, 1) for t in (-1, 0, 1)}


def test_reset_and_step_have_identical_dtypes_no_retrace():
    env = Amoeba()
    s0 = env.reset(jax.random.PRNGKey(0))
    s1 = env.step(s0, jnp.zeros(2))
    assert jax.tree.map(lambda a: (a.dtype, a.shape, getattr(a, "weak_type", False)), s0) == \
        jax.tree.map(lambda a: (a.dtype, a.shape, getattr(a, "weak_type", False)), s1)
    traces = []

    @jax.jit
    def f(s, a):
        traces.append(1)
        return env.step(s, a)

    s = f(s0, jnp.zeros(2))
    f(s, jnp.zeros(2))
    assert len(traces) == 1


def test_random_start_and_reset_at():
    env = Amoeba(random_start=True)
    obs = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 256)).obs
    assert np.abs(obs[:, :2]).max() <= 1 and np.std(obs[:, 0]) > 0.4
    s = Amoeba().reset_at(None, jnp.array([0.5, -0.25, math.pi / 2]))
    np.testing.assert_allclose(s.obs, [0.5, -0.25, 0, 1], atol=1e-6)


def test_registry_and_make():
    env = brax.envs.get_environment("amoeba")
    assert isinstance(env, Amoeba) and env.observation_size == 4 and env.action_size == 2
    assert isinstance(sags_brax.make("amoeba", random_start=True), Amoeba)
    with pytest.raises(ValueError, match="unknown env 'nope'; allowed: amoeba"):
        sags_brax.make("nope")
    with pytest.raises(TypeError, match="unknown options"):
        Amoeba(speed=3)


def test_brax_training_wrappers_run_it():
    env = brax.envs.training.wrap(Amoeba(), episode_length=10, action_repeat=1)
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    s = jax.jit(env.reset)(keys)
    step = jax.jit(env.step)
    for _ in range(12):
        s = step(s, jnp.tile(jnp.array([1.0, 0.0]), (4, 1)))
    assert s.obs.shape == (4, 4)
    # auto-reset after 10 steps: 2 steps since, at 0.02 each along +x
    np.testing.assert_allclose(s.obs[:, 0], 0.04, atol=1e-6)


def run_brax_ppo(env, num_timesteps=512, episode_length=16):
    """Brax's own PPO on ``env`` as it is, tiny: returns ``(steps reported to progress_fn,
    final metrics, a deterministic policy)``. 8 envs x 4 unroll steps = 32 env steps per
    training step, so 512 steps are 16 training steps."""
    from brax.training.agents.ppo import train as ppo

    reported = []
    make_policy, params, metrics = ppo.train(
        environment=env, num_timesteps=num_timesteps, episode_length=episode_length,
        num_envs=8, batch_size=8, num_minibatches=1, unroll_length=4, num_evals=1, seed=0,
        num_updates_per_batch=1, progress_fn=lambda step, m: reported.append((step, m)))
    return reported, metrics, make_policy(params, deterministic=True)


def check_brax_ppo_run(env, reported, metrics, policy, num_timesteps=512, episode_length=16):
    assert [s for s, _ in reported] and reported[-1][1] is metrics
    steps = reported[-1][0]
    # every env step it was asked for, and at most one training step (32) more
    assert num_timesteps <= steps < num_timesteps + 32
    for k in ("training/total_loss", "training/policy_loss", "training/v_loss",
              "eval/episode_reward", "eval/avg_episode_length"):
        assert k in metrics, sorted(metrics)             # it trained, then evaluated
    bad = {k: v for k, v in metrics.items() if not np.all(np.isfinite(np.asarray(v)))}
    assert not bad
    assert float(metrics["eval/episode_reward"]) == 0.0  # reward 0, as the spec says
    assert float(metrics["eval/avg_episode_length"]) == episode_length  # never done
    action, _ = policy(env.reset(jax.random.PRNGKey(0)).obs, jax.random.PRNGKey(1))
    assert action.shape == (env.action_size,)
    assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1)


@pytest.mark.slow
def test_brax_ppo_trains_on_it_unchanged():
    env = Amoeba()
    check_brax_ppo_run(env, *run_brax_ppo(env))
