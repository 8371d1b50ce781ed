"""The planar body (MJX) against its spec: speeds, turning, coasting, walls, no NaN, and
that Brax's own registry and wrappers run it.

MJX compiles slowly on 2 cores: every physics check runs in ONE batched rollout (one
scenario per lane) through one jitted function shared by the module.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sags_brax
from sags_brax.envs.planar import PlanarBody

T = 40  # steps per chunk (every call of the rollout has this shape: one compile)
AMOEBA_STEP, AMOEBA_TURN = 0.02, math.pi / 20

# lane: (start pose [x, y, th], action per step t -> [thrust, turn])
SCENARIOS = {
    "thrust_x": ([0.0, 0.0, 0.0], lambda t: [1.0, 0.0]),
    "thrust_y": ([0.0, 0.0, math.pi / 2], lambda t: [1.0, 0.0]),
    "reverse": ([0.0, 0.0, 0.0], lambda t: [-1.0, 0.0]),
    "turn_left": ([0.2, -0.3, 0.0], lambda t: [0.0, 1.0]),
    "turn_right": ([0.0, 0.0, 0.0], lambda t: [0.0, -1.0]),
    "coast": ([-0.5, 0.0, 0.0], lambda t: [1.0 if t < 10 else 0.0, 0.0]),
    "wall_px": ([0.8, 0.0, 0.0], lambda t: [1.0, 0.0]),
    "wall_corner": ([-0.8, -0.8, -3 * math.pi / 4], lambda t: [1.0, 0.0]),
}
LANES = {name: i for i, name in enumerate(SCENARIOS)}


@pytest.fixture(scope="module")
def env():
    return PlanarBody()


@pytest.fixture(scope="module")
def rs_env():
    return PlanarBody(random_start=True)


@pytest.fixture(scope="module")
def roll(env):
    """``roll(states, actions [T, B, 2]) -> (states, poses [T + 1, B, 3])``, jitted once."""

    @jax.jit
    def f(states, actions):
        def body(s, a):
            s = jax.vmap(env.step)(s, a)
            return s, jax.vmap(env.pose)(s)

        last, poses = jax.lax.scan(body, states, actions)
        return last, jnp.concatenate([jax.vmap(env.pose)(states)[None], poses])

    return f


@pytest.fixture(scope="module")
def scenarios(env, roll):
    """Poses ``[T + 1, lanes, 3]`` of every scenario, from one call."""
    starts = jnp.array([p for p, _ in SCENARIOS.values()], jnp.float32)
    keys = jax.random.split(jax.random.PRNGKey(0), len(SCENARIOS))
    states = jax.jit(jax.vmap(env.reset_at))(keys, starts)
    actions = np.array([[fn(t) for _, fn in SCENARIOS.values()] for t in range(T)], np.float32)
    _, poses = roll(states, jnp.asarray(actions))
    return np.asarray(poses, np.float64)


def lane(scenarios, name):
    return scenarios[:, LANES[name]]


def test_sizes_and_kwargs(env):
    assert env.observation_size == 4 and env.action_size == 2 and env.backend == "mjx"
    with pytest.raises(TypeError, match="unknown options.*bogus.*random_start"):
        PlanarBody(bogus=1)


def test_full_thrust_moves_along_heading_at_amoeba_speed(scenarios):
    p = lane(scenarios, "thrust_x")
    step = np.diff(p[:, 0])
    assert step[0] > 0.004  # it starts moving at once ...
    np.testing.assert_allclose(step[10:], AMOEBA_STEP, rtol=0.03)  # ... at Amoeba's speed
    assert np.abs(p[:, 1]).max() < 1e-5 and np.abs(p[:, 2]).max() < 1e-5
    q = lane(scenarios, "thrust_y")
    np.testing.assert_allclose(np.diff(q[:, 1])[10:], AMOEBA_STEP, rtol=0.03)
    assert np.abs(q[:, 0]).max() < 1e-4
    np.testing.assert_allclose(q[:, 2], math.pi / 2, atol=1e-5)
    r = lane(scenarios, "reverse")
    np.testing.assert_allclose(np.diff(r[:, 0])[10:], -AMOEBA_STEP, rtol=0.03)


def test_yaw_motor_turns_at_amoeba_rate_in_place(scenarios):
    for name, sign in (("turn_left", 1), ("turn_right", -1)):
        p = lane(scenarios, name)
        dth = np.diff(np.unwrap(p[:, 2]))
        np.testing.assert_allclose(dth[10:], sign * AMOEBA_TURN, rtol=0.03)
        np.testing.assert_allclose(p[:, :2], p[:1, :2].repeat(len(p), 0), atol=1e-5)
        assert np.all(np.abs(p[:, 2]) <= math.pi + 1e-6)  # pose() wraps the heading


def test_damping_makes_it_coast_to_a_stop(scenarios):
    x = lane(scenarios, "coast")[:, 0]
    step = np.diff(x)
    assert step[9] > 0.019  # at speed when the thrust stops (after step 10)
    coast = x[-1] - x[10]
    assert 0.01 < coast < 0.04, coast  # it coasts on, about one step's worth ...
    assert np.all(np.diff(step[10:]) <= 1e-7)  # ... slowing down every step ...
    assert step[25:].max() < 1e-4  # ... to a stop
    assert step[10:].min() >= -1e-7  # and never backwards


def test_walls_hold_it_in_the_arena(scenarios):
    p = lane(scenarios, "wall_px")
    assert p[-1, 0] > 0.99 and p[:, 0].max() < 1.0 + 5e-3
    assert np.abs(p[:, 1]).max() < 1e-4
    c = lane(scenarios, "wall_corner")
    assert np.all(c[-1, :2] < -0.99) and np.all(c[:, :2] > -1.0 - 5e-3)


def test_random_start_and_reset_at(env, rs_env):
    s = jax.jit(jax.vmap(rs_env.reset))(jax.random.split(jax.random.PRNGKey(1), 64))
    pose = np.asarray(jax.vmap(rs_env.pose)(s))
    assert np.all(np.abs(pose[:, :2]) <= 1.0) and pose[:, :2].std(0).min() > 0.3
    assert pose[:, 2].std() > 1.0
    np.testing.assert_allclose(np.asarray(s.obs[:, 2:]),
                               np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], -1),
                               atol=1e-6)
    assert np.all(np.asarray(s.pipeline_state.qd) == 0)
    s0 = jax.jit(env.reset)(jax.random.PRNGKey(0))
    np.testing.assert_array_equal(np.asarray(s0.obs), [0, 0, 1, 0])
    s1 = jax.jit(env.reset_at)(jax.random.PRNGKey(0), jnp.array([2.0, -0.5, 1.0]))
    np.testing.assert_allclose(np.asarray(env.pose(s1)), [1.0, -0.5, 1.0], atol=1e-6)


def test_reset_and_step_dtypes_match_so_jit_does_not_retrace(env):
    traces = []

    def step_fn(s, a):
        traces.append(1)  # runs once per trace, not per call
        return env.step(s, a)

    step = jax.jit(step_fn)
    s0 = jax.jit(env.reset)(jax.random.PRNGKey(0))
    s1 = step(s0, jnp.array([1.0, 0.5]))
    s2 = step(s1, jnp.array([1.0, 0.5]))
    assert len(traces) == 1
    sig = lambda s: [(x.shape, x.dtype, x.weak_type) for x in jax.tree.leaves(s)]
    assert jax.tree.structure(s0) == jax.tree.structure(s2) and sig(s0) == sig(s2)
    assert s2.obs.dtype == jnp.float32 and s2.reward.dtype == jnp.float32


def test_long_random_rollout_has_no_nan(rs_env, roll):
    keys = jax.random.split(jax.random.PRNGKey(2), len(SCENARIOS))
    states = jax.jit(jax.vmap(rs_env.reset))(keys)
    key = jax.random.PRNGKey(3)
    lo, hi = np.inf, -np.inf
    for _ in range(1000 // T):  # 1000 steps x 8 envs, in chunks of the one compiled shape
        key, k = jax.random.split(key)
        actions = jax.random.uniform(k, (T, len(SCENARIOS), 2), minval=-1, maxval=1)
        states, poses = roll(states, actions)
        poses = np.asarray(poses)
        assert np.all(np.isfinite(poses)) and np.all(np.isfinite(np.asarray(states.obs)))
        lo, hi = min(lo, poses[..., :2].min()), max(hi, poses[..., :2].max())
    assert -1.0 - 5e-3 < lo and hi < 1.0 + 5e-3


def test_brax_registry_and_wrappers_run_it():
    from brax import envs as brax_envs
    from brax.envs.wrappers import training

    assert "planar" in sags_brax.envs.ENV_NAMES
    env = brax_envs.get_environment("planar", random_start=True)
    assert isinstance(env, PlanarBody) and env.random_start
    assert isinstance(sags_brax.make("planar"), PlanarBody)
    wrapped = training.wrap(env, episode_length=3, action_repeat=1)
    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 2))
    step = jax.jit(wrapped.step)
    for _ in range(4):  # past the episode length: AutoReset brings it back
        state = step(state, jnp.ones((2, 2)))
    assert state.obs.shape == (2, 4) and np.all(np.isfinite(np.asarray(state.obs)))
    assert np.asarray(state.info["steps"]).tolist() == [1, 1]


@pytest.mark.slow
def test_brax_ppo_trains_on_it_unchanged():
    """Brax's own PPO runs on the planar body as registered: every env step it was asked
    for, finite losses, reward 0 and full-length episodes, a policy acting in [-1, 1]."""
    from test_amoeba_env import check_brax_ppo_run, run_brax_ppo

    env = sags_brax.make("planar")
    check_brax_ppo_run(env, *run_brax_ppo(env))
