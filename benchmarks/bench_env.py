"""Amoeba env steps/s through the Brax env API against a bare jnp loop of the same
dynamics, at the same batch, measured side by side in one run.

    python benchmarks/bench_env.py [--batch 32] [--steps 2000]

Both sides run ``lax.scan`` over steps of random actions from the 3 x 3 table; the API
side goes through ``jax.vmap(env.step)`` on ``brax.envs.base.State``, the bare side
updates an ``[batch, 3]`` pose array with the same equations written inline.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

from sags_brax.envs import ACTION_TABLE
from sags_brax.envs.amoeba import Amoeba


def bare_loop(batch: int, steps: int):
    table = jnp.asarray(ACTION_TABLE)

    def run(key):
        def body(pose, k):
            a = table[jax.random.randint(k, (batch,), 0, 9)]
            th = pose[:, 2] + a[:, 1] * (jnp.pi / 20)
            th = jnp.arctan2(jnp.sin(th), jnp.cos(th))
            x = jnp.clip(pose[:, 0] + a[:, 0] * 0.02 * jnp.cos(th), -1, 1)
            y = jnp.clip(pose[:, 1] + a[:, 0] * 0.02 * jnp.sin(th), -1, 1)
            pose = jnp.stack([x, y, th], -1)
            obs = jnp.stack([x, y, jnp.cos(th), jnp.sin(th)], -1)
            return pose, obs.sum()

        pose, s = jax.lax.scan(body, jnp.zeros((batch, 3)), jax.random.split(key, steps))
        return pose, s
    return jax.jit(run)


def api_loop(batch: int, steps: int):
    env = Amoeba()
    table = jnp.asarray(ACTION_TABLE)

    def run(key):
        state = jax.vmap(env.reset)(jax.random.split(key, batch))

        def body(state, k):
            a = table[jax.random.randint(k, (batch,), 0, 9)]
            state = jax.vmap(env.step)(state, a)
            return state, state.obs.sum()

        state, s = jax.lax.scan(body, state, jax.random.split(key, steps))
        return state.pipeline_state, s
    return jax.jit(run)


def rate(fn, batch: int, steps: int, repeats: int) -> float:
    jax.block_until_ready(fn(jax.random.PRNGKey(0)))
    best = float("inf")
    for r in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(jax.random.PRNGKey(r + 1)))
        best = min(best, time.perf_counter() - t0)
    return batch * steps / best


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, nargs="+", default=[32, 1024])
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    print(f"{'batch':>6} {'env API steps/s':>16} {'bare jnp steps/s':>17} {'ratio':>6}")
    for b in args.batch:
        api = rate(api_loop(b, args.steps), b, args.steps, args.repeats)
        bare = rate(bare_loop(b, args.steps), b, args.steps, args.repeats)
        print(f"{b:>6} {api:>16,.0f} {bare:>17,.0f} {api / bare:>6.2f}")


if __name__ == "__main__":
    main()
