"""Environments behind one API, Brax's ``Env``; ``make(name)`` builds any of them.

Every env here is also registered with Brax, so ``brax.envs.get_environment("amoeba")``
works after ``import sags_brax``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from brax import envs as brax_envs

from sags_brax.envs.amoeba import Amoeba

# (move, turn) for each of the 9 discrete actions: the fixed 3 x 3 table {-1, 0, 1}^2.
ACTION_TABLE = np.array([[m, t] for m in (-1.0, 0.0, 1.0) for t in (-1.0, 0.0, 1.0)], np.float32)

_ENVS = {"amoeba": Amoeba}


def _planar(**kwargs):
    from sags_brax.envs.planar import PlanarBody  # MJX is imported only when asked for

    return PlanarBody(**kwargs)


_ENVS["planar"] = _planar

ENV_NAMES = tuple(sorted(_ENVS))


def make(name: str, **kwargs):
    """Build the env called ``name`` (one of ``ENV_NAMES``) with its options."""
    if name not in _ENVS:
        raise ValueError(f"unknown env {name!r}; allowed: {', '.join(ENV_NAMES)}")
    return _ENVS[name](**kwargs)


def action_table(env) -> jnp.ndarray:
    """The discrete action table a soft-Q agent acts through for ``env``."""
    if env.action_size != 2:
        raise ValueError(
            f"the discrete agent needs a 2-D (move, turn) action, env has {env.action_size}"
        )
    return jnp.asarray(ACTION_TABLE)


for _name, _cls in _ENVS.items():
    brax_envs.register_environment(_name, _cls)
