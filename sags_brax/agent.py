"""A trained SAGS agent: ``sags_brax.load(run_dir)`` and the methods scripts rely on."""

from __future__ import annotations

import functools
import json
import os

import jax
import jax.numpy as jnp
import numpy as np

from sags_brax import envs
from sags_brax.config import Config, ConfigError, from_dict
from sags_brax.planning import ATTENTION_RULES, check_points, make_policy
from sags_brax.train import make_env, make_networks


class RunError(ValueError):
    """A run directory is missing, incomplete or of another version."""


class Agent:
    """Encoder + soft-Q policy, with the env they were trained on.

    ``encode(obs)``: latents ``L(s)``; ``rollout(w, steps, key, alpha, start)``:
    observations ``[steps + 1, obs_size]`` under the fixed skill ``w = A * C``;
    ``reach(goal_xy, ...)`` and ``follow(waypoints_xy, ...)``: closed-loop planning, each
    returning ``(observations, arrived)``.
    """

    def __init__(self, config: Config, q_params, enc_params, env=None):
        self.config = config
        self.env = env if env is not None else make_env(config)
        self.nets = make_networks(config, self.env)
        self.table = envs.action_table(self.env)
        self.q_params, self.enc_params = q_params, enc_params

    @property
    def skills(self) -> int:
        return self.config.skills

    def policy(self, q_params=None, enc_params=None):
        return make_policy(self.env, self.table, self.nets,
                           self.q_params if q_params is None else q_params,
                           self.enc_params if enc_params is None else enc_params, self.config)

    # -- jitted kernels: parameters are arguments, so one compile serves any params --
    @functools.cached_property
    def _encode(self):
        return jax.jit(lambda ep, obs: self.policy(self.q_params, ep).latent_fn(obs))

    def encode(self, obs) -> jax.Array:
        """``L(s)`` for observations ``[..., obs_size]``: ``[..., skills]``."""
        return self._encode(self.enc_params, jnp.asarray(obs, jnp.float32))

    def _start(self, start):
        if start is None:
            return jnp.zeros(3, jnp.float32)
        s = np.asarray(start, np.float32).reshape(-1)
        if s.shape[0] == 2:
            s = np.concatenate([s, [0.0]])
        if s.shape[0] != 3:
            raise ValueError(f"start must be x,y or x,y,heading, got {start!r}")
        check_points(s[:2], "start")
        return jnp.asarray(s)

    def rollout(self, w, steps: int = 200, key=None, alpha: float = 0.01, start=None):
        """Act under skill ``w = A * C`` (shape ``[skills]``) for ``steps`` steps from
        ``start`` (pose ``x, y[, heading]``; default the origin, heading 0). Returns the
        observations, ``[steps + 1, obs_size]``. ``alpha = 0`` acts greedily."""
        w = jnp.asarray(w, jnp.float32).reshape(-1)
        if w.shape[0] != self.skills:
            raise ValueError(f"skill w has {w.shape[0]} entries; this agent has "
                             f"{self.skills} skills")
        from sags_brax import batched  # the jitted kernels shared by agents of one structure

        return batched.rollouts(self, w[None], int(steps), float(alpha), key,
                                self._start(start))[0]

    def follow(self, waypoints_xy, max_steps: int = 400, radius: float = 0.05, key=None,
               alpha: float = 0.01, rule: str = "direction", start=None):
        """Plan closed loop through ``waypoints_xy`` (``[k, 2]``). Returns
        ``(observations [max_steps + 1, obs_size], arrived)``, arrived = every waypoint
        reached in order within ``radius``."""
        if rule not in ATTENTION_RULES:
            raise ValueError(f"unknown attention rule {rule!r}; allowed: "
                             f"{', '.join(ATTENTION_RULES)}")
        wps = check_points(waypoints_xy, "waypoint")
        from sags_brax import batched

        obs, reached = batched.plans(self, wps[None], int(max_steps), float(alpha),
                                     float(radius), rule, key, self._start(start))
        return obs[0], bool(np.all(reached[0] >= 0))

    def reach(self, goal_xy, max_steps: int = 400, radius: float = 0.05, key=None,
              alpha: float = 0.01, rule: str = "direction", start=None):
        """Plan closed loop to ``goal_xy``; ``(observations, arrived)``."""
        goal = check_points(goal_xy, "goal")
        if goal.shape[0] != 1:
            raise ValueError(f"a goal is one x,y pair, got {goal.shape[0]}")
        return self.follow(goal, max_steps, radius, key, alpha, rule, start)


def load(run_dir: str) -> Agent:
    """Load the agent of a run directory written by ``sags-brax train``."""
    from sags_brax.checkpoint import latest_checkpoint, restore_params

    if not os.path.isdir(run_dir):
        raise RunError(f"run directory {run_dir!r} does not exist")
    cfg_path = os.path.join(run_dir, "config.json")
    if not os.path.isfile(cfg_path):
        raise RunError(f"{run_dir!r} is not a sags_brax run: it has no config.json")
    try:
        with open(cfg_path) as fh:
            config = from_dict(json.load(fh))
    except (json.JSONDecodeError, ConfigError) as e:
        raise RunError(f"{cfg_path!r} is not a valid sags_brax config: {e}") from None
    ckpt = latest_checkpoint(run_dir)
    if ckpt is None:
        raise RunError(f"{run_dir!r} has no checkpoint yet (is the run still starting?)")
    q_params, enc_params = restore_params(ckpt, config)
    return Agent(config, q_params, enc_params)
