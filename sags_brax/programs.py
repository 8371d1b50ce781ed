"""The one compile seam: every program sags_brax runs is built here.

This module alone decides ``jax.jit``, shardings, ``vmap`` over a sweep's members,
donation and caching:

- ``run_programs(configs, devices)``: a run's ``init`` and ``step`` for one member (a
  plain run: the step of ``train.make_train``) or several that differ only in seed and
  ``config.SWEEPABLE`` values (a sweep: one ``jax.vmap`` over the whole ``TrainState``,
  the members' seeds and values compiled in as constants), on one device or split over a
  mesh of ``devices`` (``sags_brax.parallel``: one run's episodes and minibatches, or a
  sweep's members). The step donates its state.
- ``eval_kernels(agent)``: the jitted rollouts, plans, latent field and encoder of the
  eval, figures and planner, shared by every agent of one structure (the parameters are
  arguments), so a second seed's agent, or the untrained row, compiles nothing new;
  ``eval_draws(key, build)``: the eval's random draws as one program, shared likewise;
  ``initial_params(config, env, seed)``: the networks as initialised, one program.
- ``enable_cache()``: JAX's persistent compilation cache, which the command line turns on,
  so a second process of the same shapes loads its programs from disk.

Caches: jit's own, JAX's persistent cache, and ``_EVAL``, the eval programs by structure.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from sags_brax import parallel
from sags_brax.build import init_networks, make_env, make_networks
from sags_brax.config import SWEEPABLE, Config
from sags_brax.planning import follow_waypoints, latent_gradients, skill_rollout
from sags_brax.train import make_train

ENV_OFF = "SAGS_BRAX_COMPILE_CACHE"
ENV_DIR = "SAGS_BRAX_CACHE"


# -- JAX's persistent cache ----------------------------------------------------------------
def cache_dir() -> str:
    return os.environ.get(ENV_DIR) or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "sags_brax", "jax")


def enable_cache(path: str | None = None) -> str | None:
    """Point JAX's compilation cache at ``path`` (default ``cache_dir()``, from
    ``$SAGS_BRAX_CACHE``) and cache every program, however quick to compile (an eval makes
    dozens of small ones); returns the directory, or ``None`` when
    ``SAGS_BRAX_COMPILE_CACHE=0`` or the directory cannot be created."""
    if os.environ.get(ENV_OFF, "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    path = path or cache_dir()
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None  # a read-only home: run without the cache
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


# -- a run's programs -----------------------------------------------------------------------
@dataclasses.dataclass
class RunPrograms:
    """A run's compiled ``init() -> state`` and ``step(state) -> (state, metrics)``, the
    state donated to the step. ``slots`` maps each member the program computes to its
    place on the state's member axis (a sweep's; a plain run's state has none)."""

    configs: list[Config]
    env: Any
    learner: Any
    mesh: Any
    init: Callable[[], Any]
    step: Callable[[Any], tuple[Any, dict]]
    slots: dict[int, int]
    _step_of: Callable | None = None  # a sweep's: the step of some members, for a state

    @property
    def sweep(self) -> bool:
        """Whether the state has a member axis (several members in one program)."""
        return self._step_of is not None

    def member(self, tree, k: int):
        """Member ``k``'s part of a state or metrics of this program."""
        return jax.tree.map(lambda x: x[self.slots[k]], tree) if self.sweep else tree

    def host_member(self, tree, k: int):
        """Member ``k``'s part of a state (or any tree of this program) as host arrays: on
        one device only its part is copied; a tree split over processes is gathered
        first."""
        if self.mesh is None:
            return parallel.to_host(self.member(tree, k))
        return self.member(parallel.to_host(tree), k)

    def params(self, state, k: int):
        """Member ``k``'s ``(policy_params, enc_params)`` as host arrays."""
        return self.host_member((self.learner.policy_params(state.agent), state.enc_params), k)

    def narrow(self, state, going: list[int]):
        """Once the members still ``going`` are no more than the devices, the program of
        those alone and their state (padded to the device count by the last one again);
        else ``(self, state)``. A sweep's step costs by its members (8 Amoeba members about
        1 s an iteration on 2 cores, one member on each device about 0.3 s) and a new
        program a compile,
        so this happens once (docs/speed.md)."""
        ndev = 1 if self.mesh is None else self.mesh.devices.size
        keep = fewer(going, len(self.slots_used), ndev) if self.sweep else None
        if keep is None:
            return self, state
        at = jnp.asarray([self.slots[k] for k in keep])
        shard = None if self.mesh is None else NamedSharding(self.mesh, P(parallel.AXIS))
        state = jax.jit(lambda s: jax.tree.map(lambda x: x[at], s), out_shardings=shard)(state)
        slots = {k: keep.index(k) for k in set(keep)}
        return dataclasses.replace(self, step=self._step_of(keep, state), slots=slots), state

    @property
    def slots_used(self) -> set[int]:
        return set(self.slots.values())

    def restored(self, template, state):
        """A state read from a checkpoint (host arrays of ``template``'s structure) placed
        as ``init`` places its state, with its dtypes: what the compiled step takes."""
        state = jax.tree.map(lambda t, x: np.asarray(x, t.dtype), template, state)
        if self.mesh is None:
            return jax.device_put(state)
        return parallel.place(state, parallel.state_shardings(state, self.mesh,
                                                              members=self.sweep))


