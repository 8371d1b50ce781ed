"""The training configuration: one frozen dataclass, validated when it is built.

Every option the paper discusses is a field. ``Config.help`` documents each one; the CLI
prints it under ``sags-brax train --help``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any

from sags_brax import agents, envs
from sags_brax.errors import InputError
from sags_brax.methods import METHOD_DEFAULTS, REGISTRY

CONFIG_VERSION = 1

# The fields a sweep may vary inside one compiled program (``sags_brax.sweep``): numbers
# that enter the trainer only as values, never as shapes or branches.
SWEEPABLE = ("lr", "encoder_lr", "alpha", "lambda_l", "reward_scale")

# What unset iterations, Q updates and stopping resolve to where the env's schedule has
# none (``EnvInfo.schedule``; Amoeba's at 8 skills: 50, 100 and 5): the project's numbers
# were measured with 250 and 200, without stopping.
DEFAULT_ITERATIONS = 250
DEFAULT_Q_UPDATES = 200


def _measured(key: str, fallback) -> str:
    """Help text: what unset ``key`` resolves to, read off the registry's schedules (at
    the default 8 skills with sags: where each env has one), else ``fallback``."""
    got = [(n, v) for n in envs.ENV_NAMES
           if (v := envs.info(n).schedule(8, "sags").get(key)) is not None]
    return "".join(f"{v} for {n} at 8 skills with sags, " for n, v in got) + \
        f"else {fallback}"


def _first_checks() -> str:
    """Help text: each stopping env's first check (``StoppingRule.first_check``)."""
    return ", ".join(f"{i.stopping.first_check} for {n}" for n, i in envs.REGISTRY.items()
                     if i.stopping is not None)


def resolved_schedule(env: str, skills: int, method: str) -> dict:
    """What unset ``iterations``, ``q_updates`` and ``stop_every`` resolve to for ``env``
    at ``skills`` skills with ``method``."""
    return {"iterations": DEFAULT_ITERATIONS, "q_updates": DEFAULT_Q_UPDATES, "stop_every": 0,
            **envs.info(env).schedule(skills, method)}


class ConfigError(InputError):
    """A config field has a bad value; the message names the field and what is allowed."""


def _f(default, help: str, **kw):
    return field(default=default, metadata={"help": help, **kw})


