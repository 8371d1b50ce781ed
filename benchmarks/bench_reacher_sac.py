"""SAGS zero-shot on the reacher against Brax's own SAC trained on the reacher's task
reward, at the same env-step budget and backend, both scored on the same targets.

    python benchmarks/bench_reacher_sac.py [--seed 0] [--eval-seed 1000] [--targets 200]
        [--iterations N] [--out results/reacher_sac.json]

- SAGS: ``sags-brax train --env reacher``'s config (``Config.for_env("reacher")``),
  no task reward; its budget is its iterations x envs x 50 steps. Scored with the eval's
  planner (Algorithm 2: plan to the target, brake while within the radius).
- SAC: ``brax.training.agents.sac.train`` on Brax's ``reacher`` (same backend), with the
  reward Brax gives it (``-|fingertip - target| - |action|^2``): 64 envs, 50-step
  episodes, batch 256, 4 updates per 64 env steps, 2 x 256 networks, lr 3e-4, discount
  0.95, normalised observations, the same env steps. Scored with its deterministic
  policy, the target set in Brax's state.
- Targets: ``--targets`` drawn as Brax's reacher draws them (uniform angle, radius 0.2 *
  U(0, 1); the reacher spec's ``sample_goals``) from ``--eval-seed``; every episode
  starts with the arm straight (angles 0) and runs 50 steps. Scores: ``goal_hit``
  (within 0.02 at some step), ``goal_end`` (within 0.02 at the 50th), ``goal_dist`` (mean
  final distance), ``goal_steps`` (mean steps to first arrival, a miss counting 50), and
  the same for uniformly random torques (``random``).

Prints a markdown table and writes the JSON (``--out``).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np


def sags_row(cfg, goals, seed):
    import sags_brax
    from sags_brax import batched
    from sags_brax.evaluation import goal_metrics

    t0 = time.perf_counter()
    agent = sags_brax.train(cfg, progress=False, evaluate_at_end=False)
    wall = time.perf_counter() - t0
    p = agent.spec.protocol
    rows = {}
    for name, random in (("SAGS zero-shot", False), ("random torques", True)):
        recs, reached = batched.plans(agent, goals[:, None], p.goal_steps, p.plan_alpha,
                                      p.radius, p.rule, jax.random.PRNGKey(seed),
                                      random=random)
        rows[name] = goal_metrics(recs["pos"], goals, reached[:, 0], p.radius, p.goal_steps)
    rows["SAGS zero-shot"]["train_seconds"] = round(agent.metrics[-1]["wall_time"], 1)
    rows["SAGS zero-shot"]["run_seconds"] = round(wall, 1)
    return rows, agent


def sac_row(backend, env_steps, goals, seed, radius, steps, position):
    """Brax's SAC on the task reward, scored on ``goals``; ``position(state)``: the
    fingertip (the reacher spec's position plane, which reads Brax's own state)."""
    from brax import envs as brax_envs
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac

    from sags_brax.evaluation import goal_metrics

    env = brax_envs.get_environment("reacher", backend=backend)
    factory = functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=(256, 256))
    curve = []
    t0 = time.perf_counter()
    make_policy, params, _ = sac.train(
        environment=env, num_timesteps=env_steps, episode_length=steps, num_envs=64,
        num_eval_envs=64, learning_rate=3e-4, discounting=0.95, seed=seed,
        batch_size=256, num_evals=6, normalize_observations=True, reward_scaling=1.0,
        tau=0.005, min_replay_size=1024, max_replay_size=1_000_000,
        grad_updates_per_step=4, network_factory=factory,
        progress_fn=lambda n, m: curve.append((int(n), float(m.get("eval/episode_reward",
                                                                     np.nan)))))
    wall = time.perf_counter() - t0
    policy = make_policy(params, deterministic=True)

    def episode(goal, key):
        state = env.reset(key)
        ps = state.pipeline_state
        ps = env.pipeline_init(jnp.concatenate([jnp.zeros(2), goal]), jnp.zeros_like(ps.qd))
        state = state.replace(pipeline_state=ps, obs=env._get_obs(ps))

        def body(s, k):
            a, _ = policy(s.obs, k)
            return env.step(s, a), position(s)

        last, pos = jax.lax.scan(body, state, jax.random.split(key, steps))
        return jnp.concatenate([pos, position(last)[None]], axis=0)

    keys = jax.random.split(jax.random.PRNGKey(seed), len(goals))
    pos = np.asarray(jax.jit(jax.vmap(episode))(jnp.asarray(goals), keys))
    inside = np.linalg.norm(pos - goals[:, None], axis=-1) < radius
    reached = np.where(inside.any(axis=1), np.argmax(inside, axis=1), -1)
    row = goal_metrics(pos, goals, reached, radius, steps)
    row.update(train_seconds=round(wall, 1), eval_reward_curve=curve)
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-seed", type=int, default=1000)
    p.add_argument("--targets", type=int, default=200)
    p.add_argument("--iterations", type=int, help="SAGS's iterations (default the env's: "
                   "500), and so the budget of both")
    p.add_argument("--out", default="results/reacher_sac.json")
    args = p.parse_args(argv)
    warnings.simplefilter("ignore")
    import sags_brax
    from sags_brax.provenance import source_commit

    cfg = sags_brax.Config.for_env("reacher", seed=args.seed,
                                   **({} if args.iterations is None else
                                      {"iterations": args.iterations}))
    spec = sags_brax.make("reacher").spec
    goals = np.asarray(spec.sample_goals(jax.random.PRNGKey(args.eval_seed), (args.targets,)))
    rows, agent = sags_row(cfg, goals, args.eval_seed)
    env_steps = cfg.iterations * cfg.num_envs * cfg.episode_length
    pr = spec.protocol
    rows["Brax SAC, task reward"] = sac_row(agent.env.backend, env_steps, goals, args.seed,
                                            pr.radius, pr.goal_steps, spec.position)
    result = {"command": "python benchmarks/bench_reacher_sac.py " + " ".join(argv or
                                                                            sys.argv[1:]),
              "commit": source_commit(), "date": time.strftime("%Y-%m-%d"), "cores": os.cpu_count(),
              "device": jax.devices()[0].platform, "backend": agent.env.backend,
              "env_steps": env_steps, "targets": args.targets, "radius": pr.radius,
              "steps": pr.goal_steps, "rows": rows}
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(result, fh, indent=1)
    print(f"reacher, {args.targets} targets, {env_steps:,} env steps ({agent.env.backend}), "
          f"within {pr.radius} in {pr.goal_steps} steps")
    print("| | goal_hit | goal_end | goal_dist | goal_steps | training |")
    print("|---|---|---|---|---|---|")
    for name, r in rows.items():
        t = f"{r['train_seconds']} s" if "train_seconds" in r else "-"
        print(f"| {name} | {r['goal_hit']:.2f} | {r['goal_end']:.2f} | {r['goal_dist']:.3f} "
              f"| {r['goal_steps']:.1f} | {t} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
