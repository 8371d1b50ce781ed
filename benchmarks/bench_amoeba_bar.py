"""The Amoeba bar's wall time (issue #11): the default run, cold and warm, beside variants.

    python benchmarks/bench_amoeba_bar.py [--seeds 7 9] [--repeats 1]
        [--variants default jax-cache q200 full]

For each seed, one after another in fresh processes: ``sags-brax train --env amoeba
--skills 8 --seed S --quiet`` with the defaults (stopping when done, ``stop_every``; 100
Q updates per iteration), first with an empty compilation cache (cold), then again with
the cache it filled (warm). Beside it, each cold then warm in a cache of its own:
``q200``, the default before (``--set q_updates=200``); and ``full``, all of the
ceiling's 50 iterations (``--set stop_every=0``). Prints the wall
time, iterations, training time and the eval against the bar (goal_hit >= 0.98,
goal_end >= 0.95, goal_steps <= 40, coverage >= 0.75; eval seed = seed + 1000), the
ratios to the default per seed, and the issue's goals (20 s cold, 12 s warm). Needs a
quiet machine: every number is one process's wall clock. Before the first run and after
the last, it times this machine's speed (``machine_speed``: a bare chain of a default Q
update's matrix products, ``bench_profile.bare_chain``): the VM's speed moves by up to
2.3x from day to day, and the wall times with it, so a figure is read beside that speed.

``--sweep 8`` instead times ``sags-brax train --seeds 8 --seed S`` (8 seeds in one
program over the cores, each member stopping when done) for each seed S, beside
``full`` (every member to 50 iterations, as sweeps ran before), cold then warm, with
how many of the 8 members meet the bar on their own eval and the goal of 60 s.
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
SWEEP_GOAL = 60.0


def run(seed: int, extra: list[str], cache: str, out: str, env_extra=None,
        sweep: int = 0) -> dict:
    """One fresh process's wall time and eval; every run's eval under ``members`` and, as
    the row's numbers, the worst of them (with ``sweep`` seeds, the last member's
    iterations and training time)."""
    cmd = [sys.executable, "-m", "sags_brax.cli", "train", "--env", "amoeba", "--skills", "8",
           "--seed", str(seed), "--quiet", "--force", "--out", out, *extra]
    if sweep:
        cmd += ["--seeds", str(sweep)]
    env = {**os.environ, "SAGS_BRAX_CACHE": cache, **(env_extra or {})}
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    dirs = [os.path.join(out, f"seed{seed + k}") for k in range(sweep)] if sweep else [out]
    evs = []
    for d in dirs:
        with open(os.path.join(d, "eval.json")) as fh:
            evs.append(json.load(fh))
    worst = {"goal_hit": min(e["goal_hit"] for e in evs),
             "goal_end": min(e["goal_end"] for e in evs),
             "goal_steps": max(e["goal_steps"] for e in evs),
             "coverage": min(e["coverage"] for e in evs),
             "iterations": max(e["iterations"] for e in evs),
             "train_wall_time": max(e["train_wall_time"] for e in evs)}
    return {"wall": wall, **worst, "members": evs}


def machine_speed(repeats: int = 7) -> float:
    """GFLOP/s of a bare ``lax.scan`` chain of one iteration's Q-update matrix products at
    the default config's shapes (``bench_profile.bare_chain``), the median of ``repeats``
    timings after the compile: this machine's speed at the work that dominates a run."""
    from bench_profile import bare_chain, matmul_flops, timed, update_sizes

    from sags_brax.config import Config

    cfg = Config()
    sizes = update_sizes(cfg)
    chain, args = bare_chain(sizes, cfg.batch_size, cfg.q_updates)
    median = timed(chain, *args, repeats=repeats)[0]
    return matmul_flops(sizes, cfg.batch_size, cfg.q_updates) / median / 1e9


VARIANTS = {"default": [], "q200": ["--set", "q_updates=200"],
            "full": ["--set", "stop_every=0"]}


def main() -> None:
    from sags_brax.envs import info
    from sags_brax.stopping import meets

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[7])
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--variants", nargs="+", choices=tuple(VARIANTS), default=None,
                   help="default: all; with --sweep: default full")
    p.add_argument("--sweep", type=int, default=0, metavar="N",
                   help="time N seeds in one program from each --seeds S instead")
    args = p.parse_args()
    if args.sweep < 0:
        p.error(f"--sweep {args.sweep}: expected a number of seeds >= 1 (or 0: single runs)")
    variants = args.variants or (["default", "full"] if args.sweep else list(VARIANTS))
    goals = {"cold": SWEEP_GOAL, "warm": SWEEP_GOAL} if args.sweep else GOALS
    what = f"members at the bar (of {args.sweep})" if args.sweep else "at the bar"
    if args.sweep:
        print("eval columns: the worst member's; iterations and training: the last member's")
    print("| seed | run | cache | wall s | iterations | training s | goal_hit | goal_end | "
          f"goal_steps | coverage | {what} |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    speeds = [machine_speed()]
    walls: dict = {}
    tmp = tempfile.mkdtemp(prefix="bench_bar_")
    try:
        for _ in range(args.repeats):
            for seed in args.seeds:
                for name in variants:
                    cache = os.path.join(tmp, f"cache_{seed}_{name}")
                    shutil.rmtree(cache, ignore_errors=True)
                    for phase in ("cold", "warm"):
                        ev = run(seed, VARIANTS[name], cache, os.path.join(tmp, "run"),
                                 None, args.sweep)
                        walls.setdefault((name, phase), []).append(ev["wall"])
                        at_bar = sum(meets(e, info("amoeba").stopping.bar) for e in ev["members"])
                        print(f"| {seed} | {name} | {phase} | {ev['wall']:.1f} | "
                              f"{ev['iterations']} | {ev['train_wall_time']:.1f} | "
                              f"{ev['goal_hit']:.2f} | {ev['goal_end']:.2f} | "
                              f"{ev['goal_steps']:.1f} | {ev['coverage']:.3f} | "
                              + (f"{at_bar} |" if args.sweep else
                                 f"{'yes' if at_bar else 'no'} |"), flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    speeds.append(machine_speed())
    print(f"machine speed (bare chain of a default Q update's products): {speeds[0]:.1f} "
          f"GFLOP/s before the runs, {speeds[1]:.1f} after (about 55 to 125 on this VM "
          "class so far: 72 to 154 on the chain before 2026-12-18, which ran 14 of the 19 "
          "products and counted 20; the bar's goals held at about 90 and more, not at 65: "
          "docs/speed.md)")
    for (name, phase), ws in walls.items():
        line = f"{name}, {phase}: " + ", ".join(f"{w:.1f}" for w in ws) + " s"
        base = walls.get(("default", phase))
        if name != "default" and base:
            line += "; default / this = " + ", ".join(
                f"{b / w:.2f}" for b, w in zip(base, ws, strict=True))
        if name == "default" and phase in goals:
            line += f"; the goal is {goals[phase]:.0f} s"
        print(line)


if __name__ == "__main__":
    main()
