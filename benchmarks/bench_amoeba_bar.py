"""The Amoeba bar's wall time (issue #11): the default run, cold and warm, beside variants.

    python benchmarks/bench_amoeba_bar.py [--seeds 7 9] [--repeats 1]
        [--variants default jax-cache q200 full]

For each seed, one after another in fresh processes: ``sags-brax train --env amoeba
--skills 8 --seed S --quiet`` with the defaults (stopping when done, ``stop_every``; 100
Q updates per iteration), first with an empty compilation cache (cold), then again with
the cache it filled (warm). Beside it, each cold then warm in a cache of its own:
``jax-cache``, the same with JAX's cache only (``SAGS_BRAX_EXECUTABLES=0``: no
executables of ours, so a warm run traces and lowers the training step and the eval's
kernels again, as before); ``q200``, the default before (``--set q_updates=200``); and
``full``, all of the ceiling's 50 iterations (``--set stop_every=0``). Prints the wall
time, iterations, training time and the eval against the bar (goal_hit >= 0.98,
goal_end >= 0.95, goal_steps <= 40, coverage >= 0.75; eval seed = seed + 1000), the
ratios to the default per seed, and the issue's goals (20 s cold, 12 s warm). Needs a
quiet machine: every number is one process's wall clock.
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


def run(seed: int, extra: list[str], cache: str, out: str, env_extra=None) -> dict:
    cmd = [sys.executable, "-m", "sags_brax.cli", "train", "--env", "amoeba", "--skills", "8",
           "--seed", str(seed), "--quiet", "--force", "--out", out, *extra]
    env = {**os.environ, "SAGS_BRAX_CACHE": cache, **(env_extra or {})}
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    with open(os.path.join(out, "eval.json")) as fh:
        ev = json.load(fh)
    return {"wall": wall, **ev}


VARIANTS = {"default": [], "jax-cache": [], "q200": ["--set", "q_updates=200"],
            "full": ["--set", "stop_every=0"]}
ENVS = {"jax-cache": {"SAGS_BRAX_EXECUTABLES": "0"}}


def main() -> None:
    from sags_brax.stopping import BARS, meets

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[7])
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--variants", nargs="+", choices=tuple(VARIANTS), default=list(VARIANTS))
    args = p.parse_args()
    print("| seed | run | cache | wall s | iterations | training s | goal_hit | goal_end | "
          "goal_steps | coverage | at the bar |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    walls: dict = {}
    tmp = tempfile.mkdtemp(prefix="bench_bar_")
    try:
        for _ in range(args.repeats):
            for seed in args.seeds:
                for name in args.variants:
                    cache = os.path.join(tmp, f"cache_{seed}_{name}")
                    shutil.rmtree(cache, ignore_errors=True)
                    for phase in ("cold", "warm"):
                        ev = run(seed, VARIANTS[name], cache, os.path.join(tmp, "run"),
                                 ENVS.get(name))
                        walls.setdefault((name, phase), []).append(ev["wall"])
                        print(f"| {seed} | {name} | {phase} | {ev['wall']:.1f} | "
                              f"{ev['iterations']} | {ev['train_wall_time']:.1f} | "
                              f"{ev['goal_hit']:.2f} | {ev['goal_end']:.2f} | "
                              f"{ev['goal_steps']:.1f} | {ev['coverage']:.3f} | "
                              f"{'yes' if meets(ev, BARS['amoeba']) else 'no'} |", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    for (name, phase), ws in walls.items():
        line = f"{name}, {phase}: " + ", ".join(f"{w:.1f}" for w in ws) + " s"
        base = walls.get(("default", phase))
        if name != "default" and base:
            line += "; default / this = " + ", ".join(
                f"{b / w:.2f}" for b, w in zip(base, ws, strict=True))
        if name == "default" and phase in GOALS:
            line += f"; the goal is {GOALS[phase]:.0f} s"
        print(line)


if __name__ == "__main__":
    main()
