"""Brax's locomotion suite behind the SAGS env contract."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sags_brax
from sags_brax.errors import InputError


@pytest.mark.parametrize("name,feat,pos", [
    ("ant", 2, 2), ("halfcheetah", 1, 1), ("humanoid", 2, 2)])
def test_suite_env_resets_and_steps(name, feat, pos):
    env = sags_brax.make(name)
    spec = env.spec
    assert spec.feature_size == feat and spec.position_size == pos and spec.bounds is None
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    s = reset(jax.random.PRNGKey(0))
    x0 = np.asarray(spec.position(s))
    key = jax.random.PRNGKey(1)
    for _ in range(30):  # random actions: a humanoid falls within 30 steps of 0.015 s
        key, k = jax.random.split(key)
        s = step(s, jax.random.uniform(k, (env.action_size,), minval=-1, maxval=1))
    f = np.asarray(spec.features(s))
    assert f.shape == (feat,) and np.all(np.isfinite(f))
    assert np.all(np.isfinite(np.asarray(s.obs))) and s.obs.shape == (env.observation_size,)
    assert float(s.done) == 0.0 and float(s.info["bad"]) == 0.0  # termination off
    # the features are the torso's position in the physics state
    np.testing.assert_allclose(f, np.asarray(s.pipeline_state.q[:feat]))
    assert not np.allclose(np.asarray(spec.position(s)), x0)


def test_features_options_and_bad_names():
    vel = sags_brax.make("ant", features="xy_vel").spec
    assert vel.feature_names == ("x", "y", "vx", "vy") and vel.zero_dims == (2, 3)
    obs = sags_brax.make("ant", features="obs").spec
    assert obs.feature_size == 27 and not obs.can_plan
    assert sags_brax.make("halfcheetah", features="x_vel").spec.feature_names == ("x", "vx")
    with pytest.raises(InputError, match="unknown features 'z' for ant; allowed: xy, xy_vel"):
        sags_brax.make("ant", features="z")
    with pytest.raises(InputError, match="unknown backend 'warp' for ant; allowed: mjx"):
        sags_brax.make("ant", backend="warp")
    with pytest.raises(InputError, match="unknown env 'antt'; allowed: amoeba, planar, ant"):
        sags_brax.make("antt")


def test_reset_at_moves_the_torso_and_keeps_the_observation():
    env = sags_brax.make("ant", random_start=False)
    # jitted: run eagerly, MJX compiles about a thousand one-op programs
    s0 = jax.jit(env.reset)(jax.random.PRNGKey(0))
    s1 = jax.jit(env.reset_at)(jax.random.PRNGKey(0), jnp.array([3.0, -2.0]))
    np.testing.assert_allclose(np.asarray(env.spec.position(s1)), [3.0, -2.0], atol=1e-6)
    np.testing.assert_allclose(np.asarray(s1.obs), np.asarray(s0.obs), atol=1e-6)


@pytest.mark.parametrize("field,value", [("qvel", float("nan")), ("qpos", 2e6)])
def test_a_blow_up_is_flagged_and_frozen(field, value):
    # NaN or a value past BLOW_UP in MJX's own state (qpos / qvel; Brax mirrors them in
    # q / qd)
    env = sags_brax.make("ant")
    reset = jax.jit(env.reset)  # eagerly, MJX compiles about a thousand one-op programs
    s = reset(jax.random.PRNGKey(0))
    ps = s.pipeline_state
    mirror = {"qvel": "qd", "qpos": "q"}[field]
    ps = ps.replace(**{field: getattr(ps, field).at[0].set(value),
                       mirror: getattr(ps, mirror).at[0].set(value)})
    step = jax.jit(env.step)
    nxt = step(s.replace(pipeline_state=ps), jnp.zeros(env.action_size))
    assert float(nxt.info["bad"]) == 1.0
    later = step(nxt, jnp.ones(env.action_size))
    assert float(later.info["bad"]) == 1.0  # stays flagged
    np.testing.assert_array_equal(np.asarray(later.obs), np.asarray(nxt.obs))  # frozen
    fine = step(reset(jax.random.PRNGKey(0)), jnp.zeros(env.action_size))
    assert float(fine.info["bad"]) == 0.0


@pytest.mark.slow
def test_terminate_option_keeps_brax_termination():
    env = sags_brax.make("humanoid", terminate=True)
    s = jax.jit(env.reset)(jax.random.PRNGKey(0))
    step = jax.jit(env.step)
    for _ in range(120):  # a humanoid with zero torques falls over
        s = step(s, jnp.zeros(env.action_size))
    assert float(s.done) == 1.0


def test_short_sags_run_on_ant_writes_a_loadable_run(tmp_path):
    cfg = sags_brax.Config.for_env(
        "ant", skills=2, num_envs=4, episode_length=20, buffer_size=400, q_updates=4,
        batch_size=16, encoder_batch_size=16, hidden_layers=1, hidden_size=32, iterations=2,
        checkpoint_every=1)
    assert cfg.agent == "auto" and cfg.alpha_mode == "tuned" and cfg.obs_norm
    out = str(tmp_path / "ant")
    agent = sags_brax.train(cfg, out, progress=False, evaluate_at_end=False)
    assert len(agent.metrics) == 2
    assert all(math.isfinite(v) for m in agent.metrics for v in m.values())
    loaded = sags_brax.load(out)
    assert loaded.nets.learner.name == "sac" and loaded.spec.name == "ant"
    # coverage and log q rollouts of one shape (4 x 20 steps, the episode length): one
    # compiled rollout kernel serves both (compiling MJX is most of this test's time)
    proto = loaded.spec.protocol.replace(goals=3, goal_steps=15, coverage_skills=4,
                                         coverage_steps=20, log_q_episodes=4)
    ev = sags_brax.evaluate(loaded, seed=1, protocol=proto)
    assert ev["env"] == "ant" and ev["coverage_cells"] >= 1 and ev["coverage"] >= 1
    assert 0.0 <= ev["goal_hit"] <= 1.0 and ev["random_policy"]["coverage_cells"] >= 1
    assert ev["waypoint_done"] is None  # the suite protocol has no tours
