"""Zero-shot motion planning (Algorithm 2, Sec. III-F) and skill rollouts.

Each step of closed-loop planning: ``dl = L(target) - L(s_t)``, ``C = sign(dl)`` and an
attention ``A`` by one of three rules, then act with ``w = A * C`` (SAGS; another method
plans by its own rule, ``sags_brax.methods``: METRA's ``w = dl / ||dl||``). The target is the
env's ``spec.target_features(features(s_t), goal)`` (the goal's position, zero velocity
where velocity is a feature; ``sags_brax.envs.spec``), so planning runs in any feature
space and arrival is measured in the env's position plane.

- ``direction``: ``A = |dl| / ||dl||_1``, the rule the original code used (default);
- ``paper``: eq. 17, ``A = log sigmoid(C * dl) / ||log sigmoid(C * dl)||_1``, taken in
  magnitude so that A is a valid attention (non-negative, sums to 1): as printed, every
  entry is negative and would flip ``w``. It weighs dimensions with small ``|dl|`` most;
- ``argmax``: one-hot at the largest ``log sigmoid(C * dl)``, i.e. the largest ``|dl|``
  (the exact maximiser of ``A . log sigmoid(C * dl)`` over the simplex).

Beyond the paper, for bodies with momentum (``EvalProtocol.on_arrival`` and
``approach``, per env): the rest action after arrival (Algorithm 2's ``while not
arrived`` taken literally) and on the way in, where the body moves fast for the distance
left (``follow_waypoints``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sags_brax import envs
from sags_brax.errors import InputError

ATTENTION_RULES = ("direction", "paper", "argmax")
ON_ARRIVAL = ("plan", "stop")  # after the last waypoint: plan on to it, or stop (Algorithm 2)


# -- what a rollout or a plan is asked: checked once, at the public entry points -----------
def _number(v) -> bool:
    return (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
            and math.isfinite(v))


# each value's kind: (what is allowed, in words or as the choices; its test)
ALLOWED = {
    "steps": ("an integer >= 1", lambda v: isinstance(v, (int, np.integer))
              and not isinstance(v, bool) and v >= 1),
    "alpha": ("a finite number >= 0", lambda v: _number(v) and v >= 0),
    "radius": ("a finite number > 0", lambda v: _number(v) and v > 0),
    "approach": ("a finite number >= 0 (0: off)", lambda v: _number(v) and v >= 0),
    "rule": (ATTENTION_RULES, lambda v: v in ATTENTION_RULES),
    "on_arrival": (ON_ARRIVAL, lambda v: v in ON_ARRIVAL),
}
_CHOICE_NAMES = {"rule": "attention rule", "on_arrival": "on_arrival"}


def check_value(kind: str, value, name: str | None = None, error=InputError):
    """``value`` if ``ALLOWED[kind]`` allows it, else a one-line ``error`` naming it as
    ``name`` (default ``kind``; the CLI gives its flag) and saying what is allowed."""
    allowed, ok = ALLOWED[kind]
    if isinstance(value, str) is isinstance(allowed, tuple) and ok(value):
        return value
    if isinstance(allowed, tuple):
        raise error(f"unknown {_CHOICE_NAMES[kind]} {value!r}; allowed: {', '.join(allowed)}")
    raise error(f"{name or kind} {value!r} is out of range; allowed: {allowed}")


def check_request(error=InputError, **values) -> None:
    """Every value given (not None) of a rollout or plan request, by kind (``steps=``,
    ``alpha=``, ``radius=``, ``approach=``, ``rule=``, ``on_arrival=``): ``check_value``."""
    for kind, value in values.items():
        if value is not None:
            check_value(kind, value, error=error)


class PlanSettings(NamedTuple):
    """How a closed-loop plan runs (``follow_waypoints``), resolved: ``plan_settings``."""
    radius: float      # arrival within this distance in the position plane
    alpha: float       # the acting temperature
    rule: str          # the attention rule (``ATTENTION_RULES``)
    on_arrival: str    # after the last waypoint (``ON_ARRIVAL``)
    approach: float    # rest on the way in (0: off)


def plan_settings(protocol, radius=None, alpha=None, rule=None, on_arrival=None,
                  approach=None, error=InputError) -> PlanSettings:
    """The env's eval ``protocol``'s planning settings with those given instead, each
    checked (``check_value``): the one place where they are resolved."""
    s = PlanSettings(radius=protocol.radius if radius is None else radius,
                     alpha=protocol.plan_alpha if alpha is None else alpha,
                     rule=protocol.rule if rule is None else rule,
                     on_arrival=protocol.on_arrival if on_arrival is None else on_arrival,
                     approach=protocol.approach if approach is None else approach)
    check_request(error, **s._asdict())
    return s._replace(radius=float(s.radius), alpha=float(s.alpha),
                      approach=float(s.approach))


# -- Algorithm 2 ------------------------------------------------------------------------------
_MAGNITUDE = {  # each rule's unnormalised attention from ``dl`` and ``C = sign(dl)``
    "direction": lambda dl, c: jnp.abs(dl),
    "paper": lambda dl, c: jnp.abs(jax.nn.log_sigmoid(c * dl)),
    "argmax": lambda dl, c: jax.nn.one_hot(jnp.argmax(jax.nn.log_sigmoid(c * dl), axis=-1),
                                           dl.shape[-1]),
}


def plan_skill(dl: jax.Array, rule: str = "direction"):
    """``(A, C)`` for a desired latent step ``dl`` (last axis = skills), ``rule`` one of
    ``ATTENTION_RULES`` (checked by the caller)."""
    c = jnp.where(dl < 0, -1.0, 1.0)
    mag = _MAGNITUDE[rule](dl, c)
    total = jnp.sum(mag, axis=-1, keepdims=True)
    n = dl.shape[-1]
    a = jnp.where(total > 0, mag / jnp.where(total > 0, total, 1.0), 1.0 / n)
    return a, c


class Policy:
    """What a rollout needs: the env, ``act(obs, w, key, temperature) -> env action``,
    ``latent_fn(features) -> L`` (both closing over parameters) and ``plan_fn(L(target),
    L(s), rule) -> w``, the method's zero-shot skill (``plan_skill`` for SAGS)."""

    def __init__(self, env, act, latent_fn, plan_fn=None):
        self.env, self.act, self.latent_fn = env, act, latent_fn
        self.plan_fn = sags_plan if plan_fn is None else plan_fn
        self.spec = env.spec


