"""The reacher arm (``sags_brax.envs.reacher``) and point features (``envs.bodies``):
the fingertip against Brax's own observation, the disc of reach, the torque table, the
brake, a short run that evaluates with chance rows and films, and a 3-D feature (pusher's
arm tip) through training, planning and eval."""

import json
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs import get_environment

import sags_brax
from sags_brax import batched, cli
from sags_brax.config import Config, ConfigError
from sags_brax.envs import bodies, reacher
from sags_brax.errors import InputError
from sags_brax.evaluation import evaluate
from sags_brax.planning import plan_settings

warnings.simplefilter("ignore")

TINY = dict(num_envs=4, episode_length=10, iterations=2, q_updates=2, batch_size=16,
            encoder_batch_size=16, buffer_size=400, hidden_layers=1, hidden_size=16,
            checkpoint_every=1)


@pytest.fixture(scope="module")
def arm():
    env = sags_brax.make("reacher")
    return env, jax.jit(env.reset), jax.jit(env.step)


def test_fingertip_features_are_brax_observations_fingertip(arm):
    """Brax's reacher observes ``fingertip - target`` (its last 3 entries) and holds the
    target in ``q[2:4]``: their sum is the fingertip, which the features hold (in units of
    the reach) and the position plane (in metres), at every step of random torques."""
    env, reset, step = arm
    brax_env = env._env
    state = reset(jax.random.PRNGKey(0))
    keys = jax.random.split(jax.random.PRNGKey(1), 12)
    for k in keys:
        state = step(state, jax.random.uniform(k, (2,), minval=-1.0, maxval=1.0))
        ps = state.pipeline_state
        brax_obs = brax_env._get_obs(ps)
        tip = np.asarray(brax_obs[8:10] + ps.q[2:4])
        np.testing.assert_allclose(np.asarray(env.spec.position(state)), tip, atol=1e-6)
        np.testing.assert_allclose(np.asarray(env.spec.features(state)) * reacher.REACH, tip,
                                   atol=1e-6)
        np.testing.assert_allclose(np.asarray(state.obs[6:8]), tip, atol=1e-6)
        assert np.linalg.norm(tip) <= reacher.REACH + 1e-4


def test_the_target_is_neither_feature_nor_observation(arm):
    """Moving Brax's target changes neither the features nor the policy's observation."""
    env, reset, _ = arm
    state = reset(jax.random.PRNGKey(2))
    ps = state.pipeline_state
    moved = state.replace(pipeline_state=env._env.pipeline_init(
        ps.q.at[2:4].set(jnp.array([0.15, -0.1])), ps.qd))
    moved = moved.replace(obs=reacher.arm_obs(env._env._get_obs(moved.pipeline_state)))
    assert env.spec.feature_size == 2 and env.observation_size == 8
    np.testing.assert_allclose(env.spec.features(moved), env.spec.features(state), atol=1e-6)
    np.testing.assert_allclose(moved.obs, state.obs, atol=1e-6)


def test_disc_of_reach_bounds_goals_and_cells():
    spec = sags_brax.make("reacher").spec
    assert spec.check_points([[0.1, 0.1]]).shape == (1, 2)
    with pytest.raises(InputError, match=r"goal \[0.2, 0.1\] is out of reach of reacher; "
                                         r"allowed: within 0.21 of the origin"):
        spec.check_points([[0.2, 0.1]])
    # Brax's draw: uniform angle, radius 0.2 * U(0, 1), about the origin
    goals = np.asarray(spec.sample_goals(jax.random.PRNGKey(0), (4000,)))
    r = np.linalg.norm(goals, axis=1)
    assert r.max() <= 0.2 + 1e-6 and abs(np.mean(r) - 0.1) < 0.005
    assert abs(np.mean(goals[:, 0] > 0) - 0.5) < 0.03
    # the cells of 0.02 that meet the disc, and none outside it
    corner = spec.cells(np.array([[0.209, 0.209]]))
    assert len(corner) == 0
    assert spec.coverage(np.array([[0.0, 0.0], [0.005, 0.005], [0.1, 0.0]]))[
        "coverage_cells"] == 2


