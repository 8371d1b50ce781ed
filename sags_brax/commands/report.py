"""``sags-brax report --run DIR [--run DIR ...] [--out FILE]``: one HTML page per run.

The page (``sags_brax.report``) shows what the run is (env, method, agent, skills, env
steps, training time, what stopped it, the config beyond the env's defaults, the command,
commit, date, cores and devices that made it), its eval against random actions and the
untrained agent with what each metric means on its env, its training curves, the paper's
figures that fit its env and its videos (one filmed with render's defaults where it has
none). It works offline from a file:// URL: pictures are embedded, videos are files beside
the page. Several --run give one table side by side, their eval rows and their curves
together. Default --out: RUN/report.html (several runs: report.html in their common folder).
"""

from __future__ import annotations

import argparse
import sys

from sags_brax.report import report


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="write one HTML page of a run (or several side by "
                       "side): what it is, its eval, curves, figures and videos",
                       description=__doc__.split("\n\n", 1)[1],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", action="append", required=True, metavar="DIR",
                   help="run directory written by `sags-brax train`, with its eval.json "
                   "(repeatable: several runs side by side)")
    p.add_argument("--out", metavar="FILE", help="the page to write, .html (default "
                   "RUN/report.html; several runs: report.html in their common folder)")
    p.add_argument("--no-figures", action="store_true", help="leave out the paper's figures "
                   "(drawing those not in RUN/figs/ compiles rollouts)")
    p.add_argument("--no-video", action="store_true", help="do not film a video where the "
                   "run has none")
    p.add_argument("--seed", type=int, default=0, help="random seed of the figures' "
                   "rollouts (default 0)")


def run(args) -> int:
    path = report(args.run, args.out, figures=not args.no_figures,
                  video=not args.no_video, seed=args.seed,
                  note=lambda text: print(f"report: {text}", file=sys.stderr))
    print(path)
    return 0
