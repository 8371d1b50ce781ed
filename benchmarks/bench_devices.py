"""Stepping a suite env on two host devices: throughput, and whether MJX still deadlocks.

    python benchmarks/bench_devices.py [--env ant] [--backend mjx] [--trials 3]
        [--batches 64,128,256] [--steps 200] [--timeout 300]

DESIGN.md records that a program with LAPACK calls (the mjx pipeline) froze at 0% CPU,
intermittently, on two forced host devices once each device's batch was about 128 to 256.
Each trial here is a fresh process with ``--xla_force_host_platform_device_count=2``:
``jax.jit`` of ``--steps`` random-action steps (``lax.scan``) over a batch split on a
2-device mesh, run twice; a trial that does not finish within ``--timeout`` s is counted
as hung. One-device trials at the same total batch run beside them, for the ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

TRIAL = r"""
import json, sys, time
import jax, jax.numpy as jnp
from jax.sharding import NamedSharding, PartitionSpec as P
import sags_brax
from sags_brax.parallel import make_mesh

env_name, backend, total, steps, devices = sys.argv[1], sys.argv[2], int(sys.argv[3]), \
    int(sys.argv[4]), int(sys.argv[5])
env = sags_brax.make(env_name, backend=backend)
mesh = make_mesh(devices)
sh = NamedSharding(mesh, P("data"))

def rollout(key):
    keys = jax.lax.with_sharding_constraint(jax.random.split(key, total), sh)
    state = jax.vmap(env.reset)(keys)
    def body(s, k):
        a = jax.random.uniform(k, (total, env.action_size), minval=-1, maxval=1)
        s = jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, sh),
                         jax.vmap(env.step)(s, a))
        return s, ()
    state, _ = jax.lax.scan(body, state, jax.random.split(key, steps))
    return state.obs.sum()

f = jax.jit(rollout)
t0 = time.perf_counter(); jax.block_until_ready(f(jax.random.PRNGKey(0)))
compile_s = time.perf_counter() - t0
t0 = time.perf_counter(); jax.block_until_ready(f(jax.random.PRNGKey(1)))
run_s = time.perf_counter() - t0
print(json.dumps({"compile_s": compile_s, "steps_per_s": total * steps / run_s}))
"""


def trial(args, total: int, devices: int) -> dict:
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") +
                        " --xla_force_host_platform_device_count=2").strip()
    try:
        res = subprocess.run([sys.executable, "-c", TRIAL, args.env, args.backend, str(total),
                              str(args.steps), str(devices)], env=env, capture_output=True,
                             text=True, timeout=args.timeout)
    except subprocess.TimeoutExpired:
        return {"hung": True}
    if res.returncode:
        return {"error": res.stderr.strip().splitlines()[-1]}
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="ant")
    p.add_argument("--backend", default="mjx")
    p.add_argument("--trials", type=int, default=3)
    p.add_argument("--batches", default="64,128,256", help="per-device batches")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--timeout", type=int, default=300)
    args = p.parse_args()
    print(f"{args.env} ({args.backend}), {args.steps} steps, {args.trials} trials each")
    print(f"{'per device':>10} {'devices':>8} {'done':>5} {'hung':>5} {'steps/s (median)':>17}")
    for per in (int(b) for b in args.batches.split(",")):
        for devices in (2, 1):
            runs = [trial(args, per * 2, devices) for _ in range(args.trials)]
            ok = sorted(r["steps_per_s"] for r in runs if "steps_per_s" in r)
            hung = sum(1 for r in runs if r.get("hung"))
            errs = [r["error"] for r in runs if "error" in r]
            med = f"{ok[len(ok) // 2]:,.0f}" if ok else "-"
            print(f"{per if devices == 2 else per * 2:>10} {devices:>8} {len(ok):>5} "
                  f"{hung:>5} {med:>17}" + (f"  errors: {errs[0]}" if errs else ""))


if __name__ == "__main__":
    main()