@dataclass(frozen=True)
class Config:
    # --- problem ---
    env: str = _f("amoeba", "environment name: amoeba, planar or any Brax env (ant, "
                  "halfcheetah, humanoid, ...; see sags_brax.envs.ENV_NAMES)")
    backend: str | None = _f(None, "physics backend of a Brax suite env (mjx, spring, "
                             "positional, generalized); unset: the env's default",
                             kind=str)
    terminate: bool = _f(False, "keep Brax's early termination (suite envs; off: whole "
                         "episodes)")
    end_on_flip: bool = _f(False, "end a training episode once the body has fallen over "
                           "(its up axis past 60 degrees from vertical: frozen, reward 0 "
                           "after); suite bodies that can fall (ant, humanoid, halfcheetah, "
                           "...); the eval's rollouts stay whole")
    observe_position: bool = _f(False, "the agent observes the torso's position too (suite "
                                "envs, whose observations leave it out): the encoder's "
                                "features, so SAGS's reward is a function of what it sees")
    end_unhealthy: bool = _f(False, "end a training episode also where Brax's own rule "
                             "calls the body unhealthy: its torso's height outside the "
                             "model's healthy_z_range (ant 0.2 to 1.0: a jump too); the "
                             "eval's rollouts stay whole")
    alive_bonus: float = _f(0.0, "added to the reward of every training step of an episode "
                            "that has not ended (end_on_flip, end_unhealthy, terminate): a "
                            "survival reward, as Brax's healthy_reward; 0: off",
                            lo=0.0, hi=1e6)
    action_cost: float = _f(0.0, "subtracted, times the action's squared norm, from the "
                            "reward of every training step before an episode's end: a "
                            "control cost, as Brax's ctrl_cost_weight (continuous actions "
                            "only); 0: off", lo=0.0, hi=1e6)
    restart_on_end: bool = _f(False, "where a training episode ends (end_on_flip, "
                              "end_unhealthy, terminate), start the env afresh for the "
                              "iteration's steps left (as Brax's auto-reset) instead of "
                              "keeping it frozen")
    method: str = _f("sags", "skill-discovery method: sags (the paper), diayn or metra, or a "
                     "probe of the learner on a fixed reward: oracle_direction, "
                     "oracle_forward (sags_brax.methods); only the skill prior, the intrinsic "
                     "reward and the representation's objective change")
    agent: str = _f("auto", "policy learner: soft_q (discrete action table), sac "
                    "(continuous), auto = by the env's action space",
                    choices=("auto", "soft_q", "sac"))
    skills: int = _f(8, "number of skills n = latent dimensions", lo=1, hi=64)
    seed: int = _f(0, "random seed", lo=0, hi=2**31 - 1)
    random_start: bool = _f(True, "start training episodes at random states (uniform position "
                             "and heading) instead of the origin")
    # --- collection ---
    iterations: int | None = _f(None, "training iterations (collect -> policy -> encoder); "
                                "unset: the schedule measured for the env and skill count "
                                f"({_measured('iterations', DEFAULT_ITERATIONS)}; "
                                "sags_brax.envs.EnvInfo.schedule)", lo=1, hi=10**7, kind=int)
    max_minutes: float | None = _f(None, "a wall-time budget: stop once training has taken "
                                   "this many minutes in all (a resume goes on with what "
                                   "is left), iterations being the ceiling; unset: none "
                                   "(30 for the Brax suite's envs: sags_brax.envs.suite)",
                                   lo=0.0, hi=1e7, open_lo=True, kind=float)
    stop_every: int | None = _f(None, "every this many iterations (from the env's first "
                                f"check on: {_first_checks()}) evaluate on validation goals "
                                "and stop once the env's rule holds (its quality bar with a "
                                "margin; sags_brax.stopping), iterations being the ceiling; "
                                "0: run every iteration; unset: "
                                f"{_measured('stop_every', 0)}", lo=0, hi=10**7, kind=int)
    num_envs: int = _f(32, "parallel episodes per iteration", lo=1, hi=65536)
    episode_length: int = _f(200, "steps per episode", lo=1, hi=100000)
    # --- skills and reward (eq. 15) ---
    attention: str = _f("exp", "attention sampling: exp = Exp(1), uniform = U(0, 1), "
                        "then L1-normalised", choices=("exp", "uniform"))
    latent_scale: float = _f(10.0, "static scale on the encoder output so that latent steps "
                             "span about (-1, 1)", lo=1e-6, hi=1e6)
    reward_scale: float | None = _f(None, "static scale on the intrinsic reward; unset: "
                                    "the method's (100 for sags: mean |r| about 1; 1 for "
                                    "diayn and metra, their papers' unscaled rewards)",
                                    lo=1e-6, hi=1e6, kind=float)
    sigmoid_floor: float = _f(1e-3, "sigmoid clamped below at this value inside the log "
                              "(0 disables)", lo=0.0, hi=0.5)
    relabel: bool = _f(True, "recompute buffer rewards with the current encoder every "
                       "iteration (False: keep the reward stored at collection)")
    # --- encoder (J_L) ---
    encoder_features: str | None = _f(None, "what the encoder sees: xy = position (x for "
                                      "1-D envs), xy_vel = position and velocity (planar, "
                                      "suite), obs = whole observation, or (Brax's envs) a "
                                      "body or point <body>[.axes], e.g. torso.xyz, "
                                      "fingertip; unset: the env's default (xy; reacher: "
                                      "fingertip)", kind=str)
    lambda_l: float | None = _f(None, "weight of the L2 term on latent steps in J_L; "
                                "unset (null; --set lambda_l=auto): sqrt(8 / skills), i.e. "
                                "1 at 8 skills and 2 at 2", lo=0.0, hi=1e6, kind=float)
    l2_penalty: str = _f("norm", "J_L's L2 term on latent steps: norm = ||dl||_2 (the paper), "
                         "squared = ||dl||_2^2", choices=("norm", "squared"))
    encoder_lr: float | None = _f(None, "learning rate (AdamW) of the representation (the "
                                  "SAGS encoder, DIAYN's discriminator, METRA's phi and its "
                                  "dual); unset: the method's (3e-6 sags, 3e-4 diayn, 1e-4 "
                                  "metra)", lo=0.0, hi=1.0, open_lo=True, kind=float)
    encoder_batch_size: int = _f(256, "encoder minibatch (transitions)", lo=1, hi=10**6)
    encoder_epochs: int = _f(1, "epochs of encoder updates over each new batch", lo=0, hi=1000)
    # --- soft Q-learning ---
    alpha: float = _f(0.25, "entropy temperature of soft Q-learning", lo=0.0, hi=100.0,
                      open_lo=True)
    discount: float = _f(0.9, "discount factor", lo=0.0, hi=1.0, open_hi=True)
    n_step: int = _f(1, "the learner's returns over n env steps (stopping at an "
                     "episode's end or cut), then its value; 1: one-step TD", lo=1, hi=10**4)
    lr: float = _f(1e-3, "Q-network learning rate (AdamW)", lo=0.0, hi=1.0, open_lo=True)
    weight_decay: float = _f(0.01, "AdamW weight decay (both networks)", lo=0.0, hi=1.0)
    batch_size: int = _f(256, "Q-learning minibatch (transitions)", lo=1, hi=10**6)
    q_updates: int | None = _f(None, "policy updates per iteration; unset: the number measured "
                               "for the env and skill count "
                               f"({_measured('q_updates', DEFAULT_Q_UPDATES)}; the env's "
                               "schedule)", lo=0, hi=10**6, kind=int)
    buffer_size: int = _f(32000, "replay buffer capacity in transitions (whole episodes)",
                          lo=1, hi=10**8)
    target_period: int = _f(100, "Q updates between hard target-network refreshes "
                            "(soft_q)", lo=1, hi=10**7)
    # --- continuous agent (sac) ---
    tau: float = _f(0.005, "Polyak rate of the SAC target critics", lo=0.0, hi=1.0,
                    open_lo=True)
    alpha_mode: str = _f("fixed", "SAC temperature: fixed = alpha, tuned = learned to "
                         "target_entropy (starting at alpha)", choices=("fixed", "tuned"))
    target_entropy: float | None = _f(None, "SAC target entropy when tuned; unset: "
                                      "-action_size", lo=-1e4, hi=1e4, kind=float)
    obs_norm: bool = _f(False, "normalise SAC observations by running mean and std")
    # --- networks ---
    hidden_layers: int = _f(4, "hidden layers of both MLPs", lo=1, hi=32)
    hidden_size: int = _f(128, "units per hidden layer (ELU)", lo=1, hi=8192)
    critic_norm: bool = _f(False, "layer norm before each hidden ELU of SAC's critics (for "
                           "many updates per env step: Ball et al. 2023)")
    # --- bookkeeping ---
    checkpoint_every: int = _f(50, "iterations between checkpoints", lo=1, hi=10**7)
    keep_checkpoints: int = _f(3, "how many recent checkpoints to keep", lo=1, hi=1000)
    version: int = _f(CONFIG_VERSION, "config format version (do not set)")

    def __post_init__(self):
        for f in dataclasses.fields(self):
            _check_field(f, getattr(self, f.name))
        if self.method not in REGISTRY:
            raise ConfigError(f"method: {self.method!r} is not allowed; allowed: "
                              f"{', '.join(REGISTRY)}")
        if self.env not in envs.REGISTRY:
            raise ConfigError(f"env: unknown env {self.env!r}; allowed: "
                              f"{', '.join(envs.ENV_NAMES)}")
        info = envs.info(self.env)
        # unset fields resolved once: to_dict() and run dirs hold the numbers
        resolved = {**resolved_schedule(self.env, self.skills, self.method),
                    **METHOD_DEFAULTS.get(self.method, {})}
        for k, v in resolved.items():
            if getattr(self, k) is None:
                object.__setattr__(self, k, v)
        if self.stop_every and info.stopping is None:
            having = [n for n, i in envs.REGISTRY.items() if i.stopping is not None]
            raise ConfigError(f"stop_every: env {self.env!r} has no stopping rule; "
                              f"allowed: {', '.join(having)} (or stop_every=0)")
        if self.encoder_features is not None:
            try:
                info.check_feature(self.encoder_features)
            except InputError as e:
                raise ConfigError(f"encoder_features: {e}") from None
        if self.alive_bonus and not self.episodes_end:
            raise ConfigError(f"alive_bonus: {self.alive_bonus} rewards episodes that have not "
                              "ended, but none ends; allowed with end_on_flip, end_unhealthy "
                              "or terminate (or alive_bonus=0)")
        if self.restart_on_end and not self.episodes_end:
            raise ConfigError("restart_on_end: no training episode ends to restart; allowed "
                              "with end_on_flip, end_unhealthy or terminate "
                              "(or restart_on_end=false)")
        if self.end_unhealthy and not info.healthy_range:
            having = [n for n, i in envs.REGISTRY.items() if i.healthy_range]
            raise ConfigError(f"end_unhealthy: {self.env} has no healthy range of its "
                              f"torso's height; allowed: {', '.join(having)} "
                              "(or end_unhealthy=false)")
        if self.observe_position and not info.position_option:
            having = [n for n, i in envs.REGISTRY.items() if i.position_option]
            raise ConfigError(f"observe_position: {self.env} has no option to observe its "
                              f"position; allowed: {', '.join(having)} "
                              "(or observe_position=false)")
        if self.end_on_flip and not info.suite:
            raise ConfigError(f"end_on_flip: {self.env} is not a body that can fall over; "
                              "allowed: a suite env with a free root joint or pitch hinge")
        if self.backend is not None and self.backend not in info.backends:
            raise ConfigError(f"backend: {self.env} has no backend {self.backend!r}; "
                              f"allowed: {', '.join(info.backends)}")
        if self.agent == "soft_q" and info.action_table is None:
            tables = [n for n, i in envs.REGISTRY.items() if i.action_table is not None]
            raise ConfigError(f"agent: soft_q needs an env with an action table "
                              f"({', '.join(tables)}), not {self.env}; use sac or auto")
        soft_q = agents.resolve(self.agent, info.action_table is not None) == "soft_q"
        if self.action_cost and soft_q:
            raise ConfigError(f"action_cost: {self.action_cost} is a cost of continuous "
                              f"actions; {self.env}'s learner picks from an action table; "
                              "allowed with agent sac (or action_cost=0)")
        if self.critic_norm and soft_q:
            raise ConfigError(f"critic_norm: the soft-Q learner of {self.env} has no "
                              "critics; allowed with agent sac (or critic_norm=false)")
        if self.n_step > self.episode_length:
            raise ConfigError(f"n_step: {self.n_step} is longer than an episode "
                              f"(episode_length {self.episode_length}); allowed: 1 to "
                              f"{self.episode_length}")
        if self.buffer_size < self.num_envs * self.episode_length:
            raise ConfigError(
                f"buffer_size: {self.buffer_size} is smaller than one iteration of data "
                f"(num_envs * episode_length = {self.num_envs * self.episode_length})"
            )
        if self.encoder_batch_size > self.num_envs * self.episode_length:
            raise ConfigError(
                f"encoder_batch_size: {self.encoder_batch_size} is larger than one iteration "
                f"of data ({self.num_envs * self.episode_length} transitions)"
            )
        if self.version != CONFIG_VERSION:
            raise ConfigError(
                f"version: config version {self.version} is not supported; this sags_brax "
                f"reads version {CONFIG_VERSION}"
            )

    # --- derived sizes ---
    @property
    def buffer_episodes(self) -> int:
        return self.buffer_size // self.episode_length

    @property
    def episodes_end(self) -> bool:
        """Whether a training episode can end before its length: at a fall
        (``end_on_flip``), outside Brax's healthy height (``end_unhealthy``) or by Brax's
        rule (``terminate``)."""
        return bool(self.end_on_flip or self.terminate or self.end_unhealthy)

    @property
    def lambda_l_value(self) -> float:
        """The lambda_L in use: ``lambda_l``, or when unset ``sqrt(8 / skills)``.

        J_L's score gradient on one latent dimension scales with its attention, about
        ``1 / n``; the L2 term's, ``lambda_L * |dl_i| / ||dl||_2``, with about
        ``lambda_L / sqrt(n)``. ``lambda_L = sqrt(8 / n)`` keeps their ratio at its value
        for 8 skills and lambda_L = 1, where the defaults were tuned. With lambda_L = 1
        at 2 skills the latent kept growing and coverage and goal steps fell short
        (docs/amoeba.md, "Two skills and lambda_L"). Both are above ``||A||_2 / 2``, where
        J_L's maximum is an encoder that does not move, and only the game's dynamics hold
        the latent apart; on the suite's bodies they did not (HalfCheetah's default is 0.25,
        the Ant's 0.5: docs/suite.md, "Why SAGS's reward fades")."""
        if self.lambda_l is not None:
            return float(self.lambda_l)
        return math.sqrt(8.0 / self.skills)

    def hyper(self) -> dict[str, float]:
        """The ``SWEEPABLE`` values in use (``lambda_l`` resolved), as Python floats: what
        ``train.make_train``'s ``step(state, hp)`` reads when ``hp`` is traced."""
        return {k: self.lambda_l_value if k == "lambda_l" else float(getattr(self, k))
                for k in SWEEPABLE}

    @property
    def encoder_updates(self) -> int:
        return self.encoder_epochs * (self.num_envs * self.episode_length
                                      // self.encoder_batch_size)

    @staticmethod
    def for_env(env: str, preset: str | None = None, **changes) -> Config:
        """The defaults for ``env`` (its ``EnvInfo.train_defaults``: none for the arena
        bodies, SAC-sized for the suite; then its ``method_defaults`` for the method),
        then its ``preset`` (``EnvInfo.presets``, e.g. ``gpu``), then ``changes``."""
        try:
            info = envs.info(env)
        except InputError as e:
            raise ConfigError(f"env: {e}") from None
        base = dict(info.train_defaults)
        base.update(info.method_defaults.get(changes.get("method", Config.method), {}))
        if preset is not None:
            if preset not in info.presets:
                raise ConfigError(f"preset: {env} has no preset {preset!r}; allowed: "
                                  f"{', '.join(info.presets) or 'none'}")
            base.update(info.presets[preset])
        plain = Config().to_dict()
        for k in ("iterations", "q_updates", "stop_every", *METHOD_DEFAULTS["sags"]):
            plain.pop(k)  # unset: resolved for this env, skills, method
        return from_dict({**plain, **base, "env": env, **changes})

    # --- (de)serialisation ---
    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **changes) -> Config:
        """A copy with ``changes``. A change of ``method`` also re-resolves the fields that
        still hold the old method's defaults (``methods.METHOD_DEFAULTS``, the env's
        ``method_defaults`` and ``stop_every``)."""
        d = self.to_dict()
        new_method = changes.get("method", self.method)
        if new_method != self.method:
            for k, v in METHOD_DEFAULTS.get(self.method, {}).items():
                if k not in changes and d[k] == v:
                    d[k] = None
            info = envs.info(self.env)
            by_method = {k for m in (self.method, new_method)
                         for k in info.method_defaults.get(m, {})}
            for k in by_method - set(changes):
                if d[k] == _env_default(info, self.method, k):
                    d[k] = _env_default(info, new_method, k)
            stop = resolved_schedule(self.env, self.skills, self.method)["stop_every"]
            if "stop_every" not in changes and d["stop_every"] == stop:
                d["stop_every"] = None
        return from_dict({**d, **changes})

    @staticmethod
    def help() -> dict[str, str]:
        return {f.name: f.metadata["help"] for f in dataclasses.fields(Config)}


