"""Where a training iteration's time goes, and how far each part is from this machine's
limit, measured in one run.

    python benchmarks/bench_profile.py [--config author|default] [--repeats 5]

Parts of one iteration, through the step's own phases (``sags_brax.train``'s functions,
each jitted alone, timed after compile, median of ``--repeats``): the random draws, the collection
(the env and the policy, ``num_envs`` episodes, with the relabelling of the buffer by the
encoder), the policy update loop (``q_updates`` soft-Q steps in one ``lax.scan``; it and
the bare chain below alternate, loop, chain, loop, ...), the encoder updates, and the
host round trip of the metrics. Then the limits, at the same
shapes: the update loop's throughput against a bare ``lax.scan`` chain of the same matrix
products (per update and layer: the online and target forward ``x W``, the backward
``dY W^T``, but for the first layer, and ``X^T dY``). Both do the same matrix-product
FLOPs (counted from the shapes: XLA's cost analysis counts a loop body once; the script
prints how many products each compiled program holds, which must match), so the ratio
of their times is the update loop's fraction of the bare chain's throughput.
"""

from __future__ import annotations

import argparse
import re
import statistics
import time

import jax

from sags_brax.config import Config, author_config
from sags_brax.train import init, make_trainer, step, update_encoder, update_policy


def timed(f, *args, repeats: int):
    jax.block_until_ready(f(*args))  # compile
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), min(ts), max(ts)


def timed_pair(f, f_args, g, g_args, repeats: int):
    """``f`` and ``g`` timed alternately (f, g, f, g, ...), so that drift in the machine's
    speed hits both alike: their ``(median, min, max)`` and the per-pair ratios ``g / f``."""
    for fn, a in ((f, f_args), (g, g_args)):
        jax.block_until_ready(fn(*a))  # compile
    tf, tg = [], []
    for _ in range(repeats):
        for fn, a, ts in ((f, f_args, tf), (g, g_args, tg)):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*a))
            ts.append(time.perf_counter() - t0)
    stats = lambda ts: (statistics.median(ts), min(ts), max(ts))
    return stats(tf), stats(tg), [b / a for a, b in zip(tf, tg, strict=True)]


def count_products(compiled) -> int:
    """The matrix products (``dot`` instructions) in a compiled program
    (``jax.jit(f).lower(...).compile()``): a loop body's products appear once."""
    return len(re.findall(r" dot\(", compiled.as_text()))


def matmul_flops(sizes, batch: int, updates: int) -> float:
    """Matrix-product FLOPs of ``updates`` soft-Q updates, ``2 * batch * a * b`` a
    product: per layer the online and the target forward ``x W`` and the weight gradient
    ``X^T dY``, and for every layer but the first the input gradient ``dY W^T`` (the
    observations' gradient is never formed)."""
    pairs = list(zip(sizes[:-1], sizes[1:], strict=True))
    products = sum(3 * a * b for a, b in pairs) + sum(a * b for a, b in pairs[1:])
    return updates * 2.0 * batch * products


def update_sizes(cfg: Config) -> list[int]:
    """The widths of a Q update's layers for ``cfg``: the input (observation and skill),
    the hidden layers and the action table."""
    from sags_brax.agents import make_learner
    from sags_brax.build import make_env

    env = make_env(cfg)
    return [env.observation_size + cfg.skills] + [cfg.hidden_size] * cfg.hidden_layers + \
        [make_learner(cfg, env).table.shape[0]]


