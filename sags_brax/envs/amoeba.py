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

from sags_brax.envs.arena import (
    ACTION_TABLE,
    ARENA,
    ARENA_PROTOCOL,
    arena_spec,
    load_mj_model,
    pose_to_obs,
    start_pose,
)
from sags_brax.envs.spec import EnvInfo, RenderSpec, StoppingRule

MOVE_STEP = 0.02
TURN_STEP = jnp.pi / 20


def amoeba_dynamics(pose: jax.Array, action: jax.Array) -> jax.Array:
    """One Amoeba step on a pose ``[x, y, th]``: turn first, then move, then clip."""
    move = jnp.clip(action[..., 0], -1.0, 1.0)
    turn = jnp.clip(action[..., 1], -1.0, 1.0)
    th = pose[..., 2] + turn * TURN_STEP
    th = jnp.arctan2(jnp.sin(th), jnp.cos(th))  # wrap to (-pi, pi]
    x = jnp.clip(pose[..., 0] + move * MOVE_STEP * jnp.cos(th), -ARENA, ARENA)
    y = jnp.clip(pose[..., 1] + move * MOVE_STEP * jnp.sin(th), -ARENA, ARENA)
    return jnp.stack([x, y, th], axis=-1)


class Amoeba(Env):
    """Kinematic Amoeba. ``pipeline_state`` is the pose ``[x, y, th]`` (float32).

    Args:
      random_start: start each episode at a uniform position in [-1, 1]^2 with a uniform
        heading, instead of the origin with heading 0.
      features: what the encoder sees: ``xy`` (default) or ``obs`` (see ``arena_spec``).
    """

    FEATURES = ("xy", "obs")

    def __init__(self, random_start: bool = False, features: str = "xy", **kwargs):
        if kwargs:
            raise TypeError(f"amoeba got unknown options {sorted(kwargs)}; allowed: "
                            "random_start, features")
        self.random_start = bool(random_start)
        self.feature = features
        self.spec = arena_spec("amoeba", features, lambda s: s.obs, self.pose,
                               render=RenderSpec(load_mj_model, self.pose, ("top", "angled")))

    def reset(self, rng: jax.Array) -> State:
        return self._state(start_pose(rng, self.random_start),
                           State(None, None, None, None, {}, {}))

    def reset_at(self, rng: jax.Array, pose: jax.Array) -> State:
        """Reset to a given start pose ``[x, y, th]`` (x, y clipped to the arena; the
        spec's ``start_size`` entries)."""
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




def schedule(skills: int, method: str) -> dict:
    """The schedule measured for Amoeba (docs/amoeba.md, "The schedule"): at 8 skills, 50
    iterations put 8 of 8 training seeds at the bar, evaluated every 5 on other goals (30
    put 7 of 8); 100 Q updates per iteration put as many of 32 seeds at the bar per
    iteration as 200, at 0.62 of the time; SAGS checks its stopping rule every 5
    iterations. Elsewhere ``Config``'s fallbacks (250 iterations, 200 Q updates, no
    stopping) hold: at 2 skills, 60 iterations put only 6 of 8 seeds at the bar."""
    if skills != 8:
        return {}
    return {"iterations": 50, "q_updates": 100, **({"stop_every": 5} if method == "sags" else {})}


# The bar a run should meet on anyone's goals, and the rule checked on validation goals:
# the bar with a margin on goal steps and coverage, from iteration 30 on. Chosen on 16
# training seeds (100 to 107, 200 to 207) and confirmed on 8 more: with the bar itself
# checked from iteration 5, 13 of those 16 seeds met the bar on other goals where they
# stopped; with this rule, 16 (docs/runs.md, "Stopping when done").
STOPPING = StoppingRule(
    bar={"goal_hit": (">=", 0.98), "goal_end": (">=", 0.95), "goal_steps": ("<=", 40.0),
         "coverage": (">=", 0.75)},
    rule={"goal_hit": (">=", 0.98), "goal_end": (">=", 0.95), "goal_steps": ("<=", 38.0),
          "coverage": (">=", 0.78)},
    first_check=30)

INFO = EnvInfo(name="amoeba", make=Amoeba, features=Amoeba.FEATURES, backends=("kinematic",),
               schedule=schedule, stopping=STOPPING, action_table=ACTION_TABLE,
               protocol=ARENA_PROTOCOL)
