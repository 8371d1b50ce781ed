"""Environments behind one API, Brax's ``Env``; ``make(name)`` builds any of them.

- ``amoeba``: the paper's kinematic 2-D body (pure JAX); ``planar``: the same body as MJX
  physics. Both are registered with Brax, so ``brax.envs.get_environment("amoeba")`` works
  after ``import sags_brax``.
- Any registered Brax env by name (``ant``, ``halfcheetah``, ``humanoid``, ...), wrapped
  by ``SuiteEnv`` (``sags_brax.envs.suite``).

Every built env carries ``env.spec``, a ``TaskSpec`` (``sags_brax.envs.spec``): what SAGS
needs from it. Every env name has an entry in ``REGISTRY``, an ``EnvInfo``: what the
config needs to know before building it (``info(name)``). Adding an env is a module that
defines the env and its ``EnvInfo``, and one line in ``_OWN`` below (``_WRAPPED`` for a
Brax env given a module of its own, as the reacher: ``sags_brax.envs.reacher``).
"""

from __future__ import annotations

import jax.numpy as jnp
from brax import envs as brax_envs

from sags_brax.envs import amoeba, planar, reacher, suite
from sags_brax.envs.arena import ACTION_TABLE
from sags_brax.envs.spec import EnvInfo, EvalProtocol, StoppingRule, TaskSpec
from sags_brax.errors import InputError

_OWN = (amoeba.INFO, planar.INFO)
for _info in _OWN:
    brax_envs.register_environment(_info.name, _info.make)

# Brax's envs that have a module of their own here (not registered with Brax: Brax's
# own name keeps Brax's env).
_WRAPPED = (reacher.INFO,)

REGISTRY: dict[str, EnvInfo] = {i.name: i for i in _OWN}
REGISTRY.update({n: suite.info(n) for n in suite.brax_names(tuple(REGISTRY))})
REGISTRY.update({i.name: i for i in _WRAPPED})
SUITE_NAMES = tuple(n for n, i in REGISTRY.items() if i.suite)
ENV_NAMES = tuple(sorted(n for n, i in REGISTRY.items() if not i.suite)) + SUITE_NAMES


def info(name: str) -> EnvInfo:
    """The registry's entry for env ``name``; a one-line ``InputError`` for an unknown one."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise InputError(f"unknown env {name!r}; allowed: {', '.join(ENV_NAMES)}") from None


def make(name: str, **kwargs):
    """Build the env called ``name`` (one of ``ENV_NAMES``) with its options: for all,
    ``features=`` and ``random_start=``; for suite envs also ``backend=``, ``terminate=``
    and the Brax env's own keyword arguments."""
    entry = info(name)
    if not entry.suite:
        backend = kwargs.pop("backend", None)
        if backend not in (None, *entry.backends):
            raise InputError(f"{name} has no backend {backend!r}; allowed: "
                             f"{', '.join(entry.backends)}")
        try:
            return entry.make(**kwargs)
        except TypeError as e:
            raise InputError(str(e)) from None
    return entry.make(**kwargs)


def protocol_values(key: str) -> str:
    """Help text: ``EvalProtocol.<key>`` of every registered env, grouped by value, the
    most common last as "the others" (e.g. ``0.05 for amoeba, planar, pusher; 0.02 for
    reacher; 1 for the others``)."""
    groups: dict = {}
    for name in ENV_NAMES:
        groups.setdefault(getattr(REGISTRY[name].protocol, key), []).append(name)
    common = max(groups, key=lambda v: len(groups[v]))
    text = lambda v: f"{v:g}" if isinstance(v, float) else str(v)
    if len(groups) == 1:
        return f"{text(common)} for every env"
    return "; ".join([f"{text(v)} for {', '.join(ns)}" for v, ns in groups.items()
                      if v != common] + [f"{text(common)} for the others"])


def has_action_table(env) -> bool:
    """Whether ``env`` can be acted on through a discrete action table."""
    entry = REGISTRY.get(getattr(getattr(env, "spec", None), "name", None))
    return entry is not None and entry.action_table is not None


def action_table(env) -> jnp.ndarray:
    """The discrete action table a soft-Q agent acts through for ``env``."""
    if not has_action_table(env):
        tables = ", ".join(n for n, i in REGISTRY.items() if i.action_table is not None)
        name = getattr(getattr(env, "spec", None), "name", env)
        raise InputError(f"the discrete agent needs an env with an action table ({tables}), "
                         f"not {name!r}; use agent=sac")
    return jnp.asarray(REGISTRY[env.spec.name].action_table)


__all__ = ["ACTION_TABLE", "ENV_NAMES", "EnvInfo", "EvalProtocol", "REGISTRY", "StoppingRule",
           "TaskSpec", "action_table", "has_action_table", "info", "make",
           "protocol_values"]
