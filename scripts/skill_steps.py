"""What a suite run's skills do step by step, up to the body's fall: eq. 15's reward, the
latent progress along the skill, and when the body falls over (docs/suite.md, "Why the
Ant's SAGS skills fall").

    python scripts/skill_steps.py --run R [--rollouts 8] [--steps 200] [--alpha 0 0.5]

Rolls out each of the method's basis skills (``+-e_i``) ``--rollouts`` times for
``--steps`` steps at each temperature of ``--alpha`` (0: greedy, as the eval; the run's
last ``alpha`` metric: as in training) in the eval's env (whole episodes), and prints, per
temperature, the statistics of ``step_stats`` as JSON. A body falls where its up axis
first passes 60 degrees from vertical (``TaskSpec.up_cosine``, the eval's ``upright`` and
the trainer's ``end_on_flip``).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from sags_brax.skills import log_q

LINEAR = 2.0  # past |x| = 2 eq. 15's log sigmoid(x) + log 2 is within 0.13 of log 2 or of x


def step_stats(w: np.ndarray, latents: np.ndarray, upright: np.ndarray,
               floor: float = 1e-3) -> dict:
    """Statistics of rollouts under skills ``w`` ``[B, n]`` (``A * C``) with latents
    ``[B, T + 1, n]`` and ``upright`` ``[B, T + 1]`` (bool), over each rollout's steps
    before its fall (the steps whose both states are upright: ``0 .. f - 2`` where state
    ``f`` is the first one fallen; all ``T`` steps if it never falls):

    - ``fell``: the fraction of rollouts that fall; ``fall_step``: the median ``f``
      (``T + 1`` for one that never falls);
    - ``reward``: eq. 15's reward per step unscaled, ``A . log sigmoid(C * dl) + log 2``
      (``sags_brax.skills.log_q``, floored at ``floor`` as in training), its mean over those steps;
      ``gain`` / ``loss``: the means of its positive and negative parts, so that
      ``reward = gain + loss``;
    - ``progress``: the latent step along the skill, ``x = sum(A * C * dl)``, its mean;
      ``saturated``: the fraction of those steps with ``|x| > 2``, where a step forward
      earns nearly ``log 2`` however long it is and a step back costs about ``|x|``;
    - ``latent_step``: the mean ``|dl|`` per latent dimension;
    - ``fall_reward`` / ``fall_progress``: eq. 15's reward and ``x`` on the step into the
      fall (from state ``f - 1`` to ``f``), their means over the rollouts that fall
      (``None`` if none does): what a fall pays against a step before it.
    """
    a, c = (w != 0).astype(np.float64), np.sign(w)
    dl = np.diff(latents, axis=1)                                   # [B, T, n]
    x = np.sum(a[:, None] * c[:, None] * dl, -1)                   # [B, T]
    r = np.asarray(log_q(a[:, None], c[:, None], dl, floor), np.float64)  # [B, T]
    T = dl.shape[1]
    fall = np.where(upright.all(1), T + 1, np.argmin(upright, 1))    # first fallen state
    live = np.arange(T)[None] < (fall[:, None] - 1)                 # both ends upright
    n = max(int(live.sum()), 1)
    mean = lambda v: float(np.sum(np.where(live, v, 0.0)) / n)
    fell = np.flatnonzero(fall <= T)
    at_fall = lambda v: float(np.mean(v[fell, fall[fell] - 1])) if fell.size else None
    return dict(fell=float(np.mean(fall <= T)), fall_step=float(np.median(fall)),
                steps=int(live.sum()), reward=mean(r), gain=mean(np.maximum(r, 0.0)),
                loss=mean(np.minimum(r, 0.0)), progress=mean(x),
                saturated=mean(np.abs(x) > LINEAR),
                latent_step=float(np.sum(np.where(live[..., None], np.abs(dl), 0.0))
                                  / (n * dl.shape[-1])),
                fall_reward=at_fall(r), fall_progress=at_fall(x))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", required=True)
    p.add_argument("--rollouts", type=int, default=8, help="per basis skill (default 8)")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--alpha", type=float, nargs="+", default=[0.0])
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    import jax
    import jax.numpy as jnp

    from sags_brax import batched, load
    from sags_brax.envs.spec import UPRIGHT_COSINE

    agent = load(args.run)
    if agent.spec.up_cosine is None:
        raise SystemExit(f"{agent.spec.name} has no body that can fall over")
    w = np.repeat(np.asarray(agent.method.basis_skills(agent.skills)), args.rollouts, 0)
    out = {}
    for alpha in args.alpha:
        recs = batched.rollouts(agent, w, args.steps, alpha, jax.random.PRNGKey(args.seed))
        lat = np.asarray(agent.encode(recs["feat"]), np.float64)
        up = np.asarray(agent.spec.up_cosine(jnp.asarray(recs["qpos"]))) >= UPRIGHT_COSINE
        out[f"alpha={alpha:g}"] = step_stats(w, lat, up, agent.config.sigmoid_floor)
    print(json.dumps({"run": args.run, **out}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
