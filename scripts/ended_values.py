"""The SAC learner's entropy and value at the live and the ended states of a run's replay
buffer, checkpoint by checkpoint (docs/suite.md, "Why the Ant's SAGS skills fall").

    python scripts/ended_values.py --run R [--iterations 100 200] [--batch 8192]

For each checkpoint (default: every one kept) it samples ``--batch`` transitions of the
saved buffer and prints, as JSON, the temperature, the share of transitions after an
episode's end (``EpisodeBuffer.ended``: ``end_on_flip`` or ``terminate``), and for the
live and the ended ones the policy's entropy (``-log pi`` of a sampled action), the
critics' ``min_k Q_k(s, a)`` at the stored action and the stored reward. A learner that
values an end above staying up shows it here: ended states worth more than live ones.
"""

from __future__ import annotations

import argparse
import json
import sys


def _means(mask, entropy, q, reward) -> dict | None:
    """The means over ``mask`` (None where it selects nothing)."""
    if not mask.any():
        return None
    return dict(entropy=float(entropy[mask].mean()), q=float(q[mask].mean()),
                reward=float(reward[mask].mean()))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", required=True)
    p.add_argument("--iterations", type=int, nargs="*", default=None)
    p.add_argument("--batch", type=int, default=8192)
    args = p.parse_args(argv)
    import jax
    import jax.numpy as jnp
    import numpy as np

    from sags_brax import checkpoint
    from sags_brax.agents.sac import SACLearner
    from sags_brax.rundir import RunDir
    from sags_brax.train import init, make_trainer

    run = RunDir(args.run)
    cfg = run.config()
    tr = make_trainer(cfg)
    if not isinstance(tr.learner, SACLearner):
        raise SystemExit(f"{args.run}: not a SAC learner ({type(tr.learner).__name__})")
    template = jax.eval_shape(lambda k: init(tr, k, cfg.hyper()), jax.random.PRNGKey(0))
    rows = []
    for it, path in run.checkpoints():
        if args.iterations and it not in args.iterations:
            continue
        ts = checkpoint.from_bytes(template, open(path, "rb").read(), path)
        b = ts.buffer.gather(*ts.buffer.sample_indices(jax.random.PRNGKey(1), (args.batch,)))
        ag, w = ts.agent, b.a * b.c
        _, logp = tr.learner._sample(ag.actor, ag.obs_stats, b.obs, w, jax.random.PRNGKey(2))
        q = jnp.min(tr.learner._q(ag.critic, ag.obs_stats, b.obs, w, b.action), -1)
        live = np.asarray(b.alive) > 0
        ent, q, r = -np.asarray(logp), np.asarray(q), np.asarray(b.reward)
        rows.append(dict(iteration=it, alpha=float(jnp.exp(ag.log_alpha)),
                         ended_share=float(1.0 - live.mean()),
                         live=_means(live, ent, q, r), ended=_means(~live, ent, q, r)))
    print(json.dumps({"run": args.run, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
