"""``sags-brax``: train, eval, plan (and render, figures, reproduce) from the shell.

Every error a user can cause (an ``InputError``, see ``sags_brax.errors``) is printed as
one line, ``sags-brax: error: ...``, with exit code 2 and no traceback; anything else is a
bug and surfaces with its traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

import jax
import numpy as np

from sags_brax import parallel
from sags_brax.agent import load
from sags_brax.commands import compare, figures, render, reproduce
from sags_brax.commands.args import (
    UsageError,
    check_count,
    check_number,
    check_rule,
    parse_point,
    parse_vector,
    parse_waypoints,
    split_cores,
)
from sags_brax.config import Config, load_json, parse_override
from sags_brax.errors import InputError
from sags_brax.evaluation import evaluate
from sags_brax.fileio import atomic_write, write_json
from sags_brax.hooks import DivergenceError
from sags_brax.planning import ON_ARRIVAL
from sags_brax.programs import enable_cache
from sags_brax.runner import train
from sags_brax.sweep import SUMMARY_KEYS, members, parse_grid, sweep

COMMANDS = {"render": render, "figures": figures, "reproduce": reproduce, "compare": compare}

VALUE_FLAGS = ("--goal", "--waypoints", "--skill", "--start")
# train flags that choose the config: a resumed run keeps the config saved in its directory
CONFIG_FLAGS = (("set", "--set"), ("config", "--config"), ("env", "--env"),
                ("method", "--method"), ("skills", "--skills"), ("seed", "--seed"),
                ("seeds", "--seeds"), ("grid", "--grid"), ("preset", "--preset"))


def _config_epilog() -> str:
    lines = ["config fields (set with --set key=value or --config file.json):"]
    for f in dataclasses.fields(Config):
        if f.name == "version":
            continue
        default = "unset" if f.default is None else repr(f.default)
        lines.append(f"  {f.name:<20} default {default:<10} {f.metadata['help']}")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sags-brax", description="SAGS skill discovery on "
                                "Brax/MJX: train, evaluate, plan, render.")
    p.add_argument("--no-compile-cache", action="store_true", help="do not use JAX's "
                   "persistent compilation cache (default: on, in ~/.cache/sags_brax/jax "
                   "or $SAGS_BRAX_CACHE; SAGS_BRAX_COMPILE_CACHE=0 also turns it off)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    t = sub.add_parser("train", help="train SAGS skills", epilog=_config_epilog(),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    t.add_argument("--env", help="environment (default amoeba)")
    t.add_argument("--method", help="skill-discovery method: sags (default), diayn or metra")
    t.add_argument("--skills", type=int, help="number of skills (default 8)")
    t.add_argument("--seed", type=int, help="random seed (default 0)")
    t.add_argument("--iterations", type=int, help="training iterations")
    t.add_argument("--out", help="run directory to write (default runs/<env>-n<skills>-s<seed>)")
    t.add_argument("--config", help="JSON file of config fields")
    t.add_argument("--preset", help="the env's config for other hardware, over its "
                   "defaults and under --config and --set: gpu (Brax's suite; "
                   "sags_brax.envs.EnvInfo.presets)")
    t.add_argument("--max-minutes", type=float, metavar="M", help="stop training after M "
                   "minutes (a wall-time budget; the iterations stay the ceiling)")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config field (repeatable)")
    t.add_argument("--resume", metavar="RUN", help="continue the run in RUN from its last "
                   "checkpoint")
    t.add_argument("--force", action="store_true", help="overwrite an existing run directory")
    t.add_argument("--no-eval", action="store_true", help="skip the final evaluation")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.add_argument("--devices", type=int, help="split the work over this many devices "
                   "(data parallel; a sweep's members). On CPU the command makes one XLA "
                   "host device a core (XLA_FLAGS=--xla_force_host_platform_device_count=N "
                   "sets another count); default: 1 for a run, as many as divide the "
                   "members for a sweep, every process's devices with --coordinator")
    t.add_argument("--coordinator", metavar="HOST:PORT", help="join a multi-process job "
                   "(jax.distributed): the address of process 0")
    t.add_argument("--num-processes", type=int, default=1, help="processes in the job")
    t.add_argument("--process-id", type=int, default=0, help="this process's index; 0 "
                   "writes the run directory")
    t.add_argument("--coordinator-timeout", type=int, default=60, metavar="S",
                   help="seconds to wait for every process to join (default 60)")
    t.add_argument("--seeds", type=int, help="train this many seeds (from --seed) together "
                   "in one compiled program; OUT gets one run directory each and a summary")
    t.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="sweep a field over values, with every seed, in the same program "
                   "(repeatable; fields: lr, encoder_lr, alpha, lambda_l, reward_scale)")

    e = sub.add_parser("eval", help="evaluate a run: log_q, coverage, goal reaching")
    e.add_argument("--run", required=True)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--on-arrival", choices=ON_ARRIVAL, default=None,
                   help="after arrival the planner plans on to the goal (plan, the env's "
                   "protocol default) or, as Algorithm 2's while-not-arrived, rests while "
                   "within the radius (stop)")
    e.add_argument("--approach", type=float, default=None, metavar="G",
                   help="rest on the way in whenever the last step moved more than G times "
                   "the distance left (0: off; default the env's protocol: 0.25 for the "
                   "reacher, else 0)")
    e.add_argument("--out", help="JSON file to write (default RUN/eval_seed<S>.json)")

    pl = sub.add_parser("plan", help="steer a trained agent zero-shot to a goal or waypoints")
    pl.add_argument("--run", required=True)
    g = pl.add_mutually_exclusive_group(required=True)
    g.add_argument("--goal", help="a point of the env's position plane: x,y (in [-1, 1]^2 "
                   "for Amoeba and planar; x for halfcheetah)")
    g.add_argument("--waypoints", help='"x,y x,y ..."')
    pl.add_argument("--start", help="x,y[,heading] for the arena bodies, the position for "
                    "the suite (default the origin)")
    pl.add_argument("--max-steps", type=int, default=400)
    pl.add_argument("--radius", type=float, default=None, help="arrival radius (default "
                    "the env's: 0.05 for Amoeba, 1 for the suite)")
    pl.add_argument("--alpha", type=float, default=None, help="acting temperature (0: "
                    "greedy; default the env's protocol: 0.01 for amoeba and planar, 0 for "
                    "the suite, 1 for the reacher)")
    pl.add_argument("--rule", default="direction", help="attention rule: direction, paper, "
                    "argmax")
    pl.add_argument("--on-arrival", choices=ON_ARRIVAL, default=None,
                    help="after the last waypoint: plan on to it (plan) or, as Algorithm 2's "
                    "while-not-arrived, give the env's rest action while within the radius "
                    "(stop); default the env's protocol (stop for the reacher, else plan)")
    pl.add_argument("--approach", type=float, default=None, metavar="G",
                    help="rest on the way in whenever the last step moved more than G times "
                    "the distance left (0: off; default the env's protocol)")
    pl.add_argument("--seed", type=int, default=0)
    pl.add_argument("--out", help="write the trajectory to this JSON file")

    for command in COMMANDS.values():
        command.add_parser(sub)
    return p


def cmd_train(args) -> int:
    if not args.coordinator:
        # one XLA host device a core: a sweep splits its members over them (a single run
        # uses one unless --devices asks for more)
        split_cores()
    if args.devices is not None:
        check_count("--devices", args.devices)
    if args.coordinator:
        check_count("--coordinator-timeout", args.coordinator_timeout)
        parallel.initialize(args.coordinator, args.num_processes, args.process_id,
                            timeout=args.coordinator_timeout)
    elif args.num_processes != 1 or args.process_id != 0:
        raise UsageError("--num-processes and --process-id need --coordinator HOST:PORT")

    if args.resume:
        if args.out and os.path.abspath(args.out) != os.path.abspath(args.resume):
            raise UsageError("--resume takes the run directory; do not pass a different --out")
        for attr, flag in CONFIG_FLAGS:
            if getattr(args, attr) not in (None, []):
                raise UsageError(f"{flag} cannot be used with --resume: a resumed run keeps "
                                 f"the config saved in {args.resume} (only --iterations may "
                                 "change, to extend it)")
        agent = train(None, args.resume, resume=True, progress=not args.quiet,
                      evaluate_at_end=not args.no_eval, iterations=args.iterations,
                      devices=args.devices, max_seconds=_max_seconds(args))
        _print_eval(agent.eval)
        return 0
    fields = load_json(args.config) if args.config else {}
    if not isinstance(fields, dict):
        raise UsageError(f"config file {args.config!r} must hold a JSON object")
    for text in args.set:
        k, v = parse_override(text)
        fields[k] = v
    for k in ("env", "method", "skills", "seed", "iterations"):
        if getattr(args, k) is not None:
            fields[k] = getattr(args, k)
    config = Config.for_env(fields.pop("env", "amoeba"), preset=args.preset, **fields)
    max_seconds = _max_seconds(args)
    if args.seeds is not None or args.grid:
        if args.max_minutes is not None:
            raise UsageError("--max-minutes is for one run, not with --seeds or --grid")
        return _train_sweep(args, config)
    out = args.out or os.path.join("runs", f"{_run_stem(config)}-s{config.seed}")
    agent = train(config, out, force=args.force, progress=not args.quiet,
                  evaluate_at_end=not args.no_eval, devices=args.devices,
                  max_seconds=max_seconds)
    if args.process_id:
        return 0  # process 0 writes and reports
    print(f"run written to {out}", file=sys.stderr)
    _print_eval(agent.eval)
    return 0


def _max_seconds(args) -> float | None:
    if args.max_minutes is None:
        return None
    if not 0 < args.max_minutes < float("inf"):
        raise UsageError(f"--max-minutes must be a positive number, got {args.max_minutes:g}")
    return 60.0 * args.max_minutes


def _train_sweep(args, config) -> int:
    grid = parse_grid(args.grid)
    seeds = 1 if args.seeds is None else args.seeds
    mem = members(config, seeds, grid)  # every check before anything is written
    devices = args.devices
    if devices is None and not args.coordinator:
        # the members split over as many devices (cores) as divide their number
        devices = max(d for d in range(1, jax.device_count() + 1) if len(mem) % d == 0)
    out = args.out or os.path.join("runs", f"{_run_stem(config)}-sweep")
    names, agents = sweep(config, out, seeds=seeds, grid=grid, force=args.force,
                          progress=not args.quiet, evaluate_at_end=not args.no_eval,
                          devices=devices)
    if args.process_id:
        return 0
    print(f"{len(names)} runs written under {out} (summary: {out}/summary.md)",
          file=sys.stderr)
    for name, agent in zip(names, agents, strict=True):
        ev = agent.eval or {}
        row = {"member": name, **{k: ev.get(k) for k in SUMMARY_KEYS}}
        if agent.error:
            row["error"] = agent.error
        print(json.dumps(row))
    return 0


def _run_stem(config) -> str:
    """``amoeba-n8`` (SAGS) or ``amoeba-diayn-n8``: the start of a default run directory."""
    method = "" if config.method == "sags" else f"-{config.method}"
    return f"{config.env}{method}-n{config.skills}"


def _print_eval(ev) -> None:
    if ev:
        print(json.dumps({k: v for k, v in ev.items() if k != "protocol"}))


def cmd_eval(args) -> int:
    if args.approach is not None:
        check_number("--approach", args.approach)
    agent = load(args.run)
    changes = {k: v for k, v in (("on_arrival", args.on_arrival),
                                 ("approach", args.approach)) if v is not None}
    protocol = agent.spec.protocol.replace(**changes) if changes else None
    ev = evaluate(agent, seed=args.seed, protocol=protocol)
    out = args.out or os.path.join(args.run, f"eval_seed{args.seed}.json")
    write_json(out, ev)
    _print_eval(ev)
    return 0


def cmd_plan(args) -> int:
    # every check of the flags before anything is loaded or compiled
    check_count("--max-steps", args.max_steps)
    if args.alpha is not None:
        check_number("--alpha", args.alpha)
    if args.radius is not None:
        check_number("--radius", args.radius, positive=True)
    if args.approach is not None:
        check_number("--approach", args.approach)
    check_rule(args.rule)
    wps = [parse_point(args.goal)] if args.goal else parse_waypoints(args.waypoints)
    start = parse_vector(args.start, "start") if args.start else None
    agent = load(args.run)
    agent.spec.check_points(wps, "goal" if args.goal else "waypoint")
    radius = agent.spec.protocol.radius if args.radius is None else args.radius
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


def _join_value_flags(argv: list[str]) -> list[str]:
    """``--goal -0.5,0.3`` -> ``--goal=-0.5,0.3``: argparse would read the value as a flag."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in VALUE_FLAGS and i + 1 < len(argv):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    argv = _join_value_flags(list(sys.argv[1:] if argv is None else argv))
    no_cache = "--no-compile-cache" in argv  # accepted before or after the command
    argv = [a for a in argv if a != "--no-compile-cache"]
    args = build_parser().parse_args(argv)
    if not no_cache:
        enable_cache()

    handlers = {"train": cmd_train, "eval": cmd_eval, "plan": cmd_plan}
    try:
        if args.command in handlers:
            return handlers[args.command](args)
        return COMMANDS[args.command].run(args)
    except InputError as e:  # bad user input only: any other ValueError is a bug
        print(f"sags-brax: error: {e}", file=sys.stderr)
        return 2
    except DivergenceError as e:
        print(f"sags-brax: error: {e} (last good checkpoint kept)", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"sags-brax: error: {e.strerror or e}: {e.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("sags-brax: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
