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
    whole = make_env(cfg)  # the eval's: the same fall goes on
    assert float(jax.jit(whole.step)(flipped, zero).done) == 0.0
    with pytest.raises(ConfigError, match="end_on_flip: amoeba is not a body that can fall"):
        sags_brax.Config(env="amoeba", end_on_flip=True)
    with pytest.raises(InputError, match="end_on_flip: reacher has no body that can fall"):
        sags_brax.make("reacher", end_on_flip=True)


def test_end_unhealthy_ends_a_training_episode_outside_brax_healthy_height():
    """``end_unhealthy``: a step that leaves the torso's height outside Brax's
    ``healthy_z_range`` (the hopper's: above 0.7) ends a training episode, as Brax's own
    termination would, and the eval's env of the same config keeps it going; an env
    without such a range is refused."""
    import jax
    import jax.numpy as jnp

    from sags_brax.build import make_env, training_env
    from sags_brax.config import ConfigError

    cfg = sags_brax.Config.for_env("hopper", backend="spring", end_unhealthy=True)
    assert cfg.episodes_end
    env = training_env(cfg, make_env(cfg))
    step, zero = jax.jit(env.step), jnp.zeros(env.action_size)
    s = env.reset(jax.random.PRNGKey(0))
    assert float(step(s, zero).done) == 0.0  # at its start height, 1.25
    ps = s.pipeline_state
    low = s.replace(pipeline_state=env._env.pipeline_init(ps.q.at[1].set(-0.8), ps.qd))
    one = step(low, zero)
    assert float(one.pipeline_state.x.pos[0, 2]) < 0.7 and float(one.done) == 1.0
    assert float(jax.jit(make_env(cfg).step)(low, zero).done) == 0.0  # the eval's
    with pytest.raises(ConfigError, match="end_unhealthy: halfcheetah has no healthy range "
                       "of its torso's height; allowed: ant, hopper, humanoid, walker2d"):
        sags_brax.Config.for_env("halfcheetah", end_unhealthy=True)


def test_the_alive_bonus_and_action_cost_count_the_steps_before_an_end_only():
    """``alive_bonus`` is added to, and ``action_cost`` times the action's squared norm
    taken from, the method's reward of the steps from a state whose episode is still going
    (``train.alive`` of the ended flags), never a step from an ended state; without an
    end to reward the bonus is refused, and the cost where the actions are a table's."""
    from types import SimpleNamespace

    import jax.numpy as jnp

    from sags_brax.config import ConfigError
    from sags_brax.train import alive, learned_reward

    ended = jnp.array([[0.0, 0.0, 1.0, 1.0, 1.0]])  # the fall into state 2, then frozen
    live = alive(ended)
    np.testing.assert_array_equal(live, [[1.0, 1.0, 0.0, 0.0]])
    r = jnp.array([[0.1, -0.2, 0.0, 0.0]])
    action = jnp.array([[[1.0, 0.0], [0.5, -0.5], [1.0, 1.0], [0.0, 0.0]]])
    tr = lambda bonus, cost: SimpleNamespace(cfg=SimpleNamespace(alive_bonus=bonus,
                                                                 action_cost=cost))
    np.testing.assert_allclose(learned_reward(tr(0.5, 0.0), r, live, action),
                               [[0.6, 0.3, 0.0, 0.0]])
    # the control cost: 0.2 |a|^2 = 0.2 and 0.1 before the end, none after
    np.testing.assert_allclose(learned_reward(tr(0.5, 0.2), r, live, action),
                               [[0.4, 0.2, 0.0, 0.0]], rtol=1e-6)
    assert learned_reward(tr(0.0, 0.0), r, live, action) is r
    with pytest.raises(ConfigError, match="alive_bonus: 0.5 rewards episodes that have not "
                       "ended, but none ends; allowed with end_on_flip, end_unhealthy "
                       "or terminate"):
        sags_brax.Config.for_env("humanoid", alive_bonus=0.5)  # whole episodes by default
    assert sags_brax.Config.for_env("ant", alive_bonus=0.5).alive_bonus == 0.5  # ant ends
    with pytest.raises(ConfigError, match="action_cost: 0.1 is a cost of continuous "
                       "actions; amoeba's learner picks from an action table"):
        sags_brax.Config(action_cost=0.1)


