"""Random-action env steps/s of Brax's ant, halfcheetah and humanoid on each physics
backend, through ``sags_brax.make(name, backend=b)`` (termination off), side by side.

    python benchmarks/bench_suite_env.py [--envs ant halfcheetah humanoid]
        [--backends mjx spring positional generalized] [--batch 64] [--ant-batch 64 256]
        [--steps 200] [--repeats 3]

Each (env, backend, batch) is one jitted function: ``vmap(env.reset)`` from random keys,
then ``lax.scan`` over ``--steps`` of ``vmap(env.step)`` with actions uniform in
[-1, 1]^A, as the trainer collects. All functions of an env are compiled first (compile
time printed, excluded from the rates); then ``--repeats`` rounds time each of them once in
turn (round-robin, so that a change in the machine's load hits every backend alike). A
timing includes the reset (one step's worth). Printed per row: every repeat's env steps
per wall second, their median, and env steps per CPU second of this process (what an
otherwise idle machine would give on the cores this process got), then the fastest
backend per env (by median wall rate at the first batch) next to
the env's default (``sags_brax.envs.suite.FACTS``). A backend that fails to build or compile is
reported and skipped.
"""

from __future__ import annotations

import argparse
import statistics
import time
import traceback

import jax

import sags_brax
from sags_brax.envs.suite import BACKENDS, facts


def make_run(name: str, backend: str, batch: int, steps: int):
    env = sags_brax.make(name, backend=backend)

    @jax.jit
    def run(key):
        k0, k1 = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(k0, batch))

        def body(s, k):
            a = jax.random.uniform(k, (batch, env.action_size), minval=-1.0, maxval=1.0)
            s = jax.vmap(env.step)(s, a)
            return s, s.obs[:, 0].sum()

        s, out = jax.lax.scan(body, state, jax.random.split(k1, steps))
        return out, s.info["bad"].sum()

    return run


def time_once(run, key) -> tuple[float, float, float]:
    """(wall s, CPU s, blown-up episodes) of one call."""
    t0, c0 = time.perf_counter(), time.process_time()
    out, bad = jax.block_until_ready(run(key))
    return time.perf_counter() - t0, time.process_time() - c0, float(bad)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="+", default=["ant", "halfcheetah", "humanoid"])
    p.add_argument("--backends", nargs="+", default=list(BACKENDS))
    p.add_argument("--batch", type=int, nargs="+", default=[64])
    p.add_argument("--ant-batch", type=int, nargs="+", default=[64, 256],
                   help="batches for ant (default 64 and 256)")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}, {args.steps} steps per "
          f"timing, {args.repeats} repeats (round-robin), compile excluded", flush=True)

    rows, failures, fastest = [], [], {}
    for name in args.envs:
        batches = args.ant_batch if name == "ant" else args.batch
        runs = {}
        for b in args.backends:
            for n in batches:
                t0 = time.perf_counter()
                try:
                    run = make_run(name, b, n, args.steps)
                    jax.block_until_ready(run(jax.random.PRNGKey(0)))
                except Exception as e:  # noqa: BLE001 - report any backend failure
                    msg = f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
                    failures.append((name, b, n, msg))
                    print(f"  {name:<12} {b:<12} {n:>5}  FAILED  {msg}", flush=True)
                    traceback.print_exc(limit=1)
                    break  # a failing backend fails at every batch
                runs[(b, n)] = run
                print(f"  {name:<12} {b:<12} {n:>5}  compiled in "
                      f"{time.perf_counter() - t0:6.1f} s", flush=True)
        times = {k: [] for k in runs}
        for r in range(args.repeats):
            for k, run in runs.items():
                times[k].append(time_once(run, jax.random.PRNGKey(r + 1)))
        for (b, n), ts in times.items():
            wall = [n * args.steps / w for w, _, _ in ts]
            cpu = [n * args.steps / max(c, 1e-9) for _, c, _ in ts]
            rows.append((name, b, n, wall, statistics.median(cpu), max(x for *_, x in ts)))
        by_batch = {}
        for (b, n), ts in times.items():
            by_batch.setdefault(n, []).append((statistics.median(
                n * args.steps / w for w, _, _ in ts), b))
        fastest[name] = {n: max(v)[1] for n, v in by_batch.items()}

    print()
    print(f"{'env':<12} {'backend':<12} {'batch':>5} {'median steps/s':>15} "
          f"{'repeats (steps/s)':<30} {'per CPU s':>10} {'blow-ups':>8}")
    for name, b, n, wall, cpu, bad in rows:
        reps = " ".join(f"{w:,.0f}" for w in wall)
        print(f"{name:<12} {b:<12} {n:>5} {statistics.median(wall):>15,.0f} {reps:<30} "
              f"{cpu:>10,.0f} {int(bad):>8}")
    print()
    for name, per in fastest.items():
        for n, b in per.items():
            d = facts(name).backend
            agree = "agrees" if b == d else "DISAGREES"
            print(f"fastest for {name} at {n} envs: {b} (default: {d}, {agree})")
    for name, b, n, msg in failures:
        print(f"failed: {name} on {b} at {n} envs: {msg}")


if __name__ == "__main__":
    main()