def sags_plan(target: jax.Array, now: jax.Array, rule: str = "direction") -> jax.Array:
    """Algorithm 2's skill towards a target: ``w = A * C`` of ``plan_skill(L(target) -
    L(s_t), rule)``."""
    a, c = plan_skill(target - now, rule)
    return a * c


def _record(pol: Policy, state) -> dict:
    """What a rollout keeps of each state: observation, features, position and (for
    filming) the model's ``qpos``."""
    spec = pol.spec
    rec = {"obs": state.obs, "feat": spec.features(state), "pos": spec.position(state)}
    if spec.render is not None:
        rec["qpos"] = spec.render.qpos(state)
    return rec


def _stack(recs: dict, last: dict) -> dict:
    return {k: jnp.concatenate([v, last[k][None]], axis=0) for k, v in recs.items()}


def skill_rollout(pol: Policy, w, steps: int, key, alpha, start, random=False) -> dict:
    """Roll out the fixed skill ``w = A * C`` for ``steps`` steps from ``start`` (the
    spec's ``start_names``) at temperature ``alpha``. Returns the records (``_record``),
    each ``[steps + 1, ...]``. ``random``: act uniformly at random instead (the chance
    level of the eval); ``alpha`` and ``random`` may be traced scalars."""
    k0, key = jax.random.split(key)
    state = pol.env.reset_at(k0, start)

    def body(state, k):
        if random is True:
            action = random_action(pol.env, k)
        else:
            action = pol.act(state.obs, w, k, alpha)
            if random is not False:  # a traced flag: one compiled rollout serves both
                action = jnp.where(random, random_action(pol.env, k), action)
        return pol.env.step(state, action), _record(pol, state)

    last, recs = jax.lax.scan(body, state, jax.random.split(key, steps))
    return _stack(recs, _record(pol, last))


def random_action(env, key) -> jax.Array:
    """A uniformly random action: a random row of the action table (discrete envs) or
    uniform in [-1, 1]^action_size."""
    if envs.has_action_table(env):
        table = envs.action_table(env)
        return table[jax.random.randint(key, (), 0, table.shape[0])]
    return jax.random.uniform(key, (env.action_size,), minval=-1.0, maxval=1.0)


