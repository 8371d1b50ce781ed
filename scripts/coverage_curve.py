"""Coverage against env steps from a run's checkpoints (``sags-brax train`` keeps the last
``keep_checkpoints``; raise it, e.g. ``--set keep_checkpoints=100``, to keep the curve).

    python scripts/coverage_curve.py --run runs/ant-n8-s0 [--seed 1000] [--out curve]

Evaluates every checkpoint with the env's coverage protocol (random skills' rollouts, no
goals; the rollouts compile once for all checkpoints) and writes ``OUT.json`` (one row per
checkpoint: iteration, env steps, training seconds, coverage, coverage_cells,
displacement, upright: the fraction of the rollouts' steps with the body upright, ``None``
for a body that cannot fall) and ``OUT.png`` (against env steps and against training
seconds), with the random policy's coverage (in the first checkpoint's eval) as a dashed
line (default OUT: RUN/coverage_curve).
"""

from __future__ import annotations

import argparse
import json
import os
import sys


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", required=True)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--out", help="output path without extension (default RUN/coverage_curve)")
    args = p.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import sags_brax
    from sags_brax.agent import Agent
    from sags_brax.evaluation import evaluate
    from sags_brax.rundir import RunDir

    agent = sags_brax.load(args.run)  # the config, env and networks
    cfg = agent.config
    proto = agent.spec.protocol.replace(goals=0, tours=0)
    steps_per_iter = cfg.num_envs * cfg.episode_length
    wall = {r["iteration"]: r["wall_time"] for r in RunDir(args.run).metrics()}
    rows, random_cov = [], None
    for it, path in RunDir(args.run).checkpoints():
        pp, ep = RunDir(args.run).load_params(cfg, agent.env, path)
        ev = evaluate(Agent(cfg, pp, ep, agent.env), args.seed, proto, chance=random_cov is None)
        if random_cov is None:
            random_cov = ev["random_policy"]["coverage"]
            random_up = ev["random_policy"].get("upright")
        rows.append({"iteration": it, "env_steps": it * steps_per_iter,
                     "wall_time": wall.get(it), "coverage": ev["coverage"],
                     "coverage_cells": ev["coverage_cells"],
                     "displacement": ev["displacement"], "upright": ev.get("upright")})
        print(json.dumps(rows[-1]), file=sys.stderr)
    if not rows:
        print(f"no checkpoints in {args.run}", file=sys.stderr)
        return 1
    out = args.out or os.path.join(args.run, "coverage_curve")
    with open(out + ".json", "w") as fh:
        json.dump({"run": args.run, "seed": args.seed, "random_policy_coverage": random_cov,
                   "random_policy_upright": random_up, "rows": rows}, fh, indent=1)
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2), sharey=True)
    for ax, key, label in ((axes[0], "env_steps", "env steps"),
                           (axes[1], "wall_time", "training seconds")):
        ax.plot([r[key] for r in rows], [r["coverage"] for r in rows], "o-", label="SAGS")
        ax.axhline(random_cov, ls="--", c="grey", label="random policy")
        ax.set_xlabel(label)
    axes[0].set_ylabel("coverage" + (" (cells)" if agent.spec.bounds is None else ""))
    axes[0].legend()
    fig.suptitle(f"{cfg.env}, {cfg.skills} skills, seed {cfg.seed}")
    fig.tight_layout()
    fig.savefig(out + ".png", dpi=100)
    print(out + ".json", out + ".png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
