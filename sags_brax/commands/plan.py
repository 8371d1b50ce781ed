"""``sags-brax plan --run R --goal x,y`` (or ``--waypoints``): steer a trained agent
zero-shot (Algorithm 2) and print where it went."""

from __future__ import annotations

import json

import jax
import numpy as np

from sags_brax.agent import load
from sags_brax.commands.args import (
    add_arrival_flags,
    add_plan_flags,
    check_flags,
    parse_point,
    parse_vector,
    parse_waypoints,
)
from sags_brax.fileio import atomic_write
from sags_brax.planning import plan_settings


def add_parser(sub) -> None:
    pl = sub.add_parser("plan", help="steer a trained agent zero-shot to a goal or waypoints")
    pl.add_argument("--run", required=True)
    g = pl.add_mutually_exclusive_group(required=True)
    g.add_argument("--goal", help="a point of the env's position plane: x,y (in [-1, 1]^2 "
                   "for Amoeba and planar; x for halfcheetah)")
    g.add_argument("--waypoints", help='"x,y x,y ..."')
    pl.add_argument("--start", help="x,y[,heading] for the arena bodies, the position for "
                    "the suite (default the origin)")
    pl.add_argument("--max-steps", type=int, default=400)
    add_plan_flags(pl)
    add_arrival_flags(pl)
    pl.add_argument("--seed", type=int, default=0)
    pl.add_argument("--out", help="write the trajectory to this JSON file")


def run(args) -> int:
    # every check of the flags before anything is loaded or compiled
    check_flags(steps=("--max-steps", args.max_steps), alpha=("--alpha", args.alpha),
                radius=("--radius", args.radius), approach=("--approach", args.approach),
                rule=("--rule", args.rule))
    _plan_points(args)  # the syntax now; the number of entries once the env is known
    start = parse_vector(args.start, "start") if args.start else None
    agent = load(args.run)
    wps = _plan_points(args, agent.spec)
    agent.spec.check_points(wps, "goal" if args.goal else "waypoint")
    radius = plan_settings(agent.spec.protocol, args.radius).radius
    recs, arrived = agent.follow(wps, max_steps=args.max_steps, radius=radius,
                                 key=jax.random.PRNGKey(args.seed), alpha=args.alpha,
                                 rule=args.rule, start=start, on_arrival=args.on_arrival,
                                 approach=args.approach)
    pos = np.asarray(recs["pos"])  # the env's position plane
    d = np.linalg.norm(pos[:, None] - np.asarray(wps, np.float32)[None], axis=-1)
    res = {"arrived": arrived, "final_position": pos[-1].round(4).tolist(),
           "final_distance": float(d[-1, -1]), "steps": int(pos.shape[0] - 1),
           "radius": radius}
    if len(wps) == 1:
        hits = np.nonzero(d[:, 0] < radius)[0]
        res["first_arrival_step"] = int(hits[0]) if hits.size else None
    print(json.dumps(res))
    if args.out:
        atomic_write(args.out, json.dumps({**res, "waypoints": wps,
                                           "positions": pos.tolist()}).encode())
    return 0


def _plan_points(args, spec=None) -> list[list[float]]:
    """``plan``'s goal or waypoints, parsed as ``render`` parses them."""
    if args.goal:
        return [parse_point(args.goal, "goal", spec)]
    return parse_waypoints(args.waypoints, spec)
