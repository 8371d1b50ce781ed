"""Policies behind one small interface: ``soft_q`` (discrete, an action table) and ``sac``
(continuous, a tanh-Gaussian policy), both the soft Q-learning of the paper.

A learner is built by ``make_learner(config, env)`` and offers:

- ``init(key, hp) -> state``: parameters, targets, optimiser states (a pytree); ``hp``
  is ``Config.hyper()``, its values possibly traced (a sweep's members);
- ``policy_params(state)``: what acting needs (one pytree, an argument of jitted code);
- ``act(params, obs, w, key, temperature) -> (env_action, stored_action, entropy)``:
  ``temperature`` is the acting temperature: the training ``config.alpha`` samples as in
  training, 0 acts greedily / deterministically;
- ``observe(state, obs) -> state``: sees a batch of collected observations (the SAC
  learner's running observation statistics; a no-op for soft-Q);
- ``update(state, batch, key, hp) -> (state, metrics)``: one gradient step on a
  ``Batch`` at ``hp``'s rates (``key``: the step's draws, unused by soft-Q);
- ``action_shape`` / ``action_dtype``: how actions are stored in the replay buffer.

``config.agent`` picks one (``auto``: ``soft_q`` where the env has an action table, the
Amoeba and planar bodies, else ``sac``).
"""

from __future__ import annotations

from sags_brax import envs
from sags_brax.agents import sac, soft_q

AGENTS = ("soft_q", "sac")


def resolve(agent: str, has_table: bool) -> str:
    """The learner ``agent`` names; ``auto`` picks by the env's action space: soft_q
    where it has an action table (``has_table``), else sac."""
    if agent != "auto":
        return agent
    return "soft_q" if has_table else "sac"


def agent_name(config, env) -> str:
    """The learner ``config.agent`` asks for on the built ``env``."""
    return resolve(config.agent, envs.has_action_table(env))


def make_learner(config, env):
    name = agent_name(config, env)
    if name == "soft_q":
        return soft_q.SoftQLearner(config, env)
    return sac.SACLearner(config, env)
