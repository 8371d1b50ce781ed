"""What a config names, built: its env and its networks (the learner and the method)."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax

from sags_brax import envs
from sags_brax.agents import make_learner
from sags_brax.config import Config
from sags_brax.methods import make_method


class Networks(NamedTuple):
    learner: Any
    method: Any  # sags_brax.methods: the skill prior, the encoder and its objective


def make_env(config: Config):
    """The env of ``config`` with its options (features, starts, backend, termination,
    what its observation holds)."""
    kw = dict(random_start=config.random_start)
    if config.encoder_features is not None:
        kw["features"] = config.encoder_features
    if envs.info(config.env).suite:
        kw.update(backend=config.backend, terminate=config.terminate,
                  observe_position=config.observe_position)
    return envs.make(config.env, **kw)


def training_env(config: Config, env):
    """The trainer's view of ``env``: itself, or the same built env with episodes that
    end on a fall (``config.end_on_flip``) or outside Brax's healthy range
    (``config.end_unhealthy``); the eval's stay whole."""
    if config.end_on_flip:
        env = env.ending_on_flip()
    return env.ending_when_unhealthy() if config.end_unhealthy else env


def make_networks(config: Config, env) -> Networks:
    return Networks(learner=make_learner(config, env),
                    method=make_method(config, env))


def init_networks(nets: Networks, spec, key: jax.Array, hp: dict):
    """``(learner state, encoder params, rest of the key)``: the networks as initialised
    from ``key`` with hyperparameters ``hp`` (``Config.hyper()``; ``TrainState`` init, the
    eval's untrained row)."""
    kq, ke, key = jax.random.split(key, 3)
    enc_params = nets.method.init(ke, spec.feature_size)
    return nets.learner.init(kq, hp), enc_params, key
