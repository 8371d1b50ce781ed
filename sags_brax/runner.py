"""Training runs: ``train`` (one run) and ``train_members`` (a sweep's members, or one).

A run is: its programs (``programs.run_programs``: the one place that compiles), the
members' bookkeeping (``hooks.Member``, with a ``RunDir`` each where it writes), the loop
(``run_loop``: step, then hand the iteration to the hooks), then one ``Agent`` per member
and its final eval. Python only here; each iteration is one call of the compiled step.
"""

from __future__ import annotations

import os
import sys
import time

import jax

from sags_brax import parallel, stopping
from sags_brax.agent import Agent
from sags_brax.config import Config
from sags_brax.errors import InputError
from sags_brax.evaluation import evaluate
from sags_brax.hooks import DivergenceError, Hooks, Iteration, Member, apply, default_hooks, merge
from sags_brax.programs import RunPrograms, run_programs
from sags_brax.rundir import RunDir, RunDirError

__all__ = ["DivergenceError", "RunDirError", "run_loop", "train", "train_members"]


def train(config: Config | None, out: str | None = None, *, resume: bool = False,
          force: bool = False, progress: bool = True, evaluate_at_end: bool = True,
          eval_seed: int | None = None, iterations: int | None = None,
          devices: int | None = None, max_seconds: float | None = None) -> Agent:
    """Train SAGS with ``config``; returns the trained ``Agent`` (``agent.metrics`` holds
    the per-iteration log and ``agent.eval`` the final eval, if run). ``devices`` > 1
    trains data-parallel over that many devices (``sags_brax.parallel``).

    With ``out``, writes a run directory (``sags_brax.rundir``); ``resume=True`` continues
    the run in ``out`` from its last checkpoint with the config saved there, and ends where
    the uninterrupted run would have ended. With ``resume``, ``iterations`` (if given)
    replaces the saved iteration count, which extends the run (or shortens one not yet
    that far; a run its stopping rule stopped stays stopped); it must be at least the
    iterations already done, and the new count is written to ``out/config.json``.
    Without ``resume``, it overrides ``config.iterations``. ``max_seconds``: stop once
    this process has trained this long (a wall-time budget in place of the config's
    ``max_minutes``, which counts the whole run's; ``iterations`` stays the ceiling).
    """
    if max_seconds is not None and not (isinstance(max_seconds, (int, float))
                                        and 0 < max_seconds < float("inf")):
        raise InputError(f"max_seconds must be a positive number of seconds, got "
                         f"{max_seconds!r}")
    if max_seconds is not None and jax.process_count() > 1:
        raise InputError("max_seconds: a multi-process run goes to its iterations (its "
                         "processes would spend the budget at different ones)")
    if resume:
        if out is None:
            raise RunDirError("resume needs a run directory")
        if not os.path.isdir(out):
            raise RunDirError(f"cannot resume: run directory {out!r} does not exist")
        config = _resumed_config(RunDir(out), iterations)
    elif iterations is not None:
        config = config.replace(iterations=iterations)
    parallel.check_devices(devices, config)  # before anything is written
    run = None
    if out is not None:  # process 0 writes it; the others only read it on resume
        run = RunDir.create(out, config, force) if parallel.is_main_process() and \
            not resume else RunDir(out)
    return train_members([config], [run], resume=resume, progress=progress,
                         evaluate_at_end=evaluate_at_end, eval_seed=eval_seed,
                         devices=devices, max_seconds=max_seconds)[0]


def _resumed_config(run: RunDir, iterations: int | None) -> Config:
    """The config saved in ``run``, its iterations changed to ``iterations`` (checked
    against the iterations done, and written back) if given."""
    config = run.config()
    if iterations is None or iterations == config.iterations:
        return config
    latest = run.latest()
    done = latest[0] if latest else 0
    if iterations < done:
        raise RunDirError(f"cannot resume {run.path!r} with iterations {iterations}: it has "
                          f"already done {done} iterations (allowed: >= {done})")
    print(f"resuming {run.path}: iterations {config.iterations} -> {iterations}",
          file=sys.stderr)
    config = config.replace(iterations=iterations)
    run.write_config(config)
    return config


