"""Training speed at the original author's settings, against its measured 6.1 s/iteration.

    python benchmarks/bench_train.py [--iterations 20] [--skills 8]

Prints seconds per iteration (compile excluded, reported separately), env steps/s and
gradient steps/s (Q updates + encoder updates), and the speed-up over the PyTorch code's
6.1 s per iteration at 8 skills on this machine class (issue #2's fact; that code is not
run here). Also times the default config for comparison.
"""

from __future__ import annotations

import argparse
import time

import jax

from sags_brax.config import Config, author_config
from sags_brax.train import make_train

AUTHOR_SECONDS_PER_ITER = 6.1


def time_config(cfg: Config, iterations: int) -> dict:
    init, step = make_train(cfg)
    t0 = time.perf_counter()
    state = jax.jit(init)(jax.random.PRNGKey(0))
    jstep = jax.jit(step, donate_argnums=0)
    state, m = jstep(state)
    jax.block_until_ready(m)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(iterations):
        state, m = jstep(state)
        jax.device_get(m)  # the runner fetches metrics every iteration too
    sec = (time.perf_counter() - t0) / iterations
    grads = cfg.q_updates + cfg.encoder_updates
    return {"s_per_iter": sec, "compile_s": compile_s,
            "env_steps_per_s": cfg.num_envs * cfg.episode_length / sec,
            "grad_steps_per_s": grads / sec, "grad_steps_per_iter": grads}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=20)
    p.add_argument("--skills", type=int, default=8)
    args = p.parse_args()
    rows = [("author settings", author_config(skills=args.skills)),
            ("sags_brax default", Config(skills=args.skills))]
    print(f"{'config':<18} {'s/iter':>8} {'compile s':>10} {'env steps/s':>12} "
          f"{'grad steps/s':>13} {'vs 6.1 s/iter':>14}")
    for name, cfg in rows:
        r = time_config(cfg, args.iterations)
        print(f"{name:<18} {r['s_per_iter']:>8.3f} {r['compile_s']:>10.1f} "
              f"{r['env_steps_per_s']:>12,.0f} {r['grad_steps_per_s']:>13,.0f} "
              f"{AUTHOR_SECONDS_PER_ITER / r['s_per_iter']:>13.1f}x")
    print(f"(PyTorch original: {AUTHOR_SECONDS_PER_ITER} s/iter, ~1,000 env steps/s, "
          "~230 grad steps/s, measured by the issue's author on this machine class)")


if __name__ == "__main__":
    main()
