"""Seconds per Amoeba training iteration at other update schedules, side by side.

    python benchmarks/bench_updates.py [--repeats 7]

Builds the default config's training step and variants of it (fewer or larger Q updates,
fewer envs per iteration) in one process, fills each buffer with 3 iterations, then
times one iteration of each in turn (default, variant, variant, ..., default, ...) and
prints the median and the ratio to the default. Which of them learns as fast per
iteration is another question, measured over seeds by ``scripts/amoeba_schedule.py``
(docs/amoeba.md, "The schedule").
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax

from sags_brax.config import Config
from sags_brax.train import make_train

VARIANTS = {
    "default (200 x 256, before)": dict(q_updates=200),
    "q_updates=100 (the default now)": dict(q_updates=100),
    "q_updates=100, batch 512": dict(q_updates=100, batch_size=512),
    "q_updates=50, batch 1024": dict(q_updates=50, batch_size=1024),
    "num_envs=16": dict(q_updates=200, num_envs=16),
    "q_updates=100, num_envs=16": dict(q_updates=100, num_envs=16),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args()
    steps = {}
    for name, kw in VARIANTS.items():
        init, step = make_train(Config(**kw))
        state, jstep = jax.jit(init)(jax.random.PRNGKey(0)), jax.jit(step)
        for _ in range(3):
            state, m = jstep(state)
        jax.block_until_ready(m)
        steps[name] = (jstep, state)
    times = {name: [] for name in VARIANTS}
    for _ in range(args.repeats):
        for name, (jstep, state) in steps.items():
            t0 = time.perf_counter()
            jax.block_until_ready(jstep(state)[1])
            times[name].append(time.perf_counter() - t0)
    base = statistics.median(next(iter(times.values())))
    print(f"Amoeba, 8 skills, s per iteration: median (min-max) of {args.repeats}, "
          "interleaved")
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"{name:34s} {med:.3f} ({min(ts):.3f}-{max(ts):.3f})  x{med / base:.2f}")


if __name__ == "__main__":
    main()
