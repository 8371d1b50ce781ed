"""SAGS's continuous trainer on Ant against Brax's own SAC (``brax.training.agents.sac``)
at matched settings, timed side by side in one process.

    python benchmarks/bench_suite.py [--quick] [--repeats 4] [--episode-length 200]
        [--updates-per-64 1] [--num-envs 64]

Matched settings: Ant on the mjx backend, termination off (Brax's env built with
``terminate_when_unhealthy=False``, as ``sags_brax.make("ant")`` does), ``--num-envs``
parallel envs, episodes of ``--episode-length`` steps, actor and twin critics of
256 x 256 (ELU on both sides: ours always, Brax's via ``make_sac_networks(activation=)``,
``--brax-activation relu`` for its default), batch 256, Adam 3e-4, discount 0.99, tuned
temperature, observation normalisation, a 10^6-transition replay buffer, and the same
gradient updates per env step: SAGS's ``q_updates = updates_per_64 * episode_length *
num_envs / 64`` per iteration of ``num_envs * episode_length`` env steps; Brax's
``grad_updates_per_step = updates_per_64 * num_envs / 64`` per loop step of ``num_envs``
env steps (default 1 update per 64 env steps on both sides, the suite's default).

What is timed:

- SAGS: ``make_train(Config.for_env("ant", ...))``; ``init`` and one ``step`` (jitted,
  ``donate_argnums=0``) are run first (compile, reported separately); then each timed
  ``step`` is one iteration (collect ``num_envs`` episodes, SAGS rewards and relabelling,
  ``q_updates`` SAC updates, the encoder's updates), closed by ``block_until_ready``.
- Brax: one ``sac.train`` call with ``num_evals = repeats + 2``, so that each of its
  ``repeats + 1`` training epochs is ``episode_length`` loop steps, i.e. the same
  ``num_envs * episode_length`` env steps and the same number of updates as one SAGS
  iteration (``num_timesteps`` is set so). Its rate is the ``training/sps`` that Brax
  reports to ``progress_fn`` for each epoch: env steps over the epoch's wall time measured
  by Brax itself around the jitted epoch and ``block_until_ready`` (its eval and the
  replay prefill are outside it). The first epoch includes compilation and is dropped.
  Gradient steps/s = sps / num_envs * grad_updates_per_step.
- Interleaving: the SAGS steps run inside Brax's ``progress_fn``, one after each Brax
  epoch, so the two alternate (Brax epoch, SAGS step, Brax epoch, ...) and a change in the
  machine's load hits both alike. Each SAGS step is paired with the Brax epoch just before
  it; the ratio SAGS / Brax is given per pair and as the median of the pairs.
- Brax's evaluator (outside its timing anyway) is replaced by a pass-through unless
  ``--brax-eval``: compiling its eval rollout took minutes on the shared 2-core machine.

``--quick`` (about 2-4 minutes, mostly compilation): 100-step episodes, 3 repeats; the
update rate per env step is unchanged. Compilation (several MJX rollouts: SAGS's step,
Brax's prefill, epoch and eval) dominates either way on a small CPU.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import time

import jax
from flax import linen

from sags_brax.config import Config
from sags_brax.train import make_train

GOAL = 0.9  # the target: SAGS >= 0.9 x Brax SAC's throughput


class _NoEval:
    """Stands in for ``brax.training.acting.Evaluator`` (unless ``--brax-eval``): passes
    the training metrics through, so ``progress_fn`` still gets ``training/sps`` without
    an eval rollout to compile and run. Brax's training epochs are unchanged."""

    def __init__(self, *args, **kwargs):
        pass

    def run_evaluation(self, policy_params, training_metrics, aggregate_episodes=True):
        return dict(training_metrics)