def follow_waypoints(pol: Policy, waypoints, max_steps: int, radius: float, key,
                     alpha: float = 0.01, rule: str = "direction", start=None,
                     random: bool = False, stop=False, approach=0.0):
    """Closed-loop planning along ``waypoints`` ``[k, P]`` (a goal is ``k = 1``).

    The target switches to the next waypoint once within ``radius`` of the current one.
    After the last one is reached the planner goes on planning to it (``stop`` False), or
    acts as Algorithm 2's ``while not arrived`` loop, checked at every step (``stop``
    True): while within ``radius`` of the last waypoint the body gets the env's rest
    action (``spec.rest_action``: all zeros, no thrust or turn, by default; the reacher's
    brakes its joints), and should it coast or fall out
    of the radius the planner takes over again. ``approach`` > 0 slows a body with
    momentum on its way in (``_approaching``): the rest action replaces the planner's
    whenever the last step moved the position by more than ``approach`` times the
    distance left to the target. Returns ``(records, reached [k] first-arrival step or
    -1)``; ``random`` acts uniformly at random instead (the chance level); ``alpha``,
    ``radius``, ``random``, ``stop`` and ``approach`` may be traced scalars."""
    k = waypoints.shape[0]
    k0, key = jax.random.split(key)
    state = pol.env.reset_at(k0, start)
    spec = pol.spec

    def body(carry, kk):
        state, i, reached, t, before = carry
        pos = spec.position(state)
        hit = jnp.linalg.norm(pos - waypoints[i]) < radius
        reached = jnp.where(hit & (reached[i] < 0), reached.at[i].set(t), reached)
        at_last = hit & (i == k - 1)  # within the radius of the last waypoint, now
        i = jnp.where(hit, jnp.minimum(i + 1, k - 1), i)
        if random is True:
            action = random_action(pol.env, kk)
        else:
            feat = spec.features(state)
            w = pol.plan_fn(pol.latent_fn(spec.target_features(feat, waypoints[i])),
                            pol.latent_fn(feat), rule)
            action = pol.act(state.obs, w, kk, alpha)
            if random is not False:  # a traced flag
                action = jnp.where(random, random_action(pol.env, kk), action)
        rest = _approaching(pos, before, waypoints[i], approach)
        if stop is not False:  # Algorithm 2: no planning while arrived
            rest = rest | (stop & at_last)
        action = jnp.where(rest, spec.rest_action(state, action), action)
        return (pol.env.step(state, action), i, reached, t + 1, pos), _record(pol, state)

    pos0 = spec.position(state)
    init = (state, jnp.zeros((), jnp.int32), -jnp.ones((k,), jnp.int32), jnp.zeros((), jnp.int32),
            pos0)
    (last, i, reached, t, _), recs = jax.lax.scan(body, init, jax.random.split(key, max_steps))
    # the last state may arrive too
    hit = jnp.linalg.norm(spec.position(last) - waypoints[i]) < radius
    reached = jnp.where(hit & (reached[i] < 0), reached.at[i].set(t), reached)
    return _stack(recs, _record(pol, last)), reached


def _approaching(pos, before, target, approach) -> jax.Array:
    """Whether to rest on the way in: the last step (``before`` to ``pos``) moved more than
    ``approach`` times the distance left to ``target``, so that the body's speed falls
    with the distance (a step of 0.14 against an arrival radius of 0.02 passes through it
    between two steps, and cannot stop inside it). Never where ``approach`` is 0."""
    moved = jnp.linalg.norm(pos - before)
    return (approach > 0) & (moved > approach * jnp.linalg.norm(pos - target))


def make_policy(env, nets, policy_params, enc_params) -> Policy:
    learner, method = nets.learner, nets.method

    def act(obs, w, key, temperature):
        return learner.act(policy_params, obs, w, key, temperature)[0]

    def latent_fn(feat):
        return method.represent(enc_params, feat)

    return Policy(env, act, latent_fn, method.plan)


def latent_gradients(latent_fn, xy, base, dims):
    """``L`` and its gradient with respect to the position features ``dims`` (the spec's
    ``goal_dims``: x, y) at points ``xy`` ``[P, len(dims)]``, on the features ``base``
    (``TaskSpec.field_base()``) with those entries set. ``latent_fn`` maps one feature
    vector to ``[n]``. Returns ``(latents [P, n], grads [P, n, len(dims)])``."""
    idx = jnp.asarray(dims)

    def f(p):
        return latent_fn(base.at[idx].set(p))

    xy = jnp.asarray(xy, jnp.float32)
    return jax.vmap(f)(xy), jax.vmap(jax.jacfwd(f))(xy)
