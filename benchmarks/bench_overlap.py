"""One run's step as one program against the same step on two devices (sags_brax.overlap).

    python benchmarks/bench_overlap.py [--configs default author planar] [--repeats 8]

For each config, in one process with two XLA host devices: the one-program step
(``jax.jit(step)``, on device 0, as before) and ``overlap.make_step`` (the collection and
the policy updates on device 0, the encoder's updates on device 1 beside them), each
from its own state of the same seed, timed alternately (``--iters`` steps per timing).
Prints each one's median (min-max) seconds per iteration and the ratio one / two per
pair. The two give bitwise the same states (tests/test_overlap.py); this measures only
the time. Needs a quiet machine: both sides use the second core.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                           + " --xla_force_host_platform_device_count=2").strip()

CONFIGS = ("default", "author", "planar")


def config_of(name: str):
    from sags_brax.config import Config, author_config

    if name == "author":
        return author_config()
    return Config.for_env("planar") if name == "planar" else Config()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--configs", nargs="+", choices=CONFIGS, default=list(CONFIGS))
    p.add_argument("--repeats", type=int, default=8)
    p.add_argument("--iters", type=int, default=3)
    args = p.parse_args()

    import jax
    import numpy as np

    from sags_brax import overlap
    from sags_brax.train import make_train

    print("| config | one program, s / iteration | two devices, s / iteration | one / two "
          "(per pair) |")
    print("|---|---|---|---|")
    for name in args.configs:
        init, step = make_train(config_of(name))
        key = jax.random.PRNGKey(0)
        steps = {"one": jax.jit(step, donate_argnums=0),
                 "two": overlap.make_step(step.phases, jax.eval_shape(init, key))}
        states = {k: jax.jit(init)(key) for k in steps}
        for k, f in steps.items():  # compile and warm up
            states[k], _ = f(states[k])
            jax.block_until_ready(states[k])
        times: dict = {k: [] for k in steps}
        for _ in range(args.repeats):
            for k, f in steps.items():
                t0 = time.perf_counter()
                for _ in range(args.iters):
                    states[k], m = f(states[k])
                jax.block_until_ready((states[k], m))
                times[k].append((time.perf_counter() - t0) / args.iters)
        one, two = (np.asarray(times[k]) for k in ("one", "two"))
        r = one / two

        def show(t):
            return f"{np.median(t):.3f} ({t.min():.3f}-{t.max():.3f})"

        print(f"| {name} | {show(one)} | {show(two)} | {np.median(r):.2f} "
              f"({r.min():.2f}-{r.max():.2f}) |", flush=True)


if __name__ == "__main__":
    main()
