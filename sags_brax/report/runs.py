"""What a run directory says about itself, read once for the page: its config, metrics,
final eval and provenance, and the facts derived from them (the agent in use, the fields
set beyond the env's defaults, what stopped it, the eval's protocol)."""

from __future__ import annotations

import dataclasses
import datetime
import os
from dataclasses import dataclass

from sags_brax import envs
from sags_brax.agents import agent_name
from sags_brax.build import make_env
from sags_brax.config import Config
from sags_brax.envs.spec import EvalProtocol
from sags_brax.rundir import RunDir

# The eval's numbers, in the table's order; ``position_min`` / ``position_max`` are arrays
# and ``goal_rule`` a word, shown apart.
METRICS = ("coverage", "coverage_cells", "displacement", "upright", "goal_hit", "goal_end",
           "goal_dist", "goal_steps", "waypoint_done", "log_q")
# The eval's rows: the trained agent (the JSON's top level) and its chance levels.
ROWS = (("trained", "trained agent"), ("random_policy", "random actions"),
        ("untrained", "untrained agent"))
LOG_Q_MEANING = ("the method's score of its skills on random skills' training episodes: "
                 "SAGS's eq. 13, log q(z | L(s_T) - L(s_0)); DIAYN's log q(z | f(s_T)) - "
                 "log p(z); METRA has none")


@dataclass
class RunInfo:
    """One run directory, read: ``run`` (its ``RunDir``), ``config``, ``metrics`` (the
    records of metrics.jsonl), ``eval`` (eval.json) and ``provenance`` (the records of
    provenance.json, oldest first)."""

    run: RunDir
    config: Config
    metrics: list[dict]
    eval: dict
    provenance: list[dict]

    @property
    def path(self) -> str:
        return self.run.path

    def rows(self) -> dict[str, dict]:
        """The eval's rows that it holds, by ``ROWS``' key (``trained`` always)."""
        out = {"trained": self.eval}
        for key, _ in ROWS[1:]:
            if isinstance(self.eval.get(key), dict):
                out[key] = self.eval[key]
        return out


def read_run(path: str) -> RunInfo:
    """The run directory at ``path``; a one-line ``RunDirError`` where it is missing, is
    not a run, or has no final eval."""
    run = RunDir.existing(path)
    config = run.config()
    return RunInfo(run, config, run.metrics(), run.eval(), run.provenance())


def build_env(config: Config):
    """The env of ``config`` (its spec says what the metrics mean there)."""
    return make_env(config)


def agent_in_use(info: RunInfo, env) -> str:
    """The learner the run trained (``auto`` resolved), as ``soft_q (auto)``."""
    name = agent_name(info.config, env)
    return name if info.config.agent == name else f"{name} ({info.config.agent})"


def changed_fields(config: Config) -> dict:
    """The config's fields that differ from ``sags-brax train --env E --method M --skills
    N --seed S``'s (``Config.for_env``): what was set beyond the env's defaults."""
    base = Config.for_env(config.env, method=config.method, skills=config.skills,
                          seed=config.seed).to_dict()
    return {k: v for k, v in config.to_dict().items() if base.get(k) != v}


def iterations_done(info: RunInfo) -> int:
    if "iterations" in info.eval:
        return int(info.eval["iterations"])
    return int(info.metrics[-1]["iteration"]) if info.metrics else 0


def env_steps(info: RunInfo) -> int:
    cfg = info.config
    return int(info.eval.get("env_steps", iterations_done(info) * cfg.num_envs
                             * cfg.episode_length))


def train_seconds(info: RunInfo) -> float | None:
    t = info.eval.get("train_wall_time")
    if t is None and info.metrics:
        t = info.metrics[-1].get("wall_time")
    return None if t is None else float(t)


def stopped_by(info: RunInfo) -> str:
    """What ended training, in words: its iterations, the env's stopping rule, or the
    time budget."""
    done, cfg = iterations_done(info), info.config
    why = info.eval.get("stopped_by")
    if why == "rule":
        rule = envs.info(cfg.env).stopping.rule
        bar = ", ".join(f"{k} {op} {v:g}" for k, (op, v) in rule.items())
        return (f"the {cfg.env} stopping rule at iteration {done} of {cfg.iterations}, on "
                f"validation goals ({bar}; checked every {cfg.stop_every})")
    if why == "deadline":
        return (f"the time budget (max_minutes, or --max-minutes) at iteration {done} of "
                f"{cfg.iterations}")
    return f"its iterations: {done} of {cfg.iterations}"


def eval_protocol(info: RunInfo, spec) -> EvalProtocol:
    """The protocol the final eval ran (eval.json's ``protocol``; the spec's where the
    file has none)."""
    saved = info.eval.get("protocol")
    if not isinstance(saved, dict):
        return spec.protocol
    names = {f.name for f in dataclasses.fields(EvalProtocol)}
    return EvalProtocol(**{k: tuple(v) if isinstance(v, list) else v
                           for k, v in saved.items() if k in names})


def written_at(path: str) -> str:
    """When the file at ``path`` was last written, as ``YYYY-MM-DD HH:MM`` (UTC)."""
    t = datetime.datetime.fromtimestamp(os.path.getmtime(path), datetime.timezone.utc)
    return t.strftime("%Y-%m-%d %H:%M UTC")
