"""``sags-brax figures --run DIR [--run DIR ...] --out figs/``: the paper's figures.

For each run: latent fields (Fig. 1 at n = 2, Fig. 8 otherwise), chosen skills' paths
(Fig. 2), attention interpolation (Fig. 3 at n = 2, Fig. 5 otherwise), 64 random skills
(Fig. 4), planning to targets (Fig. 6) and along waypoints (Fig. 7), and the training
curves from ``metrics.jsonl``; files ``fig<k>_<what>_n<skills>.{png,pdf}``. With
``--measure``, also the skill-geometry numbers (gradient angles, near-duplicate skills,
composition) in ``geometry_n<skills>.json``. Figures are drawn in the env's position
plane (x against time for 1-D ones such as halfcheetah); the latent fields and the
geometry need a 2-D position in the encoder's features and planning a position to plan
to: runs without are skipped for those with a one-line note.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from sags_brax.agent import load
from sags_brax.commands.args import UsageError
from sags_brax.composition import skill_geometry
from sags_brax.fileio import atomic_write
from sags_brax.viz import FIGURE_KINDS, paper_figures

ALLOWED_FORMATS = ("png", "pdf", "svg")


def add_parser(sub) -> None:
    p = sub.add_parser("figures", help="draw the paper's figures (Figs. 1-8) and training "
                       "curves for trained runs", description=__doc__.split("\n\n", 1)[1],
                       formatter_class=_raw())
    p.add_argument("--run", action="append", required=True, metavar="DIR",
                   help="run directory written by `sags-brax train` (repeatable: e.g. an "
                   "n = 2 and an n = 8 run)")
    p.add_argument("--out", default="figs", help="folder for the figures (default figs/)")
    p.add_argument("--formats", default="png,pdf", help="comma-separated file formats "
                   f"({', '.join(ALLOWED_FORMATS)}; default png,pdf)")
    p.add_argument("--dpi", type=int, default=100, help="PNG resolution (default 100)")
    p.add_argument("--only", help="comma-separated figure kinds to draw; allowed: "
                   + ", ".join(FIGURE_KINDS))
    p.add_argument("--seed", type=int, default=0, help="random seed for the rollouts")
    p.add_argument("--measure", action="store_true", help="also write the skill-geometry "
                   "measurements to OUT/geometry_n<skills>.json")


def _raw():
    return argparse.RawDescriptionHelpFormatter


def parse_list(text: str, allowed, what: str) -> tuple[str, ...]:
    items = tuple(t for t in text.replace(" ", "").split(",") if t)
    bad = [t for t in items if t not in allowed]
    if bad or not items:
        raise UsageError(f"unknown {what} {', '.join(bad) or repr(text)}; allowed: "
                         f"{', '.join(allowed)}")
    return items


def run(args) -> int:
    formats = parse_list(args.formats, ALLOWED_FORMATS, "format")
    kinds = parse_list(args.only, FIGURE_KINDS, "figure kind") if args.only else FIGURE_KINDS
    if args.dpi < 10 or args.dpi > 1200:
        raise UsageError(f"--dpi {args.dpi} is out of range; allowed: 10 to 1200")
    agents = [(d, load(d)) for d in args.run]  # fail on a bad run before drawing anything
    counts: dict[int, int] = {}
    for _, a in agents:
        counts[a.skills] = counts.get(a.skills, 0) + 1
    for run_dir, agent in agents:
        out = args.out
        if counts[agent.skills] > 1:  # two runs with the same n: one folder each
            out = os.path.join(out, os.path.basename(os.path.normpath(run_dir)))
        metrics = run_dir if os.path.isfile(os.path.join(run_dir, "metrics.jsonl")) else None
        print(f"figures for {run_dir} (n = {agent.skills}) -> {out}", file=sys.stderr)
        written = paper_figures(agent, out, metrics=metrics, kinds=kinds, seed=args.seed,
                                formats=formats, dpi=args.dpi,
                                progress=lambda k: print(f"  {k}", file=sys.stderr),
                                note=lambda m: print(f"  {m}", file=sys.stderr))
        for paths in written.values():
            for p in paths:
                print(p)
        if args.measure:
            geo = skill_geometry(agent)
            if "note" in geo:  # no 2-D position in the features: nothing to measure
                print(f"  {geo['note']}", file=sys.stderr)
            path = os.path.join(out, f"geometry_n{agent.skills}.json")
            atomic_write(path, json.dumps(geo, indent=1).encode())
            print(path)
    return 0
