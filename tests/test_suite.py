"""Brax's locomotion suite behind the SAGS env contract."""

import functools
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sags_brax
from sags_brax.config import ConfigError
from sags_brax.errors import InputError


@functools.cache
def jitted(name: str):
    """``(env, jit(reset), jit(step))`` of the default ``name``, shared by the tests below
    (compiling MJX takes seconds; eagerly it compiles about a thousand one-op programs)."""
    env = sags_brax.make(name)
    return env, jax.jit(env.reset), jax.jit(env.step)


@pytest.mark.parametrize("name,feat,pos", [
    pytest.param("ant", 2, 2, marks=pytest.mark.slow), ("halfcheetah", 1, 1),
    pytest.param("humanoid", 2, 2, marks=pytest.mark.slow)])  # ant 39 s, humanoid 48 s
def test_suite_env_resets_and_steps(name, feat, pos):
    env, reset, step = jitted(name)
    spec = env.spec
    assert spec.feature_size == feat and spec.position_size == pos and spec.bounds is None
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


def test_observe_position_puts_the_torso_position_first_in_the_observation():
    env = sags_brax.make("halfcheetah", observe_position=True, random_start=False)
    assert env.observation_size == sags_brax.make("halfcheetah").observation_size + 1
    s = jax.jit(env.reset_at)(jax.random.PRNGKey(0), jnp.array([3.0]))
    assert float(s.obs[0]) == 3.0
    np.testing.assert_allclose(np.asarray(s.obs), np.asarray(env._env._get_obs(
        s.pipeline_state)), atol=1e-6)  # as Brax observes the moved body
    s = jax.jit(env.step)(s, jnp.ones(env.action_size))
    np.testing.assert_allclose(np.asarray(s.obs[:1]), np.asarray(env.spec.position(s)))
    with pytest.raises(InputError, match="exclude_current_positions_from_observation: set"):
        sags_brax.make("ant", exclude_current_positions_from_observation=False)
    with pytest.raises(InputError, match="observe_position: pusher has no option to observe"
                                         " its position; allowed: ant, halfcheetah"):
        sags_brax.make("pusher", observe_position=True)
    with pytest.raises(ConfigError, match="observe_position: amoeba has no option"):
        sags_brax.Config(env="amoeba", observe_position=True)


@pytest.mark.parametrize("field,value", [("qvel", float("nan")), ("qpos", 2e6)])
def test_a_blow_up_is_flagged_and_frozen(field, value):
    # NaN or a value past BLOW_UP in MJX's own state (qpos / qvel; Brax mirrors them in
    # q / qd)
    env, reset, step = jitted("ant")
    s = reset(jax.random.PRNGKey(0))
    ps = s.pipeline_state
    mirror = {"qvel": "qd", "qpos": "q"}[field]
    ps = ps.replace(**{field: getattr(ps, field).at[0].set(value),
                       mirror: getattr(ps, mirror).at[0].set(value)})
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


# --- a short SAGS run on ant, end to end: train, load, evaluate, film, draw ---------
# Every rollout below is one skill (or one goal) of STEPS steps, the training episode
# length: the eval, the video and the figures share one compiled rollout kernel and one
# planning kernel (``sags_brax.batched``), since tracing and compiling MJX is most of
# the time here.
STEPS = 20


@pytest.fixture(scope="module")
def ant_run(tmp_path_factory):
    cfg = sags_brax.Config.for_env(
        "ant", skills=2, num_envs=4, episode_length=STEPS, buffer_size=400, q_updates=4,
        batch_size=16, encoder_batch_size=16, hidden_layers=1, hidden_size=32, iterations=2,
        checkpoint_every=1)
    assert cfg.agent == "auto" and cfg.alpha_mode == "tuned" and cfg.obs_norm
    out = str(tmp_path_factory.mktemp("suite") / "ant")
    agent = sags_brax.train(cfg, out, progress=False, evaluate_at_end=False)
    assert len(agent.metrics) == 2
    assert all(math.isfinite(v) for m in agent.metrics for v in m.values())
    return out


@pytest.fixture(scope="module")
def ant_agent(ant_run):
    return sags_brax.load(ant_run)


