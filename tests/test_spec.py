"""The env contract (TaskSpec): goals, bounds, coverage by hand; the eval's random draws,
compiled as one program, against the same draws op by op; a 3-D unbounded test env
through training, planning and eval; a physics blow-up dropped and counted."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import Env, State

import sags_brax
from sags_brax import evaluation
from sags_brax.agent import Agent
from sags_brax.build import make_networks
from sags_brax.compare import configs
from sags_brax.config import Config
from sags_brax.envs.spec import EvalProtocol, TaskSpec
from sags_brax.errors import InputError
from sags_brax.evaluation import coverage_fraction, evaluate, goal_metrics
from sags_brax.train import make_train


def test_amoeba_spec_declares_its_arena():
    spec = sags_brax.make("amoeba").spec
    assert spec.feature_names == ("x", "y") and spec.position_names == ("x", "y")
    assert spec.bounds == ((-1.0, -1.0), (1.0, 1.0)) and spec.goal_dims == (0, 1)
    obs_spec = sags_brax.make("amoeba", features="obs").spec
    assert obs_spec.feature_size == 4
    with pytest.raises(InputError, match="unknown features 'nope' for amoeba; allowed: xy, obs"):
        sags_brax.make("amoeba", features="nope")


def test_training_defaults_are_declared_in_the_registry_and_applied():
    from sags_brax.envs import info

    for name in ("amoeba", "planar"):
        assert dict(info(name).train_defaults) == {}
        assert Config.for_env(name) == Config(env=name)
    ant = info("ant").train_defaults
    assert (ant["hidden_size"], ant["q_updates"], ant["end_on_flip"]) == (128, 2048, True)
    assert (ant["restart_on_end"], ant["n_step"], ant["alive_bonus"], ant["action_cost"]) == (
        True, 3, 0.1, 0.05)
    assert (ant["end_unhealthy"], ant["critic_norm"]) == (True, True)  # the Ant's falls
    assert Config.for_env("humanoid").max_minutes == 30.0  # the suite trains in 30 minutes,
    assert Config().max_minutes is None                    # Amoeba to its iterations,
    assert {c.max_minutes for c in configs("ant").values()} == {None}  # compare its budget
    assert "end_on_flip" not in info("humanoid").train_defaults  # per env: where measured
    assert "restart_on_end" not in info("halfcheetah").train_defaults
    assert info("halfcheetah").train_defaults["lambda_l"] == 0.25  # below ||A||_2 / 2
    assert Config.for_env("halfcheetah").lambda_l_value == 0.25
    assert Config.for_env("ant").lambda_l_value == 0.5  # the top of ||A||_2 / 2 at 2 skills
    assert Config.for_env("humanoid").lambda_l_value == 2.0  # sqrt(8 / 2 skills)
    cfg = Config.for_env("ant", num_envs=8)  # a change wins over the env's default
    assert (cfg.num_envs, cfg.skills, cfg.q_updates, cfg.obs_norm) == (8, 2, 2048, True)
    assert (Config().skills, Config().q_updates) == (8, 100)  # Config's own are untouched


def test_an_envs_method_defaults_apply_to_that_method_only():
    """The Ant's survival reward is 0.2 for SAGS, 0.1 (the Ant's) for every other method:
    through ``for_env``, ``compare``'s configs and a change of method, a value set by hand
    kept."""
    assert {m: c.alive_bonus for m, c in configs("ant").items()} == {
        "sags": 0.2, "diayn": 0.1, "metra": 0.1}
    assert Config.for_env("ant", method="oracle_direction").alive_bonus == 0.1
    sags, metra = Config.for_env("ant"), Config.for_env("ant", method="metra")
    assert sags.replace(method="metra") == metra and metra.replace(method="sags") == sags
    assert Config.for_env("ant", alive_bonus=0.3).replace(method="metra").alive_bonus == 0.3
    assert Config.for_env("ant", method="metra", alive_bonus=0.3).alive_bonus == 0.3
    assert Config.for_env("humanoid").replace(method="metra").alive_bonus == 0.0


def test_target_features_set_goal_and_zero_velocity():
    spec = sags_brax.make("planar", features="xy_vel").spec
    assert spec.feature_names == ("x", "y", "vx", "vy") and spec.zero_dims == (2, 3)
    t = spec.target_features(jnp.array([0.1, 0.2, 0.3, -0.4]), jnp.array([0.5, -0.5]))
    np.testing.assert_allclose(np.asarray(t), [0.5, -0.5, 0.0, 0.0])
    obs = sags_brax.make("amoeba", features="obs").spec
    t = obs.target_features(jnp.array([0.1, 0.2, 0.6, 0.8]), jnp.array([0.5, -0.5]))
    np.testing.assert_allclose(np.asarray(t), [0.5, -0.5, 0.6, 0.8])  # heading kept


def test_check_points_names_the_bad_point():
    spec = sags_brax.make("amoeba").spec
    assert spec.check_points([0.5, -0.5]).shape == (1, 2)
    with pytest.raises(InputError, match=r"goal \[1.5, 0.0\] is outside the arena of amoeba; "
                                         r"allowed: x in \[-1, 1\], y in \[-1, 1\]"):
        spec.check_points([1.5, 0.0])
    with pytest.raises(InputError, match="2 numbers"):
        spec.check_points([1.0, 2.0, 3.0])
    with pytest.raises(InputError, match="finite"):
        spec.check_points([float("nan"), 0.0])


def test_coverage_by_hand():
    spec = sags_brax.make("amoeba").spec
    # cells of 0.1: (0.05, 0.05) and (0.07, 0.02) share a cell; (-1, -1) and (1, 1) are the
    # corner cells (clipped in); 4 distinct cells of 400
    pts = np.array([[0.05, 0.05], [0.07, 0.02], [-1.0, -1.0], [1.0, 1.0], [-0.05, 0.05]],
                   np.float32)
    cov = spec.coverage(pts)
    assert cov == {"coverage": 4 / 400, "coverage_cells": 4}
    assert coverage_fraction(pts) == 4 / 400  # the old formula agrees
    # unbounded, cells of 0.25: floor(x / 0.25) per coordinate: (0, 1, 3) twice,
    # (-1, 1, 3), (14, -10, 40)
    ub = _point3d().spec
    pts3 = np.array([[0.2, 0.3, 0.9], [0.1, 0.4, 0.8], [-0.2, 0.3, 0.9], [3.5, -2.5, 10.0]])
    assert ub.coverage(pts3) == {"coverage": 3.0, "coverage_cells": 3}


def test_goal_metrics_by_hand():
    pos = np.zeros((3, 4, 2))
    pos[0, :, 0] = [0.0, 0.3, 0.5, 0.5]      # reaches (0.5, 0) at step 2 and stays
    pos[1, :, 0] = [0.0, 0.5, 0.2, 0.0]      # passes the goal at step 1, ends away
    pos[2, :, 0] = [0.0, 0.1, 0.1, 0.1]      # never gets there
    goals = np.array([[0.5, 0.0], [0.5, 0.0], [0.5, 0.0]])
    reached = np.array([2, 1, -1])
    m = goal_metrics(pos, goals, reached, radius=0.05, budget=3)
    assert m["goal_hit"] == pytest.approx(2 / 3) and m["goal_end"] == pytest.approx(1 / 3)
    assert m["goal_dist"] == pytest.approx((0.0 + 0.5 + 0.4) / 3)
    assert m["goal_steps"] == pytest.approx((2 + 1 + 3) / 3)


def test_sample_goals_at_distance_in_3d():
    spec = _point3d().spec
    g = np.asarray(spec.sample_goals(jax.random.PRNGKey(0), (500, 1)))
    d = np.linalg.norm(g[:, 0], axis=-1)
    assert g.shape == (500, 1, 3) and d.min() >= 0.5 - 1e-5 and d.max() <= 1.0 + 1e-5
    assert np.all(np.abs(g[:, 0].mean(axis=0)) < 0.1)  # uniform directions


# ----------------------------------------------------------------- a 3-D test env


class Point3D(Env):
    """A point in R^3 moving by 0.05 * action per step, unbounded; for one env index the
    physics "blows up" (NaN) when ``blow_up`` is set (a test of the trainer's guard)."""

    def __init__(self, blow_up: float = 0.0):
        self.blow_up = blow_up
        self.spec = TaskSpec(
            name="point3d", feature="xyz", feature_names=("x", "y", "z"),
            features=lambda s: s.pipeline_state, position_names=("x", "y", "z"),
            position=lambda s: s.pipeline_state, goal_dims=(0, 1, 2), bounds=None,
            protocol=EvalProtocol(goals=6, goal_distance=(0.5, 1.0), goal_steps=30,
                                  radius=0.2, plan_alpha=0.0, coverage_skills=6,
                                  coverage_steps=20, coverage_alpha=0.0, cell=0.25,
                                  log_q_episodes=4, tours=2, tour_waypoints=2,
                                  tour_steps=40),
            start_names=("x", "y", "z"))

    def reset(self, rng):
        doomed = (jax.random.uniform(rng) < self.blow_up).astype(jnp.float32)
        return State(jnp.zeros(3), jnp.zeros(3), jnp.zeros(()), jnp.zeros(()), {},
                     {"bad": jnp.zeros(()), "doomed": doomed})

    def reset_at(self, rng, start):
        s = self.reset(rng)
        p = jnp.asarray(start, jnp.float32)
        return s.replace(pipeline_state=p, obs=p)

    def step(self, state, action):
        p = state.pipeline_state + 0.05 * jnp.clip(action, -1, 1)
        p = jnp.where(state.info["doomed"] > 0, jnp.nan, p)
        bad = jnp.maximum(state.info["bad"], jnp.any(~jnp.isfinite(p)).astype(jnp.float32))
        return state.replace(pipeline_state=p, obs=p, info={**state.info, "bad": bad})

    @property
    def observation_size(self):
        return 3

    @property
    def action_size(self):
        return 3

    @property
    def backend(self):
        return "jnp"


def _point3d(**kw):
    return Point3D(**kw)


def _tiny_config(**kw):
    base = dict(skills=3, num_envs=8, episode_length=20, buffer_size=800, q_updates=20,
                batch_size=32, encoder_batch_size=32, hidden_layers=1, hidden_size=32,
                iterations=3, agent="sac", lr=1e-3)
    base.update(kw)
    return Config(**base)


def _train(cfg, env, iters):
    init, step = make_train(cfg, env)
    st = jax.jit(init)(jax.random.PRNGKey(cfg.seed))
    jstep = jax.jit(step)
    logs = []
    for _ in range(iters):
        st, m = jstep(st)
        logs.append({k: float(v) for k, v in m.items()})
    return st, logs


def test_3d_unbounded_env_trains_plans_and_evaluates():
    env = _point3d()
    cfg = _tiny_config()
    st, logs = _train(cfg, env, 3)
    assert all(math.isfinite(v) for m in logs for v in m.values())
    nets = make_networks(cfg, env)
    agent = Agent(cfg, nets.learner.policy_params(st.agent), st.enc_params, env)
    recs, arrived = agent.reach([0.3, -0.2, 0.4], max_steps=25, radius=0.2)
    assert recs["pos"].shape == (26, 3) and recs["feat"].shape == (26, 3)
    assert isinstance(arrived, bool)
    for bad in (-0.5, float("nan"), True):
        with pytest.raises(InputError, match=r"approach .* is out of range; allowed: a "
                           r"finite number >= 0 \(0: off\)"):
            agent.reach([0.3, -0.2, 0.4], max_steps=25, approach=bad)
    ev = evaluate(agent, seed=1)
    assert ev["env"] == "point3d" and len(ev["position_min"]) == 3
    assert 1 <= ev["coverage_cells"] == ev["coverage"]  # unbounded: a count
    assert 0.0 <= ev["goal_hit"] <= 1.0 and ev["waypoint_done"] is not None
    for row in ("random_policy", "untrained"):
        assert 0.0 <= ev[row]["goal_hit"] <= 1.0 and ev[row]["coverage_cells"] >= 1
    # random actions move: the random policy's rollouts leave the start
    assert ev["random_policy"]["displacement"] > 0.0


@pytest.mark.parametrize("env_name, cfg", [
    ("amoeba", dict(skills=8)),  # the default protocol: bounded goals, Exp(1) attention
    ("amoeba", dict(skills=4, method="metra")),  # unit normal skills
    ("amoeba", dict(skills=4, method="diayn")),  # one-hot skills, no planner
    ("point3d", dict(attention="uniform")),  # goals at a distance in 3-D directions
])
def test_eval_draws_as_one_program_equal_the_draws_op_by_op(env_name, cfg):
    """The eval draws its random numbers in one program (``evaluation._draw_program``, at
    XLA's default options); op by op, as the eval drew them before, every number is
    bitwise the same (the skills' L1 and unit normalisations, the goals' directions; at
    -O1 the last two came out an ulp apart)."""
    env = _point3d() if env_name == "point3d" else None
    config = _tiny_config(**cfg) if env_name == "point3d" else Config(**cfg)
    agent = Agent(config, None, None, env)  # the draws need no parameters
    p = agent.env.spec.protocol
    for seed in (0, 1011, 2**31 + 3):
        key = jax.random.PRNGKey(seed)
        one = evaluation._draw_program(agent, p)(key)
        by_op = evaluation._draws(agent.method, agent.env.spec, p)(key)  # not jitted
        assert set(one) == set(by_op)
        if agent.env.spec.can_plan:
            assert {"goals", "tour_goals"} <= set(one)
        for k in one:
            a, b = np.asarray(jax.random.key_data(one[k]) if k.startswith("k_") else one[k]), \
                np.asarray(jax.random.key_data(by_op[k]) if k.startswith("k_") else by_op[k])
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), k