def train_members(configs: list[Config], runs: list[RunDir | None], *, names=None,
                  resume: bool = False, progress: bool = True, evaluate_at_end: bool = True,
                  eval_seed: int | None = None, devices: int | None = None,
                  max_seconds: float | None = None) -> list[Agent]:
    """Train runs that differ only in seed and ``config.SWEEPABLE`` values in one compiled
    program (one member: a plain run; several: a sweep, ``sags_brax.sweep``). Each
    member's ``RunDir`` (created by the caller; None: nothing written) is a normal run
    directory. A member that diverges stops being logged and checkpointed; the others go
    on (``agent.error`` says why). A member that meets its stopping rule keeps its
    networks there; the program ends when every member has stopped (or at
    ``iterations``). Returns one ``Agent`` each, evaluated unless ``evaluate_at_end`` is
    False.

    ``devices`` > 1 splits the work over that many devices (``sags_brax.parallel``): a
    sweep's members, or one run's episodes, buffer and minibatches. After
    ``parallel.initialize`` it defaults to every process's devices, and only process 0
    writes, evaluates and shows progress.
    """
    main = parallel.is_main_process()
    # one process checks the stopping rule: a multi-process run goes to its iterations
    checks = jax.process_count() == 1 and configs[0].stop_every > 0
    members = [Member(c, r if main else None, n) for c, r, n in
               zip(configs, runs, names or [None] * len(configs), strict=True)]
    programs = run_programs(configs, devices)
    state = programs.init()
    # the networks as initialised, for the eval's untrained row (host copies: the state
    # is donated to the step)
    initial = [programs.params(state, k) for k in range(len(members))]
    start = 0
    if resume:
        state, start = _resume(programs, state, members[0], runs[0], checks)
    warm = Agent(configs[0], *initial[0], programs.env) if checks and members[0].going \
        else None  # the checks need the eval's kernels
    budget = _budget(members[0], start, max_seconds)
    hooks = default_hooks(members, start, progress and main, checks, budget, warm)
    programs, state = run_loop(programs, state, members, start, hooks)
    if progress and main:
        _print_stops(members)
    agents = []
    for k, mem in enumerate(members):
        params = mem.final if mem.final is not None else programs.params(state, k)
        agent = Agent(mem.config, *params, programs.env)
        agent.metrics, agent.eval, agent.error = mem.log, None, mem.error
        agents.append(agent)
    if evaluate_at_end and main:
        for k, mem in enumerate(members):
            if mem.error is None:
                agents[k].eval = _final_eval(agents[k], mem, initial[k], eval_seed, start)
                if mem.run is not None:
                    mem.run.write_eval(agents[k].eval)
    if len(members) == 1:  # its count gathered on every process, printed by one
        bad = int(parallel.to_host(state.bad_episodes))
        if progress and main:
            _print_summary(agents[0], members[0], start, bad)
    return agents


def run_loop(programs: RunPrograms, state, members: list[Member], start: int, hooks: Hooks):
    """Step ``programs`` from iteration ``start`` to the members' ``iterations`` and hand
    each iteration to ``hooks`` (``sags_brax.hooks``: the deciders, whose merged decisions
    are applied to the members, then the recorders), until no member is going. A member
    that leaves (stopped or diverged) keeps its networks in ``member.final``; once those
    still going are no more than the devices, a sweep goes on in a program of theirs
    alone (``RunPrograms.narrow``). Returns the last programs and state."""
    t0 = time.time()
    try:
        for it in range(start + 1, members[0].config.iterations + 1):
            if not any(m.going for m in members):
                break
            state, m = programs.step(state)
            m = parallel.to_host(m)
            step = Iteration(it, state, programs, members, {
                k: {n: float(v) for n, v in programs.member(m, k).items()}
                for k, mem in enumerate(members) if mem.going}, time.time() - t0)
            step = apply(step, merge([decide(step) for decide in hooks.deciders]))
            for record in hooks.recorders:
                record(step)
            for k, mem in enumerate(members):
                if not mem.going and mem.final is None:
                    mem.final = programs.params(state, k)
            programs, state = programs.narrow(state, [k for k, mem in enumerate(members)
                                                      if mem.going])
    finally:
        for hook in (*hooks.deciders, *hooks.recorders):
            getattr(hook, "close", lambda: None)()
    return programs, state


