"""``sags-brax train``: train skills (one run, a sweep of seeds and grids, or a resumed
run), write the run directory with its provenance and print the final eval."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

import jax

from sags_brax import parallel
from sags_brax.commands.args import UsageError, check_count, print_eval, split_cores
from sags_brax.config import Config, load_json, parse_override
from sags_brax.provenance import command_line, provenance
from sags_brax.rundir import RunDir
from sags_brax.runner import train
from sags_brax.sweep import SUMMARY_KEYS, members, parse_grid, sweep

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


def add_parser(sub) -> None:
    t = sub.add_parser("train", help="train SAGS skills", epilog=_config_epilog(),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    t.add_argument("--env", help="environment (default amoeba)")
    t.add_argument("--method", help="skill-discovery method: sags (default), diayn or metra; "
                   "or a probe of the learner: oracle_direction, oracle_forward")
    t.add_argument("--skills", type=int, help="number of skills (default 8; 2 for Brax's suite)")
    t.add_argument("--seed", type=int, help="random seed (default 0)")
    t.add_argument("--iterations", type=int, help="training iterations")
    t.add_argument("--out", help="run directory to write (default runs/<env>-n<skills>-s<seed>)")
    t.add_argument("--config", help="JSON file of config fields")
    t.add_argument("--preset", help="the env's config for other hardware, over its "
                   "defaults and under --config and --set: gpu (Brax's suite; "
                   "sags_brax.envs.EnvInfo.presets)")
    t.add_argument("--max-minutes", type=float, metavar="M", help="stop training after M "
                   "minutes of this process (a wall-time budget in place of the config's "
                   "max_minutes: 30 for Brax's suite; the iterations stay the ceiling)")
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


def run(args) -> int:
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
                                 f"the config saved in {args.resume} (only --iterations, to "
                                 "extend it, and --max-minutes may change)")
        prov = provenance(command_line(args))  # the commit and date it starts from
        agent = train(None, args.resume, resume=True, progress=not args.quiet,
                      evaluate_at_end=not args.no_eval, iterations=args.iterations,
                      devices=args.devices, max_seconds=_max_seconds(args))
        if not args.process_id:
            RunDir(args.resume).add_provenance(prov)
        print_eval(agent.eval)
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
    prov = provenance(command_line(args))
    agent = train(config, out, force=args.force, progress=not args.quiet,
                  evaluate_at_end=not args.no_eval, devices=args.devices,
                  max_seconds=max_seconds)
    if args.process_id:
        return 0  # process 0 writes and reports
    RunDir(out).add_provenance(prov)
    print(f"run written to {out}", file=sys.stderr)
    print_eval(agent.eval)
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
    prov = provenance(command_line(args))
    names, agents = sweep(config, out, seeds=seeds, grid=grid, force=args.force,
                          progress=not args.quiet, evaluate_at_end=not args.no_eval,
                          devices=devices)
    if args.process_id:
        return 0
    for name in names:
        RunDir(os.path.join(out, name)).add_provenance(prov)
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
