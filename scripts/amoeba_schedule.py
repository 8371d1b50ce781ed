"""How many iterations the Amoeba default needs: quality against iterations over many seeds.

    XLA_FLAGS=--xla_force_host_platform_device_count=2 \
    python scripts/amoeba_schedule.py [--seeds 8] [--skills 8] [--iterations 60]
        [--every 5] [--eval-seed 11] [--out runs/schedule]

Trains ``--seeds`` seeds of the default config together (``sags_brax.sweep``, one
program, split over the host devices), keeping a checkpoint every ``--every``
iterations, then evaluates each seed at each checkpoint on eval seed ``--eval-seed``
(goals other than the training seed's default eval) and prints, per iteration count,
the mean and worst of goal_hit, goal_end, goal_steps, coverage and waypoints, and how
many seeds meet the bar (issue #11: hit >= 0.98, end >= 0.95, steps <= 40, coverage
>= 0.75). With ``--eval-seeds K`` each checkpoint is evaluated on the K eval seeds from
``--eval-seed`` on, and the counts are of (training seed, eval seed) pairs: how often
a run meets the bar on someone else's goals, which one eval seed per run measures
coarsely.

It also runs the in-run stopping rule's validation eval (``sags_brax.stopping``, eval
seed = training seed + 2000) at each checkpoint and prints, per seed, where the rule
(``stop_every = --every``) would have stopped the run and whether the run met the bar on
the other goals there.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from sags_brax.stopping import BARS
from sags_brax.stopping import meets as meets_bar

BAR = BARS["amoeba"]


def meets(ev: dict) -> bool:
    return meets_bar(ev, BAR)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--seed", type=int, default=100, help="first training seed")
    p.add_argument("--skills", type=int, default=8)
    p.add_argument("--iterations", type=int, default=60)
    p.add_argument("--every", type=int, default=5)
    p.add_argument("--eval-seed", type=int, default=11)
    p.add_argument("--eval-seeds", type=int, default=1,
                   help="evaluate each checkpoint on this many eval seeds from --eval-seed")
    p.add_argument("--out", default="runs/schedule")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args()
    if args.eval_seeds < 1:
        raise SystemExit(f"--eval-seeds must be >= 1, got {args.eval_seeds}")

    import sags_brax
    from sags_brax.agent import Agent
    from sags_brax.config import parse_override
    from sags_brax.rundir import RunDir

    over = dict(parse_override(t) for t in args.set)
    cfg = sags_brax.Config.for_env("amoeba", skills=args.skills, seed=args.seed,
                                   iterations=args.iterations, checkpoint_every=args.every,
                                   keep_checkpoints=1000, **{"stop_every": 0, **over})
    import jax

    devices = max(d for d in range(1, jax.device_count() + 1) if args.seeds % d == 0)
    names, agents = sags_brax.sweep(cfg, args.out, seeds=args.seeds, force=True,
                                    evaluate_at_end=False, devices=devices)
    from sags_brax.stopping import checks_at, validate

    rows: dict[int, list[dict]] = {}
    stops = []
    for name in names:
        run = RunDir(os.path.join(args.out, name))
        mcfg = run.config()
        stop = None
        for it, ck in run.checkpoints():  # in iteration order
            ag = Agent(mcfg, *run.load_params(mcfg, agents[0].env, ck))
            evs = [sags_brax.evaluate(ag, seed=args.eval_seed + j, chance=False)
                   for j in range(args.eval_seeds)]
            val = validate(ag)
            for ev in evs:
                ev["validation"] = val
            rows.setdefault(it, []).extend(evs)
            if stop is None and ((checks_at(mcfg.replace(stop_every=args.every), it)
                                  and val["passed"])
                                 or it == args.iterations):
                stop = (it, evs)
        stops.append((name, *stop))
    keys = ("goal_hit", "goal_end", "goal_steps", "coverage", "waypoint_done")
    which = (f"eval seed {args.eval_seed}" if args.eval_seeds == 1 else
             f"eval seeds {args.eval_seed} to {args.eval_seed + args.eval_seeds - 1}")
    unit = "seeds" if args.eval_seeds == 1 else "(seed, eval seed) pairs"
    print(f"{args.seeds} seeds from {args.seed}, {args.skills} skills, {which}; mean "
          f"(worst) per iteration count")
    print("| iterations | " + " | ".join(keys) + f" | {unit} at the bar |")
    print("|---" * (len(keys) + 2) + "|")
    table = {}
    for it in sorted(rows):
        evs = rows[it]
        cells = []
        for k in keys:
            v = np.array([e[k] for e in evs])
            worst = v.max() if k == "goal_steps" else v.min()
            cells.append(f"{v.mean():.3g} ({worst:.3g})")
        ok = sum(meets(e) for e in evs)
        table[it] = {"bar": ok, **{k: [e[k] for e in evs] for k in keys},
                     "validation": [e["validation"] for e in evs]}
        print(f"| {it} | " + " | ".join(cells) + f" | {ok}/{len(evs)} |")
    print(f"\nthe stopping rule (checked every {args.every} iterations, ceiling "
          f"{args.iterations}): where each seed stops, and its eval on {which} there"
          + ("" if args.eval_seeds == 1 else " (mean, worst; at the bar: how many)"))
    print("| seed | stops at | goal_hit | goal_end | goal_steps | coverage | at the bar |")
    print("|---|---|---|---|---|---|---|")

    def cell(evs, k):
        v = [e[k] for e in evs]
        if len(v) == 1:
            return f"{v[0]:.3g}"
        return f"{np.mean(v):.3g} ({max(v) if k == 'goal_steps' else min(v):.3g})"

    for name, it, evs in stops:
        ok = sum(meets(e) for e in evs)
        at = ("yes" if ok else "no") if len(evs) == 1 else f"{ok}/{len(evs)}"
        print(f"| {name} | {it} | " + " | ".join(cell(evs, k) for k in keys[:4]) + f" | {at} |")
    its = [s[1] for s in stops]
    ok = sum(meets(e) for s in stops for e in s[2])
    print(f"mean stop {np.mean(its):.1f} iterations (min {min(its)}, max {max(its)}); "
          f"{ok}/{len(stops) * args.eval_seeds} {unit} at the bar where they stop")
    table["stops"] = {name: {"iteration": it, "bar": [meets(e) for e in evs]}
                      for name, it, evs in stops}
    with open(os.path.join(args.out, "schedule.json"), "w") as fh:
        json.dump(table, fh, indent=1)


if __name__ == "__main__":
    main()