def _budget(mem: Member, start: int, max_seconds: float | None) -> float | None:
    """The seconds this process may train: ``max_seconds`` where given, else what is left
    of the config's ``max_minutes`` (a budget for the whole run: a resumed run has spent
    ``wall_before``). A resumed run whose budget is spent stays stopped, as the run it
    continues had (its members' ``stopped_by`` is "deadline"). A multi-process run has
    none and goes to its iterations, as it does past its stopping rule: the processes'
    clocks would stop them at different iterations."""
    if jax.process_count() > 1:
        return None
    if max_seconds is not None or mem.config.max_minutes is None:
        return max_seconds
    left = 60.0 * mem.config.max_minutes - mem.wall_before
    if left <= 0 and mem.going and start < mem.config.iterations:
        mem.stopped_at, mem.stopped_by = start, "deadline"
    return max(left, 1e-9)


def _resume(programs: RunPrograms, state, mem: Member, run: RunDir, checks: bool):
    """A plain run's state at its last checkpoint, and that iteration; its log cut back
    to there. Where that iteration is one of the stopping rule's checks and the rule holds
    there, the member has stopped, as the run it continues had."""
    latest = run.latest()
    start = 0
    if latest is not None:
        start, path = latest
        template = parallel.to_host(state)  # split arrays are gathered first
        state = programs.restored(template, run.restore(template, path))
    mem.log = run.truncate_metrics(start) if mem.run is not None else \
        [r for r in run.metrics() if r.get("iteration", 0) <= start]
    mem.wall_before = mem.log[-1]["wall_time"] if mem.log else 0.0
    cfg = mem.config
    if checks and start and start < cfg.iterations and stopping.checks_at(cfg, start):
        if stopping.validate(Agent(cfg, *programs.params(state, 0), programs.env))["passed"]:
            mem.stopped_at, mem.stopped_by = start, "rule"
    return state, start


def _final_eval(agent: Agent, mem: Member, initial, eval_seed: int | None, start: int) -> dict:
    cfg = mem.config
    done = mem.log[-1]["iteration"] if mem.log else start
    ev = evaluate(agent, seed=cfg.seed + 1000 if eval_seed is None else eval_seed,
                  initial=initial)
    ev.update(env_steps=done * cfg.num_envs * cfg.episode_length,
              train_wall_time=mem.log[-1]["wall_time"] if mem.log else 0.0,
              iterations=done, stopped_early=mem.stopped_at is not None,
              stopped_by=mem.stopped_by)
    return ev


def _print_stops(members: list[Member]) -> None:
    stopped = [m.stopped_at for m in members if m.stopped_by == "rule"]
    cfg = members[0].config
    late = [m.stopped_at for m in members if m.stopped_by == "deadline"]
    if late:
        print(f"stopped at iteration {late[0]} of {cfg.iterations}: the time budget "
              "(max_minutes, or max_seconds / --max-minutes) is spent", file=sys.stderr)
    if not stopped:
        return
    where = (f"iteration {stopped[0]}" if len(members) == 1 else
             f"iterations {', '.join(map(str, stopped))} ({len(stopped)} of "
             f"{len(members)} members)")
    print(f"stopped at {where} of {cfg.iterations}: the {cfg.env} stopping rule is met on "
          f"validation goals (checked every {cfg.stop_every}; sags_brax.stopping)",
          file=sys.stderr)


def _print_summary(agent: Agent, mem: Member, start: int, bad: int) -> None:
    cfg = mem.config
    done = mem.log[-1]["iteration"] if mem.log else start
    wall = mem.log[-1]["wall_time"] if mem.log else 0.0
    summary = (f"done: {done} iterations, {done * cfg.num_envs * cfg.episode_length:,} env "
               f"steps in {wall:.1f} s")
    if bad:
        summary += f"; {bad} episodes dropped for a physics blow-up"
    if agent.eval:
        e = agent.eval
        summary += "; " + " ".join(
            f"{k} {e[k]:.{d}f}" for k, d in (("goal_hit", 2), ("goal_end", 2),
                                              ("goal_steps", 1), ("coverage", 2),
                                              ("log_q", 3)) if e.get(k) is not None)
    print(summary, file=sys.stderr)

