"""The Amoeba bar's wall time (issue #11): the default run, cold and warm, beside a full one.

    python benchmarks/bench_amoeba_bar.py [--seeds 7 9] [--repeats 1]

For each seed, one after another in fresh processes: ``sags-brax train --env amoeba
--skills 8 --seed S --quiet`` with the defaults (stopping when done, ``stop_every``) and
with ``--set stop_every=0`` (all of the ceiling's 50 iterations), each first with an
empty compilation cache (cold) and then again with the cache it filled (warm). Prints
the wall time, iterations, training time and the eval against the bar (goal_hit >= 0.98,
goal_end >= 0.95, goal_steps <= 40, coverage >= 0.75; eval seed = seed + 1000), the ratio
default / full per seed, and the issue's goals (20 s cold, 12 s warm). Needs a quiet
machine: every number is one process's wall clock.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

GOALS = {"cold": 20.0, "warm": 12.0}


def run(seed: int, extra: list[str], cache: str, out: str) -> dict:
    cmd = [sys.executable, "-m", "sags_brax.cli", "train", "--env", "amoeba", "--skills", "8",
           "--seed", str(seed), "--quiet", "--force", "--out", out, *extra]
    env = {**os.environ, "SAGS_BRAX_CACHE": cache}
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    with open(os.path.join(out, "eval.json")) as fh:
        ev = json.load(fh)
    return {"wall": wall, **ev}


def main() -> None:
    from sags_brax.stopping import BARS, meets

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[7])
    p.add_argument("--repeats", type=int, default=1)
    args = p.parse_args()
    print("| seed | run | cache | wall s | iterations | training s | goal_hit | goal_end | "
          "goal_steps | coverage | at the bar |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    ratios: dict[str, list[float]] = {"cold": [], "warm": []}
    tmp = tempfile.mkdtemp(prefix="bench_bar_")
    try:
        for _ in range(args.repeats):
            for seed in args.seeds:
                walls = {}
                for name, extra in (("default", []), ("stop_every=0", ["--set", "stop_every=0"])):
                    cache = os.path.join(tmp, f"cache_{seed}_{name}")
                    shutil.rmtree(cache, ignore_errors=True)
                    for phase in ("cold", "warm"):
                        ev = run(seed, extra, cache, os.path.join(tmp, "run"))
                        walls[name, phase] = ev["wall"]
                        print(f"| {seed} | {name} | {phase} | {ev['wall']:.1f} | "
                              f"{ev['iterations']} | {ev['train_wall_time']:.1f} | "
                              f"{ev['goal_hit']:.2f} | {ev['goal_end']:.2f} | "
                              f"{ev['goal_steps']:.1f} | {ev['coverage']:.3f} | "
                              f"{'yes' if meets(ev, BARS['amoeba']) else 'no'} |", flush=True)
                for phase in ("cold", "warm"):
                    ratios[phase].append(walls["default", phase] / walls["stop_every=0", phase])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    for phase, rs in ratios.items():
        print(f"{phase}: default / all 50 iterations = "
              + ", ".join(f"{r:.2f}" for r in rs) + f"; the goal is {GOALS[phase]:.0f} s wall")


if __name__ == "__main__":
    main()
