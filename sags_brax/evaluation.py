"""Skill-quality metrics the paper never gave (``sags-brax eval``), on any env.

The protocol is the env's (``env.spec.protocol``, ``sags_brax.envs.spec.EvalProtocol``);
positions are ``env.spec.position`` (x, y; the torso's for the suite). Keys of the result:

- ``log_q``: mean over episodes of ``log q(z | L(s_T) - L(s_0))`` (eq. 13), for random
  skills acting at the training temperature for one training episode length (DIAYN:
  ``log q(z | f(s_T)) - log p(z)``; METRA has no q: ``None``).
- ``coverage``, ``coverage_cells``: cells of side ``protocol.cell`` of the position plane
  visited by ``coverage_skills`` random skills' ``coverage_steps``-step rollouts from the
  start at ``coverage_alpha`` (0: deterministic); ``coverage`` is the fraction of the
  arena's cells (bounded envs: Amoeba's 20 x 20) or the count (unbounded: METRA's metric).
- ``displacement``: mean distance from the start at the end of those rollouts;
  ``position_min`` / ``position_max``: the extent they reached on each position axis;
  ``upright``: the fraction of their steps with the body's up axis within 60 degrees of
  vertical (``TaskSpec.upright``; ``None`` for a body that cannot fall: Amoeba, an arm).
- ``goal_hit`` / ``goal_end``: fraction of ``goals`` goals (uniform in the shrunk arena,
  or at ``goal_distance`` from the start) that the closed-loop planner, started fresh at
  the origin for each, comes within ``radius`` of at any step / at the last step, in
  ``goal_steps`` steps at ``plan_alpha`` (after arrival it plans on to the goal, or with
  ``protocol.on_arrival = "stop"`` the body gets the env's rest action while within the
  radius, Algorithm 2's ``while not arrived``; the JSON's ``protocol`` says which);
  ``goal_dist``: mean final distance;
  ``goal_steps``: mean steps to first arrival (a miss counts ``goal_steps``);
  ``goal_steps_straight``: the mean steps a straight line at the body's top speed needs
  to arrive (``TaskSpec.top_speed``; ``None`` where it has none: the suite). Absent
  (``None``) where the features do not hold the position. ``goal_rule`` says how the
  skill was chosen: ``planner`` (the method's zero-shot rule: SAGS's Algorithm 2,
  METRA's ``z = dphi / ||dphi||``) or ``best_of_k`` for a method without one (DIAYN: every
  skill is rolled out for ``goal_steps`` steps and the one ending nearest the goal kept,
  an open-loop choice that sees the outcome; no waypoint tours).
- ``waypoint_done``: fraction of waypoint tours (``tour_waypoints`` random waypoints each)
  completed (``None`` when ``tours`` is 0 or with ``evaluate(..., tours=False)``).
- ``random_policy`` and ``untrained`` (with ``chance=True``): the same numbers for
  uniformly random actions (``goal_rule``: ``random``, no skill is chosen) and for the
  agent at initialisation (its method's rule), the chance levels.
"""

from __future__ import annotations

from dataclasses import asdict

import jax
import numpy as np

from sags_brax import batched
from sags_brax.agent import Agent, untrained
from sags_brax.envs.spec import EvalProtocol
from sags_brax.planning import plan_settings
from sags_brax.programs import eval_draws

__all__ = ["EvalProtocol", "coverage_fraction", "evaluate", "goal_metrics"]


def coverage_fraction(xy: np.ndarray, grid: int = 20) -> float:
    """Fraction of the ``grid x grid`` cells of [-1, 1]^2 that points ``[..., 2]`` visit."""
    xy = np.asarray(xy).reshape(-1, 2)
    cells = np.clip(np.floor((xy + 1.0) / 2.0 * grid).astype(int), 0, grid - 1)
    return len({(int(i), int(j)) for i, j in cells}) / float(grid * grid)


def goal_metrics(pos: np.ndarray, goals: np.ndarray, reached: np.ndarray, radius: float,
                 budget: int) -> dict:
    """Hit, end, final distance and steps to arrive, from planned positions ``[G, T + 1,
    P]``, goals ``[G, P]`` and first-arrival steps ``[G]`` (-1: never)."""
    final = np.linalg.norm(pos[:, -1] - goals, axis=-1)
    hit = reached >= 0
    return {"goal_hit": float(np.mean(hit)), "goal_end": float(np.mean(final < radius)),
            "goal_dist": float(np.mean(final)),
            "goal_steps": float(np.mean(np.where(hit, reached, budget)))}


