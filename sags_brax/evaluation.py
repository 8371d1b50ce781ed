"""Skill-quality metrics the paper never gave (``sags-brax eval``).

- ``log_q``: mean over episodes of ``log q(z | L(s_T) - L(s_0))`` (eq. 13), for random
  skills acting at the training temperature for one training episode length.
- ``coverage``: fraction of the 20 x 20 cells of [-1, 1]^2 visited by 64 random skills'
  200-step rollouts from the start, acting at alpha 0.01.
- ``goal_hit`` / ``goal_end``: fraction of 50 goals uniform in [-0.9, 0.9]^2 that the
  closed-loop planner, started fresh at the origin for each, comes within 0.05 of at any
  step / at the last step, in 400 steps at alpha 0.01; ``goal_dist``: mean final
  distance; ``goal_steps``: mean steps to first arrival (a miss counts 400).
- ``waypoint_done``: fraction of waypoint tours (4 random waypoints each) completed.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import jax
import numpy as np

from sags_brax.skills import log_q, sample_skills


@dataclass(frozen=True)
class EvalProtocol:
    goals: int = 50
    goal_range: float = 0.9
    goal_steps: int = 400
    radius: float = 0.05
    plan_alpha: float = 0.01
    rule: str = "direction"
    coverage_skills: int = 64
    coverage_steps: int = 200
    coverage_alpha: float = 0.01
    grid: int = 20
    log_q_episodes: int = 64
    tours: int = 10
    tour_waypoints: int = 4
    tour_steps: int = 800


def coverage_fraction(xy: np.ndarray, grid: int = 20) -> float:
    """Fraction of the ``grid x grid`` cells of [-1, 1]^2 that points ``[..., 2]`` visit."""
    xy = np.asarray(xy).reshape(-1, 2)
    cells = np.clip(np.floor((xy + 1.0) / 2.0 * grid).astype(int), 0, grid - 1)
    return len({(int(i), int(j)) for i, j in cells}) / float(grid * grid)


def evaluate(agent, seed: int = 0, protocol: EvalProtocol = EvalProtocol()) -> dict:
    """Run every metric of the protocol on ``agent``; returns a JSON-ready dict.

    Rollouts go through ``sags_brax.batched``: one compile per agent structure, so a
    second seed's agent is evaluated without compiling again."""
    from sags_brax import batched

    p = protocol
    cfg = agent.config
    n = cfg.skills
    key = jax.random.PRNGKey(seed)
    k_goal, k_plan, k_cov_z, k_cov, k_lq_z, k_lq, k_tour, k_tour_run = jax.random.split(key, 8)
    goals = jax.random.uniform(k_goal, (p.goals, 1, 2), minval=-p.goal_range,
                               maxval=p.goal_range)
    tours = jax.random.uniform(k_tour, (p.tours, p.tour_waypoints, 2), minval=-p.goal_range,
                               maxval=p.goal_range)
    g_obs, g_reached = batched.plans(agent, goals, p.goal_steps, p.plan_alpha, p.radius,
                                     p.rule, k_plan)
    a, c = sample_skills(k_cov_z, p.coverage_skills, n, "exp")
    cov_obs = batched.rollouts(agent, a * c, p.coverage_steps, p.coverage_alpha, k_cov)
    a2, c2 = sample_skills(k_lq_z, p.log_q_episodes, n, cfg.attention)
    lq_obs = batched.rollouts(agent, a2 * c2, cfg.episode_length, cfg.alpha, k_lq)
    lat = np.asarray(agent.encode(lq_obs[:, [0, -1]]))  # L(s_0), L(s_T)
    lq = np.asarray(log_q(a2, c2, lat[:, 1] - lat[:, 0]))
    _, t_reached = batched.plans(agent, tours, p.tour_steps, p.plan_alpha, p.radius, p.rule,
                                 k_tour_run)
    final = np.linalg.norm(g_obs[:, -1, :2] - np.asarray(goals)[:, 0], axis=-1)
    hit = g_reached[:, 0] >= 0
    return {
        "log_q": float(np.mean(lq)),
        "coverage": coverage_fraction(cov_obs[..., :2], p.grid),
        "goal_hit": float(np.mean(hit)),
        "goal_end": float(np.mean(final < p.radius)),
        "goal_dist": float(np.mean(final)),
        "goal_steps": float(np.mean(np.where(hit, g_reached[:, 0], p.goal_steps))),
        "waypoint_done": float(np.mean(np.all(t_reached >= 0, axis=-1))),
        "seed": int(seed),
        "protocol": asdict(p),
    }
