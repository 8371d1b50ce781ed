"""``sags-brax render``: film a trained agent's rollouts to a video (see sags_brax.render)."""

from __future__ import annotations

import argparse
import json
import os
import sys

EPILOG = """what is filmed (any mix; each gives one rollout, tiled or in sequence):
  --skill W        a skill w = A * C, comma separated, one entry per skill (repeatable;
                   several in one value separated by ';' or spaces); L1-normalised
  --random N       N random skills (C uniform +-1, A as in training); the default
                   when nothing else is asked for is --random 4
  --goal x,y       plan zero-shot to a goal in [-1, 1]^2 (repeatable)
  --waypoints ...  plan through "x,y x,y ..." in order (repeatable)

examples:
  sags-brax render --run runs/a8 --out skills.mp4 --random 9
  sags-brax render --run runs/a8 --out goal.mp4 --goal 0.5,-0.3 --camera angled
  sags-brax render --run runs/a8 --out tour.mp4 --waypoints "0.5,0.5 -0.5,0.5 0,-0.6"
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
                   help="a goal to plan to (repeatable)")
    r.add_argument("--waypoints", action="append", default=[], metavar='"X,Y X,Y ..."',
                   help="waypoints to plan through in order (repeatable)")
    r.add_argument("--start", help="x,y[,heading] to start from (default the origin, "
                   "heading 0)")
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
    r.add_argument("--fps", type=float, default=20.0, help="video frames per second; 20 = "
                   "real time for the planar body's 0.05 s step (default 20)")
    r.add_argument("--camera", help="camera: top (default) or angled")
    r.add_argument("--seed", type=int, default=0, help="random seed of skills and acting")
    r.add_argument("--alpha", type=float, default=0.01, help="acting temperature (0: "
                   "greedy; default 0.01)")
    r.add_argument("--radius", type=float, default=0.05, help="arrival radius of goals and "
                   "waypoints (default 0.05)")
    r.add_argument("--rule", default="direction", help="attention rule for planning: "
                   "direction, paper, argmax")
    r.add_argument("--no-trail", action="store_true", help="do not draw the path")
    r.add_argument("--full", action="store_true", help="film planned rollouts for all "
                   "--steps, not only until half a second after arrival")


def _skills(texts: list[str]) -> list[list[float]]:
    from sags_brax.cli import parse_vector

    out = []
    for text in texts:
        for item in text.replace(";", " ").split():
            out.append(parse_vector(item, "skill"))
    return out


def run(args) -> int:
    from sags_brax.cli import UsageError, parse_vector, parse_waypoints, parse_xy

    skills = _skills(args.skill)
    goals = [parse_xy(g) for g in args.goal]
    routes = [parse_waypoints(w) for w in args.waypoints]
    start = parse_vector(args.start, "start") if args.start else None
    random = args.random
    if random is None:
        random = 0 if (skills or goals or routes) else 4
    if random < 0:
        raise UsageError(f"--random must be >= 0, got {random}")
    out = args.out or os.path.join(args.run, "render.mp4")

    from sags_brax import render

    for g in goals:
        render.check_points(g, "goal")
    for w in routes:
        render.check_points(w, "waypoint")
    render.check_size(args.width, args.height, args.fps)
    if os.path.splitext(out)[1].lower() not in render.CODECS:
        raise UsageError(f"--out {out!r}: the video must end in {' or '.join(render.CODECS)}")
    render.gl_backend()  # fail on missing GL before loading and compiling anything

    from sags_brax.agent import load

    agent = load(args.run)
    res = render.render_agent(
        agent, out, skills=skills or None, random=random, goal=goals or None,
        waypoints=routes or None, steps=args.steps, alpha=args.alpha, seed=args.seed,
        start=start, radius=args.radius, rule=args.rule, stop_at_arrival=not args.full,
        width=args.width, height=args.height, fps=args.fps, camera=args.camera,
        layout=args.layout, cols=args.cols, trail=not args.no_trail)
    n = len(res["clips"])
    print(f"rendered {res['frames']} frames of {res['width']}x{res['height']} ({n} "
          f"rollout{'' if n == 1 else 's'}, {args.layout}) at {res['fps_render']:.0f} "
          f"frames/s with MUJOCO_GL={res['backend']}; wrote {res['path']}", file=sys.stderr)
    print(json.dumps({k: (round(v, 3) if isinstance(v, float) else v)
                      for k, v in res.items()}))
    return 0