def _env_default(info, method: str, key: str) -> Any:
    """Field ``key``'s default for ``method`` on env ``info`` (``Config.for_env``'s)."""
    return info.method_defaults.get(method, {}).get(
        key, info.train_defaults.get(key, getattr(Config, key)))


def _check_field(f: dataclasses.Field, value: Any) -> None:
    name, meta = f.name, f.metadata
    want = meta.get("kind", type(f.default))
    if value is None and f.default is None:
        return  # an optional field left unset
    if want is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: expected true or false, got {value!r}")
        return
    if want is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name}: expected an integer, got {value!r}")
    elif want is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{name}: expected a finite number, got {value!r}")
    elif want is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: expected a string, got {value!r}")
        if "choices" in meta and value not in meta["choices"]:
            raise ConfigError(
                f"{name}: {value!r} is not allowed; allowed: {', '.join(meta['choices'])}"
            )
        return
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is None:
        return
    too_low = value <= lo if meta.get("open_lo") else value < lo
    too_high = value >= hi if meta.get("open_hi") else value > hi
    if too_low or too_high:
        left = "(" if meta.get("open_lo") else "["
        right = ")" if meta.get("open_hi") else "]"
        raise ConfigError(f"{name}: {value!r} is out of range; allowed: {left}{lo}, {hi}{right}")