@pytest.mark.slow  # the Ant run: 112 s with its fixture
def test_short_sags_run_on_ant_writes_a_loadable_run(ant_agent, eval_records):
    from sags_brax import programs

    loaded = ant_agent
    assert loaded.nets.learner.name == "sac" and loaded.spec.name == "ant"
    proto = loaded.spec.protocol.replace(goals=1, goal_steps=STEPS, coverage_skills=1,
                                         coverage_steps=STEPS, log_q_episodes=1)
    ev = sags_brax.evaluate(loaded, seed=1, protocol=proto)
    assert ev["env"] == "ant" and 0.0 <= ev["goal_hit"] <= 1.0
    # coverage recomputed from the eval's own coverage rollouts (the agent's, the random
    # actions' and the untrained agent's): unbounded, it is the count of the cells of side
    # protocol.cell (1.0 here) of the torso's (x, y) that they visit, as METRA counts them
    cov = [r for r in eval_records if r["kind"] == "rollouts" and r["steps"] == STEPS
           and len(r["w"]) == 1 and r["alpha"] == proto.coverage_alpha]
    rows = {"agent": [r for r in cov if r["agent"] is loaded and not r["random"]],
            "random_policy": [r for r in cov if r["agent"] is loaded and r["random"]],
            "untrained": [r for r in cov if r["agent"] is not loaded]}
    assert [len(v) for v in rows.values()] == [1, 1, 1], [len(v) for v in rows.values()]
    for name, (r,) in rows.items():
        row = ev if name == "agent" else ev[name]
        xy = r["pos"].reshape(-1, 2)
        assert xy.shape == (STEPS + 1, 2) and np.isfinite(xy).all()
        cells = {(int(i), int(j)) for i, j in np.floor(xy / proto.cell)}
        assert row["coverage_cells"] == len(cells), (name, row["coverage_cells"], cells)
        assert row["coverage"] == float(len(cells)), name
    assert ev["waypoint_done"] is None  # the suite protocol has no tours
    # the agent, the random policy and the untrained row (its parameters initialised
    # afresh, the loaded ones restored from disk) ran through one trace of each kernel
    assert programs.eval_kernels(loaded).traces == {"rollouts": 1, "plans": 1}


@pytest.mark.slow  # shares the Ant run
def test_render_suite_agent_video(gl, ant_run, ant_agent, tmp_path, capsys):
    """Two random skills and a goal at 2,0 of the ant run are filmed into a video whose
    frames change and are not blank; then the same through ``sags-brax render`` on the
    run directory."""
    import imageio.v3 as iio

    from sags_brax import cli, render

    out = tmp_path / "ant.mp4"
    res = render.render_agent(ant_agent, out, random=2, goal=[2.0, 0.0], steps=STEPS,
                              width=64, height=48)
    assert len(res["clips"]) == 3 and res["clips"][2].startswith("goal 2,0")
    assert res["fps"] == 20.0 and (res["width"], res["height"]) == (128, 96)
    video = iio.imread(out)
    assert video.shape[0] == res["frames"] == STEPS + 1
    assert len(np.unique(video[0].reshape(-1, 3), axis=0)) > 20  # not one colour
    first = video[0, :48, :64].astype(int)  # a random skill's tile
    assert max(np.abs(v[:48, :64].astype(int) - first).mean() for v in video[1:]) > 1

    capsys.readouterr()
    rc = cli.main(["render", "--run", ant_run, "--out", str(tmp_path / "cli.mp4"), "--random",
                   "2", "--goal", "2,0", "--steps", str(STEPS), "--width", "64", "--height",
                   "48"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert json.loads(cap.out)["frames"] == STEPS + 1 and "of ant" in cap.err
    rc = cli.main(["render", "--run", ant_run, "--goal", "1,2,3"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "expected x,y (2 numbers) for ant" in err


@pytest.mark.slow  # shares the Ant run
def test_path_figures_of_an_unbounded_suite_agent(ant_agent, tmp_path):
    """The ant run (no arena: limits from the data) draws the random-skill and skill-path
    figures, each a non-blank PNG of its size and a PDF."""
    import matplotlib.image

    from sags_brax import viz

    assert ant_agent.spec.bounds is None
    dpi = 40
    for paths, kind in (
            (viz.random_skill_paths(ant_agent, str(tmp_path / "rs"), count=1, steps=STEPS,
                                    dpi=dpi), "random_skills"),
            (viz.skill_paths(ant_agent, str(tmp_path / "sp"), skills=[[1.0, 0.0]],
                             steps=STEPS, dpi=dpi), "skill_paths")):
        assert [p[-4:] for p in paths] == [".png", ".pdf"]
        img = matplotlib.image.imread(paths[0])
        w, h = viz.SIZES[kind]
        assert img.shape[:2] == (round(h * dpi), round(w * dpi))
        assert img[..., :3].std() > 0.01
        with open(paths[1], "rb") as fh:
            assert fh.read(5) == b"%PDF-"


def test_the_private_names_read_from_brax_and_jax_are_still_there():
    """Brax's env registry, its models' healthy height range (``end_unhealthy``) and JAX's
    "backends started" flag are read through one function each (no public way exists);
    if one moves in a new release this fails first."""
    import jax
    from brax.envs.base import Env

    from sags_brax.commands.args import jax_started
    from sags_brax.envs.suite import brax_classes

    classes = brax_classes()
    assert {"ant", "halfcheetah", "humanoid", "reacher"} <= set(classes)
    assert all(issubclass(c, Env) for c in classes.values())
    assert sags_brax.make("hopper", backend="spring")._env._healthy_z_range[0] == 0.7
    jax.numpy.zeros(1)  # JAX is started in this process now
    assert jax_started() is True
