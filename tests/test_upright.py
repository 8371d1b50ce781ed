"""``TaskSpec.upright``: the body's up axis within 60 degrees of vertical, read off each
suite model's root joints, against hand-made poses; and the eval reports it."""

import math

import numpy as np
import pytest

import sags_brax


def _quat_about_x(deg):
    h = math.radians(deg) / 2
    return [math.cos(h), math.sin(h), 0.0, 0.0]  # w, x, y, z


@pytest.mark.parametrize("name", ["ant", "humanoid"])
def test_a_free_body_is_upright_within_60_degrees(name):
    spec = sags_brax.make(name).spec
    nq = spec.render.model().nq
    poses = np.zeros((5, nq))
    for row, deg in enumerate((0, 45, 59, 61, 180)):
        poses[row, 3:7] = _quat_about_x(deg)
    np.testing.assert_allclose(spec.up_cosine(poses)[[0, 1, 4]], [1.0, math.sqrt(0.5), -1.0],
                               atol=1e-6)
    assert spec.upright(poses).tolist() == [True, True, True, False, False]
    # a yaw (about z) leaves it standing
    yaw = np.zeros((1, nq))
    yaw[0, 3:7] = [math.cos(1.0), 0.0, 0.0, math.sin(1.0)]
    assert spec.upright(yaw).tolist() == [True]


def test_a_planar_body_is_upright_by_its_pitch():
    spec = sags_brax.make("halfcheetah").spec
    model = spec.render.model()
    q = np.zeros((4, model.nq))
    q[:, 2] = np.radians([0, 50, 70, 180])  # rootx, rootz, rooty
    assert spec.upright(q).tolist() == [True, True, False, False]


def test_an_arm_has_no_upright():
    spec = sags_brax.make("reacher").spec
    assert spec.up_cosine is None and spec.upright(np.zeros((3, 4))) is None
    assert sags_brax.make("amoeba").spec.upright(np.zeros((3, 4))) is None


def test_end_on_flip_freezes_a_fallen_body_in_training_only():
    """``end_on_flip``: a step that leaves the body past 60 degrees ends the episode (done
    1, the state frozen from then on); an upright body goes on; the eval's env of the same
    config keeps whole episodes; a body that cannot fall is refused."""
    import jax
    import jax.numpy as jnp

    from sags_brax.build import make_env, training_env
    from sags_brax.config import ConfigError
    from sags_brax.errors import InputError
    from sags_brax.train import live_steps

    cfg = sags_brax.Config.for_env("halfcheetah", end_on_flip=True)
    env = training_env(cfg, make_env(cfg))
    assert env.end_on_flip and not make_env(cfg).end_on_flip
    s = env.reset(jax.random.PRNGKey(0))
    step = jax.jit(env.step)
    zero = jnp.zeros(env.action_size)
    assert float(step(s, zero).done) == 0.0  # standing: goes on
    ps = s.pipeline_state
    flipped = s.replace(pipeline_state=env._env.pipeline_init(ps.q.at[2].set(2.0), ps.qd))
    one = step(flipped, zero)
    two = step(one, jnp.ones(env.action_size))
    assert float(one.done) == 1.0 and float(two.done) == 1.0
    np.testing.assert_array_equal(np.asarray(two.pipeline_state.q),
                                  np.asarray(one.pipeline_state.q))  # frozen
    # the trainer tells the ended steps by their frozen observation (train.live_steps)
    obs = jnp.stack([s.obs, step(s, zero).obs, flipped.obs, one.obs, two.obs])
    np.testing.assert_array_equal(np.asarray(live_steps(obs[:-1], obs[1:]))[[0, 2, 3]],
                                  [1.0, 1.0, 0.0])
    whole = make_env(cfg)  # the eval's: the same fall goes on
    assert float(jax.jit(whole.step)(flipped, zero).done) == 0.0
    with pytest.raises(ConfigError, match="end_on_flip: amoeba is not a body that can fall"):
        sags_brax.Config(env="amoeba", end_on_flip=True)
    with pytest.raises(InputError, match="end_on_flip: reacher has no body that can fall"):
        sags_brax.make("reacher", end_on_flip=True)


def test_the_alive_bonus_rewards_the_steps_before_an_end_only():
    """``alive_bonus`` is added to the method's reward of the steps whose episode is still
    going (the observation moved), never to an ended episode's frozen steps; without an
    end to reward it is refused."""
    from types import SimpleNamespace

    import jax.numpy as jnp

    from sags_brax.config import ConfigError
    from sags_brax.train import learned_reward

    obs = jnp.array([[[0.0, 1.0], [0.5, 1.0], [0.5, 2.0], [0.5, 2.0], [0.5, 2.0]]])
    r = jnp.array([[0.1, -0.2, 0.0, 0.0]])
    bonus = SimpleNamespace(cfg=SimpleNamespace(alive_bonus=0.5))
    np.testing.assert_allclose(learned_reward(bonus, r, obs[:, :-1], obs[:, 1:]),
                               [[0.6, 0.3, 0.0, 0.0]])
    off = SimpleNamespace(cfg=SimpleNamespace(alive_bonus=0.0))
    assert learned_reward(off, r, obs[:, :-1], obs[:, 1:]) is r
    with pytest.raises(ConfigError, match="alive_bonus: 0.5 rewards episodes that have not "
                       "ended, but none ends; allowed with end_on_flip or terminate"):
        sags_brax.Config.for_env("humanoid", alive_bonus=0.5)  # whole episodes by default
    assert sags_brax.Config.for_env("ant", alive_bonus=0.5).alive_bonus == 0.5  # ant ends


@pytest.mark.slow  # compiles a SAC step on halfcheetah (about a minute); the fast siblings
# above check the bonus and the ends by hand
def test_a_run_with_ends_learns_from_the_bonus_and_logs_its_ends():
    import jax

    from sags_brax.train import live_steps, make_train, make_trainer, rewards

    cfg = sags_brax.Config.for_env(
        "halfcheetah", method="oracle_direction", skills=2, end_on_flip=True,
        alive_bonus=0.25, num_envs=4, episode_length=10, buffer_size=400, q_updates=2,
        batch_size=8, encoder_batch_size=8, hidden_layers=1, hidden_size=16, iterations=1)
    init, step = make_train(cfg)
    ts, m = jax.jit(step)(jax.jit(init)(jax.random.PRNGKey(0)))
    buf, E = ts.buffer, cfg.num_envs
    live = np.asarray(live_steps(buf.obs[:E, :-1], buf.obs[:E, 1:]))
    assert float(m["ended"]) == pytest.approx(1.0 - live.mean(), abs=1e-6)
    r, _ = rewards(make_trainer(cfg), ts.enc_params, buf.feat[:E], buf.a[:E], buf.c[:E], 1.0)
    np.testing.assert_allclose(np.asarray(buf.reward[:E]), np.asarray(r) + 0.25 * live,
                               rtol=1e-5, atol=1e-6)  # what the policy learns from
    assert float(m["reward"]) == pytest.approx(float(np.mean(r)), rel=1e-5)  # the method's
