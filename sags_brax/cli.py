"""``sags-brax``: train, eval, plan (and render, figures, reproduce) from the shell.

Every error a user can cause is printed as one line, ``sags-brax: error: ...``, with a
non-zero exit; no traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

VALUE_FLAGS = ("--goal", "--waypoints", "--skill", "--start")


class UsageError(ValueError):
    pass


def parse_xy(text: str, what: str = "goal"):
    parts = text.replace(" ", "").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = (float(p) for p in parts)
    except ValueError:
        raise UsageError(f"malformed {what} {text!r}: expected x,y (two numbers, e.g. "
                         "0.5,-0.3)") from None
    return [x, y]


def parse_waypoints(text: str):
    items = text.replace(";", " ").split()
    if not items:
        raise UsageError(f"malformed waypoints {text!r}: expected \"x,y x,y ...\"")
    return [parse_xy(t, "waypoint") for t in items]


def parse_vector(text: str, what: str):
    try:
        return [float(p) for p in text.replace(" ", "").split(",")]
    except ValueError:
        raise UsageError(f"malformed {what} {text!r}: expected comma-separated numbers") \
            from None


def _config_epilog() -> str:
    from sags_brax.config import Config

    lines = ["config fields (set with --set key=value or --config file.json):"]
    for f in dataclasses.fields(Config):
        if f.name == "version":
            continue
        lines.append(f"  {f.name:<20} default {f.default!r:<10} {f.metadata['help']}")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sags-brax", description="SAGS skill discovery on "
                                "Brax/MJX: train, evaluate, plan, render.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    t = sub.add_parser("train", help="train SAGS skills", epilog=_config_epilog(),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    t.add_argument("--env", help="environment (default amoeba)")
    t.add_argument("--skills", type=int, help="number of skills (default 8)")
    t.add_argument("--seed", type=int, help="random seed (default 0)")
    t.add_argument("--iterations", type=int, help="training iterations")
    t.add_argument("--out", help="run directory to write (default runs/<env>-n<skills>-s<seed>)")
    t.add_argument("--config", help="JSON file of config fields")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config field (repeatable)")
    t.add_argument("--resume", metavar="RUN", help="continue the run in RUN from its last "
                   "checkpoint")
    t.add_argument("--force", action="store_true", help="overwrite an existing run directory")
    t.add_argument("--no-eval", action="store_true", help="skip the final evaluation")
    t.add_argument("--quiet", action="store_true", help="no progress bar")

    e = sub.add_parser("eval", help="evaluate a run: log_q, coverage, goal reaching")
    e.add_argument("--run", required=True)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--out", help="JSON file to write (default RUN/eval_seed<S>.json)")

    pl = sub.add_parser("plan", help="steer a trained agent zero-shot to a goal or waypoints")
    pl.add_argument("--run", required=True)
    g = pl.add_mutually_exclusive_group(required=True)
    g.add_argument("--goal", help="x,y in [-1, 1]^2")
    g.add_argument("--waypoints", help='"x,y x,y ..."')
    pl.add_argument("--start", help="x,y[,heading] (default the origin, heading 0)")
    pl.add_argument("--max-steps", type=int, default=400)
    pl.add_argument("--radius", type=float, default=0.05)
    pl.add_argument("--alpha", type=float, default=0.01, help="acting temperature (0: greedy)")
    pl.add_argument("--rule", default="direction", help="attention rule: direction, paper, "
                    "argmax")
    pl.add_argument("--seed", type=int, default=0)
    pl.add_argument("--out", help="write the trajectory to this JSON file")

    for name in ("render", "figures", "reproduce"):
        mod = _optional_command(name)
        if mod is not None:
            mod.add_parser(sub)
    return p


def _optional_command(name: str):
    import importlib

    try:
        return importlib.import_module(f"sags_brax.commands.{name}")
    except ModuleNotFoundError:
        return None


def cmd_train(args) -> int:
    from sags_brax.config import Config, from_dict, load_json, parse_override
    from sags_brax.runner import train

    if args.resume:
        if args.out and os.path.abspath(args.out) != os.path.abspath(args.resume):
            raise UsageError("--resume takes the run directory; do not pass a different --out")
        agent = train(None, args.resume, resume=True, progress=not args.quiet,
                      evaluate_at_end=not args.no_eval)
        _print_eval(agent.eval)
        return 0
    fields = load_json(args.config) if args.config else {}
    if not isinstance(fields, dict):
        raise UsageError(f"config file {args.config!r} must hold a JSON object")
    for text in args.set:
        k, v = parse_override(text)
        fields[k] = v
    for k in ("env", "skills", "seed", "iterations"):
        if getattr(args, k) is not None:
            fields[k] = getattr(args, k)
    config = from_dict({**Config().to_dict(), **fields})
    out = args.out or os.path.join("runs", f"{config.env}-n{config.skills}-s{config.seed}")
    agent = train(config, out, force=args.force, progress=not args.quiet,
                  evaluate_at_end=not args.no_eval)
    print(f"run written to {out}", file=sys.stderr)
    _print_eval(agent.eval)
    return 0


def _print_eval(ev) -> None:
    if ev:
        print(json.dumps({k: v for k, v in ev.items() if k != "protocol"}))


def cmd_eval(args) -> int:
    from sags_brax.agent import load
    from sags_brax.checkpoint import atomic_write
    from sags_brax.evaluation import evaluate

    agent = load(args.run)
    ev = evaluate(agent, seed=args.seed)
    out = args.out or os.path.join(args.run, f"eval_seed{args.seed}.json")
    atomic_write(out, json.dumps(ev, indent=2).encode())
    _print_eval(ev)
    return 0


def cmd_plan(args) -> int:
    import jax
    import numpy as np

    from sags_brax.agent import load

    wps = [parse_xy(args.goal)] if args.goal else parse_waypoints(args.waypoints)
    start = parse_vector(args.start, "start") if args.start else None
    agent = load(args.run)
    obs, arrived = agent.follow(wps, max_steps=args.max_steps, radius=args.radius,
                                key=jax.random.PRNGKey(args.seed), alpha=args.alpha,
                                rule=args.rule, start=start)
    obs = np.asarray(obs)
    d = np.linalg.norm(obs[:, None, :2] - np.asarray(wps)[None], axis=-1)
    res = {"arrived": arrived, "final_xy": obs[-1, :2].round(4).tolist(),
           "final_distance": float(d[-1, -1]), "steps": int(obs.shape[0] - 1)}
    if len(wps) == 1:
        hits = np.nonzero(d[:, 0] < args.radius)[0]
        res["first_arrival_step"] = int(hits[0]) if hits.size else None
    print(json.dumps(res))
    if args.out:
        from sags_brax.checkpoint import atomic_write

        atomic_write(args.out, json.dumps({**res, "waypoints": wps,
                                           "xy": obs[:, :2].tolist()}).encode())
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
    args = build_parser().parse_args(argv)
    from sags_brax.agent import RunError
    from sags_brax.checkpoint import CheckpointError
    from sags_brax.config import ConfigError
    from sags_brax.runner import DivergenceError, RunDirError

    handlers = {"train": cmd_train, "eval": cmd_eval, "plan": cmd_plan}
    try:
        if args.command in handlers:
            return handlers[args.command](args)
        return _optional_command(args.command).run(args)
    except (UsageError, ConfigError, RunError, RunDirError, CheckpointError) as e:
        print(f"sags-brax: error: {e}", file=sys.stderr)
        return 2
    except DivergenceError as e:
        print(f"sags-brax: error: {e} (last good checkpoint kept)", file=sys.stderr)
        return 1
    except ValueError as e:  # our own input checks (goal outside the arena, ...)
        print(f"sags-brax: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"sags-brax: error: {e.strerror or e}: {e.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("sags-brax: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
