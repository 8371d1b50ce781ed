"""``sags-brax compare --env amoeba``: SAGS, DIAYN and METRA trained and evaluated alike.

Trains every method (``--methods``, default all three) on one env with the same config but
for the method, the same env-step budget and ``--seeds`` seeds (each method's seeds in one
program), evaluates every run with the same protocol, and writes a table per env to
``--report`` (default results/COMPARE.md; with compare.json and figures/compare_<env>.png
beside it; other envs already there are kept). Run directories go under
``--out``/<env>/<method>/. Each method's record keeps this command line, the commit, the
date, the core count, the JAX devices and the eval seeds (``provenance``); COMPARE.md
opens with them. See sags_brax/compare.py.
"""

from __future__ import annotations

import argparse
import json
import sys

from sags_brax.commands.args import UsageError, check_count
from sags_brax.commands.figures import parse_list
from sags_brax.compare import compare
from sags_brax.config import parse_override
from sags_brax.methods import METHODS
from sags_brax.provenance import command_line


def add_parser(sub) -> None:
    p = sub.add_parser("compare", help="train and evaluate SAGS, DIAYN and METRA alike on "
                       "one env", description=__doc__.split("\n\n", 1)[1],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="amoeba", help="environment (default amoeba)")
    p.add_argument("--methods", default=",".join(METHODS),
                   help=f"comma-separated methods (default {','.join(METHODS)})")
    p.add_argument("--seeds", type=int, default=3, help="seeds per method (default 3)")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--iterations", type=int, help="training iterations (default: the env's)")
    p.add_argument("--skills", type=int, help="skills (DIAYN's K, METRA's dimension; "
                   "default: the env's)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a config field for every method (repeatable)")
    p.add_argument("--eval-seed", type=int, default=0, help="seed of the eval's goals and "
                   "skills (default 0)")
    p.add_argument("--out", default="runs/compare", help="folder of the run directories "
                   "(default runs/compare)")
    p.add_argument("--report", default="results/COMPARE.md", help="the Markdown table to "
                   "write (default results/COMPARE.md)")
    p.add_argument("--note", help="a line on how the runs were made (e.g. what else shared "
                   "the machine), printed with their rows")
    p.add_argument("--force", action="store_true", help="overwrite existing comparison runs")
    p.add_argument("--quiet", action="store_true", help="no progress")


def run(args) -> int:
    methods = parse_list(args.methods, METHODS, "methods")
    check_count("--seeds", args.seeds)
    check_count("--eval-seed", args.eval_seed, lo=0)
    changes = dict(parse_override(t) for t in args.set)
    if "method" in changes or "env" in changes:
        raise UsageError("--set method / env: compare varies the method over --methods and "
                         "takes the env from --env")
    for k in ("iterations", "skills", "seed"):
        if getattr(args, k) is not None:
            changes[k] = getattr(args, k)
    res = compare(args.env, args.out, methods=methods, seeds=args.seeds, report=args.report,
                  eval_seed=args.eval_seed, force=args.force, progress=not args.quiet,
                  note=args.note, command=command_line(args), **changes)
    print(f"compared {', '.join(methods)} on {args.env}: {args.report}", file=sys.stderr)
    print(json.dumps({m: r["summary"] for m, r in res["methods"].items()}))
    return 0
