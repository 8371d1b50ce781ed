"""Brax's locomotion suite (ant, halfcheetah, humanoid, ... any registered Brax env) for SAGS.

``SuiteEnv`` wraps a Brax env, gives the ant and the humanoid floor contacts for their
torso and limbs (``sags_brax.envs.ground``: Brax's models collide by their feet only, so a
body that falls over sinks through the floor), and declares its ``TaskSpec``: the
encoder sees the torso's x, y from the physics state by default
(``pipeline_state.q[:2]``: the x-y prior of DADS; Brax's observations exclude the current
position), x alone for halfcheetah. Early termination is off by default (skills need
whole episodes, as in METRA and DADS); with ``terminate=True`` a terminated episode stays
in its last state (reward 0 after, SAGS's reward for no latent step), and with
``end_on_flip=True`` so does one whose body has fallen over (its up axis past 60 degrees
from vertical: ``up_cosine``, the eval's ``upright`` measure). Brax's task reward is
ignored: SAGS brings its own.

A physics blow-up (NaN or huge values) is flagged in ``state.info["bad"]`` and the state
frozen, so that the trainer can drop the episode and count it (``sags_brax.train``).
"""

from __future__ import annotations

import copy
import inspect
import warnings
from types import MappingProxyType
from typing import Any, Mapping, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
from brax import envs as brax_envs
from brax.envs.base import Env, State

from sags_brax.envs import bodies
from sags_brax.envs.ground import FLOOR_GEOMS, solid_ground
from sags_brax.envs.spec import UPRIGHT_COSINE, EnvInfo, EvalProtocol, RenderSpec, TaskSpec
from sags_brax.errors import InputError

BACKENDS = ("mjx", "spring", "positional", "generalized")  # Brax's backends
# A value this large in the physics state counts as a blow-up.
BLOW_UP = 1e6

# Eval defaults for the unbounded suite (METRA's protocol: 48 skills, 200 steps,
# deterministic, 1 x 1 cells); goals at a distance the skills cover.
SUITE_PROTOCOL = EvalProtocol(goals=50, goal_distance=(2.0, 5.0), goal_steps=200, radius=1.0,
                              plan_alpha=0.0, coverage_skills=48, coverage_steps=200,
                              coverage_alpha=0.0, cell=1.0, tours=0, tour_waypoints=2,
                              tour_steps=400)


class Facts(NamedTuple):
    """What a suite env differs in (``FACTS``; an env not there has these defaults)."""
    backend: str = "mjx"   # its default backend
    one_d: bool = False    # motion along x only: the position plane is 1-D
    protocol: EvalProtocol = SUITE_PROTOCOL
    train: Mapping[str, Any] = MappingProxyType({})  # its own over TRAIN_DEFAULTS
    by_method: Mapping[str, Mapping[str, Any]] = MappingProxyType({})  # over train, by method


# Where measured better (docs/suite.md, "Learning per CPU second"): a training episode
# ends at a fall, so that a flipped body is not pushed along.
ENDS_ON_FLIP = MappingProxyType(dict(end_on_flip=True))
# The Ant's also starts afresh on the step after its fall, so that the steps after a fall
# are not frozen ones (70 to 80% of the batch); 3-step returns; a survival reward of 0.1
# and a control cost of 0.05 |a|^2 per step before a fall (Brax's own Ant reward has
# both). 30 minutes: the oracle's coverage 90 -> 299 cells, SAGS's 45 to 79 -> 103
# (random 58). On HalfCheetah, which seldom falls, the same covered less at 30 minutes.
# The Ant's SAGS encoder at lambda_L = 0.5, the top of J_L's bound ||A||_2 / 2 for 2 skills
# (above it J_L's maximum is an encoder that does not move; see HalfCheetah's below): its
# latent step held at 0.6 to 0.8 where at 2 it shrank ten-fold and at 0.25 it ran away
# (30 minutes, seeds 0 to 3: 108, 113, 141, 93 cells; seed 1 at 2: 103, at 0.25: 59;
# random 58). The other methods ignore lambda_L.
# A training episode also ends at a jump out of Brax's healthy_z_range (half the falls
# followed one), and the critics are layer-normed (their TD error was over half their mean Q):
# 30 minutes, SAGS, seeds 1 and 2: 113 / 141 cells, 0.74 / 0.51 upright -> 169 / 154,
# 0.86 / 0.85; seed 0 at 200 iterations: 195, 0.84 (docs/suite.md, "The Ant's falls";
# random 58, 0.29). The layer norm costs about 13% of an iteration's time.
ANT_TRAINING = MappingProxyType(dict(ENDS_ON_FLIP, restart_on_end=True, n_step=3,
                                     alive_bonus=0.1, action_cost=0.05, lambda_l=0.5,
                                     end_unhealthy=True, critic_norm=True))
