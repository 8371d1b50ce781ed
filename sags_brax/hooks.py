"""What the run loop hands each iteration to: small hooks, each one concern.

The loop (``sags_brax.runner.run_loop``) steps the program and hands the ``Iteration``
(the iteration's number, the program's state, the metrics of each member still going) to
the hooks in two rounds; no hook decides anything by changing a member:

1. the deciders (``guard``, ``Validation``, ``Deadline``) read it and return what they
   decide, a ``Decision`` per member (it diverged, it stops here and why, metrics to add);
   the loop merges the decisions (``merge``: the same whatever the hooks' order) and
   applies them to the members (``apply``), in one place;
2. the recorders (``MetricsLog``, ``checkpoints``, ``ProgressBar``) read the iteration as
   decided: the metrics of the members not dropped, with the added ones, and each
   member's stop. They record (a member's log, its files) and show progress.

Reordering the hooks of either round cannot change a run (``tests/test_runs.py``
reverses them). A hook may have a ``close()``, called when the loop ends, however it
ends.

Only process 0 writes: a member's ``run`` is None elsewhere (and without a directory).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import threading
from typing import Any, NamedTuple

from sags_brax import stopping
from sags_brax.agent import Agent
from sags_brax.config import Config
from sags_brax.evaluation import evaluate
from sags_brax.rundir import RunDir

# A latent step larger than this (in scaled latent units) counts as an explosion: healthy
# runs step about 0.01 to 1.
MAX_LATENT_STEP = 1e3
GUARDED = ("q_loss", "q_mean", "encoder_loss", "log_q", "reward", "latent_step_max",
           "latent_abs_max")


class DivergenceError(RuntimeError):
    """Training produced NaN/Inf or an exploding latent; the last good checkpoint is kept."""


@dataclasses.dataclass
class Member:
    """One run's bookkeeping in the loop (a plain run has one; a sweep one a config)."""

    config: Config
    run: RunDir | None = None    # where it writes (None: nowhere, or not process 0)
    name: str | None = None      # a sweep member's name
    log: list[dict] = dataclasses.field(default_factory=list)
    wall_before: float = 0.0     # training seconds before a resume
    error: str | None = None     # why it diverged
    stopped_at: int | None = None  # where its stopping rule (or the deadline) stopped it
    stopped_by: str | None = None  # "rule" or "deadline"
    final: Any = None            # its (policy, encoder) params once it left the program

    @property
    def going(self) -> bool:
        return self.error is None and self.stopped_at is None


@dataclasses.dataclass(frozen=True)
class Decision:
    """What a decider decides of one member at one iteration."""

    error: str | None = None   # it diverged: why (it is dropped: not logged, not saved)
    stop: str | None = None    # it stops here: "rule" or "deadline"
    metrics: dict = dataclasses.field(default_factory=dict)  # to log beside its own


# Where two deciders stop the same member at the same iteration, the stop named first
# is the one recorded (a rule met is a result; a deadline only a budget).
STOPS = ("rule", "deadline")


@dataclasses.dataclass
class Iteration:
    """One iteration as the hooks see it: ``metrics[k]`` for each member ``k`` still going
    (the recorders: those still going after the deciders, with their added metrics);
    ``params(k)`` its networks."""

    it: int
    state: Any
    programs: Any          # sags_brax.programs.RunPrograms
    members: list[Member]
    metrics: dict[int, dict]
    wall: float            # training seconds so far in this process

    def params(self, k: int):
        return self.programs.params(self.state, k)


def divergence(metrics: dict, iteration: int) -> str | None:
    """Why ``metrics`` show a diverged run, or None."""
    if metrics.get("all_bad", 0.0) > 0:
        return (f"training diverged at iteration {iteration}: the physics of every episode "
                "blew up (NaN or huge values)")
    for name in GUARDED:
        v = metrics.get(name, 0.0)  # log_q is absent for a method without it (METRA)
        if not math.isfinite(v):
            return f"training diverged at iteration {iteration}: {name} is {v}"
    if metrics["latent_step_max"] > MAX_LATENT_STEP:
        return (f"training diverged at iteration {iteration}: latent step "
                f"{metrics['latent_step_max']:.3g} exceeds {MAX_LATENT_STEP:g}")
    return None


def guard(step: Iteration) -> dict[int, Decision]:
    """A diverged member is dropped: not logged nor checkpointed from here (``apply``: a
    plain run raises ``DivergenceError``); the others go on."""
    out = {}
    for k, m in step.metrics.items():
        why = divergence(m, step.it)
        if why is not None:
            out[k] = Decision(error=why)
    return out