@pytest.mark.slow  # compiles a SAC step on halfcheetah (about a minute); the fast siblings
# above check the bonus and the ends by hand
def test_a_run_with_ends_learns_from_the_bonus_and_logs_its_ends():
    import jax

    from sags_brax.train import make_train, make_trainer, rewards

    cfg = sags_brax.Config.for_env(
        "halfcheetah", method="oracle_direction", skills=2, end_on_flip=True,
        alive_bonus=0.25, num_envs=4, episode_length=10, buffer_size=400, q_updates=2,
        batch_size=8, encoder_batch_size=8, hidden_layers=1, hidden_size=16, iterations=1)
    init, step = make_train(cfg)
    ts, m = jax.jit(step)(jax.jit(init)(jax.random.PRNGKey(0)))
    buf, E = ts.buffer, cfg.num_envs
    # a step from an ended state leaves the frozen observation the same to the bit
    live = np.any(np.asarray(buf.obs[:E, :-1] != buf.obs[:E, 1:]), -1).astype(np.float32)
    np.testing.assert_array_equal(1.0 - np.asarray(buf.ended[:E, :-1]), live)
    assert float(m["ended"]) == pytest.approx(1.0 - live.mean(), abs=1e-6)
    r, _ = rewards(make_trainer(cfg), ts.enc_params, buf.feat[:E], buf.a[:E], buf.c[:E], 1.0)
    np.testing.assert_allclose(np.asarray(buf.reward[:E]), np.asarray(r) + 0.25 * live,
                               rtol=1e-5, atol=1e-6)  # what the policy learns from
    assert float(m["reward"]) == pytest.approx(float(np.mean(r)), rel=1e-5)  # the method's


def test_a_restart_takes_the_ended_envs_only_and_keeps_a_blow_up_flagged():
    """``train.restarted``: each env whose last state had ended goes on from its fresh
    start (every field of it); the others keep their step; ``info["bad"]`` stays the
    step's, so that a blown-up episode is still dropped after a restart."""
    import jax.numpy as jnp
    from brax.envs.base import State

    from sags_brax.train import restarted

    nxt = State(pipeline_state=jnp.array([[1.0], [2.0], [3.0]]),
                obs=jnp.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]), reward=jnp.zeros(3),
                done=jnp.array([0.0, 1.0, 1.0]), metrics={},
                info={"bad": jnp.array([0.0, 0.0, 1.0])})
    fresh = State(pipeline_state=jnp.array([[7.0], [8.0], [9.0]]),
                  obs=jnp.array([[7.0, 7.0], [8.0, 8.0], [9.0, 9.0]]), reward=jnp.zeros(3),
                  done=jnp.zeros(3), metrics={}, info={"bad": jnp.zeros(3)})
    out = restarted(nxt, fresh, jnp.array([False, True, True]))
    np.testing.assert_array_equal(out.obs, [[1.0, 1.0], [8.0, 8.0], [9.0, 9.0]])
    np.testing.assert_array_equal(out.pipeline_state, [[1.0], [8.0], [9.0]])
    np.testing.assert_array_equal(out.done, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(out.info["bad"], [0.0, 0.0, 1.0])


def test_restart_on_end_needs_an_end():
    from sags_brax.config import ConfigError

    with pytest.raises(ConfigError, match="restart_on_end: no training episode ends"):
        sags_brax.Config.for_env("humanoid", restart_on_end=True)  # whole episodes
    assert sags_brax.Config.for_env("ant", restart_on_end=True).restart_on_end


@pytest.mark.slow  # compiles a halfcheetah rollout (about a minute)
def test_a_restarted_episode_goes_on_from_its_fresh_start():
    """With ``restart_on_end`` an episode that starts fallen over is ended at state 0
    (its flag 1), goes on from the fresh start at state 1 (flag 0, the start's own
    observation), its first step earns no reward and the encoder sees it not moving."""
    import jax

    from sags_brax.train import alive, draw, encoder_steps, init, make_trainer, rollout

    cfg = sags_brax.Config.for_env(
        "halfcheetah", method="oracle_direction", skills=2, end_on_flip=True,
        restart_on_end=True, num_envs=2, episode_length=4, hidden_layers=1,
        hidden_size=16, batch_size=8, encoder_batch_size=8, buffer_size=80)
    tr = make_trainer(cfg)
    d = draw(tr, jax.random.PRNGKey(0))
    ps = d.start.pipeline_state
    flipped = jax.vmap(tr.env._env.pipeline_init)(ps.q.at[:, 2].set(2.0), ps.qd)
    start = jax.vmap(lambda s: tr.env._clean(s, s, s.info["bad"]))(
        d.start.replace(pipeline_state=flipped))
    assert np.all(np.asarray(start.done) == 1.0)
    agent = init(tr, jax.random.PRNGKey(1), cfg.hyper()).agent
    ep = jax.jit(lambda d: rollout(tr, tr.learner.policy_params(agent), d, 0.1))(
        d._replace(start=start))
    ended = np.asarray(ep.ended)
    np.testing.assert_array_equal(ended[:, :2], [[1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_array_equal(np.asarray(ep.obs[:, 1]), np.asarray(d.restart.obs))
    np.testing.assert_array_equal(np.asarray(alive(ep.ended))[:, 0], [0.0, 0.0])
    f, f1, _, _ = encoder_steps(ep)  # [E * T]: steps 0 and 4 are the two jumps
    np.testing.assert_array_equal(np.asarray(f1[::4]), np.asarray(f[::4]))
    assert np.all(np.asarray(f1[1::4]) != np.asarray(f[1::4]))  # a live step moves