def test_eval_draws_program_is_shared_by_configs_that_draw_alike():
    """One compile serves agents whose draws agree (a sweep's learning rates, a test's
    budgets), another skill count or protocol gets its own."""
    a = Agent(Config(skills=8), None, None)
    p = a.env.spec.protocol
    prog = evaluation._draw_program(a, p)
    assert evaluation._draw_program(Agent(Config(skills=8, lr=1e-3, num_envs=8), None, None,
                                           a.env), p) is prog
    assert evaluation._draw_program(Agent(Config(skills=3), None, None, a.env), p) is not prog
    assert evaluation._draw_program(a, p.replace(goals=7)) is not prog


def test_blown_up_episodes_are_dropped_and_counted():
    env = _point3d(blow_up=0.3)
    cfg = _tiny_config(seed=1)
    st, logs = _train(cfg, env, 3)
    bad = [m["bad_episodes"] for m in logs]
    assert sum(bad) > 0 and int(st.bad_episodes) == int(sum(bad))
    assert all(math.isfinite(m["q_loss"]) and math.isfinite(m["encoder_loss"]) for m in logs)
    assert np.all(np.isfinite(np.asarray(st.buffer.feat)))
    assert np.all(np.isfinite(np.asarray(st.buffer.obs)))


def test_every_episode_blowing_up_stops_the_run(tmp_path):
    from sags_brax.hooks import divergence

    env = _point3d(blow_up=1.0)
    _, logs = _train(_tiny_config(), env, 1)
    assert logs[0]["all_bad"] == 1.0
    assert "every episode blew up" in divergence(logs[0], 1)
