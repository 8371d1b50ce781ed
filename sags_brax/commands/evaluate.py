"""``sags-brax eval --run R``: every metric of the env's eval protocol, with the chance
rows, as JSON (``sags_brax.evaluation``)."""

from __future__ import annotations

import os

from sags_brax.agent import load
from sags_brax.commands.args import add_arrival_flags, check_flags, print_eval
from sags_brax.evaluation import evaluate
from sags_brax.fileio import write_json


def add_parser(sub) -> None:
    e = sub.add_parser("eval", help="evaluate a run: log_q, coverage, goal reaching")
    e.add_argument("--run", required=True)
    e.add_argument("--seed", type=int, default=0)
    add_arrival_flags(e)
    e.add_argument("--out", help="JSON file to write (default RUN/eval_seed<S>.json)")


def run(args) -> int:
    check_flags(approach=("--approach", args.approach))
    agent = load(args.run)
    changes = {k: v for k, v in (("on_arrival", args.on_arrival),
                                 ("approach", args.approach)) if v is not None}
    protocol = agent.spec.protocol.replace(**changes) if changes else None
    ev = evaluate(agent, seed=args.seed, protocol=protocol)
    out = args.out or os.path.join(args.run, f"eval_seed{args.seed}.json")
    write_json(out, ev)
    print_eval(ev)
    return 0
