"""``sags-brax render``: film a trained agent's rollouts to a video (see sags_brax.render)."""

from __future__ import annotations

import argparse
import json
import os
import sys

from sags_brax import render
from sags_brax.agent import load
from sags_brax.commands.args import (
    UsageError,
    add_plan_flags,
    check_flags,
    parse_point,
    parse_vector,
    parse_waypoints,
)

EPILOG = """what is filmed (any mix; each gives one rollout, tiled or in sequence):
  --skill W        a skill w = A * C, comma separated, one entry per skill (repeatable;
                   several in one value separated by ';' or spaces); L1-normalised
  --random N       N random skills (C uniform +-1, A as in training); the default
                   when nothing else is asked for is --random 4
  --goal P         plan zero-shot to a point of the env's position plane: x,y (in
                   [-1, 1]^2 for amoeba and planar; in the disc of radius 0.21 for the
                   reacher's fingertip; any point for ant, humanoid), x for halfcheetah
                   (repeatable)
  --waypoints ...  plan through "P P ..." in order (repeatable)

Arena bodies (amoeba, planar) are filmed by fixed cameras framing [-1, 1]^2 (top,
angled); suite envs (ant, halfcheetah, humanoid, ...) by a camera following the torso
(track, side), the goal a disc of the arrival radius and the trail on the floor.

examples:
  sags-brax render --run runs/a8 --out skills.mp4 --random 9
  sags-brax render --run runs/a8 --out goal.mp4 --goal 0.5,-0.3 --camera angled
  sags-brax render --run runs/a8 --out tour.mp4 --waypoints "0.5,0.5 -0.5,0.5 0,-0.6"
  sags-brax render --run runs/ant --out ant.mp4 --random 4 --goal 3,2 --camera side
"""


def add_parser(sub) -> None:
    r = sub.add_parser("render", help="film a trained agent's rollouts to mp4",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("--run", required=True, help="run directory written by sags-brax train")
    r.add_argument("--out", help="video file, .mp4 or .gif (default RUN/render.mp4)")
    r.add_argument("--skill", action="append", default=[], metavar="W",
                   help="a skill w = A * C, e.g. 0.7,-0.3 (repeatable)")
    r.add_argument("--random", type=int, default=None, metavar="N", help="N random skills")
    r.add_argument("--goal", action="append", default=[], metavar="X,Y",
                   help="a goal to plan to: x,y (x for halfcheetah) (repeatable)")
    r.add_argument("--waypoints", action="append", default=[], metavar='"X,Y X,Y ..."',
                   help="waypoints to plan through in order (repeatable)")
    r.add_argument("--start", help="where to start: x,y[,heading] for amoeba and planar "
                   "(default the origin, heading 0), the position for suite envs")
    r.add_argument("--layout", choices=("tile", "sequence"), default="tile",
                   help="several rollouts side by side in a grid, or one after another "
                   "(default tile)")
    r.add_argument("--cols", type=int, help="grid columns for --layout tile (default about "
                   "square)")
    r.add_argument("--steps", type=int, default=200, help="rollout length; for goals and "
                   "waypoints the planning budget (default 200)")
    r.add_argument("--width", type=int, default=320, help="pixels of one rollout's view "
                   "(even; default 320)")
    r.add_argument("--height", type=int, default=240, help="pixels of one rollout's view "
                   "(even; default 240)")
    r.add_argument("--fps", type=float, default=None, help="video frames per second "
                   "(default real time: 1 / the env's control step; 20 for amoeba, planar, "
                   "ant)")
    r.add_argument("--camera", help="camera: top or angled (amoeba, planar), track or side "
                   "(suite envs); default the first")
    r.add_argument("--seed", type=int, default=0, help="random seed of skills and acting")
    add_plan_flags(r, alpha=0.01)
    r.add_argument("--no-trail", action="store_true", help="do not draw the path")
    r.add_argument("--full", action="store_true", help="film planned rollouts for all "
                   "--steps, not only until half a second after arrival")


def _skills(texts: list[str]) -> list[list[float]]:
    out = []
    for text in texts:
        for item in text.replace(";", " ").split():
            out.append(parse_vector(item, "skill"))
    return out


def run(args) -> int:
    check_flags(steps=("--steps", args.steps), alpha=("--alpha", args.alpha),
                radius=("--radius", args.radius), rule=("--rule", args.rule))
    skills = _skills(args.skill)
    for g in args.goal:  # the syntax now; the number of entries once the env is known
        parse_point(g)
    for w in args.waypoints:
        parse_waypoints(w)
    start = parse_vector(args.start, "start") if args.start else None
    random = args.random
    if random is None:
        random = 0 if (skills or args.goal or args.waypoints) else 4
    if random < 0:
        raise UsageError(f"--random must be >= 0, got {random}")
    out = args.out or os.path.join(args.run, "render.mp4")

    render.check_size(args.width, args.height, 20.0 if args.fps is None else args.fps)
    if os.path.splitext(out)[1].lower() not in render.CODECS:
        raise UsageError(f"--out {out!r}: the video must end in {' or '.join(render.CODECS)}")
    render.gl_backend()  # fail on missing GL before loading and compiling anything

    agent = load(args.run)
    spec = agent.spec
    goals = [parse_point(g, "goal", spec) for g in args.goal]
    routes = [parse_waypoints(w, spec) for w in args.waypoints]
    res = render.render_agent(
        agent, out, skills=skills or None, random=random, goal=goals or None,
        waypoints=routes or None, steps=args.steps, alpha=args.alpha, seed=args.seed,
        start=start, radius=args.radius, rule=args.rule, stop_at_arrival=not args.full,
        width=args.width, height=args.height, fps=args.fps, camera=args.camera,
        layout=args.layout, cols=args.cols, trail=not args.no_trail)
    n = len(res["clips"])
    print(f"rendered {res['frames']} frames of {res['width']}x{res['height']} ({n} "
          f"rollout{'' if n == 1 else 's'}, {args.layout}) of {spec.name} at "
          f"{res['fps_render']:.0f} frames/s with MUJOCO_GL={res['backend']}; wrote "
          f"{res['path']}", file=sys.stderr)
    print(json.dumps({k: (round(v, 3) if isinstance(v, float) else v)
                      for k, v in res.items()}))
    return 0
