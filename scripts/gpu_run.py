"""SAGS on a Brax env (default Ant) for a fixed wall time on one GPU, then its coverage
curve and a film of its skills.

    python scripts/gpu_run.py [--env ant] [--minutes 8] [--out runs/ant-gpu] [--seed 0]
        [--brax-sac] [--tiny]

1. Trains ``Config.for_env(env, preset="gpu")`` (``sags_brax.envs.suite.GPU_PRESET``)
   until ``--minutes`` of training are spent (``train(..., max_seconds=)``; the iteration
   in progress finishes), a checkpoint every 5 iterations, then the final eval with its
   random-policy and untrained rows (``OUT/eval.json``).
2. Evaluates every checkpoint's coverage with the env's protocol and eval seed
   ``seed + 1000``, the random policy's in the same eval as the first:
   ``OUT/coverage_curve.json`` (iteration, env steps, training seconds, coverage) and
   ``.png`` (coverage against env steps and against wall time, random dashed).
3. Films 4 random skills: ``OUT/skills.mp4``.
4. With ``--brax-sac``: Brax's own SAC and SAGS's trainer timed side by side on the same
   device at the preset's envs (``benchmarks/bench_suite.py --quick``), for their
   throughput.

``--tiny`` shrinks everything (4 envs of 20 steps, 2 updates, 16-unit networks, a few
seconds of training) to check the script end to end on a CPU; tests/test_gpu_run.py runs
it so. Prints one JSON line: the files written and the final coverage beside the random
policy's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

TINY = dict(num_envs=4, episode_length=20, q_updates=2, batch_size=16, buffer_size=800,
            encoder_batch_size=16, hidden_layers=1, hidden_size=16, checkpoint_every=1,
            iterations=3)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="ant")
    p.add_argument("--minutes", type=float, default=8.0, help="training wall time")
    p.add_argument("--out", help="run directory (default runs/<env>-gpu)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--brax-sac", action="store_true", help="also time Brax's SAC beside it")
    p.add_argument("--tiny", action="store_true", help="a tiny run, to test on a CPU")
    args = p.parse_args(argv)
    if not 0 < args.minutes < float("inf"):
        p.error(f"--minutes must be a positive number, got {args.minutes:g}")
    out = args.out or os.path.join("runs", f"{args.env}-gpu")

    import jax

    import sags_brax
    from sags_brax import cli

    config = sags_brax.Config.for_env(args.env, preset="gpu", seed=args.seed,
                                      **(TINY if args.tiny else {}))
    print(f"{args.env} on {jax.devices()[0].platform}: {config.num_envs} envs x "
          f"{config.episode_length} steps, {config.q_updates} updates an iteration, "
          f"{args.minutes:g} min", file=sys.stderr)
    agent = sags_brax.train(config, out, force=True, max_seconds=60.0 * args.minutes)
    curve = coverage_curve(out, args.seed + 1000)
    video = os.path.join(out, "skills.mp4")
    cli.main(["render", "--run", out, "--random", "4", "--out", video,
              *(["--width", "64", "--height", "48", "--steps", "10"] if args.tiny else [])])
    result = {"run": out, "curve": curve, "video": video, "iterations": agent.eval["iterations"],
              "env_steps": agent.eval["env_steps"],
              "train_wall_time": agent.eval["train_wall_time"],
              "coverage": agent.eval["coverage"],
              "random_coverage": agent.eval["random_policy"]["coverage"],
              "untrained_coverage": agent.eval["untrained"]["coverage"]}
    if args.brax_sac:
        bench = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "bench_suite.py")
        subprocess.run([sys.executable, bench, "--quick", "--num-envs", str(config.num_envs)],
                       check=True)
    print(json.dumps(result))
    return 0


def coverage_curve(run: str, seed: int) -> str:
    """Every checkpoint's coverage against env steps and training seconds, with the random
    policy's (computed in the first checkpoint's eval): ``RUN/coverage_curve.json`` and
    ``.png``. Returns the JSON's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import sags_brax
    from sags_brax.agent import Agent
    from sags_brax.evaluation import evaluate
    from sags_brax.rundir import RunDir

    agent = sags_brax.load(run)
    cfg, rd = agent.config, RunDir(run)
    wall = {r["iteration"]: r["wall_time"] for r in rd.metrics()}
    proto = agent.spec.protocol.replace(goals=0, tours=0)
    rows, random_cov = [], None
    for it, path in rd.checkpoints():
        params = rd.load_params(cfg, agent.env, path)
        ev = evaluate(Agent(cfg, *params, agent.env), seed, proto, chance=random_cov is None)
        if random_cov is None:
            random_cov = ev["random_policy"]["coverage"]
        rows.append({"iteration": it, "env_steps": it * cfg.num_envs * cfg.episode_length,
                     "wall_time": wall.get(it), "coverage": ev["coverage"]})
    path = os.path.join(run, "coverage_curve.json")
    with open(path, "w") as fh:
        json.dump({"run": run, "seed": seed, "random_policy_coverage": random_cov,
                   "rows": rows}, fh, indent=1)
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
    fig.savefig(path[:-5] + ".png", dpi=100)
    plt.close(fig)
    return path


if __name__ == "__main__":
    sys.exit(main())