def fewer(going: list[int], size: int, devices: int) -> list[int] | None:
    """The members a sweep's smaller program computes, once those still ``going`` are no
    more than the ``devices`` the members split over: they, padded (by the last one again)
    to that many; None while more are going, with none going, or when the program's
    ``size`` members are already no more than the devices."""
    if not going or len(going) > devices or devices >= size:
        return None
    return going + going[-1:] * (devices - len(going))


def run_programs(configs: list[Config], devices: int | None = None) -> RunPrograms:
    """The programs of a run of ``configs`` (one member, or a sweep's: they differ only in
    seed and ``SWEEPABLE`` values) over ``devices`` (``parallel.check_devices``). The
    members' configs share one env and one set of networks."""
    config, sweep = configs[0], len(configs) > 1
    mesh = parallel.check_devices(devices, config, len(configs) if sweep else None)
    env = make_env(config)  # the eval's (whole episodes; the trainer's: build.training_env)
    init, step = make_train(config, env, mesh=None if sweep else mesh)
    nets = make_networks(config, env)
    if sweep:
        # constants of the compiled program (the same on every process)
        hps = {k: np.asarray([c.hyper()[k] for c in configs], np.float32) for k in SWEEPABLE}
        keys = np.stack([np.asarray(jax.random.PRNGKey(c.seed)) for c in configs])

        def init_fn():
            return jax.vmap(init)(keys, hps)

        def step_of(idx):
            sub = {k: v[list(idx)] for k, v in hps.items()}
            return lambda s: jax.vmap(step)(s, sub)
        args = ()
    else:
        init_fn, step_of = init, None
        args = (jax.random.PRNGKey(config.seed),)  # an argument: one program for any seed
    like = jax.eval_shape(init_fn, *args)
    out_sh = {}
    if mesh is not None:
        shardings = parallel.state_shardings(like, mesh, members=sweep)
        like = jax.tree.map(lambda x, sh: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sh),
                            like, shardings)
        m_sh = NamedSharding(mesh, P(parallel.AXIS) if sweep else P())
        metrics = jax.eval_shape(step_of(range(len(configs))) if sweep else step, like)[1]
        out_sh = {"out_shardings": (shardings, jax.tree.map(lambda _: m_sh, metrics))}

    def compiled_step(idx, state_like):
        """The step of members ``idx`` compiled ahead for states like ``state_like``, so a
        run's iterations time the step, not its compile."""
        fn = step_of(idx) if sweep else step
        return jax.jit(fn, donate_argnums=0, **out_sh).lower(state_like).compile()

    init_p = jax.jit(init_fn, **({} if mesh is None else {"out_shardings": shardings}))
    members = list(range(len(configs)))
    return RunPrograms(configs=list(configs), env=env, learner=nets.learner, mesh=mesh,
                       init=lambda: init_p(*args), step=compiled_step(members, like),
                       slots={k: k for k in members},
                       _step_of=compiled_step if sweep else None)


