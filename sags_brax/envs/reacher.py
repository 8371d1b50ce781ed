"""Brax's reacher arm for SAGS: skills of the fingertip, evaluated on the arm's own task.

``sags_brax.make("reacher")`` is Brax's reacher (two links of 0.1, a fingertip 0.11 along
the second; ``SuiteEnv``) with what SAGS needs of an arm:

- Features: the fingertip's x, y (``fingertip``, a point feature: ``envs.bodies``), in
  units of the reach ``REACH`` = 0.21 so that the encoder sees the unit disc, as it sees
  Amoeba's unit box. Brax's random target is not a feature, and not in the observation
  either: the policy sees the arm alone, ``[cos q, sin q, fingertip velocity, fingertip
  position]`` (8 numbers; Brax's has the target's position and the fingertip-to-target
  vector instead of the fingertip's position). The target is filmed under the arm's root.
- The position plane is the disc of radius ``REACH`` (``TaskSpec.reach``): goals outside
  it are refused, coverage counts the cells of 0.02 that meet it.
- The eval is the env's own task (``PROTOCOL``): targets drawn as Brax draws them
  (uniform angle, radius 0.2 * U(0, 1)), 50 steps per target (Brax's episode), arrival
  within 0.02, and Algorithm 2's stop on arrival (the arm has momentum: it brakes while
  the fingertip is within the radius, and on the way in whenever its last step was more
  than a quarter of the distance left: ``approach``). The figure that matters is
  ``goal_end``: random torques sweep the fingertip through most of the disc, so ever
  passing within 0.02 (``goal_hit``) is high by chance.
- Starts: ``reset_at(start)`` sets the two joint angles (default 0: the arm straight along
  x). Training episodes start at uniform angles (``random_start``, default), else at
  Brax's reset (angles within 0.1 of 0).
- The discrete agent acts through ``ACTION_TABLE``, the torque table {-1, 0, 1} per joint
  (``torque_table``).
"""

from __future__ import annotations

import itertools
from types import MappingProxyType

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import State

from sags_brax.envs import bodies, suite
from sags_brax.envs.spec import EnvInfo, EvalProtocol, RenderSpec, TaskSpec

REACH = 0.21  # the fingertip's farthest distance from the root: 0.1 + 0.11
BRAKE = 20.0  # the rest action's damping, N m s / rad (``ReacherEnv._brake``)
JOINT1_RANGE = 3.0  # the elbow's limit in Brax's reacher.xml (the shoulder turns freely)

# The planner's temperature and approach gain were measured on one trained run
# (docs/reacher.md, "The planner on the arm"): greedy (plan_alpha 0) the planner stalls
# where the Q-values' action gaps are below 1 in 190, and without slowing on the way in
# (approach 0) the fast arm passes through the radius between two steps.
PROTOCOL = EvalProtocol(goals=50, goal_distance=(0.0, 0.2), goal_steps=50, radius=0.02,
                        plan_alpha=1.0, on_arrival="stop", approach=0.25, coverage_skills=64,
                        coverage_steps=50, coverage_alpha=0.0, cell=0.02, tours=10,
                        tour_waypoints=3, tour_steps=150)


def torque_table(action_size: int, levels=(-1.0, 0.0, 1.0)) -> np.ndarray:
    """The discrete agent's actions for a continuous env with few actuators: every
    combination of ``levels`` per actuator, ``[len(levels) ** action_size,
    action_size]``, row ``i`` in lexicographic order (the last actuator fastest)."""
    return np.asarray(list(itertools.product(levels, repeat=action_size)), np.float32)


ACTION_TABLE = torque_table(2)

# What differs from Config's defaults (tuned on Amoeba), measured one change at a time
# (docs/reacher.md): Brax's 50-step episodes, 128 of them an iteration, discount 0.97
# (0.9: goal_end 0.20 / 0.14 at 150 iterations on eval seeds 1000 / 1001; 0.97: 0.30 /
# 0.22), 500 iterations (3.2M env steps, 4.6 minutes of training on 2 cores).
TRAIN_DEFAULTS = MappingProxyType(dict(episode_length=50, num_envs=128, buffer_size=32000,
                                       discount=0.97, iterations=500))