def straight_steps(spec, goals: np.ndarray, radius: float) -> float | None:
    """The mean steps a straight line from the start at ``spec.top_speed`` needs to come
    within ``radius`` of each of ``goals`` ``[G, P]``; None without a top speed."""
    if spec.top_speed is None:
        return None
    start = np.zeros(spec.position_size) if spec.goal_origin is None else \
        np.asarray(spec.goal_origin)
    left = np.maximum(np.linalg.norm(goals - start, axis=-1) - radius, 0.0)
    return float(np.mean(np.ceil(left / spec.top_speed)))


def _spread(spec, recs: dict) -> dict:
    """Coverage, mean final displacement, extent and the fraction of steps upright of
    rollouts' records (``pos`` ``[B, T, P]``, ``qpos``)."""
    pos = recs["pos"]
    flat = pos.reshape(-1, pos.shape[-1])
    up = spec.upright(recs["qpos"]) if "qpos" in recs else None
    return {**spec.coverage(pos),
            "upright": None if up is None else float(np.mean(up)),
            "displacement": float(np.mean(np.linalg.norm(pos[:, -1] - pos[:, 0], axis=-1))),
            "position_min": np.round(flat.min(axis=0), 4).tolist(),
            "position_max": np.round(flat.max(axis=0), 4).tolist()}


def evaluate(agent, seed: int = 0, protocol: EvalProtocol | None = None,
             chance: bool = True, tours: bool = True, initial=None) -> dict:
    """Run every metric of the protocol (default the env's) on ``agent``; returns a
    JSON-ready dict (keys in the module doc). ``chance=False`` skips the random-policy and
    untrained rows, ``tours=False`` the waypoint tours (``waypoint_done`` is then None).
    ``initial``: the ``(policy params, encoder params)`` the run started from, if the
    caller has them (the trainer does), for the untrained row; else they are initialised
    again from the config's seed (the same numbers).

    Rollouts go through ``sags_brax.batched``: one compile per agent structure, so a
    second seed's agent (and the untrained row) is evaluated without compiling again; the
    random numbers come from one program shared by every agent that draws alike
    (``_draw_program``)."""
    spec = agent.env.spec
    p = spec.protocol if protocol is None else protocol
    cfg = agent.config
    plan = spec.can_plan and p.goals > 0
    tours = plan and tours and p.tours > 0
    settings = plan_settings(p) if plan else None  # the protocol's, checked
    d = _draw_program(agent, p)(jax.random.PRNGKey(seed))
    out: dict = {}

    def goals_and_tours(random: bool) -> dict:
        if not plan:
            return {"goal_hit": None, "goal_end": None, "goal_dist": None, "goal_steps": None,
                    "goal_steps_straight": None, "waypoint_done": None, "goal_rule": None}
        goals = np.asarray(d["goals"])
        if not random and not agent.method.can_plan:
            return {**best_of_k(agent, goals[:, 0], p, d["k_plan"]),
                    "goal_steps_straight": straight_steps(spec, goals[:, 0], p.radius)}
        recs, reached = batched.plans(agent, goals, p.goal_steps, settings, d["k_plan"],
                                      random=random)
        res = goal_metrics(recs["pos"], goals[:, 0], reached[:, 0], p.radius, p.goal_steps)
        res["goal_steps_straight"] = straight_steps(spec, goals[:, 0], p.radius)
        res["waypoint_done"] = None
        res["goal_rule"] = "random" if random else "planner"
        if tours:
            _, t_reached = batched.plans(agent, d["tour_goals"], p.tour_steps, settings,
                                         d["k_tour_run"], random=random)
            res["waypoint_done"] = float(np.mean(np.all(t_reached >= 0, axis=-1)))
        return res

    res_goals = goals_and_tours(False)
    method = agent.method
    cov = batched.rollouts(agent, d["w_cov"], p.coverage_steps, p.coverage_alpha, d["k_cov"])
    lq = batched.rollouts(agent, d["w_lq"], cfg.episode_length, cfg.alpha, d["k_lq"])
    lat = np.asarray(agent.encode(lq["feat"][:, [0, -1]]))  # L(s_0), L(s_T)
    # eagerly, op by op: compiled as one program, the fused log sigmoid rounds otherwise
    score = method.score(d["a_lq"], d["c_lq"], lat[:, 0], lat[:, 1])
    out["log_q"] = None if score is None else float(np.mean(np.asarray(score)))
    out.update(_spread(spec, cov))
    out.update(res_goals)
    if chance:
        rnd = batched.rollouts(agent, d["w_cov"], p.coverage_steps, p.coverage_alpha,
                               d["k_cov"], random=True)
        out["random_policy"] = {**_spread(spec, rnd), **goals_and_tours(True)}
        out["untrained"] = _untrained(agent, seed, p, initial)
    out.update(seed=int(seed), env=spec.name, features=spec.feature, method=method.name,
               protocol=asdict(p))
    return out