# -- the eval's programs --------------------------------------------------------------------
_EVAL: dict = {}  # eval programs by what they depend on (``_structure``), the newest last
_EVAL_SIZE = 16


def _cached(key, build: Callable[[], Any]):
    """``_EVAL[key]``, built by ``build()`` the first time (the oldest dropped past
    ``_EVAL_SIZE``)."""
    try:
        hash(key)
    except TypeError:  # unhashable options: not shared
        return build()
    program = _EVAL.get(key)
    if program is None:
        if len(_EVAL) >= _EVAL_SIZE:
            _EVAL.pop(next(iter(_EVAL)))
        program = _EVAL[key] = build()
    return program


class EvalKernels:
    """The jitted kernels for every agent of one structure. ``ref`` is the first such
    agent: only its env and networks are used (through ``ref.policy``); the parameters
    come in as arguments. Each kernel is a ``jax.jit`` of a ``jax.vmap`` over its batch,
    compiled once per batch shape and static option (steps, rule); the temperature, the
    radius and the random-action flag are arguments. ``traces`` counts each kernel's
    traces (tracing MJX is slow)."""

    def __init__(self, ref):
        self.traces: dict[str, int] = {}

        def count(name):
            self.traces[name] = self.traces.get(name, 0) + 1

        # the key is split into one per rollout inside the program: eagerly, each split
        # would be a program of its own to compile
        def rollouts(pp, ep, w, key, starts, alpha, random, steps):
            count("rollouts")
            p = ref.policy(pp, ep)
            return jax.vmap(lambda w_, k, s: skill_rollout(p, w_, steps, k, alpha, s, random))(
                w, jax.random.split(key, w.shape[0]), starts)

        def plans(pp, ep, wps, key, starts, radius, alpha, random, stop, approach, max_steps,
                  rule):
            count("plans")
            p = ref.policy(pp, ep)
            return jax.vmap(lambda g, k, s: follow_waypoints(p, g, max_steps, radius, k, alpha,
                                                             rule, s, random, stop, approach))(
                wps, jax.random.split(key, wps.shape[0]), starts)

        def field(pp, ep, pts):
            spec = ref.env.spec  # the plane's features: the position's first entries
            dims = (spec.goal_dims or tuple(range(pts.shape[-1])))[: pts.shape[-1]]
            return latent_gradients(ref.policy(pp, ep).latent_fn, pts, spec.field_base(),
                                    dims)

        def encode(ep, feat):
            return ref.policy(None, ep).latent_fn(feat)

        self.rollouts = jax.jit(rollouts, static_argnames=("steps",))
        self.plans = jax.jit(plans, static_argnames=("max_steps", "rule"))
        self.field, self.encode = jax.jit(field), jax.jit(encode)


def _structure(agent) -> tuple:
    """What an agent's kernels depend on: its class, its config but for seed and run
    length, and the env's class and simple options."""
    env = agent.env
    opts = tuple(sorted((k, v) for k, v in vars(env).items()
                        if isinstance(v, (bool, int, float, str))))
    return (type(agent), agent.config.replace(seed=0, iterations=1), type(env), opts)


def eval_kernels(agent) -> EvalKernels:
    """The kernels of ``agent`` (see ``EvalKernels``), shared by its structure."""
    try:
        key = ("kernels", _structure(agent))
    except TypeError:
        key = None
    return _cached(key, lambda: EvalKernels(agent)) if key else EvalKernels(agent)


def eval_draws(key, build: Callable[[], Callable]):
    """The eval's draws program ``jax.jit(build())``, shared by every eval whose draws
    ``key`` (all they depend on) is the same."""
    return _cached(("draws", key), lambda: jax.jit(build()))


def initial_params(config: Config, env, seed: int):
    """``(policy_params, enc_params)`` of ``config``'s networks as initialised from
    ``seed`` (what training starts from), through one program shared by every seed."""
    def build():
        nets = make_networks(config, env)

        def init(key):
            state, enc_params, _ = init_networks(nets, env.spec, key, config.hyper())
            return nets.learner.policy_params(state), enc_params
        return jax.jit(init)

    struct = (config.replace(seed=0, iterations=1), type(env))
    return _cached(("init", struct), build)(jax.random.PRNGKey(seed))