class Validation:
    """At its env's checks (``stopping.checks_at``; not at the last iteration, where the
    run ends anyway), each going member's validation eval: ``val_*`` metrics, and the
    member stops here if it passed. With ``warm`` (an ``Agent``), the eval's kernels are
    compiled on a thread beside the training first (``EvalWarmUp``), and the first check
    waits for it."""

    def __init__(self, warm: Agent | None = None):
        self.warm = EvalWarmUp(warm) if warm is not None else None

    def __call__(self, step: Iteration) -> dict[int, Decision]:
        out = {}
        for k in step.metrics:
            cfg = step.members[k].config
            if not stopping.checks_at(cfg, step.it) or step.it >= cfg.iterations:
                continue
            self.close()  # the kernels the check uses are ready
            val = stopping.validate(Agent(cfg, *step.params(k), step.programs.env))
            out[k] = Decision(stop="rule" if val["passed"] else None,
                              metrics={f"val_{n}": v for n, v in val.items() if n != "passed"})
        return out

    def close(self) -> None:
        if self.warm is not None:
            self.warm.close()


class Deadline:
    """Stops every going member, with a checkpoint there, at the last iteration that ends
    within ``seconds`` of training (counted from this process's start of the loop): where
    one more iteration, at the mean pace of those after the first, would overrun. A
    wall-time budget (``max_seconds``, or what is left of ``config.max_minutes``); a
    resumed run goes on from that checkpoint."""

    def __init__(self, seconds: float):
        self.seconds = float(seconds)
        self.seen = 0
        self.first = 0.0  # the wall time at the end of the first iteration

    def __call__(self, step: Iteration) -> dict[int, Decision]:
        self.seen += 1
        if self.seen == 1:
            self.first = step.wall
        pace = (step.wall - self.first) / (self.seen - 1) if self.seen > 1 else 0.0
        if step.wall + pace < self.seconds:
            return {}
        return {k: Decision(stop="deadline") for k in step.metrics}


def merge(decisions: list[dict[int, Decision]]) -> dict[int, Decision]:
    """The deciders' decisions as one per member, whatever their order: an error wins
    (the first in sorted order where two say why), then the stop first in ``STOPS``; the
    added metrics are united (each decider adds its own names)."""
    out: dict[int, Decision] = {}
    for k in sorted({k for d in decisions for k in d}):
        mine = [d[k] for d in decisions if k in d]
        errors = sorted(x.error for x in mine if x.error is not None)
        stops = sorted((x.stop for x in mine if x.stop is not None), key=STOPS.index)
        metrics = {n: v for x in mine for n, v in x.metrics.items()}
        out[k] = Decision(error=errors[0] if errors else None,
                          stop=stops[0] if stops else None, metrics=metrics)
    return out


def apply(step: Iteration, decided: dict[int, Decision]) -> Iteration:
    """Apply the merged decisions to the members, in one place, and return the iteration
    as the recorders see it. A plain run that diverged raises ``DivergenceError``, and so
    does a sweep once every member has."""
    metrics = {}
    for k, m in step.metrics.items():
        mem, d = step.members[k], decided.get(k, Decision())
        if d.error is not None:
            if not step.programs.sweep:
                raise DivergenceError(d.error)
            mem.error = d.error
            print(f"{mem.name}: {d.error}; the other members go on", file=sys.stderr)
            continue
        if d.stop is not None:
            mem.stopped_at, mem.stopped_by = step.it, d.stop
        metrics[k] = {**m, **d.metrics}
    if not metrics and all(m.stopped_at is None for m in step.members):
        raise DivergenceError(f"training diverged at iteration {step.it} in every member")
    return dataclasses.replace(step, metrics=metrics)


class MetricsLog:
    """Each member's record of the iteration: in ``member.log``, a line of its
    ``metrics.jsonl`` and its TensorBoard scalars (by env step)."""

    def __init__(self, members: list[Member]):
        self.writers = {k: _tensorboard(m.run) for k, m in enumerate(members)}

    def __call__(self, step: Iteration) -> None:
        for k, m in step.metrics.items():
            mem = step.members[k]
            cfg = mem.config
            rec = {"iteration": step.it, "env_steps": step.it * cfg.num_envs * cfg.episode_length,
                   "wall_time": round(mem.wall_before + step.wall, 3), **m}
            mem.log.append(rec)
            if mem.run is not None:
                mem.run.append_metrics(rec)
            if self.writers[k] is not None:
                for name, v in m.items():
                    self.writers[k].add_scalar(name, v, rec["env_steps"])

    def close(self) -> None:
        for w in self.writers.values():
            if w is not None:
                w.close()


