"""The training step's speed of this tree against a git revision's, side by side.

    python benchmarks/bench_against.py --rev d739ee5 [--config default|author|ant]
        [--rounds 3] [--iterations 10]

Extracts ``--rev`` (``git archive``) into a temporary directory and times one training
iteration (compile excluded, metrics fetched every iteration as the runner does) of the
same config in both trees, in fresh processes taking turns (ABAB...: a slower or busier
machine slows both alike), ``--rounds`` times each. Prints each tree's seconds per
iteration (median, min-max) and the ratio old / new (above 1: this tree is faster).
A refactor of the trainer must keep the ratio at 0.95 or more (issue #38).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

# One iteration's timing, run inside a tree (its sags_brax first on the path).
TIMER = r"""
import json, sys, time
import jax
from sags_brax.config import Config, author_config
from sags_brax.train import make_train
name, iterations = sys.argv[1], int(sys.argv[2])
cfg = {"default": lambda: Config(), "author": author_config,
       "ant": lambda: Config.for_env("ant", q_updates=128)}[name]()
init, step = make_train(cfg)
state = jax.jit(init)(jax.random.PRNGKey(0))
jstep = jax.jit(step, donate_argnums=0)
state, m = jstep(state)
jax.block_until_ready(m)
t0 = time.perf_counter()
for _ in range(iterations):
    state, m = jstep(state)
    jax.device_get(m)
print(json.dumps({"s_per_iter": (time.perf_counter() - t0) / iterations}))
"""


def time_tree(tree: str, config: str, iterations: int) -> float:
    env = dict(os.environ, PYTHONPATH=tree, SAGS_BRAX_COMPILE_CACHE="0")
    out = subprocess.run([sys.executable, "-c", TIMER, config, str(iterations)], cwd=tree,
                         env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])["s_per_iter"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rev", required=True, help="the git revision to compare with")
    p.add_argument("--config", choices=("default", "author", "ant"), default="default")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--iterations", type=int, default=10)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="sags-rev-") as old:
        archive = subprocess.run(["git", "archive", args.rev], cwd=ROOT, check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", old], input=archive, check=True)
        times = {"old": [], "new": []}
        for _ in range(args.rounds):
            for name, tree in (("old", old), ("new", ROOT)):
                times[name].append(time_tree(tree, args.config, args.iterations))
                print(f"{name}: {times[name][-1]:.4f} s/iteration", file=sys.stderr)
    med = {k: statistics.median(v) for k, v in times.items()}
    for k, v in times.items():
        print(f"{k} ({args.rev if k == 'old' else 'this tree'}): {med[k]:.4f} s/iteration "
              f"({min(v):.4f}-{max(v):.4f})")
    print(f"ratio old / new: {med['old'] / med['new']:.3f} (min-max of the rounds' ratios "
          f"{min(o / n for o, n in zip(times['old'], times['new'], strict=True)):.3f}-"
          f"{max(o / n for o, n in zip(times['old'], times['new'], strict=True)):.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
