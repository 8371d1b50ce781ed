"""Stopping a run when it is done: a quality rule checked inside the run (issue #11).

With ``config.stop_every = k > 0`` the trainer evaluates the agent every ``k`` iterations
(from ``FIRST_CHECK`` on) on **validation goals**: eval seed ``config.seed +
VALIDATION_OFFSET``, neither the final eval's ``seed + 1000`` nor anyone's hidden goals.
It stops once the env's rule (``RULES``: its bar, ``BARS``, with a margin) is met;
``iterations`` is then a ceiling. The check is the eval's own goal reaching and coverage
(``evaluation.evaluate`` without tours or chance rows), so it reuses the kernels the
final eval compiles and costs about 0.3 s on Amoeba.

Amoeba's bar is the one of issue #11: goal_hit >= 0.98, goal_end >= 0.95, goal_steps
<= 40, coverage >= 0.75. How often a run stopped by its rule also meets the bar on other
goals was measured over training seeds (docs/scale.md, "Stopping when done"). Envs
without a rule have no stopping.
"""

from __future__ import annotations

Rule = dict[str, tuple[str, float]]

# The quality bar a run should meet on anyone's goals (issue #11's, for Amoeba) ...
BARS: dict[str, Rule] = {
    "amoeba": {"goal_hit": (">=", 0.98), "goal_end": (">=", 0.95),
               "goal_steps": ("<=", 40.0), "coverage": (">=", 0.75)},
}
# ... and the rule the run checks on its validation goals: the bar with a margin on goal
# steps and coverage (50 goals and 64 skills are a noisy sample), checked from iteration
# FIRST_CHECK on. Chosen on 16 training seeds (100 to 107, 200 to 207) and confirmed on 8
# more (docs/scale.md, "Stopping when done"): with the bar itself checked from iteration
# 5, 13 of those 16 seeds met the bar on other goals where they stopped; with this, 16.
RULES: dict[str, Rule] = {
    "amoeba": {"goal_hit": (">=", 0.98), "goal_end": (">=", 0.95),
               "goal_steps": ("<=", 38.0), "coverage": (">=", 0.78)},
}
FIRST_CHECK = {"amoeba": 30}
VALIDATION_OFFSET = 2000  # the validation eval seed is config.seed + this


def checks_at(env: str, iteration: int, every: int) -> bool:
    """Whether a run of ``env`` checking every ``every`` iterations checks at
    ``iteration``."""
    return every > 0 and iteration >= FIRST_CHECK.get(env, 0) and iteration % every == 0


def meets(ev: dict, bounds: Rule) -> bool:
    """Whether the eval ``ev`` meets every entry of ``bounds`` (a missing metric fails)."""
    for k, (op, v) in bounds.items():
        x = ev.get(k)
        if x is None or not (x >= v if op == ">=" else x <= v):
            return False
    return True


def validate(agent) -> dict:
    """The validation eval of ``agent`` (goals and coverage, no tours, no chance rows) with
    ``passed``: whether it meets its env's stopping rule."""
    from sags_brax.evaluation import evaluate

    cfg = agent.config
    rule = RULES[cfg.env]  # Config refuses stop_every on an env without a rule
    ev = evaluate(agent, seed=cfg.seed + VALIDATION_OFFSET, chance=False, tours=False)
    return {**{k: ev[k] for k in rule}, "passed": meets(ev, rule)}
