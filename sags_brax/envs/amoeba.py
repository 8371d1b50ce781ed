"""Amoeba: the paper's kinematic 2-D test environment (Sec. IV-A), as a Brax env.

State ``[x, y, cos th, sin th]``; action in [-1, 1]^2 = (move, turn). Each step the
heading turns first, ``th += turn * pi / 20``, then the body moves along the new heading,
``(x, y) += move * 0.02 * (cos th, sin th)``, and x, y are clipped to [-1, 1]. Reward is 0
and the episode never ends: SAGS brings its own reward and cuts episodes by length.
(The paper prints the turn set as {-pi/20, 0, -pi/20}: a typo for {-pi/20, 0, pi/20}.)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State

MOVE_STEP = 0.02
TURN_STEP = jnp.pi / 20
ARENA = 1.0


def amoeba_dynamics(pose: jax.Array, action: jax.Array) -> jax.Array:
    """One Amoeba step on a pose ``[x, y, th]``: turn first, then move, then clip."""
    move = jnp.clip(action[..., 0], -1.0, 1.0)
    turn = jnp.clip(action[..., 1], -1.0, 1.0)
    th = pose[..., 2] + turn * TURN_STEP
    th = jnp.arctan2(jnp.sin(th), jnp.cos(th))  # wrap to (-pi, pi]
    x = jnp.clip(pose[..., 0] + move * MOVE_STEP * jnp.cos(th), -ARENA, ARENA)
    y = jnp.clip(pose[..., 1] + move * MOVE_STEP * jnp.sin(th), -ARENA, ARENA)
    return jnp.stack([x, y, th], axis=-1)


def start_pose(rng: jax.Array, random_start: bool) -> jax.Array:
    """The pose an episode starts from: the origin with heading 0, or (``random_start``)
    a uniform position in the arena with a uniform heading."""
    if not random_start:
        return jnp.zeros(3)
    k1, k2 = jax.random.split(rng)
    xy = jax.random.uniform(k1, (2,), minval=-ARENA, maxval=ARENA)
    th = jax.random.uniform(k2, (1,), minval=-jnp.pi, maxval=jnp.pi)
    return jnp.concatenate([xy, th])


def pose_to_obs(pose: jax.Array) -> jax.Array:
    """``[x, y, th] -> [x, y, cos th, sin th]``."""
    th = pose[..., 2]
    return jnp.stack([pose[..., 0], pose[..., 1], jnp.cos(th), jnp.sin(th)], axis=-1)


class Amoeba(Env):
    """Kinematic Amoeba. ``pipeline_state`` is the pose ``[x, y, th]`` (float32).

    Args:
      random_start: start each episode at a uniform position in [-1, 1]^2 with a uniform
        heading, instead of the origin with heading 0.
    """

    def __init__(self, random_start: bool = False, **kwargs):
        if kwargs:
            raise TypeError(f"amoeba got unknown options {sorted(kwargs)}; allowed: random_start")
        self.random_start = bool(random_start)

    def reset(self, rng: jax.Array) -> State:
        return self._state(start_pose(rng, self.random_start),
                           State(None, None, None, None, {}, {}))

    def reset_at(self, rng: jax.Array, pose: jax.Array) -> State:
        """Reset to a given pose ``[x, y, th]`` (x, y clipped to the arena)."""
        del rng
        pose = jnp.asarray(pose, jnp.float32)
        pose = pose.at[:2].set(jnp.clip(pose[:2], -ARENA, ARENA))
        return self._state(pose, State(None, None, None, None, {}, {}))

    def step(self, state: State, action: jax.Array) -> State:
        return self._state(amoeba_dynamics(state.pipeline_state, action), state)

    @staticmethod
    def _state(pose: jax.Array, prev: State) -> State:
        # reset and step return identical (strong float32) dtypes so jit never retraces.
        pose = jnp.asarray(pose, jnp.float32)
        zero = jnp.zeros((), jnp.float32)
        return prev.replace(
            pipeline_state=pose, obs=pose_to_obs(pose), reward=zero, done=zero
        )

    @property
    def observation_size(self) -> int:
        return 4

    @property
    def action_size(self) -> int:
        return 2

    @property
    def backend(self) -> str:
        return "kinematic"

    def pose(self, state: State) -> jax.Array:
        """``[x, y, th]`` of the body (what the renderer films)."""
        return state.pipeline_state
