"""The chance rows of an env, by the one protocol every eval uses: the random-policy and
untrained rows of ``sags_brax.evaluate`` for each eval seed.

    python scripts/chance_rows.py --env ant [--seeds 0 1000] [--config-seed 0]

The random row is the eval's own (``random_policy``: the env's coverage protocol, its
goals and tours, with uniformly random actions), computed from the eval seed alone: the
same seed gives the same row in every eval of that env, trained or not, on the same
code and backend. The untrained row is the env's default config at ``--config-seed`` as
initialised. Prints one JSON line per eval seed. A trained run's eval carries both rows
beside its own numbers (``eval.json``): compare a coverage only with the rows of the same
eval seed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", required=True)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1000])
    p.add_argument("--config-seed", type=int, default=0)
    args = p.parse_args(argv)

    import sags_brax
    from sags_brax.agent import untrained
    from sags_brax.build import make_env

    cfg = sags_brax.Config.for_env(args.env, seed=args.config_seed)
    agent = untrained(cfg, make_env(cfg))
    for seed in args.seeds:
        ev = sags_brax.evaluate(agent, seed=seed)
        keys = ("coverage", "coverage_cells", "displacement", "goal_hit", "goal_end",
                "goal_dist")
        print(json.dumps({"env": args.env, "eval_seed": seed, "date": time.strftime("%Y-%m-%d"),
                          "backend": getattr(agent.env, "backend_name", None),
                          "random_policy": {k: ev["random_policy"].get(k) for k in keys},
                          "untrained": {k: ev.get(k) for k in keys}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
