"""Filming an agent: check the request, run its jitted rollouts and plans (which record
``qpos`` and the position), film the records."""

from __future__ import annotations

import math

import jax
import numpy as np

from sags_brax.planning import ATTENTION_RULES
from sags_brax.render.clips import (
    Clip,
    as_items,
    check_goal,
    check_points,
    check_radius,
    check_skill,
)
from sags_brax.render.common import (
    RenderError,
    allowed_cameras,
    check_layout,
    check_size,
    default_fps,
)
from sags_brax.render.frames import grid
from sags_brax.render.gl import gl_backend
from sags_brax.render.scene import on_floor
from sags_brax.render.video import check_suffix, film_clips


def _fmt(points) -> str:
    return " ".join(",".join(f"{v:.3g}" for v in p) for p in np.atleast_2d(points))


def check_request(agent, skills=None, random: int = 0, goal=None, waypoints=None,
                  steps: int = 200, alpha: float = 0.01, start=None, radius=None,
                  rule: str = "direction"):
    """Validate what ``plan_clips`` is asked to film, before any work: ``(skills, goals,
    routes, radius)`` (lists of arrays; the radius resolved to the spec's by default), or a
    one-line ``RenderError``. Goals and waypoints are points of ``agent.spec``'s position
    plane (``x, y``; ``x`` for halfcheetah), inside its arena if it has one."""
    spec = agent.spec
    if spec.render is None:
        raise RenderError(f"{spec.name} cannot be filmed: its spec has no render")
    ws = [check_skill(w, agent.skills) for w in as_items(skills, 1)]
    goals = [check_goal(g, spec) for g in as_items(goal, 1)]
    routes = [check_points(w, "waypoint", spec) for w in as_items(waypoints, 2)]
    if isinstance(random, bool) or not isinstance(random, (int, np.integer)) or random < 0:
        raise RenderError(f"random must be a whole number >= 0, got {random!r}")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise RenderError(f"steps must be a whole number >= 1, got {steps!r}")
    if rule not in ATTENTION_RULES:
        raise RenderError(f"unknown attention rule {rule!r}; allowed: "
                          f"{', '.join(ATTENTION_RULES)}")
    radius = check_radius(spec.protocol.radius if radius is None else radius)
    if isinstance(alpha, bool) or not (isinstance(alpha, (int, float, np.floating))
                                       and math.isfinite(alpha) and alpha >= 0):
        raise RenderError(f"alpha (acting temperature) must be a finite number >= 0, got "
                          f"{alpha!r}")
    if not (ws or random or goals or routes):
        raise RenderError("nothing to film: give skills, random skills, a goal or waypoints")
    if (goals or routes) and not spec.can_plan:
        raise RenderError(f"{spec.name} with features {spec.feature!r} cannot plan to goals: "
                          "its features do not hold the position")
    if start is not None:
        s = np.asarray(start, np.float64).reshape(-1)
        sizes = sorted({spec.position_size, spec.start_size})
        if s.shape[0] not in sizes:
            raise RenderError(f"start must be {','.join(spec.start_names)}"
                              + (f" or {','.join(spec.position_names)}" if len(sizes) > 1
                                 else "") + f", got {s.tolist()}")
        check_points(s[:spec.position_size], "start", spec)
    return ws, goals, routes, radius