# With those, SAGS's survival reward at 0.2 keeps its skills up on more seeds at no cost
# in cells (200 iterations, seeds 5 and 0: 164 / 195 cells, 0.72 / 0.84 upright -> 187 /
# 185, 0.82 / 0.93; seed 8: 176, 0.97; random 58). METRA's reward is about 0.2 a step here
# (SAGS's, scaled, about 15 by a run's end): at 0.2 the survival reward is all of it, and
# METRA stood (51 cells against 261 at 0.1). So 0.2 is SAGS's alone (docs/suite.md, "A
# survival reward of 0.2").
ANT_BY_METHOD = MappingProxyType({"sags": MappingProxyType(dict(alive_bonus=0.2))})
# HalfCheetah's SAGS encoder at lambda_L = 0.25, below ||A||_2 / 2 for every 2-skill
# attention: above that bound J_L's maximum is an encoder that does not move, and at the
# default sqrt(8 / n) = 2 its latent shrank 70-fold and the skills stood still (30
# minutes: 9 to 18 cells -> 31, 42 and 42 on three seeds, random 12).
HALFCHEETAH_TRAINING = MappingProxyType(dict(ENDS_ON_FLIP, lambda_l=0.25))


# The default backend is the fastest measured on a 2-core CPU (benchmarks/bench_suite_env.py,
# benchmarks/README.md, 64 envs): ant mjx (12.8k steps/s, spring 12.0k: within noise),
# halfcheetah spring (6.4k against mjx's 3.1k), humanoid mjx (7.5k, spring 5.7k).
FACTS = {
    "ant": Facts(train=ANT_TRAINING, by_method=ANT_BY_METHOD),
    "humanoid": Facts(protocol=SUITE_PROTOCOL.replace(goal_distance=(1.0, 3.0))),
    "halfcheetah": Facts(backend="spring", one_d=True, train=HALFCHEETAH_TRAINING,
                         protocol=SUITE_PROTOCOL.replace(goal_distance=(5.0, 15.0))),
    "hopper": Facts(one_d=True),
    "walker2d": Facts(one_d=True),
    "swimmer": Facts(one_d=True),
    # an arm on a table (its point features: tips_arm, object): goals within its reach
    "pusher": Facts(protocol=SUITE_PROTOCOL.replace(goal_distance=(0.05, 0.3), radius=0.05,
                                                    cell=0.05, goal_steps=100,
                                                    coverage_steps=100)),
}


def facts(name: str) -> Facts:
    return FACTS.get(name, Facts())


