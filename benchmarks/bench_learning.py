"""Learning per CPU second on a suite env: coverage against training seconds for learner
variants, each on the oracle reward and on SAGS, side by side in one run (issue #40).

    python benchmarks/bench_learning.py --env ant --minutes 10 --seeds 0 \\
        --variant base: --variant half4x:hidden_size=128,q_updates=2048 \\
        [--methods oracle_direction,sags] [--skills 2] [--out runs/bench-learning]

Every (variant, method, seed) is one ``sags-brax train --env E --max-minutes M`` with
the variant's ``--set`` changes over the env's defaults, a checkpoint every
``--checkpoint-every`` iterations; the jobs run ``--parallel`` at a time (default 2),
each pinned to one core (``taskset``; ``--cores`` names them) with one XLA host device,
so that two runs side by side see the same machine. Then ``scripts/coverage_curve.py``
(as many at a time) evaluates every checkpoint with the env's coverage protocol on eval
seed ``--eval-seed`` (its random-policy row from the same eval), and the table gives,
for each run, the coverage of the last checkpoint reached by each mark of training time
(10, 20, 30 minutes; only marks within ``--minutes``), the fraction of its last
checkpoint's rollout steps with the body upright (``TaskSpec.upright``; the random
policy's beside it), and the SAGS / oracle reward of its last 10 iterations. Once a run's
curve is written, its checkpoints but the last are deleted (each holds the replay buffer:
about 0.1 to 0.2 GB on a suite env, 2 to 3 GB a 30-minute run); ``--keep-checkpoints``
keeps them all.

Writes ``OUT/learning.json`` (every run's curve) and ``OUT/learning.md`` (the table);
prints the table. ``--variant NAME:`` (nothing after the colon) is the env's defaults:
include it, so that every table has today's defaults beside the changes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from sags_brax.rundir import RunDir

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def parse_variant(text: str) -> tuple[str, list[str]]:
    """``"name:k=v,k2=v2"`` -> ``(name, ["k=v", "k2=v2"])``."""
    name, sep, sets = text.partition(":")
    if not sep or not name:
        raise SystemExit(f"--variant: expected NAME:k=v,..., got {text!r}")
    return name, [s for s in sets.split(",") if s]


def job_command(env, method, skills, seed, sets, minutes, every, out):
    cmd = [sys.executable, "-m", "sags_brax.cli", "train", "--env", env, "--method", method,
           "--skills", str(skills), "--seed", str(seed), "--max-minutes", str(minutes),
           "--out", out, "--no-eval", "--force", "--set", f"checkpoint_every={every}",
           "--set", "keep_checkpoints=1000"]
    for s in sets:
        cmd += ["--set", s]
    return cmd


def run_pinned(jobs, cores: list[int], log_dir: str):
    """Run ``jobs`` (``(name, argv)``), one on each of ``cores`` at a time."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=1")
    free, running = list(cores), []
    pending = list(jobs)
    while pending or running:
        while pending and free:
            core = free.pop(0)
            name, argv = pending.pop(0)
            log = open(os.path.join(log_dir, f"{name}.log"), "w")
            proc = subprocess.Popen(["taskset", "-c", str(core % (os.cpu_count() or 1)),
                                     *argv], stdout=log, stderr=subprocess.STDOUT, env=env,
                                    cwd=ROOT)
            running.append((proc, core, name, log))
            print(f"started {name} on core {core}", file=sys.stderr)
        time.sleep(5)
        for item in list(running):
            proc, core, name, log = item
            if proc.poll() is not None:
                log.close()
                running.remove(item)
                free.append(core)
                print(f"done {name} (exit {proc.returncode})", file=sys.stderr)


def curve_command(run: str, seed: int) -> list[str]:
    return [sys.executable, os.path.join(ROOT, "scripts", "coverage_curve.py"), "--run", run,
            "--seed", str(seed)]


def curve(run: str) -> dict:
    path = os.path.join(run, "coverage_curve.json")
    if not os.path.exists(path):
        raise SystemExit(f"no coverage curve for {run}: see {run}-curve.log")
    with open(path) as fh:
        return json.load(fh)


