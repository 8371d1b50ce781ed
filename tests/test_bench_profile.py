"""The profile's bare chain holds the update loop's matrix products, no fewer.

``benchmarks/bench_profile.py`` reads the update loop's throughput as a fraction of a bare
chain of the same products: that holds only if XLA compiles the same products into both.
Until 2026-12-18 the chain's two forward passes were one input through one set of
weights, XLA merged them, and the chain ran 14 of a 5-layer update's 19 products."""

from __future__ import annotations

import os
import sys

import jax

from sags_brax.config import Config
from sags_brax.train import init, make_trainer, update_policy

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(__file__)), "benchmarks"))
import bench_profile  # noqa: E402


def test_matmul_flops_by_hand():
    # layers 12 -> 128 -> 9, batch 4: per layer two forward products and the weight
    # gradient; the input gradient for the second layer only
    per_update = 2 * 4 * (3 * 12 * 128 + 4 * 128 * 9)
    assert bench_profile.matmul_flops([12, 128, 9], batch=4, updates=3) == 3 * per_update


def test_chain_compiles_the_update_loops_products():
    layers = 2
    cfg = Config(hidden_layers=layers, hidden_size=16, batch_size=8, q_updates=3,
                 num_envs=2, episode_length=5, buffer_size=20, encoder_batch_size=10,
                 relabel=False)
    tr, hp = make_trainer(cfg), cfg.hyper()
    state = jax.eval_shape(lambda k: init(tr, k, hp), jax.random.PRNGKey(0))
    loop = jax.jit(lambda s: update_policy(tr, s.agent, s.buffer, None, s.key, hp)[0])
    sizes = bench_profile.update_sizes(cfg)
    assert len(sizes) == layers + 2
    chain, args = bench_profile.bare_chain(sizes, cfg.batch_size, cfg.q_updates)
    # per layer 2 forward products and the weight gradient; the input gradient for every
    # layer but the first
    expected = 4 * (layers + 1) - 1
    assert bench_profile.count_products(loop.lower(state).compile()) == expected
    assert bench_profile.count_products(chain.lower(*args).compile()) == expected