def _tensorboard(run: RunDir | None):
    if run is None:
        return None
    try:
        from tensorboardX import SummaryWriter  # optional: logging goes on without it

        return SummaryWriter(run.tb_path)
    except Exception:  # noqa: BLE001 - TensorBoard is a convenience, never a failure
        return None


def checkpoints(step: Iteration) -> None:
    """Each member's checkpoint every ``checkpoint_every`` iterations, at its last
    iteration and where it stopped: gathered on every process (a state split over
    processes), written by the one that writes."""
    for k in step.metrics:
        mem = step.members[k]
        cfg = mem.config
        if step.it % cfg.checkpoint_every == 0 or step.it == cfg.iterations or \
                mem.stopped_at == step.it:
            state = step.programs.host_member(step.state, k)
            if mem.run is not None:
                mem.run.save_checkpoint(step.it, state, cfg.keep_checkpoints)


class ProgressBar:
    """A tqdm bar on stderr: iterations, env steps per second and the members' mean
    ``log_q``, reward and entropy."""

    def __init__(self, members: list[Member], start: int):
        from tqdm import tqdm  # the command line's dependency, imported when shown

        cfg = members[0].config
        self.desc = f"{cfg.method} {cfg.env} n={cfg.skills}" + (
            f" x{len(members)}" if len(members) > 1 else "")
        self.bar = tqdm(total=cfg.iterations, initial=start, unit="it", file=sys.stderr,
                        dynamic_ncols=True, desc=self.desc)
        self.last = 0.0

    def __call__(self, step: Iteration) -> None:
        shown = list(step.metrics.values())
        if shown:
            cfg = step.members[0].config
            sps = cfg.num_envs * cfg.episode_length * len(shown) / max(step.wall - self.last,
                                                                       1e-9)
            mean = {n: sum(x[n] for x in shown) / len(shown)
                    for n in ("log_q", "reward", "entropy") if n in shown[0]}
            extra = {"log_q": f"{mean['log_q']:.3f}"} if "log_q" in mean else {}
            self.bar.set_postfix(sps=f"{sps:,.0f}", **extra, r=f"{mean['reward']:.2f}",
                                 H=f"{mean['entropy']:.2f}", refresh=False)
            self.bar.update(1)
        going = sum(m.going for m in step.members)
        if len(step.members) > 1 and going < len(step.members):
            self.bar.set_description(f"{self.desc} ({going} going)", refresh=False)
        self.last = step.wall

    def close(self) -> None:
        self.bar.close()


class EvalWarmUp:  # Validation's helper
    """The eval's kernels compiled before the run's checks need them: an eval of the
    untrained ``agent`` (goals, tours, coverage; no chance rows, which use the same
    kernels) fills the kernel caches (``programs.eval_kernels``) that the checks and the
    final eval then use, so the loop's clock times no compile. It runs on a thread beside
    the training (XLA runs the step on about one core of two) and the first check waits
    for it; ``SAGS_BRAX_WARM_EVAL=0`` runs it before the loop instead. Nothing it computes
    is kept, and it draws none of the run's random numbers."""

    def __init__(self, agent: Agent):
        self.thread = None
        if os.environ.get("SAGS_BRAX_WARM_EVAL", "1") == "0":
            evaluate(agent, seed=0, chance=False)
        else:
            self.thread = threading.Thread(target=evaluate, args=(agent,),
                                           kwargs={"seed": 0, "chance": False},
                                           name="sags-warm-eval", daemon=True)
            self.thread.start()

    def close(self) -> None:
        if self.thread is not None:
            self.thread.join()
            self.thread = None


class Hooks(NamedTuple):
    deciders: list   # (Iteration) -> {member: Decision}
    recorders: list  # (Iteration as decided) -> None


def default_hooks(members: list[Member], start: int, progress: bool,
                  checks: bool = True, max_seconds: float | None = None,
                  warm: Agent | None = None) -> Hooks:
    """The run's hooks: the guard, the validation (with ``checks``; ``warm``: the agent
    whose eval compiles the checks' kernels ahead) and the deadline (with
    ``max_seconds``) decide; the log, the checkpoints and the progress bar record."""
    deciders = [guard, *([Validation(warm)] if checks else []),
                *([Deadline(max_seconds)] if max_seconds is not None else [])]
    recorders = [MetricsLog(members), checkpoints,
                 *([ProgressBar(members, start)] if progress else [])]
    return Hooks(deciders, recorders)