def last_rewards(run: str, k: int = 10) -> float:
    with open(os.path.join(run, "metrics.jsonl")) as fh:
        rows = [json.loads(line) for line in fh if line.strip()]
    tail = [r["reward"] for r in rows[-k:]]
    return sum(tail) / max(len(tail), 1)


def at_mark(rows: list[dict], seconds: float):
    """The coverage of the last checkpoint reached within ``seconds`` of training."""
    done = [r for r in rows if r["wall_time"] is not None and r["wall_time"] <= seconds]
    return done[-1]["coverage"] if done else None


def table(results: list[dict], marks: list[int]) -> str:
    head = ("| variant | method | seed | iterations | " +
            " | ".join(f"cells at {m} min" for m in marks) +
            " | random policy | upright at the end (random) | reward (last 10 iterations) |")
    lines = [head, "|" + "---|" * (7 + len(marks))]
    for r in results:
        cells = [at_mark(r["rows"], 60 * m) for m in marks]
        up = r["rows"][-1].get("upright") if r["rows"] else None
        lines.append(f"| {r['variant']} | {r['method']} | {r['seed']} | "
                     f"{r['rows'][-1]['iteration'] if r['rows'] else 0} | " +
                     " | ".join("-" if c is None else f"{c:g}" for c in cells) +
                     f" | {r['random']:g} | {_frac(up)} ({_frac(r.get('random_up'))}) | "
                     f"{r['reward']:.3f} |")
    return "\n".join(lines)


def _frac(x) -> str:
    return "-" if x is None else f"{x:.2f}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="ant")
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--variant", action="append", required=True)
    p.add_argument("--methods", default="oracle_direction,sags")
    p.add_argument("--skills", type=int, default=2)
    p.add_argument("--checkpoint-every", type=int, default=10)
    p.add_argument("--eval-seed", type=int, default=1000)
    p.add_argument("--parallel", type=int, default=2)
    p.add_argument("--cores", type=int, nargs="+", default=None,
                   help="the cores the jobs are pinned to, one job each at a time (default "
                   "0 .. parallel - 1; another bench beside this one takes the others)")
    p.add_argument("--out", default="runs/bench-learning")
    p.add_argument("--keep-checkpoints", action="store_true",
                   help="keep every checkpoint once the curves are written (default: "
                   "only each run's last)")
    args = p.parse_args(argv)
    variants = [parse_variant(v) for v in args.variant]
    methods = [m for m in args.methods.split(",") if m]
    os.makedirs(args.out, exist_ok=True)
    jobs, meta = [], []
    for seed in args.seeds:
        for method in methods:
            for name, sets in variants:
                tag = f"{name}-{method}-s{seed}"
                run = os.path.join(args.out, tag)
                meta.append(dict(variant=name, sets=sets, method=method, seed=seed, run=run))
                if not os.path.exists(os.path.join(run, "metrics.jsonl")):
                    jobs.append((tag, job_command(args.env, method, args.skills, seed, sets,
                                                  args.minutes, args.checkpoint_every, run)))
    cores = args.cores or list(range(args.parallel))
    run_pinned(jobs, cores, args.out)
    curves = [(f"{os.path.basename(m['run'])}-curve", curve_command(m["run"], args.eval_seed))
              for m in meta if not os.path.exists(os.path.join(m["run"],
                                                               "coverage_curve.json"))]
    run_pinned(curves, cores, args.out)  # the checkpoints' evals, side by side too
    results = []
    for m in meta:
        c = curve(m["run"])
        if not args.keep_checkpoints:
            RunDir(m["run"]).prune_checkpoints(keep=1)
        results.append({**m, "rows": c["rows"], "random": c["random_policy_coverage"],
                        "random_up": c.get("random_policy_upright"),
                        "reward": last_rewards(m["run"])})
    marks = [t for t in (10, 20, 30) if t <= args.minutes + 1e-9] or [int(args.minutes)]
    text = table(results, marks)
    with open(os.path.join(args.out, "learning.json"), "w") as fh:
        json.dump({"argv": sys.argv, "env": args.env, "results": results}, fh, indent=1)
    with open(os.path.join(args.out, "learning.md"), "w") as fh:
        fh.write(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
