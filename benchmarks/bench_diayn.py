"""Our DIAYN at QDax's settings: gradient steps/s against QDax DIAYN's measured figure.

    python benchmarks/bench_diayn.py [--iterations 10] [--repeats 3]

QDax's DIAYN settings: SAC-style networks of 2 x 256 (policy, twin critics and the
discriminator), batch 256, one discriminator update with every SAC update. Here: the
continuous agent (``agent=sac``) on Amoeba (a 2-D body; QDax's figure is on a 2-D point
maze), 32 episodes of 200 steps per iteration, 200 SAC updates and 200 discriminator
updates (8 epochs of 25 minibatches of 256 over the new transitions) per iteration: one
gradient step = one SAC update + one discriminator update, as QDax counts it.

Prints, per repeat (compile excluded), gradient steps/s and env steps/s for DIAYN and, in
the same process at the same settings, for SAGS (the ratio shows what DIAYN's reward and
discriminator cost against SAGS's); then the ratio to QDax 0.5.0 DIAYN's 90 to 120
gradient steps/s (370 to 470 env steps/s), a fact measured on this machine class by the
issue's author: QDax is not installed or run here. Last, the ceiling of any
implementation on this machine: the FLOPs of one gradient step (XLA's cost analysis of the
compiled iteration, with and without its updates: the analysis counts a loop's body once)
against a bare chain of 256 x 256 matrix products at batch 256 timed in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax

from sags_brax.config import Config
from sags_brax.train import make_train

QDAX_GRAD_STEPS = (90.0, 120.0)
QDAX_ENV_STEPS = (370.0, 470.0)


def qdax_settings(method: str) -> Config:
    return Config(method=method, agent="sac", hidden_layers=2, hidden_size=256, batch_size=256,
                  num_envs=32, episode_length=200, q_updates=200, encoder_batch_size=256,
                  encoder_epochs=8, lr=3e-4, buffer_size=1_000_000, weight_decay=0.0)


def timed(cfg: Config, iterations: int, repeats: int) -> list[float]:
    """Seconds per iteration of each repeat (the first call, which compiles, excluded)."""
    init, step = make_train(cfg)
    state = jax.jit(init)(jax.random.PRNGKey(0))
    jstep = jax.jit(step, donate_argnums=0)
    state, m = jstep(state)
    jax.block_until_ready(m)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(iterations):
            state, m = jstep(state)
            jax.device_get(m)  # as the runner does every iteration
        out.append((time.perf_counter() - t0) / iterations)
    return out


def step_flops(cfg: Config) -> float:
    """FLOPs of one gradient step (one SAC update and one discriminator update): the
    compiled iteration's cost with its updates less without; XLA's analysis counts each
    ``scan`` body once, so the difference is one body of each."""
    def cost(c):
        init, step = make_train(c)
        st = jax.eval_shape(init, jax.random.PRNGKey(0))
        ca = jax.jit(step).lower(st).compile().cost_analysis()
        return (ca[0] if isinstance(ca, list) else ca)["flops"]

    return cost(cfg) - cost(cfg.replace(q_updates=0, encoder_epochs=0))


def bare_matmul_rate(n: int = 256, reps: int = 2000) -> float:
    """FLOP/s of a chain of ``[n, n] @ [n, n]`` products (ELU between, as the MLPs)."""
    w = jax.random.normal(jax.random.PRNGKey(0), (n, n)) / n ** 0.5

    @jax.jit
    def chain(x):
        return jax.lax.fori_loop(0, reps, lambda i, x: jax.nn.elu(x @ w), x)

    x = jax.random.normal(jax.random.PRNGKey(1), (n, n))
    jax.block_until_ready(chain(x))
    t0 = time.perf_counter()
    jax.block_until_ready(chain(x))
    return 2 * n ** 3 * reps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    res = {}
    for method in ("diayn", "sags"):
        cfg = qdax_settings(method)
        assert cfg.encoder_updates == cfg.q_updates
        secs = timed(cfg, args.iterations, args.repeats)
        grads = [cfg.q_updates / s for s in secs]
        envs = [cfg.num_envs * cfg.episode_length / s for s in secs]
        res[method] = grads
        print(f"{method:<6} grad steps/s " + ", ".join(f"{g:,.0f}" for g in grads)
              + f" (median {statistics.median(grads):,.0f}); env steps/s "
              + ", ".join(f"{e:,.0f}" for e in envs))
    g = statistics.median(res["diayn"])
    print(f"DIAYN / SAGS at the same settings: {g / statistics.median(res['sags']):.2f}x")
    print(f"DIAYN vs QDax DIAYN's {QDAX_GRAD_STEPS[0]:.0f}-{QDAX_GRAD_STEPS[1]:.0f} grad "
          f"steps/s: {g / QDAX_GRAD_STEPS[1]:.1f}x to {g / QDAX_GRAD_STEPS[0]:.1f}x "
          "(goal >= 3x; QDax's figure is a fact from this machine class, not run here)")
    flops = step_flops(qdax_settings("diayn"))
    rate = bare_matmul_rate()
    print(f"one gradient step: {flops / 1e9:.2f} GFLOP; bare 256 x 256 matmul chain: "
          f"{rate / 1e9:.1f} GFLOP/s; ceiling {rate / flops:,.0f} grad steps/s, ours at "
          f"{g * flops / rate:.2f} of it")


if __name__ == "__main__":
    main()
