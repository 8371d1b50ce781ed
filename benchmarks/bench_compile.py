"""Compile time of a cold run's training programs: the collection with its random draws
inside against the draws as a program of their own (sags_brax.overlap); and of the eval's
random draws, op by op against one program (sags_brax.evaluation).

    python benchmarks/bench_compile.py [--configs default author] [--repeats 5]

For each config, in one process with two XLA host devices and no compilation cache,
alternating: ``before``, the collection's program as it was (``Phases.collect`` making
its draws itself, at XLA's default -O3), and ``after``, the draws' program (``Phases.draw``
at ``compile_cache.quick``: -O1 for Amoeba) and the collection's without them (-O3); each
lowered and compiled one after another, ``jax.clear_caches()`` between. Then the whole
two-device step (``overlap.make_step``, its programs compiled side by side as a run does)
both ways. Then the eval's random draws for an agent of the config (the goals, tours,
coverage and log q skills and the keys): ``before``, drawn op by op as the eval drew
them until 2026-12-17, each op (and each ``jax.random.split`` of a key into one per
rollout) a program to compile, against ``after``, ``evaluation._draw_program``'s one program
(the per-rollout splits now inside the rollout kernels); each from empty caches, drawn
once. Prints medians (min-max) and the ratio per pair. Each pair gives bitwise the same
numbers (tests/test_overlap.py, tests/test_spec.py); this measures only the compile.
Needs a quiet machine: compiles use both cores.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                           + " --xla_force_host_platform_device_count=2").strip()


def config_of(name: str):
    from sags_brax.config import Config, author_config

    return author_config() if name == "author" else Config()


def fmt(xs) -> str:
    return f"{statistics.median(xs):.2f} s ({min(xs):.2f}-{max(xs):.2f})"


def run_config(name: str, repeats: int) -> None:
    import jax

    from sags_brax import compile_cache, evaluation, overlap
    from sags_brax.agent import Agent
    from sags_brax.train import make_env, make_train

    cfg = config_of(name)
    env = make_env(cfg)
    init, step = make_train(cfg, env)
    ph, quick = step.phases, compile_cache.quick(env)
    like = jax.eval_shape(init, jax.random.PRNGKey(0))
    draws = jax.eval_shape(ph.draw, like.key)

    # each job compiles its programs as they were ("before") or are ("after")
    def collection(variant):
        if variant == "before":
            jobs = [(ph.collect, (like,), None)]
        else:
            jobs = [(ph.draw, (like.key,), quick),
                    (lambda ts, d: ph.collect(ts, None, d), (like, draws), None)]
        for fn, a, options in jobs:
            jax.jit(fn, compiler_options=options).lower(*a).compile()

    def whole_step(variant):
        if variant == "before":  # the draws back inside the collection's program
            phases = ph._replace(draw=lambda key: (),
                                 collect=lambda ts, hp, d=None: ph.collect(ts, hp))
            overlap.make_step(phases, like)
        else:
            overlap.make_step(ph, like, quick=quick)

    agent = Agent(cfg, None, None, env)  # the draws need no parameters
    p = env.spec.protocol

    def eval_draws(variant):
        if variant == "before":  # op by op, and a split of a key per batch of rollouts
            d = evaluation._draws(agent.method, env.spec, p)(jax.random.PRNGKey(0))
            for b in {p.goals, p.tours, p.coverage_skills, p.log_q_episodes}:
                jax.random.split(d["k_plan"], b)
        else:
            d = evaluation._draw_program(agent, p)(jax.random.PRNGKey(0))
        jax.block_until_ready(d)

    for label, job in (("the collection", collection), ("the two-device step", whole_step),
                       ("the eval's draws", eval_draws)):
        times: dict = {"before": [], "after": []}
        for _ in range(repeats):
            for variant in times:
                jax.clear_caches()
                evaluation._DRAWS.clear()
                t0 = time.perf_counter()
                job(variant)
                times[variant].append(time.perf_counter() - t0)
        ratios = [a / b for a, b in zip(times["before"], times["after"], strict=True)]
        print(f"| {name} | {label} | {fmt(times['before'])} | {fmt(times['after'])} | "
              f"{statistics.median(ratios):.2f} ({min(ratios):.2f}-{max(ratios):.2f}) |",
              flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--configs", nargs="+", choices=("default", "author"), default=["default"])
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    print("| config | programs | before | after | before / after (per pair) |")
    print("|---|---|---|---|---|")
    for name in args.configs:
        run_config(name, args.repeats)


if __name__ == "__main__":
    main()