def test_cells_meeting_a_disc_by_hand():
    """A 7 x 7 grid over [-1, 1]^2 and a disc of radius 1: the four corner cells'
    nearest points (5/7, 5/7) lie 1.01 out, every other cell meets it: 45 cells."""
    spec = sags_brax.make("reacher").spec
    import dataclasses

    unit = dataclasses.replace(spec, bounds=((-1.0, -1.0), (1.0, 1.0)), reach=1.0,
                               protocol=spec.protocol.replace(cell=2 / 7))
    assert unit.total_cells == 45


def test_torque_table_entries_are_the_torques_they_name(arm):
    """Row ``i`` of the table is the torques it names ({-1, 0, 1} per joint, the last
    joint fastest); the soft-Q agent's greedy choice of row ``i`` sends exactly those
    torques to the actuators (MJX's ``ctrl``)."""
    table = reacher.torque_table(2)
    names = [(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)]
    np.testing.assert_array_equal(table, np.asarray(names, np.float32))
    assert reacher.torque_table(1, (-0.5, 0.5)).tolist() == [[-0.5], [0.5]]
    env, reset, step = arm
    cfg = Config.for_env("reacher", **TINY)
    from sags_brax.agents.soft_q import SoftQLearner

    learner = SoftQLearner(cfg, env)
    state = reset(jax.random.PRNGKey(0))
    for i in range(9):
        learner.q_values = lambda p, o, w, i=i: jax.nn.one_hot(i, 9)[None]
        action = learner.act(None, state.obs[None], jnp.zeros((1, 2)), None, 0.0)[0][0]
        np.testing.assert_array_equal(np.asarray(action), table[i])
        ctrl = step(state, action).pipeline_state.ctrl
        np.testing.assert_array_equal(np.asarray(ctrl), table[i])


def test_rest_action_brakes_the_arm(arm):
    """Spun up by full torques for 10 steps (to about 36 rad/s), the arm left at zero
    torque keeps most of its shoulder's speed for 10 steps (joint damping 1 against
    armature 1; the elbow meets its limit); braked by the rest action it stops."""
    env, reset, step = arm
    state = reset(jax.random.PRNGKey(3))
    for _ in range(10):
        state = step(state, jnp.ones(2))
    qd = np.abs(np.asarray(state.pipeline_state.qd[:2]))
    coast = brake = state
    for _ in range(10):
        coast = step(coast, jnp.zeros(2))
        brake = step(brake, env.spec.rest_action(brake, jnp.zeros(2)))
    assert qd.min() > 5.0
    assert abs(float(coast.pipeline_state.qd[0])) > 0.7 * qd[0]
    assert float(jnp.abs(brake.pipeline_state.qd[:2]).sum()) < 0.05 * qd.sum()


def test_point_features_by_name_and_bad_names():
    """Fused bodies are points on their link: reacher's fingertip 0.11 along link 1,
    pusher's tips_arm on its wrist link; bad names and axes are one line each."""
    links = get_environment("reacher", backend="mjx").sys.link_names
    assert bodies.body_point("reacher", "fingertip", links) == bodies.BodyPoint(
        1, (0.11, 0.0, 0.0), (0, 1))
    assert bodies.body_point("reacher", "body1.yz", links).axes == (1, 2)
    with pytest.raises(InputError, match="unknown body 'hand' for reacher; allowed: body0, "
                                         "body1, fingertip, target"):
        bodies.parse("reacher", "hand.xy")
    with pytest.raises(InputError, match="bad axes 'yx'"):
        bodies.parse("reacher", "fingertip.yx")
    with pytest.raises(ConfigError, match="encoder_features: unknown body 'hand'"):
        Config.for_env("reacher", encoder_features="hand.xy")
    with pytest.raises(ConfigError, match="encoder_features: unknown features 'velocity' "
                                          "for ant; allowed: xy, xy_vel, obs, <body>"):
        Config.for_env("ant", encoder_features="velocity")
    assert Config.for_env("ant", encoder_features="torso.xyz").encoder_features == "torso.xyz"