def sags_trainer(args, q_updates: int):
    cfg = Config.for_env("ant", backend="mjx", num_envs=args.num_envs,
                         episode_length=args.episode_length, hidden_layers=2,
                         hidden_size=256, batch_size=256, q_updates=q_updates,
                         buffer_size=args.buffer_size, seed=0)
    init, step = make_train(cfg)
    t0 = time.perf_counter()
    state = jax.jit(init)(jax.random.PRNGKey(0))
    jstep = jax.jit(step, donate_argnums=0)
    state, m = jstep(state)
    jax.block_until_ready((state, m))
    return cfg, jstep, state, time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true",
                   help="100-step episodes, 3 repeats (about 2-4 minutes)")
    p.add_argument("--repeats", type=int, default=None,
                   help="timed SAGS steps and Brax epochs (default 4; 3 with --quick)")
    p.add_argument("--episode-length", type=int, default=None,
                   help="steps per episode = Brax loop steps per epoch (default 200; "
                        "100 with --quick)")
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--updates-per-64", type=int, default=1,
                   help="gradient updates per 64 env steps, both sides (default 1)")
    p.add_argument("--buffer-size", type=int, default=1_000_000,
                   help="replay capacity in transitions, both sides")
    p.add_argument("--brax-activation", choices=("elu", "relu"), default="elu",
                   help="Brax SAC's hidden activation (ours is ELU; Brax's default relu)")
    p.add_argument("--brax-eval", action="store_true",
                   help="run Brax's own evaluator after each epoch (outside its timing; "
                        "default: skipped, which saves compiling its eval rollout)")
    p.add_argument("--eval-envs", type=int, default=1,
                   help="Brax's eval envs with --brax-eval")
    args = p.parse_args()
    args.repeats = args.repeats or (3 if args.quick else 4)
    args.episode_length = args.episode_length or (100 if args.quick else 200)
    E, T = args.num_envs, args.episode_length
    if (args.updates_per_64 * E) % 64:
        raise SystemExit("--updates-per-64 * --num-envs must be a multiple of 64")
    g = args.updates_per_64 * E // 64  # Brax's grad_updates_per_step
    q_updates = g * T                  # SAGS's per iteration of E * T env steps
    t_start = time.perf_counter()
    print(f"jax {jax.__version__} on {jax.devices()[0].platform}; ant/mjx, {E} envs x "
          f"{T} steps per iteration/epoch, {q_updates} updates each (Brax "
          f"grad_updates_per_step={g}), batch 256, 256 x 256, {args.repeats} repeats",
          flush=True)

    # --- SAGS: build and compile ---
    cfg, jstep, state, sags_compile = sags_trainer(args, q_updates)
    print(f"SAGS compiled (init + first step) in {sags_compile:.1f} s; "
          f"{cfg.encoder_updates} encoder updates per iteration", flush=True)

    # --- Brax SAC, with the SAGS steps interleaved in progress_fn ---
    from brax import envs as brax_envs
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac

    env = brax_envs.get_environment("ant", backend="mjx", terminate_when_unhealthy=False)
    act = {"elu": linen.elu, "relu": linen.relu}[args.brax_activation]
    factory = functools.partial(sac_networks.make_sac_networks,
                                hidden_layer_sizes=(256, 256), activation=act)
    min_replay = 4 * E  # 4 loop steps of prefill (outside the timing)
    epochs = args.repeats + 1
    num_timesteps = min_replay + epochs * T * E
    box = {"state": state, "epochs": 0}
    brax_sps, sags_s, marks = [], [], {}

    def progress(step, metrics):
        if "training/sps" not in metrics:  # the initial eval, before any training
            print(f"Brax: set up (init, env reset{', eval' if args.brax_eval else ''}) at "
                  f"{time.perf_counter() - t_start:.0f} s", flush=True)
            return
        box["epochs"] += 1
        first = box["epochs"] == 1  # Brax's first epoch includes its compilation
        sps = float(metrics["training/sps"])
        t0 = time.perf_counter()
        box["state"], m = jstep(box["state"])
        jax.block_until_ready((box["state"], m))
        dt = time.perf_counter() - t0
        if first:
            marks["first"] = float(metrics["training/walltime"])  # prefill + epoch 1
        else:
            brax_sps.append(sps)
            sags_s.append(dt)
        print(f"  epoch {box['epochs']} (env step {step:>7}): Brax {sps:>8,.0f} env "
              f"steps/s{' (with compile, dropped)' if first else ''}; then SAGS step "
              f"{dt:.2f} s = {E * T / dt:,.0f} env steps/s", flush=True)

    evaluator = sac.acting.Evaluator
    if not args.brax_eval:
        sac.acting.Evaluator = _NoEval  # this process only: no eval rollout to compile
    t0 = time.perf_counter()
    try:
        sac.train(environment=env, num_timesteps=num_timesteps, episode_length=T,
                  num_envs=E, num_eval_envs=args.eval_envs, learning_rate=3e-4,
                  discounting=0.99, seed=0, batch_size=256, num_evals=epochs + 1,
                  normalize_observations=True, reward_scaling=1.0, tau=0.005,
                  min_replay_size=min_replay, max_replay_size=args.buffer_size,
                  grad_updates_per_step=g, network_factory=factory, progress_fn=progress)
    finally:
        sac.acting.Evaluator = evaluator
    brax_total = time.perf_counter() - t0
    brax_compile = marks["first"] - T * E / statistics.median(brax_sps)  # less 1 epoch

    # --- table ---
    n = min(len(brax_sps), len(sags_s))
    sags_env = [E * T / s for s in sags_s[:n]]
    brax_env = brax_sps[:n]
    ratios = [a / b for a, b in zip(sags_env, brax_env, strict=True)]
    sags_grad = [q_updates / s for s in sags_s[:n]]
    sags_all = [(q_updates + cfg.encoder_updates) / s for s in sags_s[:n]]
    brax_grad = [s / E * g for s in brax_env]
    med = statistics.median

    def reps(xs, fmt="{:,.0f}"):
        return " ".join(fmt.format(x) for x in xs)

    print()
    print(f"{'trainer':<10} {'env steps/s':>12} {'grad steps/s':>13}   "
          f"repeats (env steps/s)")
    print(f"{'SAGS':<10} {med(sags_env):>12,.0f} {med(sags_grad):>13,.0f}   "
          f"{reps(sags_env)}")
    print(f"{'Brax SAC':<10} {med(brax_env):>12,.0f} {med(brax_grad):>13,.0f}   "
          f"{reps(brax_env)}")
    print(f"SAGS grad steps/s counting its {cfg.encoder_updates} encoder updates too: "
          f"{med(sags_all):,.0f}")
    verdict = "meets" if med(ratios) >= GOAL else "MISSES"
    print(f"ratio SAGS / Brax (per pair): {reps(ratios, '{:.2f}')}; median "
          f"{med(ratios):.2f} (min {min(ratios):.2f}, max {max(ratios):.2f}): {verdict} "
          f"the >= {GOAL}x goal")
    print(f"compile: SAGS {sags_compile:.0f} s (init + 1 step); Brax about "
          f"{brax_compile:.0f} s (its prefill and first epoch, less one steady epoch); "
          f"Brax sac.train call {brax_total:.0f} s; whole run "
          f"{time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
