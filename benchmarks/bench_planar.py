"""Planar body (MJX) env steps/s, and offscreen rendering frames/s.

    python benchmarks/bench_planar.py [--batch 32 128] [--steps 200] [--no-render]

Env: ``jax.vmap(env.step)`` inside ``lax.scan`` over random actions in [-1, 1]^2 from
random starts, as the trainer runs it; best of ``--repeats`` after one compile.
Render: a 200-step rollout filmed at 320 x 240 through each camera, with and without the
trail (shadows off), frames per second of rendering alone.
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np


def env_rate(batch: int, steps: int, repeats: int) -> tuple[float, float]:
    """(env steps per wall second, per CPU second of this process): the second is what
    an idle machine would give on one core when others compete for the CPU."""
    from sags_brax.envs.planar import PlanarBody

    env = PlanarBody(random_start=True)

    @jax.jit
    def run(key):
        k0, k1 = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(k0, batch))

        def body(s, k):
            a = jax.random.uniform(k, (batch, 2), minval=-1.0, maxval=1.0)
            s = jax.vmap(env.step)(s, a)
            return s, s.obs[:, 0].sum()

        return jax.lax.scan(body, state, jax.random.split(k1, steps))[1]

    jax.block_until_ready(run(jax.random.PRNGKey(0)))
    best, best_cpu = float("inf"), float("inf")
    for r in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        jax.block_until_ready(run(jax.random.PRNGKey(r + 1)))
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return batch * steps / best, batch * steps / best_cpu


def render_rates(steps: int = 200) -> list[tuple[str, bool, float, float]]:
    from sags_brax import render

    t = np.arange(steps + 1)
    poses = np.stack([0.8 * np.sin(t / 40), 0.6 * np.sin(t / 25), t * 0.05], -1)
    out = []
    for camera in ("top", "angled"):
        for trail in (False, True):
            stats = render.Stats()
            spec, _ = render.resolve("planar")
            clips = render.make_clips([poses], [0.5, -0.5], None, 0.05, spec,
                                      render.film_model(spec).nq)
            frames = render.frame_stream(clips, "planar", 320, 240, camera, "tile", None,
                                         trail, 0, stats)
            next(frames)  # the GL context and first frame
            stats.seconds, stats.images = 0.0, 0
            c0 = time.process_time()
            for _ in frames:
                pass
            cpu = time.process_time() - c0
            out.append((camera, trail, stats.images / stats.seconds, stats.images / cpu))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batch", type=int, nargs="+", default=[32])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--no-render", action="store_true")
    args = p.parse_args()
    print(f"{'batch':>6} {'planar env steps/s':>19} {'per CPU-second':>15}")
    for b in args.batch:
        wall, cpu = env_rate(b, args.steps, args.repeats)
        print(f"{b:>6} {wall:>19,.0f} {cpu:>15,.0f}")
    if not args.no_render:
        from sags_brax.render import gl_backend

        print(f"render 320x240, MUJOCO_GL={gl_backend()}")
        for camera, trail, fps, cpu in render_rates():
            print(f"  camera {camera:<7} trail {'on ' if trail else 'off'} {fps:7.0f} frames/s "
                  f"({cpu:5.0f} per CPU-second)")


if __name__ == "__main__":
    main()
