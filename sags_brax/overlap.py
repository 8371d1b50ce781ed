"""One run's step on two devices: the encoder's updates beside the policy's.

An iteration's policy updates (``train.Phases.q``) and encoder updates (``Phases.enc``)
start from the same collected batch and the encoder as it was before that batch (Sec.
III-E: the rewards use it), and neither reads what the other computes. XLA's CPU backend
runs one program on about one core (benchmarks/README.md, "One core of two"), while two
host devices run two programs at once. So with two devices the step is four programs:
the iteration's random draws (``train.Phases.draw``) and the collection on device 0, then
the policy updates on device 0 and the encoder's on device 1, side by side; the encoder's
result comes back to device 0, where the whole state lives between steps (checkpoints,
evals and resumes see the state as ever). The draws are a program of their own because
their random-number kernels were about 70% of the collection's compile time: on their
own they compile with the brief programs' options (``compile_cache.quick``: -O1 for
pure-jnp envs, which gives the same values as XLA's default there; docs/scale.md).

Each program computes what its part of the one-program step computes, and a run gives
bitwise the same numbers either way (tests/test_overlap.py). An Amoeba iteration at the
defaults ran 1.17x faster (1.08 to 1.40 per pair; ``benchmarks/bench_overlap.py``).

Used by ``runner.train`` for a single run on one device when a second device is there
(the command line makes one host device a core) and the step has both kinds of update;
``SAGS_BRAX_OVERLAP=0`` turns it off.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable

import jax
from jax.sharding import SingleDeviceSharding

ENV_OFF = "SAGS_BRAX_OVERLAP"


def usable(config, devices: int | None, available: int | None = None) -> bool:
    """Whether a single run of ``config`` goes on two devices: the caller asked for no
    device count (``devices`` None; 1 is one device, more is data parallel), a second
    device is there (``available``: default the local devices), the env is Amoeba or the
    planar body (where it was measured; a suite env keeps the one program, whose MJX
    physics was not tried beside a second device's work), the step has both kinds of
    update, and ``SAGS_BRAX_OVERLAP`` is not 0."""
    from sags_brax.envs import SUITE_NAMES

    if os.environ.get(ENV_OFF, "1") == "0" or devices is not None:
        return False
    if available is None:
        available = len(jax.local_devices()) if jax.process_count() == 1 else 1
    return (available >= 2 and config.env not in SUITE_NAMES and bool(config.q_updates)
            and bool(config.encoder_updates))


def _on(tree, device):
    """Abstract values of ``tree`` (arrays or shapes) placed on ``device``."""
    sh = SingleDeviceSharding(device)
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sh), tree)


def _compile(fn, args, name: str, donate: tuple[int, ...], options=None, key_args=None):
    return jax.jit(fn, donate_argnums=donate, compiler_options=options)


def _ahead(program, args):
    """``program`` compiled for ``args()`` now (a jitted function, as ``compile_cache.
    compiled`` gives for MJX envs, would compile at its first call, and again at the next
    for arguments committed to a device where the first were not)."""
    return program.lower(*args()).compile() if hasattr(program, "lower") else program


def make_step(phases, like, compile: Callable[..., Any] = _compile, devices=None,
              quick=None, key_args=None):
    """``step(state) -> (state, metrics)`` of ``phases`` (``train.make_train``'s
    ``step.phases``) over two devices, its programs compiled for ``like`` (a state, its
    shapes, or a function that gives them) by ``compile(fn, args, name, donate, options,
    key_args)`` (default: ``jax.jit``; the runner passes ``compile_cache.compiled``), the
    draws' with ``quick`` as options. ``devices``: the two (default: the first two local).

    Each program's arguments are abstract values traced from ``like`` (the collection
    among them), and ``args`` is a function that traces them, once for the four: with
    ``key_args`` (what determines ``like``'s types, e.g. the init's arguments when
    ``like`` is the init's result, as ``compile_cache.compiled`` takes them), a warm run
    whose four programs all load from the cache traces nothing: the step was ready 0.55
    to 0.8 s sooner in a warm Amoeba run (0.33 to 0.53 s after ``make_train``, against
    0.92 to 1.15 s, four pairs on 2026-12-17's slow VM)."""
    d0, d1 = devices or jax.local_devices()[:2]
    to0, to1 = SingleDeviceSharding(d0), SingleDeviceSharding(d1)

    def collect(rest, enc_params, draws):
        col = phases.collect(rest.replace(enc_params=enc_params), None, draws)
        # the rewards and latents are only for the metrics: not handed on
        return (col._replace(r=None, lat=None, entropy=None, bad=None),
                phases.collect_metrics(col))

    def q(agent, buffer, enc_params, k_q):
        return phases.q(agent, buffer, enc_params, k_q, None)

    def enc(enc_params, enc_opt, feat, a, c, k_enc):
        return phases.enc(enc_params, enc_opt, feat, a, c, k_enc, None)

    traced, lock = {}, threading.Lock()

    def args_of(name):
        def args():
            with lock:  # traced once, by the first program that compiles
                if not traced:
                    s = _on(like() if callable(like) else like, d0)
                    rest = s.replace(enc_params=None, enc_opt=None)
                    draws = _on(jax.eval_shape(phases.draw, s.key), d0)
                    col = jax.eval_shape(collect, rest, s.enc_params, draws)[0]
                    traced.update({
                        "step-draw": (s.key,),
                        "step-collect": (rest, s.enc_params, draws),
                        "step-q": (col.agent, col.buffer, s.enc_params, col.k_q),
                        "step-enc": _on((s.enc_params, s.enc_opt, col.feat, col.a, col.c,
                                         col.k_enc), d1)})
            return traced[name]
        return args

    jobs = [(phases.draw, "step-draw", (), quick), (collect, "step-collect", (0,), None),
            (q, "step-q", (0,), None), (enc, "step-enc", (0, 1), None)]

    def build(job):
        fn, name, donate, options = job
        args = args_of(name)
        return _ahead(compile(fn, args if key_args is not None else args(), name, donate,
                              options, key_args), args)

    # compiled side by side (no cache, Amoeba's default: 4.95 s, against 7.91 s with the
    # draws inside the collection's program; benchmarks/bench_compile.py)
    with ThreadPoolExecutor(len(jobs), thread_name_prefix="sags-compile") as pool:
        draw_p, collect_p, q_p, enc_p = pool.map(build, jobs)

    def step(state):
        enc_in = jax.device_put((state.enc_params, state.enc_opt), to1)
        col, m = collect_p(state.replace(enc_params=None, enc_opt=None), state.enc_params,
                           draw_p(state.key))
        enc_out = enc_p(*enc_in, *jax.device_put((col.feat, col.a, col.c, col.k_enc), to1))
        agent, q_m = q_p(col.agent, col.buffer, state.enc_params, col.k_q)
        enc_params, enc_opt, enc_m = jax.device_put(enc_out, to0)
        # metric keys in order, as one program's output dict has them
        return (phases.finish(col, agent, enc_params, enc_opt),
                dict(sorted({**m, **q_m, **enc_m}.items())))

    return step
