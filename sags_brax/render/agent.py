"""Filming an agent: check the request, run its jitted rollouts and plans (which record
``qpos`` and the position), film the records."""

from __future__ import annotations

import jax
import numpy as np

from sags_brax import batched, planning
from sags_brax.errors import InputError
from sags_brax.render.clips import (
    Clip,
    as_items,
    check_goal,
    check_points,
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
                  rule: str | None = None):
    """Validate what ``plan_clips`` is asked to film, before any work: ``(skills, goals,
    routes, settings)`` (lists of arrays; the ``planning.PlanSettings`` of the env's
    protocol with ``alpha``, ``radius`` and ``rule`` where given), or a one-line
    ``RenderError``. Goals and waypoints are points of ``agent.spec``'s position plane
    (``x, y``; ``x`` for halfcheetah), inside its arena if it has one."""
    spec = agent.spec
    if spec.render is None:
        raise RenderError(f"{spec.name} cannot be filmed: its spec has no render")
    ws = [check_skill(w, agent.skills) for w in as_items(skills, 1)]
    goals = [check_goal(g, spec) for g in as_items(goal, 1)]
    routes = [check_points(w, "waypoint", spec) for w in as_items(waypoints, 2)]
    if isinstance(random, bool) or not isinstance(random, (int, np.integer)) or random < 0:
        raise RenderError(f"random must be a whole number >= 0, got {random!r}")
    planning.check_request(RenderError, steps=steps)
    settings = planning.plan_settings(spec.protocol, radius, alpha, rule, error=RenderError)
    if not (ws or random or goals or routes):
        raise RenderError("nothing to film: give skills, random skills, a goal or waypoints")
    if (goals or routes) and not spec.can_plan:
        raise RenderError(f"{spec.name} with features {spec.feature!r} cannot plan to goals: "
                          "its features do not hold the position")
    try:
        batched.check_start(spec, start)
    except InputError as e:
        raise RenderError(str(e)) from None
    return ws, goals, routes, settings


def plan_clips(agent, skills=None, random: int = 0, goal=None, waypoints=None,
               steps: int = 200, alpha: float = 0.01, seed: int = 0, start=None,
               radius=None, rule: str | None = None,
               stop_at_arrival: bool = True) -> list[Clip]:
    """Run the agent (its jitted rollouts) and record what the camera needs: one ``Clip``
    per given skill, then per random skill, per goal, per waypoint route.

    ``skills``: one ``w = A * C`` or a list (each L1-normalised); ``random``: how many
    random skills (``C`` uniform +-1, ``A`` by the agent's attention sampler); ``goal``: one
    point of the position plane or a list; ``waypoints``: one ``[k, P]`` route or a list.
    ``steps`` is the rollout length, or the planning budget for goals and waypoints; with
    ``stop_at_arrival`` a planned clip ends half a second after reaching its last target.
    ``radius`` and ``rule`` default to the env's protocol's.
    """
    ws, goals, routes, settings = check_request(agent, skills, random, goal, waypoints, steps,
                                                alpha, start, radius, rule)
    return _clips(agent, ws, goals, routes, int(random), int(steps), settings, seed, start,
                  stop_at_arrival)


def _clips(agent, ws, goals, routes, random: int, steps: int, settings, seed: int, start,
           stop_at_arrival: bool) -> list[Clip]:
    """``plan_clips`` of a request as ``check_request`` checked it."""
    key = jax.random.PRNGKey(seed)
    k_rand, key = jax.random.split(key)
    if random:
        ws = ws + [np.asarray(x, np.float64) for x in agent.sample_skills(k_rand, random)]
    after = max(1, int(round(default_fps(agent.env) / 2)))  # frames kept after arrival
    clips = []
    keys = jax.random.split(key, len(ws) + len(goals) + len(routes))
    radius = settings.radius
    for i, w in enumerate(ws):
        recs = batched.rollouts(agent, np.asarray(w, np.float32)[None], steps,
                                settings.alpha, keys[i], start)
        clip = _clip({k: v[0] for k, v in recs.items()}, None, radius)
        clip.label = "skill " + ",".join(f"{x:.3g}" for x in w)
        clips.append(clip)
    for j, tgt in enumerate(goals + routes):
        recs, _ = batched.plans(agent, np.asarray(tgt, np.float32)[None], steps, settings,
                                keys[len(ws) + j], start)
        clip = _clip({k: v[0] for k, v in recs.items()}, tgt, radius)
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
                 radius=None, rule: str | None = None, stop_at_arrival: bool = True,
                 width: int = 320, height: int = 240, fps: float | None = None,
                 camera: str | None = None, layout: str = "tile", cols: int | None = None,
                 trail: bool = True) -> dict:
    """Roll the agent out (``plan_clips``) and film it into ``out_path`` as its env's spec
    says (``agent.spec.render``: model, cameras, tracking).

    Example::

        agent = sags_brax.load("runs/a8")
        render_agent(agent, "clip.mp4", random=4, goal=[0.5, -0.3], layout="tile")

    ``radius`` and ``rule`` default to the env's protocol's, ``camera`` to its first
    camera, ``fps`` to real time (``1 / env.dt``; 20 for Amoeba). Returns
    ``render_poses``'s dict plus ``clips``: one line describing each rollout, in tile
    order (row by row) or in sequence order.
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
    ws, goals, routes, settings = check_request(agent, skills, random, goal, waypoints,
                                                steps, alpha, start, radius, rule)
    gl_backend()  # fail on missing GL before the rollouts compile
    clips = _clips(agent, ws, goals, routes, int(random), int(steps), settings, seed, start,
                   stop_at_arrival)
    res = film_clips(clips, out_path, agent.env, width=width, height=height, fps=fps,
                     camera=camera, layout=layout, cols=cols, trail=trail)
    res["clips"] = [c.label for c in clips]
    return res