def bare_chain(sizes, batch: int, updates: int):
    """A ``lax.scan`` of the update's matrix products at its shapes, and only those
    (``matmul_flops``): per layer the online forward ``x W`` and the target network's
    ``x' W'`` (its own weights and inputs), backward ``dY W^T`` (not for the first
    layer) and ``X^T dY``, with no activations between them (XLA keeps all 19 products
    of a 5-layer update; a ``tanh`` between layers made the chain 1.2x slower at the
    default's shapes). Each step reads its own minibatch of inputs, as an update does,
    so that XLA can neither merge the two forward passes nor hoist the target's out of
    the loop. Before 2026-12-18 both passes started from one input through the same
    weights, and XLA merged them: that chain ran 14 of the update's 19 products, and its
    FLOP/s and the loop / chain ratio were counted as if it ran all 20 of
    ``4 * layers``."""
    key, k_t, k_x, k_x1 = jax.random.split(jax.random.PRNGKey(0), 4)
    pairs = list(zip(sizes[:-1], sizes[1:], strict=True))

    def weights(k):
        return [jax.random.normal(k_, s) * 0.05
                for k_, s in zip(jax.random.split(k, len(pairs)), pairs, strict=True)]

    ws, wts = weights(key), weights(k_t)
    xs = jax.random.normal(k_x, (updates, batch, sizes[0]))
    x1s = jax.random.normal(k_x1, (updates, batch, sizes[0]))

    @jax.jit
    def run(ws, wts, xs, x1s):
        def body(ws, inputs):
            x, xt = inputs
            acts = []
            for w, wt in zip(ws, wts, strict=True):
                acts.append(x)
                x = x @ w
                xt = xt @ wt
            dy = x - xt
            grads = []
            for i in reversed(range(len(ws))):
                grads.append(acts[i].T @ dy)
                if i:
                    dy = dy @ ws[i].T
            ws = [w - 1e-6 * g for w, g in zip(ws, reversed(grads), strict=True)]
            return ws, ()
        ws, _ = jax.lax.scan(body, ws, (xs, x1s))
        return ws
    return run, (ws, wts, xs, x1s)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", choices=("author", "default"), default="author")
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    cfg = author_config() if args.config == "author" else Config()
    tr, hp = make_trainer(cfg), cfg.hyper()
    state = jax.jit(lambda k: init(tr, k, hp))(jax.random.PRNGKey(0))
    jstep = jax.jit(lambda s: step(tr, s, hp))
    for _ in range(3):  # fill the buffer a little
        state, _ = jstep(state)

    # the parts: the step's own phases (sags_brax.train), each a program of its own
    key = jax.random.PRNGKey(1)
    t_step = timed(lambda s: jstep(s)[1], state, repeats=args.repeats)
    draw = jax.jit(lambda k: draw(tr, k))
    collect = jax.jit(lambda s, d: collect(tr, s, d, hp))
    draws = draw(state.key)
    col = collect(state, draws)
    t_draw = timed(draw, state.key, repeats=args.repeats)
    t_col = timed(collect, state, draws, repeats=args.repeats)
    t_enc = timed(jax.jit(lambda e, o, ep, k: update_encoder(tr, e, o, ep, k, hp)[0]),
                  state.enc_params, state.enc_opt, col.episodes, key, repeats=args.repeats)
    # both compiled once, ahead: the programs timed are the ones whose products are counted
    upd_args = (col.agent, col.buffer, state.enc_params, key)
    updates = jax.jit(lambda agent, buffer, enc, k: update_policy(
        tr, agent, buffer, enc, k, hp)[0]).lower(*upd_args).compile()
    sizes = update_sizes(cfg)
    chain, chain_args = bare_chain(sizes, cfg.batch_size, cfg.q_updates)
    chain = chain.lower(*chain_args).compile()
    t_upd, t_chain, ratios = timed_pair(updates, upd_args, chain, chain_args,
                                        repeats=args.repeats)
    f_upd = f_chain = matmul_flops(sizes, cfg.batch_size, cfg.q_updates)
    n_upd, n_chain = count_products(updates), count_products(chain)
    _, m = jstep(state)
    jax.block_until_ready(m)
    t0 = time.perf_counter()
    for _ in range(20):
        jax.device_get(m)
    t_host = (time.perf_counter() - t0) / 20

    print(f"config: {args.config} ({cfg.num_envs} envs x {cfg.episode_length} steps, "
          f"{cfg.q_updates} updates of batch {cfg.batch_size}, {cfg.hidden_layers} x "
          f"{cfg.hidden_size}); median (min-max) of {args.repeats}")
    print(f"whole iteration          {t_step[0]:.3f} s ({t_step[1]:.3f}-{t_step[2]:.3f})")
    print(f"policy update loop       {t_upd[0]:.3f} s ({t_upd[1]:.3f}-{t_upd[2]:.3f}) = "
          f"{t_upd[0] / t_step[0]:.0%} of the iteration; {f_upd / 1e9:.2f} GFLOP, "
          f"{f_upd / t_upd[0] / 1e9:.1f} GFLOP/s")
    for name, t in (("random draws", t_draw), ("collection + relabel", t_col),
                    ("encoder updates", t_enc)):
        print(f"{name:24s} {t[0]:.3f} s ({t[1]:.3f}-{t[2]:.3f}) = "
              f"{t[0] / t_step[0]:.0%} of the iteration")
    path = t_draw[0] + t_col[0] + max(t_upd[0], t_enc[0])
    print(f"two-device critical path {path:.3f} s (draws + collection + the longer of the "
          f"policy's and the encoder's updates) = {path / t_step[0]:.0%} of the iteration")
    print(f"bare matmul chain        {t_chain[0]:.3f} s ({t_chain[1]:.3f}-{t_chain[2]:.3f}); "
          f"{f_chain / 1e9:.2f} GFLOP, {f_chain / t_chain[0] / 1e9:.1f} GFLOP/s")
    print(f"matrix products compiled: update loop {n_upd}, bare chain {n_chain} (per "
          f"update: {4 * (len(sizes) - 1) - 1} expected)")
    print(f"update loop / bare chain throughput: {t_chain[0] / t_upd[0]:.2f} (ratio of the "
          f"medians; per alternating pair {min(ratios):.2f} to {max(ratios):.2f}, median "
          f"{statistics.median(ratios):.2f})")
    print(f"metrics host round trip  {t_host * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
