"""Train the SAGS agent on a fixed, known reward instead of SAGS's: a probe of the learner
on a suite env (Brax's: ``ant``, ``halfcheetah``, ...), with everything else of
``sags-brax train`` unchanged (env, agent, buffer, relabelling, config, logs, checkpoints).

    python scripts/oracle_reward.py forward   train --env ant --skills 2 --iterations 60 --no-eval
    python scripts/oracle_reward.py direction train --env ant --skills 2 --iterations 60 --no-eval
    python scripts/oracle_reward.py direction coverage-curve --run R   # its checkpoints' coverage

- ``forward``: ``r = dx / dt``, the torso's velocity along +x for every skill (Brax's
  forward reward without its survival and control terms): one task, what Brax's own SAC
  learns on Ant's reward.
- ``direction``: ``r = (dp . w / |w|) / dt`` with ``p`` the first two features (the
  torso's x, y), the velocity along the skill's direction (``--skills 2``; with more
  skills, along the direction of ``w``'s first two entries): SAGS's reward for an encoder
  that is the identity on the position plane, never trained (an ideal encoder for
  coverage), so what is left is the skill-conditioned policy.

The logged ``reward`` is then the mean velocity in m/s along the asked direction, at the
training temperature. The rewards replace the method's (``sags_brax.methods``) in the
trainer; the method's representation is the identity and its loss 0 (JAX's cache, keyed
by the program, sees the change). Such a run loads only under the same patch:
``coverage-curve`` runs ``scripts/coverage_curve.py`` with it (``sags-brax eval`` would
build SAGS's encoder).
"""

from __future__ import annotations

import os
import sys

REWARDS = ("forward", "direction")


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in REWARDS:
        print(f"usage: oracle_reward.py {{{','.join(REWARDS)}}} {{train ...|coverage-curve ...}}",
              file=sys.stderr)
        return 2
    kind, rest = argv[0], argv[1:]

    import jax.numpy as jnp

    import sags_brax.train  # noqa: F401 (the module; sags_brax.train is also a function)
    from sags_brax.cli import main as cli_main
    from sags_brax.methods.sags import SAGS

    trainer = sys.modules["sags_brax.train"]

    class Oracle(SAGS):
        def __init__(self, config):
            super().__init__(config)
            self.dt = float(trainer.make_env(config)._env.dt)  # a suite env's control step

        def init(self, key, feature_size):
            return {"z": jnp.zeros(())}  # a placeholder: nothing to learn

        def represent(self, params, feat):  # the position plane, padded to n
            p = feat[..., :2]
            pad = jnp.zeros(p.shape[:-1] + (max(self.n - 2, 0),))
            return jnp.concatenate([p, pad], -1)[..., : self.n]

        def reward(self, out_t, out_t1, a, c, scale):
            v = (out_t1 - out_t) / self.dt
            if kind == "forward":
                return v[..., 0] + 0.0 * a[..., 0]
            w = (a * c)[..., :2]
            return jnp.sum(v[..., :2] * w, -1) / (jnp.linalg.norm(w, axis=-1) + 1e-8)

        def loss(self, params, f, f1, a, c, lambda_l):
            return 0.0 * params["z"], {}

    trainer.make_method = Oracle
    if rest[:1] == ["coverage-curve"]:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        import coverage_curve

        return coverage_curve.main(rest[1:])
    return cli_main(rest)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