# Config fields that differ for the suite (``Config.for_env``): 2 skills, networks of 2 x
# 128 (lr 3e-4, batch 256), a 10^6-transition buffer, Polyak targets, normalised
# observations, the temperature tuned to a target entropy of 0 nats (about 0.24 of action
# noise per dimension: exploration kept, where -action_size let it collapse while the
# rewards were still near 0), 64 episodes of 200 steps and 2,048 gradient steps per
# iteration (one per 6.25 env steps: on 2 cores an iteration is bound by its updates, and
# half the width buys four times as many), discount 0.99, the SAGS encoder at its default
# 3e-6 (the other methods' at theirs), 200 iterations (2.6M env steps) as the ceiling of
# a 30-minute budget (``max_minutes``: 200 Ant iterations took 21 to 28 minutes on 2
# cores on a fast day and 39 to 47 on a slow one, the Humanoid's about an hour;
# docs/suite.md, "Thirty minutes on 2 cores"). Chosen by benchmarks/bench_learning.py on
# Ant and HalfCheetah (docs/suite.md, "Learning per CPU second"): the defaults before
# them, 2 x 256 networks, 512 updates and discount 0.95 at 8 skills, covered 42 Ant cells
# in 10 minutes against this learner's 80. The latent and reward scales stay Config's
# (10 and 100, tuned on Amoeba): 2.5 and 400 did no better on Ant (docs/suite.md, "Why
# Ant stands still").
TRAIN_DEFAULTS = MappingProxyType(dict(
    skills=2, num_envs=64, episode_length=200, hidden_layers=2, hidden_size=128, lr=3e-4,
    discount=0.99, batch_size=256, q_updates=2048, buffer_size=1_000_000, alpha=0.1,
    alpha_mode="tuned", target_entropy=0.0, obs_norm=True, iterations=200, max_minutes=30.0,
    encoder_batch_size=256, random_start=True, checkpoint_every=20, keep_checkpoints=20,
    weight_decay=0.0))


# One GPU (``Config.for_env(env, preset="gpu")``, ``sags-brax train --preset gpu``):
# 4x the episodes per iteration (256 x 200 = 51,200 env steps), 4x the gradient steps
# (8,192 per iteration: one per 6.25 env steps, the CPU default's ratio), batches of 512
# (1,024 for the encoder), a 2 x 10^6 buffer; a checkpoint every 5 iterations
# (400 kept) for the coverage curve; 2,000 iterations as the ceiling of a run that a
# wall-time budget ends (the suite's 30 minutes, or ``--max-minutes``). Sized from the
# GPU's strengths (wide batches and parallel envs are nearly free, sequential updates are
# not), not yet run on one: scripts/gpu_run.py.
GPU_PRESET = MappingProxyType(dict(
    num_envs=256, episode_length=200, batch_size=512, q_updates=8192,
    encoder_batch_size=1024, buffer_size=2_000_000, iterations=2000, checkpoint_every=5,
    keep_checkpoints=400))


def brax_classes() -> dict[str, type]:
    """Brax's registry of env classes by name. Brax offers no public way to list its envs
    or to get a class without building it (``brax.envs.get_environment`` builds), so this
    reads the private ``brax.envs._envs``, here alone; ``tests/test_suite.py`` fails
    loudly if it moves."""
    registry = getattr(brax_envs, "_envs", None)
    if not isinstance(registry, dict):
        raise RuntimeError("brax.envs._envs is gone: this Brax moved its registry; "
                           "sags_brax.envs.suite.brax_classes must read it elsewhere")
    return registry


def brax_names(own=("amoeba", "planar")) -> tuple[str, ...]:
    """Brax's registered envs but ``own`` (ours, registered with Brax too) and ``fast``
    (Brax's test env)."""
    return tuple(sorted(n for n in brax_classes() if n not in (*own, "fast")))


def has_option(name: str, option: str) -> bool:
    """Whether Brax env ``name``'s constructor takes ``option``."""
    return option in inspect.signature(brax_classes()[name].__init__).parameters


def position_option(name: str) -> bool:
    """Whether Brax env ``name`` can put the torso's position in its observation (its
    ``exclude_current_positions_from_observation``; ``observe_position``)."""
    return has_option(name, "exclude_current_positions_from_observation")


def healthy_range(name: str) -> bool:
    """Whether Brax env ``name``'s model has a healthy range of the torso's height (its
    ``healthy_z_range``; ``end_unhealthy``)."""
    return has_option(name, "healthy_z_range")


def features_of(name: str) -> tuple[str, ...]:
    """The encoder features suite env ``name`` offers, the first its default."""
    return ("x", "x_vel", "obs", "xy") if facts(name).one_d else ("xy", "xy_vel", "obs")


