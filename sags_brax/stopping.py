"""Stopping a run when it is done: the env's quality rule, checked inside the run.

With ``config.stop_every = k > 0`` the trainer evaluates the agent every ``k`` iterations
(from the rule's ``first_check`` on) on **validation goals**: eval seed ``config.seed +
VALIDATION_OFFSET``, neither the final eval's ``seed + 1000`` nor anyone's hidden goals.
It stops once the env's rule (``EnvInfo.stopping``, ``sags_brax.envs.spec.StoppingRule``:
its bar with a margin) is met; ``iterations`` is then a ceiling. The check is the eval's
own goal reaching and coverage (``evaluation.evaluate`` without tours or chance rows), so
it reuses the kernels the final eval compiles and costs about 0.3 s on Amoeba. Envs
without a rule have no stopping (``Config`` refuses ``stop_every`` there).

The decision is a function of the agent's parameters alone, so a resumed run checks its
checkpoint's iteration again and stops exactly where the run it continues stopped.
"""

from __future__ import annotations

from sags_brax import envs
from sags_brax.envs.spec import Rule
from sags_brax.evaluation import evaluate

VALIDATION_OFFSET = 2000  # the validation eval seed is config.seed + this


def checks_at(config, iteration: int) -> bool:
    """Whether a run of ``config`` checks its stopping rule at ``iteration``."""
    every = config.stop_every
    if not every:
        return False
    return iteration >= envs.info(config.env).stopping.first_check and iteration % every == 0


def meets(ev: dict, bounds: Rule) -> bool:
    """Whether the eval ``ev`` meets every entry of ``bounds`` (a missing metric fails)."""
    for k, (op, v) in bounds.items():
        x = ev.get(k)
        if x is None or not (x >= v if op == ">=" else x <= v):
            return False
    return True


def validate(agent) -> dict:
    """The rule's metrics of ``agent``'s validation eval (goals and coverage on the
    validation seed, no tours, no chance rows) and ``passed``: whether it meets its env's
    stopping rule."""
    rule = envs.info(agent.config.env).stopping.rule
    ev = evaluate(agent, seed=agent.config.seed + VALIDATION_OFFSET, chance=False,
                  tours=False)
    return {**{k: ev[k] for k in rule}, "passed": meets(ev, rule)}