class ReacherEnv(suite.SuiteEnv):
    """Brax's reacher with SAGS's arm spec (module doc). Args as ``SuiteEnv``'s; features
    default ``fingertip``."""

    def __init__(self, features: str | None = None, backend: str | None = None,
                 random_start: bool = True, terminate: bool = False, **kwargs):
        super().__init__("reacher", features=features or "fingertip", backend=backend,
                         random_start=random_start, terminate=terminate, **kwargs)

    def _spec(self, feature: str) -> TaskSpec:
        """The suite's spec for ``feature`` made the arm's: a point feature (the
        fingertip, or another body) in units of the reach and the point itself as the
        position plane, in the disc of reach where it is an x, y point; ``obs``: the
        fingertip's plane, no planning."""
        INFO.check_feature(feature)  # the arm's features, not the suite's torso kinds
        base = super()._spec(feature)
        point = base.goal_dims is not None
        tip = bodies.body_point("reacher", "fingertip", self.sys.link_names)
        feats = (lambda s: base.features(s) / REACH) if point else base.features
        disc = not point or base.position_names[0].endswith(".x") and base.position_size == 2
        return TaskSpec(
            name="reacher", feature=feature, feature_names=base.feature_names,
            features=feats,
            position_names=base.position_names if point else ("fingertip.x", "fingertip.y"),
            position=base.position if point else (lambda st: tip(st.pipeline_state)),
            goal_dims=base.goal_dims, feature_unit=REACH if point else 1.0,
            bounds=((-REACH, -REACH), (REACH, REACH)) if disc else None,
            reach=REACH if disc else None, protocol=PROTOCOL,
            render=RenderSpec(lambda: self.sys.mj_model, _filmed_qpos, ("top", "angled"),
                              frame=(0.0, 0.0, 0.0, 0.75)),
            start_names=("joint0", "joint1"), rest=self._brake)

    def _brake(self, state) -> jax.Array:
        """The arm's rest action: torques against the joints' velocities, ``BRAKE`` N m s
        per rad/s (a time constant of about 0.05 s on the joints' armature of 1), within
        the actuators' range. Zero torque would let the arm coast on for about a second
        (its joint damping of 1 against that armature)."""
        gear = self.sys.actuator.gear
        return jnp.clip(-BRAKE * state.pipeline_state.qd[..., :2] / gear, -1.0, 1.0)

    def reset(self, rng: jax.Array) -> State:
        if not self.random_start:
            return super().reset(rng)
        k_reset, k0, k1 = jax.random.split(rng, 3)
        angles = jnp.stack([jax.random.uniform(k0, (), minval=-jnp.pi, maxval=jnp.pi),
                            jax.random.uniform(k1, (), minval=-JOINT1_RANGE,
                                               maxval=JOINT1_RANGE)])
        return self.reset_at(k_reset, angles)

    def reset_at(self, rng: jax.Array, start: jax.Array) -> State:
        """Reset with the joint angles at ``start``; the observation read again from the
        arm so set (Brax's ``_get_obs``, the reacher's own reader)."""
        state = super().reset_at(rng, start)
        return state.replace(obs=arm_obs(self._env._get_obs(state.pipeline_state)))

    def _observed(self, state: State) -> State:
        return state.replace(obs=arm_obs(state.obs))


def arm_obs(brax_obs: jax.Array) -> jax.Array:
    """The arm's observation from Brax's ``[cos q, sin q, target, fingertip velocity,
    fingertip - target (3)]``: ``[cos q, sin q, fingertip velocity, fingertip x, y]``."""
    tip = brax_obs[..., 8:10] + brax_obs[..., 4:6]
    return jnp.concatenate([brax_obs[..., :4], brax_obs[..., 6:8], tip], axis=-1)


def _filmed_qpos(state) -> jax.Array:
    """The model's ``qpos`` with Brax's random target moved under the arm's root."""
    return state.pipeline_state.q.at[..., 2:4].set(0.0)


INFO = EnvInfo(name="reacher", make=lambda **kw: ReacherEnv(**kw),
               features=("fingertip", "obs"), backends=suite.BACKENDS,
               train_defaults=TRAIN_DEFAULTS, action_table=ACTION_TABLE,
               suite=True, check_point=lambda f: bodies.parse("reacher", f),
               protocol=PROTOCOL)
