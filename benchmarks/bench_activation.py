"""The networks' ELU written with ``exp`` (``sags_brax.networks.elu``) against
``jax.nn.elu`` (``expm1``), in whole training iterations, side by side in one process.

    python benchmarks/bench_activation.py [--configs author default sac] [--repeats 7]

For each config, two training steps are built from the same ``make_train``: one traced
with ``jax.nn.elu`` swapped in for ``sags_brax.networks.elu``, one with ours. Both are
compiled first; then their iterations alternate (old, new, old, new, ...), each from its
own state, so drift in the machine's speed hits both alike. Printed: median and range of
seconds per iteration, and the ratio of the medians. Configs: ``author`` (the original
code's settings, 1,200 updates of batch 32), ``default`` (Amoeba's defaults, 200 updates
of batch 256), ``sac`` (the continuous learner on Amoeba, 256 x 256 critics and actor).
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import jax.numpy as jnp

from sags_brax import networks
from sags_brax.config import Config, author_config
from sags_brax.train import make_train

CONFIGS = {
    "author": author_config,
    "default": Config,
    "sac": lambda: Config(agent="sac", alpha_mode="tuned", target_entropy=-2.0, lr=3e-4,
                          weight_decay=0.0, hidden_layers=2, hidden_size=256),
}


def built(cfg, activation):
    """``(jitted step, state after 2 iterations)`` with ``activation`` as the networks' ELU
    while it is traced."""
    ours = networks.elu
    networks.elu = activation
    try:
        init, step = make_train(cfg)
        jstep = jax.jit(step)
        state = jax.jit(init)(jax.random.PRNGKey(0))
        for _ in range(2):  # compile, and fill the buffer a little
            state, m = jstep(state)
        jax.block_until_ready(m)
    finally:
        networks.elu = ours
    return jstep, state


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--configs", nargs="+", choices=sorted(CONFIGS),
                   default=["author", "default", "sac"])
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args()

    x = jnp.linspace(-20.0, 20.0, 400_001)
    dv = jnp.max(jnp.abs(networks.elu(x) - jax.nn.elu(x)))
    dg = jnp.max(jnp.abs(jax.vmap(jax.grad(networks.elu))(x) - jax.vmap(jax.grad(jax.nn.elu))(x)))
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}; max |ours - jax.nn.elu| on "
          f"[-20, 20]: value {float(dv):.1e}, gradient {float(dg):.1e}")
    print(f"{'config':8s} {'jax.nn.elu s/it':>22s} {'ours s/it':>22s} {'old / new':>10s}")
    for name in args.configs:
        cfg = CONFIGS[name]()
        sides = {"old": built(cfg, jax.nn.elu), "new": built(cfg, networks.elu)}
        times = {"old": [], "new": []}
        for _ in range(args.repeats):
            for side, (jstep, state) in sides.items():
                t0 = time.perf_counter()
                state, m = jstep(state)
                jax.block_until_ready(m)
                times[side].append(time.perf_counter() - t0)
                sides[side] = (jstep, state)
        med = {k: statistics.median(v) for k, v in times.items()}
        cell = {k: f"{med[k]:.3f} ({min(v):.3f}-{max(v):.3f})" for k, v in times.items()}
        print(f"{name:8s} {cell['old']:>22s} {cell['new']:>22s} "
              f"{med['old'] / med['new']:>9.2f}x", flush=True)


if __name__ == "__main__":
    main()
