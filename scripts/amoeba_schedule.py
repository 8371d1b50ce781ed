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
>= 0.75).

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
    p.add_argument("--out", default="runs/schedule")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args()

    import sags_brax
    from sags_brax.agent import Agent
    from sags_brax.checkpoint import list_checkpoints, restore_params
    from sags_brax.config import parse_override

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
        run = os.path.join(args.out, name)
        mcfg = sags_brax.load(run).config
        stop = None
        for ck in list_checkpoints(run):  # in iteration order (zero-padded names)
            it = int(ck.rsplit("_", 1)[1].split(".")[0])
            pp, ep = restore_params(ck, mcfg)
            ag = Agent(mcfg, pp, ep)
            ev = sags_brax.evaluate(ag, seed=args.eval_seed, chance=False)
            val = validate(ag)
            ev["validation"] = val
            rows.setdefault(it, []).append(ev)
            if stop is None and ((checks_at("amoeba", it, args.every) and val["passed"])
                                 or it == args.iterations):
                stop = (it, ev)
        stops.append((name, *stop))
    keys = ("goal_hit", "goal_end", "goal_steps", "coverage", "waypoint_done")
    print(f"{args.seeds} seeds from {args.seed}, {args.skills} skills, eval seed "
          f"{args.eval_seed}; mean (worst) per iteration count")
    print("| iterations | " + " | ".join(keys) + " | seeds at the bar |")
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
          f"{args.iterations}): where each seed stops, and its eval on eval seed "
          f"{args.eval_seed} there")
    print("| seed | stops at | goal_hit | goal_end | goal_steps | coverage | at the bar |")
    print("|---|---|---|---|---|---|---|")
    for name, it, ev in stops:
        print(f"| {name} | {it} | {ev['goal_hit']:.3g} | {ev['goal_end']:.3g} | "
              f"{ev['goal_steps']:.3g} | {ev['coverage']:.3g} | {'yes' if meets(ev) else 'no'} |")
    its = [s[1] for s in stops]
    print(f"mean stop {np.mean(its):.1f} iterations (min {min(its)}, max {max(its)}); "
          f"{sum(meets(s[2]) for s in stops)}/{len(stops)} at the bar where they stop")
    table["stops"] = {name: {"iteration": it, "bar": meets(ev)} for name, it, ev in stops}
    with open(os.path.join(args.out, "schedule.json"), "w") as fh:
        json.dump(table, fh, indent=1)


if __name__ == "__main__":
    main()