def info(name: str) -> EnvInfo:
    """The registry's entry for Brax env ``name`` (its ``facts``; backends: its default
    first)."""
    f = facts(name)
    return EnvInfo(name=name, make=lambda **kw: SuiteEnv(name, **kw), features=features_of(name),
                   backends=(f.backend, *(b for b in BACKENDS if b != f.backend)),
                   train_defaults=MappingProxyType({**TRAIN_DEFAULTS, **f.train}),
                   method_defaults=f.by_method, suite=True,
                   position_option=position_option(name),
                   healthy_range=healthy_range(name),
                   check_point=lambda f: bodies.parse(name, f),
                   presets=MappingProxyType({"gpu": GPU_PRESET}), protocol=f.protocol)


class SuiteEnv(Env):
    """A Brax env with a SAGS ``TaskSpec``.

    Args:
      name: a registered Brax env (``brax_names()``).
      features: ``xy`` (torso position, default; ``x`` for 1-D envs), ``xy_vel`` (position
        and velocity; ``x_vel``), ``obs`` (the whole observation: no planning), or a
        point feature ``<body>[.axes]`` (``sags_brax.envs.bodies``: e.g. ``torso.xyz``,
        pusher's ``tips_arm.xyz``).
      backend: a Brax backend (``BACKENDS``); default the fastest measured here.
      random_start: Brax's reset noise on the initial pose (True, default) or none.
      terminate: keep Brax's early termination (off by default).
      end_on_flip: end an episode once the body has fallen over (off by default; only
        for a body that can fall: ``up_cosine``).
      observe_position: the observation includes the torso's position (Brax's
        ``exclude_current_positions_from_observation=False``; off by default), which
        the encoder's features and so the reward depend on.
      **kwargs: passed to the Brax env's constructor.
    """

    def __init__(self, name: str, features: str | None = None, backend: str | None = None,
                 random_start: bool = True, terminate: bool = False,
                 end_on_flip: bool = False, observe_position: bool = False, **kwargs):
        if name not in brax_classes():
            raise InputError(f"unknown env {name!r}; allowed: {', '.join(brax_names())}")
        backend = backend or facts(name).backend
        if backend not in BACKENDS:
            raise InputError(f"unknown backend {backend!r} for {name}; allowed: "
                             f"{', '.join(BACKENDS)}")
        cls = brax_classes()[name]
        params = inspect.signature(cls.__init__).parameters
        opts = dict(kwargs)
        if "terminate_when_unhealthy" in params:
            opts.setdefault("terminate_when_unhealthy", bool(terminate))
        if not random_start and "reset_noise_scale" in params:
            opts["reset_noise_scale"] = 0.0
        if "exclude_current_positions_from_observation" in opts:
            raise InputError("exclude_current_positions_from_observation: set by "
                             "observe_position=True/False")
        if observe_position:
            if not position_option(name):
                raise InputError(f"observe_position: {name} has no option to observe its "
                                 "position; allowed: " + ", ".join(
                                     n for n in brax_names() if position_option(n)))
            opts["exclude_current_positions_from_observation"] = False
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                self._env = cls(backend=backend, **opts)
            except (KeyError, ValueError, NotImplementedError) as e:
                raise InputError(f"env {name!r} has no backend {backend!r} ({e}); "
                                 f"allowed: {', '.join(BACKENDS)}") from None
        if name in FLOOR_GEOMS:  # Brax's model collides by its feet only
            solid_ground(self._env, name)
        self.name, self.backend_name = name, backend
        self._obs_size: int | None = None
        self.random_start, self.terminate = bool(random_start), bool(terminate)
        self.observe_position = bool(observe_position)
        self.feature = features or features_of(name)[0]
        if self.feature == "xy" and facts(name).one_d:
            self.feature = "x"  # the generic default name maps to the 1-D plane
        self.end_on_flip = self.end_unhealthy = False
        self.spec = self._spec(self.feature)
        if end_on_flip:
            self.ending_on_flip()  # refuses a body that cannot fall
            self.end_on_flip = True

    def _spec(self, feature: str) -> TaskSpec:
        """The ``TaskSpec`` for ``feature``: the torso's kinds (``features_of``), the whole
        observation, or a point feature (``sags_brax.envs.bodies``: a body's position,
        which is then the position plane too, with goals around where it rests)."""
        name = self.name
        one_d = facts(name).one_d
        pos_names = ("x",) if one_d else ("x", "y")
        p = len(pos_names)
        kinds = features_of(name)
        pos = lambda s: s.pipeline_state.q[..., :p]
        origin = None
        if feature == kinds[0]:
            feats, names, zero = pos, pos_names, ()
        elif feature == kinds[1]:
            feats = lambda s: jnp.concatenate([pos(s), s.pipeline_state.qd[..., :p]], -1)
            names, zero = pos_names + tuple(f"v{n}" for n in pos_names), tuple(range(p, 2 * p))
        elif feature == "obs":
            feats, names, zero = (lambda s: s.obs), tuple(
                f"obs{i}" for i in range(self.observation_size)), ()
        elif feature not in kinds:
            info(name).check_feature(feature)  # a point feature, or one line saying why not
            point = bodies.body_point(name, feature, self.sys.link_names,
                                      "x" if one_d else "xy")
            body = feature.partition(".")[0]
            pos_names = names = tuple(f"{body}.{bodies.AXES[a]}" for a in point.axes)
            pos = feats = lambda s: point(s.pipeline_state)
            zero, origin = (), bodies.rest_position(self.sys.mj_model, point)
        return TaskSpec(
            name=name, feature=feature, feature_names=names, features=feats,
            position_names=pos_names, position=pos,
            goal_dims=None if feature == "obs" else tuple(range(len(pos_names))),
            zero_dims=zero, bounds=None, goal_origin=origin,
            protocol=info(name).protocol,
            render=RenderSpec(lambda: self.sys.mj_model,
                              lambda s: s.pipeline_state.q, ("track", "side"), track=True),
            start_names=self._start_names(pos_names if feature in kinds else ("x", "y")[:p]),
            up_cosine=up_cosine(self.sys.mj_model))

    def _start_names(self, torso: tuple[str, ...]) -> tuple[str, ...]:
        """What ``reset_at`` sets: the first entries of ``q``, the torso's position where
        the model's root joint is free or a slide (``torso``), else the first joints'
        names (an arm's angles)."""
        mj = self.sys.mj_model
        if mj.njnt and mj.jnt_type[0] == mujoco.mjtJoint.mjJNT_HINGE:
            return tuple(mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, j)
                         for j in range(min(len(torso), mj.njnt)))
        return torso

    def ending_on_flip(self) -> SuiteEnv:
        """This env, sharing its built model, with episodes that end once the body has
        fallen over (the trainer's with ``config.end_on_flip``: ``build.training_env``)."""
        if self.spec.up_cosine is None:
            raise InputError(f"end_on_flip: {self.name} has no body that can fall over (no "
                             "free root joint or pitch hinge); allowed only for one that has")
        out = copy.copy(self)
        out.end_on_flip = True
        return out

    def ending_when_unhealthy(self) -> SuiteEnv:
        """This env, sharing its built model, with episodes that also end where Brax's
        own rule calls the body unhealthy: its torso's height outside the model's
        ``healthy_z_range`` (the Ant's 0.2 to 1.0: a jump as well as a sinking torso;
        the trainer's with ``config.end_unhealthy``)."""
        if not healthy_range(self.name):
            raise InputError(f"end_unhealthy: {self.name} has no healthy range of its "
                             "torso's height; allowed: " + ", ".join(
                                 n for n in brax_names() if healthy_range(n)))
        out = copy.copy(self)
        out.end_unhealthy = True
        return out

    # -- Brax Env API --
    def reset(self, rng: jax.Array) -> State:
        state = self._observed(self._env.reset(rng))
        return self._clean(state, state, jnp.zeros((), jnp.float32))

    def reset_at(self, rng: jax.Array, start: jax.Array) -> State:
        """Reset with the first entries of ``q`` at ``start`` (``spec.start_names``: the
        torso's position; an arm's first joint angles). For the torso the observation is
        unchanged, since it excludes the current position, or with ``observe_position``
        starts with it (as Brax's observations start with ``q``)."""
        state = self._env.reset(rng)
        ps = state.pipeline_state
        start = jnp.asarray(start, jnp.float32)
        q = ps.q.at[: start.shape[-1]].set(start)
        ps = self._env.pipeline_init(q, ps.qd)
        obs = state.obs.at[: start.shape[-1]].set(start) if self.observe_position else state.obs
        state = self._observed(state.replace(pipeline_state=ps, obs=obs))
        return self._clean(state, state, jnp.zeros((), jnp.float32))

    def _observed(self, state: State) -> State:
        """``state`` with the observation the agent sees: Brax's (an env may change it)."""
        return state

    def step(self, state: State, action: jax.Array) -> State:
        nxt = self._observed(self._env.step(state, jnp.clip(action, -1.0, 1.0)))
        ps = nxt.pipeline_state
        bad = ~(_finite(ps.q) & _finite(ps.qd) & _finite(nxt.obs))
        stop = bad | (state.info["bad"] > 0) | (state.done > 0)  # done: 0 unless ending
        out = jax.tree.map(lambda new, old: jnp.where(stop, old, new), nxt, state)
        return self._clean(out, state, jnp.maximum(state.info["bad"], bad.astype(jnp.float32)))

    def _clean(self, state: State, prev: State, bad) -> State:
        """Same keys and dtypes from reset on; reward 0 (SAGS brings its own); done by
        Brax's rule (``terminate``) or by a fall (``end_on_flip``), else never."""
        done = jnp.asarray(state.done if self.terminate else 0.0, jnp.float32)
        if self.end_on_flip:
            flipped = self.spec.up_cosine(state.pipeline_state.q) < UPRIGHT_COSINE
            done = jnp.maximum(done, flipped.astype(jnp.float32))
        if self.end_unhealthy:  # Brax's rule (ant.py, humanoid.py) on the torso's height
            lo, hi = self._env._healthy_z_range
            z = state.pipeline_state.x.pos[0, 2]
            done = jnp.maximum(done, ((z < lo) | (z > hi)).astype(jnp.float32))
        info = {**prev.info, "bad": bad}
        return state.replace(reward=jnp.zeros((), jnp.float32),
                             done=done, info=info)

    @property
    def observation_size(self) -> int:
        """From the shape of a traced reset: Brax's own property runs ``reset`` eagerly,
        which on MJX compiles about a thousand small programs (30 s on 2 cores)."""
        if self._obs_size is None:
            obs = jax.eval_shape(self.reset, jax.random.PRNGKey(0)).obs
            self._obs_size = int(obs.shape[-1])
        return self._obs_size

    @property
    def action_size(self) -> int:
        return self._env.action_size

    @property
    def backend(self) -> str:
        return self.backend_name

    @property
    def dt(self):
        return self._env.dt

    @property
    def sys(self):
        return self._env.sys


