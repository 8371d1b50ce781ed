"""The planar body: Amoeba as real physics, a MuJoCo model stepped by MJX (a Brax env).

The model is ``assets/planar_body.xml``: a puck with joints slide x, slide y and hinge yaw
(``qpos = [x, y, th]``), a thrust along its own heading (a site transmission) and a yaw
motor, joint damping so that it coasts to a stop, and joint limits at +-1 as the walls.

Action in [-1, 1]^2 = (thrust, turn), held for one control step of ``N_FRAMES`` physics
substeps of the model's 0.01 s timestep (``env.dt`` = 0.05 s in all). Full thrust reaches
a top speed of 0.4 /s = 0.02 per step, Amoeba's step; full turn turns pi rad/s = pi/20
per step, Amoeba's turn.
Both have a time constant of 0.05 s (one control step): from rest, full thrust covers
0.008, 0.015, 0.018, 0.019 in its first four steps and 0.02 from the sixth on; let go, it
coasts 0.02 further (0.012, 0.005, 0.002, ...: to a stop within about 8 steps).
Joint damping is integrated implicitly (MuJoCo's Euler with ``eulerdamp``), so the fast
time constant is stable at the 0.01 s substep. The joint limits (soft constraints) let
the body press about 0.0005 past a wall at full thrust (0.002 seen in random rollouts).

Observation ``[x, y, cos th, sin th]`` as for Amoeba. Reward 0, never done: SAGS brings
its own reward and cuts episodes by length.
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp
from brax.envs.base import PipelineEnv, State
from brax.io import mjcf

from sags_brax.envs.arena import (
    ACTION_TABLE,
    ARENA,
    ARENA_PROTOCOL,
    arena_spec,
    load_mj_model,
    start_pose,
)
from sags_brax.envs.spec import EnvInfo, RenderSpec

N_FRAMES = 5  # physics substeps per control step
VEL_SCALE = 2.5  # the xy_vel features' velocity, scaled so that full speed (0.4 /s) is 1


def _wrap(th: jax.Array) -> jax.Array:
    return jnp.arctan2(jnp.sin(th), jnp.cos(th))


class PlanarBody(PipelineEnv):
    """The planar body on MJX. ``pipeline_state`` is Brax's MJX state (``q = [x, y, th]``).

    Args:
      random_start: start each episode at a uniform position in [-1, 1]^2 with a uniform
        heading, at rest, instead of the origin with heading 0.
      features: what the encoder sees: ``xy`` (default), ``xy_vel`` (position and
        velocity, the velocity times ``VEL_SCALE``; goals ask for zero velocity) or ``obs``.
    """

    FEATURES = ("xy", "xy_vel", "obs")

    def __init__(self, random_start: bool = False, features: str = "xy", **kwargs):
        if kwargs:
            raise TypeError(f"planar got unknown options {sorted(kwargs)}; allowed: "
                            "random_start, features")
        self.feature = features
        self.spec = arena_spec("planar", features, lambda s: s.obs, self.pose,
                               velocity_fn=lambda s: VEL_SCALE * s.pipeline_state.qd[..., :2],
                               render=RenderSpec(load_mj_model, self.pose, ("top", "angled")))
        with warnings.catch_warnings():  # Brax's "System is not maintained" notice
            warnings.simplefilter("ignore", UserWarning)
            sys = mjcf.load_model(load_mj_model())
        super().__init__(sys=sys, backend="mjx", n_frames=N_FRAMES)
        self.random_start = bool(random_start)

    # -- Brax Env API --
    def reset(self, rng: jax.Array) -> State:
        return self._reset_pose(start_pose(rng, self.random_start))

    def reset_at(self, rng: jax.Array, pose: jax.Array) -> State:
        """Start at rest at the pose ``[x, y, th]`` (x, y clipped to the arena)."""
        del rng
        pose = jnp.asarray(pose, jnp.float32)
        return self._reset_pose(pose.at[:2].set(jnp.clip(pose[:2], -ARENA, ARENA)))

    def step(self, state: State, action: jax.Array) -> State:
        ctrl = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
        ps = self.pipeline_step(state.pipeline_state, ctrl)
        return self._state(ps, state)

    @property
    def observation_size(self) -> int:
        return 4

    @property
    def action_size(self) -> int:
        return 2

    # -- what the trainer, planner and renderer use --
    def pose(self, state: State) -> jax.Array:
        """``[x, y, th]`` of the body, th wrapped to (-pi, pi] (what the renderer films)."""
        q = state.pipeline_state.q
        return jnp.stack([q[..., 0], q[..., 1], _wrap(q[..., 2])], axis=-1)

    def _reset_pose(self, pose: jax.Array) -> State:
        q = jnp.asarray(pose, jnp.float32)
        ps = self.pipeline_init(q, jnp.zeros(3, jnp.float32))
        return self._state(ps, State(None, None, None, None, {}, {}))

    @staticmethod
    def _state(ps, prev: State) -> State:
        # reset and step return identical (strong float32) dtypes so jit never retraces.
        q = ps.q
        obs = jnp.stack([q[0], q[1], jnp.cos(q[2]), jnp.sin(q[2])]).astype(jnp.float32)
        zero = jnp.zeros((), jnp.float32)
        return prev.replace(pipeline_state=ps, obs=obs, reward=zero, done=zero)


INFO = EnvInfo(name="planar", make=PlanarBody, features=PlanarBody.FEATURES,
               backends=("mjx",), action_table=ACTION_TABLE, protocol=ARENA_PROTOCOL)