def plan_clips(agent, skills=None, random: int = 0, goal=None, waypoints=None,
               steps: int = 200, alpha: float = 0.01, seed: int = 0, start=None,
               radius=None, rule: str = "direction",
               stop_at_arrival: bool = True) -> list[Clip]:
    """Run the agent (its jitted rollouts) and record what the camera needs: one ``Clip``
    per given skill, then per random skill, per goal, per waypoint route.

    ``skills``: one ``w = A * C`` or a list (each L1-normalised); ``random``: how many
    random skills (``C`` uniform +-1, ``A`` by the agent's attention sampler); ``goal``: one
    point of the position plane or a list; ``waypoints``: one ``[k, P]`` route or a list.
    ``steps`` is the rollout length, or the planning budget for goals and waypoints; with
    ``stop_at_arrival`` a planned clip ends half a second after reaching its last target.
    ``radius`` defaults to the spec's arrival radius.
    """
    ws, goals, routes, radius = check_request(agent, skills, random, goal, waypoints, steps,
                                              alpha, start, radius, rule)
    key = jax.random.PRNGKey(seed)
    k_rand, key = jax.random.split(key)
    if random:
        ws += [np.asarray(x, np.float64) for x in agent.sample_skills(k_rand, int(random))]
    after = max(1, int(round(default_fps(agent.env) / 2)))  # frames kept after arrival
    clips = []
    keys = jax.random.split(key, len(ws) + len(goals) + len(routes))
    for i, w in enumerate(ws):
        rec = agent.rollout(np.asarray(w, np.float32), steps, keys[i], alpha=alpha, start=start)
        clip = _clip(rec, None, radius)
        clip.label = "skill " + ",".join(f"{x:.3g}" for x in w)
        clips.append(clip)
    for j, tgt in enumerate(goals + routes):
        rec, _ = agent.follow(tgt, max_steps=steps, radius=radius, key=keys[len(ws) + j],
                              alpha=alpha, rule=rule, start=start)
        clip = _clip(rec, tgt, radius)
        rch = clip.reached()
        if stop_at_arrival and rch[-1] >= 0:
            clip = clip.cut(rch[-1] + 1 + after)
        kind = "goal" if j < len(goals) else "waypoints"
        clip.label = (f"{kind} {_fmt(tgt)} ("
                      + (f"arrived at step {rch[-1]})" if rch[-1] >= 0 else "missed)"))
        clips.append(clip)
    return clips


def _clip(rec: dict, targets, radius: float) -> Clip:
    q = np.asarray(rec["qpos"], np.float64)
    return Clip(q, on_floor(np.asarray(rec["pos"], np.float64).reshape(len(q), -1)),
                None if targets is None else on_floor(targets), radius)


def render_agent(agent, out_path, skills=None, random: int = 0, goal=None, waypoints=None,
                 *, steps: int = 200, alpha: float = 0.01, seed: int = 0, start=None,
                 radius=None, rule: str = "direction", stop_at_arrival: bool = True,
                 width: int = 320, height: int = 240, fps: float | None = None,
                 camera: str | None = None, layout: str = "tile", cols: int | None = None,
                 trail: bool = True) -> dict:
    """Roll the agent out (``plan_clips``) and film it into ``out_path`` as its env's spec
    says (``agent.spec.render``: model, cameras, tracking).

    Example::

        agent = sags_brax.load("runs/a8")
        render_agent(agent, "clip.mp4", random=4, goal=[0.5, -0.3], layout="tile")

    ``radius`` defaults to the spec's arrival radius, ``camera`` to its first camera,
    ``fps`` to real time (``1 / env.dt``; 20 for Amoeba). Returns ``render_poses``'s dict
    plus ``clips``: one line describing each rollout, in tile order (row by row) or in
    sequence order.
    """
    spec = agent.spec
    fps = default_fps(agent.env) if fps is None else fps
    check_size(width, height, fps)
    check_suffix(out_path)
    if spec.render is None:
        raise RenderError(f"{spec.name} cannot be filmed: its spec has no render")
    if camera is not None and camera not in spec.render.cameras:
        raise RenderError(f"unknown camera {camera!r}; allowed: {allowed_cameras(spec)}")
    check_layout(layout)
    if cols is not None:
        grid(1, cols)
    _, _, _, radius = check_request(agent, skills, random, goal, waypoints, steps, alpha,
                                    start, radius, rule)
    gl_backend()  # fail on missing GL before the rollouts compile
    clips = plan_clips(agent, skills, random, goal, waypoints, steps, alpha, seed, start,
                       radius, rule, stop_at_arrival)
    res = film_clips(clips, out_path, agent.env, width=width, height=height, fps=fps,
                     camera=camera, layout=layout, cols=cols, trail=trail)
    res["clips"] = [c.label for c in clips]
    return res
