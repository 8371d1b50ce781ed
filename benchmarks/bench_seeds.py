"""Many seeds in one program against the same seeds one after another, in one run.

    python benchmarks/bench_seeds.py [--seeds 8] [--iterations 10] [--repeats 3]
        [--devices 2]

For the original author's settings and the default config: ``jax.vmap`` of the training
step over ``--seeds`` seeds (``sags_brax.sweep``'s program) against the single-seed step
run for each seed in turn (compiled once, as a loop over seeds would reuse it). Prints the
steady-state seconds per iteration of all seeds together for both, their ratio (median and
range over ``--repeats``), and each side's compile time. With ``--devices 2`` the seeds'
program is split over two host devices (both cores; ``sags_brax.parallel``, the
members on each device), against the step as one program on one device, one seed after
another (what a plain ``sags-brax train`` runs).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time


def vmapped(cfg, seeds: int, devices: int = 1):
    import jax
    import jax.numpy as jnp

    from sags_brax import parallel
    from sags_brax.config import SWEEPABLE
    from sags_brax.train import make_train

    init, step = make_train(cfg)
    hps = {k: jnp.full((seeds,), cfg.hyper()[k], jnp.float32) for k in SWEEPABLE}
    keys = jnp.stack([jax.random.PRNGKey(s) for s in range(seeds)])
    t0 = time.perf_counter()
    if devices > 1:
        mesh = parallel.make_mesh(devices)
        by_member = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec(parallel.AXIS))
        sh = parallel.state_shardings(jax.eval_shape(jax.vmap(init), keys, hps), mesh, True)
        hps = jax.device_put(hps, by_member)
        state = jax.jit(jax.vmap(init), out_shardings=sh)(keys, hps)
        vstep = jax.jit(jax.vmap(step), donate_argnums=0, out_shardings=(sh, by_member))
    else:
        state = jax.jit(jax.vmap(init))(keys, hps)
        vstep = jax.jit(jax.vmap(step), donate_argnums=0)
    state, m = vstep(state, hps)
    jax.block_until_ready(m)
    compile_s = time.perf_counter() - t0

    def run(state, iterations):
        import jax

        t0 = time.perf_counter()
        for _ in range(iterations):
            state, m = vstep(state, hps)
            jax.device_get(m)
        return state, time.perf_counter() - t0
    return state, run, compile_s


def sequential(cfg, seeds: int):
    import jax

    from sags_brax.train import make_train

    init, step = make_train(cfg)
    t0 = time.perf_counter()
    jinit = jax.jit(init)
    jstep = jax.jit(step, donate_argnums=0)
    states = []
    for s in range(seeds):
        st, m = jstep(jinit(jax.random.PRNGKey(s)))
        states.append(st)
    jax.block_until_ready(m)
    compile_s = time.perf_counter() - t0

    def run(states, iterations):
        t0 = time.perf_counter()
        out = []
        for st in states:  # one seed after another, each for all its iterations
            for _ in range(iterations):
                st, m = jstep(st)
                jax.device_get(m)
            out.append(st)
        return out, time.perf_counter() - t0
    return states, run, compile_s


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--devices", type=int, default=1)
    p.add_argument("--configs", default="author,default")
    args = p.parse_args()
    if args.devices > 1:  # before JAX starts
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_force_host_"
                                   f"platform_device_count={args.devices}").strip()
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from sags_brax.config import Config, author_config

    wanted = args.configs.split(",")
    rows = [r for r, k in zip([("author settings", author_config()),
                               ("sags_brax default", Config())], ("author", "default"),
                              strict=True) if k in wanted]
    print(f"{args.seeds} seeds, {args.iterations} iterations, {args.repeats} repeats, seeds' "
          f"program on {args.devices} device(s) (seconds per iteration of all seeds; "
          "compile excluded)")
    baselines = ["one program"]
    print(f"{'config':<18} {'vmap s/it':>10} " + " ".join(
        f"{'one-by-one s/it, ' + b:>32} {'ratio':>7} {'range':>13}" for b in baselines)
        + f" {'compile vmap / seq s':>21}")
    for name, cfg in rows:
        v_state, v_run, v_compile = vmapped(cfg, args.seeds, args.devices)
        seq = [sequential(cfg, args.seeds) for _ in baselines]
        s_states = [s_[0] for s_ in seq]
        v_times, s_times = [], [[] for _ in seq]
        ratios = [[] for _ in seq]
        for _ in range(args.repeats):  # alternate, so drift hits every side alike
            v_state, tv = v_run(v_state, args.iterations)
            v_times.append(tv / args.iterations)
            for j, (_, s_run, _) in enumerate(seq):
                s_states[j], ts = s_run(s_states[j], args.iterations)
                s_times[j].append(ts / args.iterations)
                ratios[j].append(ts / tv)
        cols = " ".join(f"{statistics.median(t):>32.3f} {statistics.median(r):>6.2f}x "
                        f"{min(r):>5.2f}-{max(r):.2f}x" for t, r in zip(s_times, ratios,
                                                                          strict=True))
        print(f"{name:<18} {statistics.median(v_times):>10.3f} {cols} {v_compile:>10.1f} / "
              f"{seq[0][2]:.1f}", flush=True)


if __name__ == "__main__":
    main()