def up_cosine(mj: mujoco.MjModel):
    """``qpos [..., nq] -> cos`` of the angle between the root body's up axis and vertical,
    read off the model's root joints: a free joint's quaternion (ant, humanoid: ``w, x, y,
    z`` at ``qpos[3:7]``, up-axis z-component ``1 - 2 (x^2 + y^2)``), or a planar body's
    pitch hinge about y (halfcheetah, hopper, walker2d: ``cos(qpos[k])``). ``None`` for a
    model with neither (an arm, a swimmer: nothing to fall over)."""
    if mj.njnt == 0:
        return None
    if mj.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE:
        k = int(mj.jnt_qposadr[0]) + 3
        return lambda q: 1.0 - 2.0 * (q[..., k + 1] ** 2 + q[..., k + 2] ** 2)
    root = mj.jnt_bodyid[0]
    for j in range(mj.njnt):
        if mj.jnt_bodyid[j] != root:
            break
        if (mj.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
                and abs(abs(float(mj.jnt_axis[j][1])) - 1.0) < 1e-6):
            k = int(mj.jnt_qposadr[j])
            return lambda q: jnp.cos(q[..., k])
    return None


def _finite(x) -> jax.Array:
    return jnp.all(jnp.isfinite(x) & (jnp.abs(x) < BLOW_UP))