def from_dict(d: dict[str, Any]) -> Config:
    """Build a Config from a dict, refusing unknown keys with a clear message."""
    if not isinstance(d, dict):
        raise ConfigError(f"a config must be a JSON object, got {type(d).__name__}")
    known = {f.name for f in dataclasses.fields(Config)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ConfigError(f"unknown config keys {unknown}; allowed: {', '.join(sorted(known))}")
    return Config(**d)


def parse_override(text: str) -> tuple[str, Any]:
    """``"key=value"`` -> ``(key, typed value)`` using the field's type."""
    if "=" not in text:
        raise ConfigError(f"--set expects key=value, got {text!r}")
    key, raw = text.split("=", 1)
    key = key.strip()
    fields = {f.name: f for f in dataclasses.fields(Config)}
    if key not in fields:
        raise ConfigError(f"unknown config key {key!r}; allowed: {', '.join(sorted(fields))}")
    want = fields[key].metadata.get("kind", type(fields[key].default))
    raw = raw.strip()
    if fields[key].default is None and raw.lower() in ("none", "null", "auto"):
        return key, None
    try:
        if want is bool:
            if raw.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError
            return key, raw.lower() in ("true", "1", "yes")
        if want is int:
            return key, int(raw)
        if want is float:
            return key, float(raw)
    except ValueError:
        raise ConfigError(f"{key}: expected {want.__name__}, got {raw!r}") from None
    return key, raw


def load_json(path: str) -> dict[str, Any]:
    try:
        with open(path) as fh:
            return json.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file {path!r} does not exist") from None
    except json.JSONDecodeError as e:
        raise ConfigError(f"config file {path!r} is not valid JSON: {e}") from None


def author_config(**changes) -> Config:
    """The original PyTorch code's settings (issue #2's facts): 8 skills, 32 episodes of
    200 steps per iteration, 4 x 128 ELU MLPs, encoder lr 3e-6, batch 32, a 32,000
    transition buffer relabelled every iteration, about 1,200 Q updates and one encoder
    epoch (200 updates) per iteration. Its target network never refreshed (a precedence
    bug); here it refreshes every ``target_period`` updates."""
    base = dict(skills=8, num_envs=32, episode_length=200, hidden_layers=4, hidden_size=128,
                discount=0.75, alpha=0.25, lr=3e-4, encoder_lr=3e-6, weight_decay=0.01,
                batch_size=32, q_updates=1200, buffer_size=32000, relabel=True,
                encoder_batch_size=32, encoder_epochs=1, reward_scale=100.0,
                latent_scale=10.0, sigmoid_floor=1e-3, lambda_l=1.0, attention="exp",
                iterations=100, target_period=1200, random_start=False)
    base.update(changes)
    return Config(**base)
