"""What a speed mechanism buys end to end: the default Amoeba run, side by side with it off.

    git worktree add /tmp/before <commit>      # a tree that still has the mechanism
    python benchmarks/bench_mechanisms.py --tree before=/tmp/before --tree now=. \\
        [--off before:overlap=SAGS_BRAX_OVERLAP=0 ...] [--seeds 0 1 2] [--phases cold warm]

Each variant is a source tree (put first on ``PYTHONPATH``) and environment variables.
For every seed, the variants run one after another in fresh processes (``sags-brax
train --env amoeba --skills 8 --seed S --quiet``: the default run, stopping when done),
each in a compilation cache of its own, first cold (empty cache) and then warm (the cache
it filled), so that every pair is timed under the same load. It prints each process's
wall time, its training time and iterations and its eval, then per variant the median
wall time and its ratio to the first variant's, seed by seed (the spread): with the
mechanism on in the first and off in another, the ratio is what it buys end to end, and
it is kept only where that is at least 1.15 (benchmarks/README.md).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time


def run(tree: str, env_extra: dict, seed: int, cache: str, out: str) -> dict:
    """One fresh process of the default Amoeba run from source ``tree``."""
    cmd = [sys.executable, "-m", "sags_brax.cli", "train", "--env", "amoeba", "--skills", "8",
           "--seed", str(seed), "--quiet", "--force", "--out", out]
    env = {**os.environ, "SAGS_BRAX_CACHE": cache, "PYTHONPATH": os.path.abspath(tree),
           **env_extra}
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tree)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} (tree {tree}) failed:\n{r.stderr[-2000:]}")
    with open(os.path.join(out, "eval.json")) as fh:
        ev = json.load(fh)
    return {"wall": wall, **{k: ev[k] for k in ("iterations", "train_wall_time", "goal_hit",
                                                "goal_end", "goal_steps", "coverage")}}


def parse_variants(trees: list[str], offs: list[str]) -> dict:
    """``{name: (tree, env)}`` from ``--tree NAME=PATH`` and ``--off TREE:NAME=VAR=VALUE``
    (the tree's run with one variable set)."""
    variants: dict = {}
    for text in trees:
        name, _, path = text.partition("=")
        if not path or not os.path.isdir(os.path.join(path, "sags_brax")):
            raise SystemExit(f"--tree {text!r}: expected NAME=PATH of a source tree")
        variants[name] = (path, {})
    for text in offs:
        base, _, rest = text.partition(":")
        name, _, assign = rest.partition("=")
        var, _, value = assign.partition("=")
        if base not in variants or not name or not var:
            raise SystemExit(f"--off {text!r}: expected TREE:NAME=VAR=VALUE with TREE one of "
                             f"{', '.join(variants)}")
        variants[f"{base}-{name}"] = (variants[base][0], {var: value})
    return variants


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tree", action="append", default=[], metavar="NAME=PATH")
    p.add_argument("--off", action="append", default=[], metavar="TREE:NAME=VAR=VALUE")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--phases", nargs="+", choices=("cold", "warm"), default=["cold", "warm"])
    args = p.parse_args()
    variants = parse_variants(args.tree or ["now=."], args.off)
    print("| seed | variant | cache | wall s | training s | iterations | goal_hit | goal_end "
          "| goal_steps | coverage |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    walls: dict = {}
    tmp = tempfile.mkdtemp(prefix="bench_mech_")
    try:
        for seed in args.seeds:
            for name, (tree, env) in variants.items():
                cache = os.path.join(tmp, f"cache_{name}_{seed}")
                for phase in ("cold", "warm"):
                    r = run(tree, env, seed, cache, os.path.join(tmp, "run"))
                    if phase not in args.phases:
                        continue  # a cold run that only fills the cache
                    walls.setdefault((name, phase), []).append(r["wall"])
                    print(f"| {seed} | {name} | {phase} | {r['wall']:.1f} | "
                          f"{r['train_wall_time']:.1f} | {r['iterations']} | "
                          f"{r['goal_hit']:.2f} | {r['goal_end']:.2f} | "
                          f"{r['goal_steps']:.1f} | {r['coverage']:.3f} |", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    first = next(iter(variants))
    for (name, phase), ws in walls.items():
        base = walls[(first, phase)]
        ratios = [w / b for b, w in zip(base, ws, strict=True)]
        print(f"{name}, {phase}: median {statistics.median(ws):.1f} s; wall {name} / {first} = "
              + ", ".join(f"{x:.2f}" for x in ratios)
              + f" (median {statistics.median(ratios):.2f})")


if __name__ == "__main__":
    main()
