"""The outer training loop: run directory, progress bar, logs, checkpoints, guard.

Python only here; each iteration is one call of the jitted ``step`` from ``train.py``.
A run directory holds ``config.json``, ``metrics.jsonl`` (one line per iteration),
TensorBoard event files under ``tb/``, ``checkpoints/`` (the last K) and, at the end,
``eval.json``.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import sys
import time

import jax

from sags_brax import checkpoint
from sags_brax.agents import make_learner
from sags_brax.config import Config, ConfigError, from_dict
from sags_brax.errors import InputError
from sags_brax.train import make_env, make_train

# A latent step larger than this (in scaled latent units) counts as an explosion: healthy
# runs step about 0.01 to 1.
MAX_LATENT_STEP = 1e3
GUARDED = ("q_loss", "q_mean", "encoder_loss", "log_q", "reward", "latent_step_max",
           "latent_abs_max")


class DivergenceError(RuntimeError):
    """Training produced NaN/Inf or an exploding latent; the last good checkpoint is kept."""


class RunDirError(InputError):
    """The output directory cannot be used as asked."""


def _check_divergence(metrics: dict, iteration: int) -> None:
    if metrics.get("all_bad", 0.0) > 0:
        raise DivergenceError(f"training diverged at iteration {iteration}: the physics of "
                              "every episode blew up (NaN or huge values)")
    for name in GUARDED:
        v = metrics[name]
        if not math.isfinite(v):
            raise DivergenceError(f"training diverged at iteration {iteration}: {name} is {v}")
    if metrics["latent_step_max"] > MAX_LATENT_STEP:
        raise DivergenceError(
            f"training diverged at iteration {iteration}: latent step "
            f"{metrics['latent_step_max']:.3g} exceeds {MAX_LATENT_STEP:g}")


def prepare_run_dir(out: str, config: Config, force: bool) -> None:
    if os.path.exists(out):
        if not os.path.isdir(out):
            raise RunDirError(f"output {out!r} exists and is not a directory")
        if os.listdir(out):
            if not force:
                raise RunDirError(f"output directory {out!r} already exists; use --resume to "
                                  "continue it or --force to start over")
            if not os.path.isfile(os.path.join(out, "config.json")):
                raise RunDirError(f"--force refuses to clear {out!r}: it is not a sags_brax "
                                  "run directory (no config.json)")
            shutil.rmtree(out)
    try:
        os.makedirs(out, exist_ok=True)
        checkpoint.atomic_write(os.path.join(out, "config.json"),
                                json.dumps(config.to_dict(), indent=2).encode())
    except OSError as e:
        raise RunDirError(f"cannot write to output directory {out!r}: {e.strerror}") from None


def read_run_config(out: str) -> Config:
    path = os.path.join(out, "config.json")
    if not os.path.isfile(path):
        raise RunDirError(f"{out!r} is not a sags_brax run directory (no config.json)")
    try:
        with open(path) as fh:
            return from_dict(json.load(fh))
    except json.JSONDecodeError as e:
        raise RunDirError(f"{path!r} is not valid JSON: {e}") from None
    except ConfigError as e:
        raise RunDirError(f"{path!r} does not hold a config this version reads: {e}") from None


def _truncate_log(path: str, iteration: int) -> None:
    """Keep the lines of ``metrics.jsonl`` up to ``iteration`` (for a resumed run)."""
    if not os.path.exists(path):
        return
    keep = []
    with open(path) as fh:
        for line in fh:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                break  # a line cut by a crash: drop it and what follows
            if rec.get("iteration", 0) <= iteration:
                keep.append(line if line.endswith("\n") else line + "\n")
    checkpoint.atomic_write(path, "".join(keep).encode())


def train(config: Config, out: str | None = None, *, resume: bool = False, force: bool = False,
          progress: bool = True, evaluate_at_end: bool = True, eval_seed: int | None = None,
          iterations: int | None = None):
    """Train SAGS with ``config``; returns the trained ``Agent`` (``agent.metrics`` holds
    the per-iteration log and ``agent.eval`` the final eval, if run).

    With ``out``, writes a run directory (see the module doc); ``resume=True`` continues
    the run in ``out`` from its last checkpoint with the config saved there. With
    ``resume``, ``iterations`` (if given) replaces the saved iteration count, which extends
    the run (or shortens one not yet that far); it must be at least the iterations already
    done, and the new count is written to ``out/config.json``. Without ``resume``, it
    overrides ``config.iterations``.
    """
    from sags_brax.agent import Agent
    from sags_brax.evaluation import evaluate

    if resume:
        if out is None:
            raise RunDirError("resume needs a run directory")
        if not os.path.isdir(out):
            raise RunDirError(f"cannot resume: run directory {out!r} does not exist")
        config = read_run_config(out)
        if iterations is not None and iterations != config.iterations:
            # the iterations done, from the last checkpoint's name: checked before anything
            # is built or written
            last = checkpoint.latest_checkpoint(out)
            done = int(re.search(r"ckpt_(\d+)\.msgpack$", last).group(1)) if last else 0
            if iterations < done:
                raise RunDirError(f"cannot resume {out!r} with iterations {iterations}: it "
                                  f"has already done {done} iterations (allowed: >= {done})")
            before = config.iterations
            config = config.replace(iterations=iterations)
            checkpoint.atomic_write(os.path.join(out, "config.json"),
                                    json.dumps(config.to_dict(), indent=2).encode())
            print(f"resuming {out}: iterations {before} -> {iterations}", file=sys.stderr)
    elif iterations is not None:
        config = config.replace(iterations=iterations)
    if not resume and out is not None:
        prepare_run_dir(out, config, force)

    env = make_env(config)
    learner = make_learner(config, env)
    init, step = make_train(config, env)
    jit_step = jax.jit(step, donate_argnums=0)
    state = jax.jit(init)(jax.random.PRNGKey(config.seed))
    start_iter, wall_before, log = 0, 0.0, []
    metrics_path = os.path.join(out, "metrics.jsonl") if out else None
    if resume:
        ckpt = checkpoint.latest_checkpoint(out)
        if ckpt is not None:
            state = checkpoint.restore(ckpt, state)
            start_iter = int(state.iteration)
        _truncate_log(metrics_path, start_iter)
        if os.path.exists(metrics_path):
            with open(metrics_path) as fh:
                log = [json.loads(line) for line in fh]
            wall_before = log[-1]["wall_time"] if log else 0.0

    writer = None
    if out:
        try:
            from tensorboardX import SummaryWriter

            writer = SummaryWriter(os.path.join(out, "tb"))
        except Exception:  # logging to TensorBoard is optional
            writer = None
    steps_per_iter = config.num_envs * config.episode_length
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.iterations, initial=start_iter, unit="it", file=sys.stderr,
                   dynamic_ncols=True, desc=f"sags {config.env} n={config.skills}")
    t0 = time.time()
    t_last = t0
    try:
        for it in range(start_iter + 1, config.iterations + 1):
            state, m = jit_step(state)
            m = {k: float(v) for k, v in jax.device_get(m).items()}
            _check_divergence(m, it)
            now = time.time()
            rec = {"iteration": it, "env_steps": it * steps_per_iter,
                   "wall_time": round(wall_before + now - t0, 3), **m}
            log.append(rec)
            if metrics_path:
                with open(metrics_path, "a") as fh:
                    fh.write(json.dumps(rec) + "\n")
            if writer is not None:
                for k, v in m.items():
                    writer.add_scalar(k, v, rec["env_steps"])
            if out and (it % config.checkpoint_every == 0 or it == config.iterations):
                checkpoint.save(out, it, state, config.keep_checkpoints)
            if bar is not None:
                sps = steps_per_iter / max(now - t_last, 1e-9)
                bar.set_postfix(sps=f"{sps:,.0f}", log_q=f"{m['log_q']:.3f}",
                                r=f"{m['reward']:.2f}", H=f"{m['entropy']:.2f}", refresh=False)
                bar.update(1)
            t_last = now
    finally:
        if bar is not None:
            bar.close()
        if writer is not None:
            writer.close()

    agent = Agent(config, learner.policy_params(state.agent), state.enc_params, env)
    agent.metrics = log
    agent.eval = None
    train_wall = log[-1]["wall_time"] if log else 0.0
    if evaluate_at_end:
        ev = evaluate(agent, seed=config.seed + 1000 if eval_seed is None else eval_seed)
        ev.update(env_steps=config.iterations * steps_per_iter, train_wall_time=train_wall,
                  iterations=config.iterations)
        agent.eval = ev
        if out:
            checkpoint.atomic_write(os.path.join(out, "eval.json"),
                                    json.dumps(ev, indent=2).encode())
    if progress:
        summary = f"done: {config.iterations} iterations, {config.iterations * steps_per_iter:,} "\
                  f"env steps in {train_wall:.1f} s"
        bad = int(state.bad_episodes)
        if bad:
            summary += f"; {bad} episodes dropped for a physics blow-up"
        if agent.eval:
            e = agent.eval
            summary += "; " + " ".join(
                f"{k} {e[k]:.{d}f}" for k, d in (("goal_hit", 2), ("goal_end", 2),
                                                  ("goal_steps", 1), ("coverage", 2),
                                                  ("log_q", 3)) if e.get(k) is not None)
        print(summary, file=sys.stderr)
    return agent

