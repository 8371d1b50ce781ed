"""Skill-discovery methods behind one small interface: ``sags`` (the paper), ``diayn``
(Eysenbach et al. 2019) and ``metra`` (Park et al. 2024).

Only the skill prior, the intrinsic reward and the representation's objective differ; the
agents, buffer, relabelling, envs, eval, checkpoints, logs and videos are shared. A skill is
stored as ``(a, c)`` and the policy sees ``w = a * c`` for every method: SAGS's attention and
signs; DIAYN's one-hot ``a`` with ``c = 1``; METRA's ``|z|`` and ``sign(z)``.

A method, built by ``make_method(config)``, offers:

- ``sample(key, batch, attention=None) -> (a, c)``: skills from its prior, each
  ``[batch, n]`` (``attention`` is SAGS's sampler, ignored by the others);
- ``init(key, feature_size) -> params`` and ``represent(params, feat) -> [..., n]``: the
  representation on the env's features (SAGS's encoder ``L``, DIAYN's discriminator
  logits, METRA's ``phi``); ``represent`` is what planning and the latent figures read;
- ``reward(out_t, out_t1, a, c, scale) -> r``: the intrinsic reward of a transition from
  the representation of its two states;
- ``loss(params, f, f1, a, c, lambda_l) -> (loss, aux)``: the representation's objective on
  a batch of transitions (``aux``: extra metrics, logged by the trainer);
- ``optimizer(lr, weight_decay)``: its optax optimiser;
- ``score(a, c, out_0, out_T)``: the eval's ``log_q`` of a trajectory, or ``None``;
- ``plan(out_target, out_now, rule) -> w``: the zero-shot skill towards a target
  (``can_plan``; DIAYN has none, and its goal row is best-of-K, ``sags_brax.evaluation``);
- ``basis_skills(n)``: the skills of the skill-path figure.

``config.method`` picks one by name from ``REGISTRY``; ``METHOD_DEFAULTS`` are the config
fields whose defaults depend on it (``Config`` resolves an unset ``reward_scale`` /
``encoder_lr`` from them). ``register(name, cls, defaults)`` adds one: the seam through
which the oracle probes (``sags_brax.methods.oracle``) enter, and a user's own method.
"""

from __future__ import annotations

from sags_brax.methods import diayn, metra, oracle, sags

METHODS = ("sags", "diayn", "metra")  # the skill-discovery methods (``compare``'s)

REGISTRY: dict[str, type] = {}
METHOD_DEFAULTS: dict[str, dict] = {}
SAGS_DEFAULTS = {"reward_scale": 100.0, "encoder_lr": 3e-6}


def register(name: str, cls: type, defaults: dict | None = None) -> None:
    """Make ``cls`` the method called ``name`` (``config.method``); ``defaults``: the config
    fields its unset ``reward_scale`` / ``encoder_lr`` resolve to (SAGS's where omitted).
    ``cls(config, env=None)`` builds it; ``env`` is the env it trains on."""
    REGISTRY[name] = cls
    METHOD_DEFAULTS[name] = {**SAGS_DEFAULTS, **(defaults or {})}


# reward_scale: SAGS's reward is ~0.01 per step before its scale (mean |r| about 1 after);
# DIAYN's and METRA's are used unscaled, as in their papers, and so are the oracles' (a
# velocity in m/s). encoder_lr: SAGS's tuned rate (docs/amoeba.md); DIAYN's discriminator
# at 3e-4 and METRA's phi at 1e-4, their papers' learning rates.
register("sags", sags.SAGS)
register("diayn", diayn.DIAYN, {"reward_scale": 1.0, "encoder_lr": 3e-4})
register("metra", metra.METRA, {"reward_scale": 1.0, "encoder_lr": 1e-4})
register("oracle_direction", oracle.OracleDirection, {"reward_scale": 1.0})
register("oracle_forward", oracle.OracleForward, {"reward_scale": 1.0})


def make_method(config, env=None):
    """The method of ``config.method`` (``env``: the env it trains on, for methods that
    read it, such as the oracles' control step)."""
    return REGISTRY[config.method](config, env)


__all__ = ["METHODS", "METHOD_DEFAULTS", "REGISTRY", "make_method", "register"]
