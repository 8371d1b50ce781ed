"""SAGS on a Brax env (default Ant) for a fixed wall time on one GPU, then its coverage
curve and a film of its skills.

    python scripts/gpu_run.py [--env ant] [--minutes 8] [--out runs/ant-gpu] [--seed 0]
        [--brax-sac] [--tiny]

1. Trains ``Config.for_env(env, preset="gpu")`` (``sags_brax.envs.suite.GPU_PRESET``)
   until ``--minutes`` of training are spent (``train(..., max_seconds=)``: the last
   iteration that ends within them), a checkpoint every 5 iterations, then the final eval with its
   random-policy and untrained rows (``OUT/eval.json``).
2. ``scripts/coverage_curve.py`` on the run: every checkpoint's coverage with the env's
   protocol and eval seed ``seed + 1000``, the random policy's in the same eval as the
   first: ``OUT/coverage_curve.json`` (iteration, env steps, training seconds, coverage)
   and ``.png`` (coverage against env steps and against training seconds).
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
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import coverage_curve  # scripts/coverage_curve.py: every checkpoint's coverage

    curve = os.path.join(out, "coverage_curve")
    if coverage_curve.main(["--run", out, "--seed", str(args.seed + 1000), "--out", curve]):
        return 1
    curve += ".json"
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


if __name__ == "__main__":
    sys.exit(main())