def _draw_program(agent, p: EvalProtocol):
    """The eval's random draws from its seed's key (``_draws``) as one program: eagerly,
    each draw and split is a program of its own to compile, 2.5 s of a cold Amoeba eval
    (docs/speed.md). Shared by every agent whose draws are the same: the key holds all
    they depend on (the method and its skills, the attention SAGS samples with, the env's
    position plane and protocol), not the agent's whole config, so the many configs of a
    sweep or a test session compile it once."""
    spec, cfg = agent.env.spec, agent.config
    key = (type(agent.method), cfg.skills, cfg.attention, type(spec), spec.can_plan,
           spec.bounds, spec.reach, spec.goal_origin, spec.position_size, spec.protocol, p)
    return eval_draws(key, lambda: _draws(agent.method, spec, p))


def _draws(method, spec, p: EvalProtocol):
    """``draws(key)``: every random number of an eval of protocol ``p`` from its seed's key
    (``jax.random.PRNGKey(seed)``), by name: the keys of the rollouts and plans, the
    coverage skills (``w_cov``), the log q skills (``a_lq``, ``c_lq``, ``w_lq``), the goals
    and the tours' waypoints (where the env plans; the tours' whether or not this eval
    tours, so that one program serves both)."""
    plan = spec.can_plan and p.goals > 0

    def draws(key):
        k_goal, k_plan, k_cov_z, k_cov, k_lq_z, k_lq, k_tour, k_tour_run = \
            jax.random.split(key, 8)
        a, c = method.sample(k_cov_z, p.coverage_skills, "exp")  # SAGS: Fig. 4's A ~ Exp(1)
        a_lq, c_lq = method.sample(k_lq_z, p.log_q_episodes)
        d = {"k_plan": k_plan, "k_cov": k_cov, "k_lq": k_lq, "k_tour_run": k_tour_run,
             "w_cov": a * c, "a_lq": a_lq, "c_lq": c_lq, "w_lq": a_lq * c_lq}
        if plan:
            d["goals"] = spec.sample_goals(k_goal, (p.goals, 1), protocol=p)
            if p.tours > 0:
                d["tour_goals"] = spec.sample_goals(k_tour, (p.tours, p.tour_waypoints),
                                                    protocol=p)
        return d

    return draws


def best_of_k(agent, goals: np.ndarray, protocol: EvalProtocol, key) -> dict:
    """The goal row of a method without a planner (DIAYN): roll out each of its skills
    (``method.basis_skills``) once from the start for ``goal_steps`` steps at
    ``plan_alpha``; for each goal ``[G, P]`` keep the rollout that ends nearest it and score
    that one as a planned path (``goal_metrics``)."""
    p = protocol
    _, best, recs = agent.nearest_skills(goals, p.goal_steps, p.plan_alpha, key)
    path = recs["pos"][best]                                                  # [G, T+1, P]
    inside = np.linalg.norm(path - goals[:, None], axis=-1) < p.radius
    reached = np.where(inside.any(axis=1), np.argmax(inside, axis=1), -1)
    res = goal_metrics(path, goals, reached, p.radius, p.goal_steps)
    return {**res, "waypoint_done": None, "goal_rule": "best_of_k"}


def _untrained(agent, seed: int, protocol: EvalProtocol, initial=None) -> dict:
    """The eval of the agent as initialised for its config's seed (same kernels)."""
    fresh = untrained(agent.config, agent.env) if initial is None else \
        Agent(agent.config, *initial, agent.env)
    res = evaluate(fresh, seed, protocol, chance=False)
    for k in ("seed", "env", "features", "method", "protocol"):
        res.pop(k)
    return res