@pytest.mark.slow  # 48 s
def test_pusher_arm_tip_is_brax_observation():
    """A 3-D point: pusher's ``tips_arm`` against Brax's observation entries 14:17."""
    env = sags_brax.make("pusher", features="tips_arm.xyz")
    spec = env.spec
    assert spec.feature_names == ("tips_arm.x", "tips_arm.y", "tips_arm.z")
    assert spec.position_size == 3 and spec.goal_dims == (0, 1, 2)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    state = jax.jit(env.step)(state, 0.5 * jnp.ones(env.action_size))
    np.testing.assert_allclose(spec.features(state), state.obs[14:17], atol=1e-6)
    # goals lie around where the tip rests
    np.testing.assert_allclose(spec.goal_origin, (0.821, -0.6, 0.0), atol=1e-6)


@pytest.mark.slow
def test_short_reacher_run_evaluates_with_chance_rows_and_films(tmp_path):
    out = str(tmp_path / "r")
    cfg = Config.for_env("reacher", **TINY)
    agent = sags_brax.train(cfg, out, progress=False)
    ev = json.load(open(f"{out}/eval.json"))
    assert ev["env"] == "reacher" and ev["protocol"]["radius"] == 0.02
    assert ev["protocol"]["on_arrival"] == "stop" and ev["protocol"]["goal_steps"] == 50
    assert ev["protocol"]["approach"] == 0.25
    for row in (ev, ev["random_policy"], ev["untrained"]):
        assert 0.0 <= row["goal_end"] <= row["goal_hit"] <= 1.0
        assert 0 < row["coverage_cells"] <= 373
    # random torques sweep the disc: most of its cells in 64 rollouts of 50 steps
    assert ev["random_policy"]["coverage"] > 0.5
    video = str(tmp_path / "arm.mp4")
    assert cli.main(["render", "--run", out, "--waypoints", "0.1,0.1 -0.1,0.05",
                     "--steps", "30", "--width", "96", "--height", "64", "--out", video]) == 0
    import av

    with av.open(video) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) >= 10
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 0.5
    assert agent.env.spec.name == "reacher"


@pytest.mark.slow
def test_3d_feature_flows_through_training_planning_and_eval(tmp_path):
    """Pusher with ``tips_arm.xyz``: a 3-D encoder input, 3-D goals around the tip's rest
    position, planned to and scored, coverage over 3-D cells."""
    cfg = Config.for_env("pusher", encoder_features="tips_arm.xyz", **TINY)
    agent = sags_brax.train(cfg, str(tmp_path / "p"), progress=False, evaluate_at_end=False)
    proto = agent.spec.protocol.replace(goals=4, goal_distance=(0.05, 0.2), goal_steps=8,
                                        radius=0.05, coverage_skills=4, coverage_steps=8,
                                        cell=0.05, log_q_episodes=4)
    ev = evaluate(agent, seed=0, protocol=proto)
    assert ev["features"] == "tips_arm.xyz" and ev["goal_rule"] == "planner"
    assert len(ev["position_min"]) == 3 and ev["goal_dist"] < 0.6
    settings = plan_settings(agent.spec.protocol, radius=0.05, alpha=0.0)
    recs, reached = batched.plans(agent, np.array([[[0.8, -0.5, 0.0]]]), 8, settings)
    assert recs["pos"].shape == (1, 9, 3) and recs["feat"].shape == (1, 9, 3)
    np.testing.assert_allclose(recs["pos"], recs["feat"], atol=1e-6)


def test_eval_goals_follow_the_eval_protocol_not_the_specs():
    """An eval with its own protocol draws its goals by that protocol (a goal distance of
    at most 0.01 here), not by the env's default one."""
    from sags_brax.evaluation import _draws
    from sags_brax.methods import make_method

    spec = sags_brax.make("reacher").spec
    near = spec.protocol.replace(goal_distance=(0.0, 0.01), goals=20)
    d = _draws(make_method(Config.for_env("reacher")), spec, near)(jax.random.PRNGKey(0))
    assert d["goals"].shape == (20, 1, 2)
    assert float(jnp.linalg.norm(d["goals"], axis=-1).max()) <= 0.01 + 1e-7
    assert float(jnp.linalg.norm(d["tour_goals"], axis=-1).max()) <= 0.01 + 1e-7
