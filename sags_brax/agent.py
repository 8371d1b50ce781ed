"""A trained SAGS agent: ``sags_brax.load(run_dir)`` and the methods scripts rely on."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from sags_brax import batched
from sags_brax.build import make_env, make_networks
from sags_brax.config import Config
from sags_brax.errors import InputError
from sags_brax.planning import check_request, make_policy, plan_settings
from sags_brax.programs import eval_kernels, initial_params
from sags_brax.rundir import RunDir


class Agent:
    """Encoder + policy, with the env they were trained on (``agent.env.spec`` says what
    the features, positions and goals are) and the method (``agent.method``: SAGS, DIAYN or
    METRA; the encoder is its representation).

    ``encode(features)``: latents ``L(s)``; ``rollout(w, steps, key, alpha, start)``: the
    records of one rollout under the fixed skill ``w = A * C`` (a dict of arrays ``obs``,
    ``feat``, ``pos``, ``qpos``, each ``[steps + 1, ...]``); ``reach(goal, ...)`` and
    ``follow(waypoints, ...)``: closed-loop planning to points of the position plane, each
    returning ``(records, arrived)``.
    """

    def __init__(self, config: Config, policy_params, enc_params, env=None):
        self.config = config
        self.env = env if env is not None else make_env(config)
        self.nets = make_networks(config, self.env)
        self.policy_params, self.enc_params = policy_params, enc_params

    @property
    def skills(self) -> int:
        return self.config.skills

    @property
    def spec(self):
        return self.env.spec

    @property
    def method(self):
        """The skill-discovery method (``sags_brax.methods``) the agent was trained with."""
        return self.nets.method

    def sample_skills(self, key, count: int) -> np.ndarray:
        """``[count, skills]`` skills ``w`` from the method's prior (SAGS: ``A * C`` with
        ``C`` uniform +-1, ``A`` by ``config.attention``)."""
        a, c = self.method.sample(key, int(count))
        return np.asarray(a * c)

    def best_skill(self, goal, steps: int = 400, key=None, alpha: float = 0.0, start=None):
        """Best-of-K, the goal reaching of a method without a planner (DIAYN): roll out
        each of the method's ``basis_skills`` (DIAYN's K one-hots; ``+-e_i`` for the others)
        for ``steps`` steps from ``start`` and return ``(w, records)`` of the one that ends
        nearest ``goal``."""
        g = self.spec.check_points(goal, "goal")
        check_request(steps=steps, alpha=alpha)
        ws, best, recs = self.nearest_skills(g, int(steps), float(alpha), key, start)
        return ws[best[0]], {k: v[best[0]] for k, v in recs.items()}

    def nearest_skills(self, goals: np.ndarray, steps: int, alpha: float, key=None,
                       start=None):
        """Each of the method's ``basis_skills`` rolled out once for ``steps`` steps, and
        for each goal ``[G, P]`` the index of the one that ends nearest it: ``(ws [K, n],
        best [G], records [K, ...])`` (arguments as checked by ``best_skill``)."""
        ws = self.method.basis_skills(self.skills)
        recs = batched.rollouts(self, ws, steps, alpha, key, start)
        end = recs["pos"][:, -1]                                             # [K, P]
        best = np.argmin(np.linalg.norm(end[None] - np.asarray(goals)[:, None], axis=-1),
                         axis=1)
        return ws, best, recs

    def policy(self, policy_params=None, enc_params=None):
        return make_policy(self.env, self.nets,
                           self.policy_params if policy_params is None else policy_params,
                           self.enc_params if enc_params is None else enc_params)

    def encode(self, features) -> jax.Array:
        """``L(s)`` for features ``[..., feature_size]`` (``env.spec.features``; for
        Amoeba's default ``xy``: x, y): ``[..., skills]``."""
        f = jnp.asarray(features, jnp.float32)
        if f.shape[-1:] != (self.spec.feature_size,):
            raise InputError(f"features must end in {self.spec.feature_size} entries "
                             f"({', '.join(self.spec.feature_names)}), got shape {f.shape}")
        return eval_kernels(self).encode(self.enc_params, f)

    def rollout(self, w, steps: int = 200, key=None, alpha: float = 0.01, start=None) -> dict:
        """Act under skill ``w = A * C`` (shape ``[skills]``) for ``steps`` steps from
        ``start`` (``env.spec.start_names``, e.g. x, y[, heading]; default the origin).
        Returns the records, each ``[steps + 1, ...]``. ``alpha = 0`` acts greedily."""
        w = jnp.asarray(w, jnp.float32).reshape(-1)
        if w.shape[0] != self.skills:
            raise InputError(f"skill w has {w.shape[0]} entries; this agent has "
                             f"{self.skills} skills")
        check_request(steps=steps, alpha=alpha)
        recs = batched.rollouts(self, w[None], int(steps), float(alpha), key, start)
        return {k: v[0] for k, v in recs.items()}

    def follow(self, waypoints, max_steps: int = 400, radius: float | None = None, key=None,
               alpha: float | None = None, rule: str | None = None, start=None,
               on_arrival: str | None = None, approach: float | None = None):
        """Plan closed loop through ``waypoints`` (``[k, P]`` points of the position plane).
        Returns ``(records, arrived)``, arrived = every waypoint reached in order within
        ``radius``. After the last waypoint the planner plans on to it
        (``on_arrival="plan"``) or, as Algorithm 2's ``while not arrived`` checked at every
        step, rests while within the radius and plans again only if the body leaves it
        (``"stop"``: a momentum body coasts to rest there). ``approach`` > 0 rests on the
        way in whenever the last step moved more than ``approach`` times the distance left
        (``planning.follow_waypoints``). ``radius``, ``alpha`` (the acting temperature),
        ``rule``, ``on_arrival`` and ``approach`` default to the env's eval protocol's
        (``planning.plan_settings``)."""
        check_request(steps=max_steps)
        settings = plan_settings(self.spec.protocol, radius, alpha, rule, on_arrival,
                                 approach)
        if not self.spec.can_plan:
            raise InputError(f"{self.spec.name} with features {self.spec.feature!r} cannot "
                             "plan to goals: its features do not hold the position")
        if not self.method.can_plan:
            raise InputError(f"method {self.method.name} has no zero-shot planner; pick a "
                             "skill by rolling each out (Agent.best_skill)")
        wps = self.spec.check_points(waypoints, "waypoint")
        recs, reached = batched.plans(self, wps[None], int(max_steps), settings, key, start)
        return {k: v[0] for k, v in recs.items()}, bool(np.all(reached[0] >= 0))

    def reach(self, goal, max_steps: int = 400, radius: float | None = None, key=None,
              alpha: float | None = None, rule: str | None = None, start=None,
              on_arrival: str | None = None, approach: float | None = None):
        """Plan closed loop to ``goal`` (a point of the position plane); ``(records,
        arrived)``. The settings as for ``follow``."""
        g = self.spec.check_points(goal, "goal")
        if g.shape[0] != 1:
            raise InputError(f"a goal is one point, got {g.shape[0]}")
        return self.follow(g, max_steps, radius, key, alpha, rule, start, on_arrival, approach)


def untrained(config: Config, env=None, seed: int | None = None) -> Agent:
    """The agent of ``config`` as initialised from ``seed`` (default ``config.seed``): what
    training starts from, the chance level of the eval's ``untrained`` row."""
    env = env if env is not None else make_env(config)
    params = initial_params(config, env, config.seed if seed is None else seed)
    return Agent(config, *params, env)


def load(run_dir: str) -> Agent:
    """Load the agent of a run directory written by ``sags-brax train`` (its newest
    checkpoint)."""
    run = RunDir.existing(run_dir)
    config = run.config()
    env = make_env(config)
    return Agent(config, *run.load_params(config, env), env)
