"""A run directory, for the writers (the trainer) and the readers (``load``, figures,
``--resume``) alike::

    config.json             the run's config (``Config.to_dict``)
    metrics.jsonl           one line per iteration (``iteration``, ``env_steps``,
                            ``wall_time`` and the step's metrics; ``val_*`` at checks)
    tb/                     TensorBoard event files of the same metrics
    checkpoints/            ckpt_<iteration>.msgpack: the last ``keep_checkpoints``
    eval.json               the final eval (``eval_seed<S>.json``: ``sags-brax eval``)
    provenance.json         how it was made: one record per command that trained it
                            (``sags-brax train`` and each ``--resume``; command line,
                            commit, date, cores, devices); absent for runs made from Python
    report.html             its page (``sags-brax report``)

Every file is written atomically (``sags_brax.fileio``) but ``metrics.jsonl``, which is
appended to and, on resume, cut back to the last checkpoint's iteration.
"""

from __future__ import annotations

import glob
import json
import os
import re
import shutil

import jax

from sags_brax import checkpoint
from sags_brax.build import init_networks, make_networks
from sags_brax.config import Config, ConfigError, from_dict
from sags_brax.errors import InputError
from sags_brax.fileio import atomic_write, write_json


class RunDirError(InputError):
    """A run directory is missing, incomplete, of another version, or cannot be used as
    asked."""


def clear_dir(out: str, force: bool, marker: str = "config.json", kind: str = "run",
              resumable: bool = True) -> None:
    """Make way for a new output directory ``out``: refuse one that exists and holds
    anything, unless ``force`` and it holds ``marker`` (it is one of ours, a ``kind``
    directory), which is then removed."""
    if os.path.exists(out):
        if not os.path.isdir(out):
            raise RunDirError(f"output {out!r} exists and is not a directory")
        if os.listdir(out):
            if not force:
                how = "use --resume to continue it or --force" if resumable else "use --force"
                raise RunDirError(f"output directory {out!r} already exists; {how} to "
                                  "start over")
            if not os.path.isfile(os.path.join(out, marker)):
                raise RunDirError(f"--force refuses to clear {out!r}: it is not a sags_brax "
                                  f"{kind} directory (no {marker})")
            shutil.rmtree(out)


class RunDir:
    """The run directory at ``path`` (see the module doc)."""

    def __init__(self, path: str):
        self.path = path
        self.config_path = os.path.join(path, "config.json")
        self.metrics_path = os.path.join(path, "metrics.jsonl")
        self.tb_path = os.path.join(path, "tb")
        self.eval_path = os.path.join(path, "eval.json")
        self.provenance_path = os.path.join(path, "provenance.json")

    @classmethod
    def create(cls, path: str, config: Config, force: bool = False) -> RunDir:
        """A new run directory holding ``config`` (``force``: replace one of ours)."""
        clear_dir(path, force)
        run = cls(path)
        try:
            os.makedirs(path, exist_ok=True)
            run.write_config(config)
        except OSError as e:
            raise RunDirError(f"cannot write to output directory {path!r}: {e.strerror}") \
                from None
        return run

    @classmethod
    def existing(cls, path: str) -> RunDir:
        """The run directory at ``path``, which must exist and hold a config."""
        if not os.path.isdir(path):
            raise RunDirError(f"run directory {path!r} does not exist")
        run = cls(path)
        if not os.path.isfile(run.config_path):
            raise RunDirError(f"{path!r} is not a sags_brax run: it has no config.json")
        return run

    # -- the config --
    def config(self) -> Config:
        try:
            with open(self.config_path) as fh:
                return from_dict(json.load(fh))
        except FileNotFoundError:
            raise RunDirError(f"{self.path!r} is not a sags_brax run directory (no "
                              "config.json)") from None
        except json.JSONDecodeError as e:
            raise RunDirError(f"{self.config_path!r} is not valid JSON: {e}") from None
        except ConfigError as e:
            raise RunDirError(f"{self.config_path!r} does not hold a config this version "
                              f"reads: {e}") from None

    def write_config(self, config: Config) -> None:
        write_json(self.config_path, config.to_dict())

    # -- metrics --
    def metrics(self) -> list[dict]:
        """The records of ``metrics.jsonl`` (none if it is absent), up to a line cut by a
        crash."""
        if not os.path.exists(self.metrics_path):
            return []
        out = []
        with open(self.metrics_path) as fh:
            for line in fh:
                try:
                    out.append(json.loads(line))
                except json.JSONDecodeError:
                    break  # a line cut by a crash: it and what follows are dropped
        return out

    def append_metrics(self, record: dict) -> None:
        with open(self.metrics_path, "a") as fh:
            fh.write(json.dumps(record) + "\n")

    def truncate_metrics(self, iteration: int) -> list[dict]:
        """Keep the records up to ``iteration`` (a resumed run's checkpoint); returns them."""
        keep = [r for r in self.metrics() if r.get("iteration", 0) <= iteration]
        if os.path.exists(self.metrics_path):
            atomic_write(self.metrics_path, "".join(json.dumps(r) + "\n" for r in keep).encode())
        return keep

    # -- checkpoints --
    def checkpoint_path(self, iteration: int) -> str:
        return os.path.join(self.path, "checkpoints", f"ckpt_{iteration:08d}.msgpack")

    def checkpoints(self) -> list[tuple[int, str]]:
        """``[(iteration, path), ...]`` of the checkpoints there, oldest first."""
        found = []
        for f in glob.glob(os.path.join(self.path, "checkpoints", "ckpt_*.msgpack")):
            m = re.search(r"ckpt_(\d{8})\.msgpack$", f)
            if m:
                found.append((int(m.group(1)), f))
        return sorted(found)

    def latest(self) -> tuple[int, str] | None:
        """The newest checkpoint's ``(iteration, path)``, or None."""
        found = self.checkpoints()
        return found[-1] if found else None

    def save_checkpoint(self, iteration: int, state, keep: int) -> str:
        """Write ``state`` as iteration ``iteration``'s checkpoint; keep the last ``keep``."""
        path = self.checkpoint_path(iteration)
        atomic_write(path, checkpoint.to_bytes(state))
        self.prune_checkpoints(keep)
        return path

    def prune_checkpoints(self, keep: int) -> None:
        """Delete the checkpoints but the newest ``keep`` (``keep >= 1``)."""
        for _, old in self.checkpoints()[:-keep]:
            os.remove(old)

    def restore(self, template, path: str):
        """The state saved at ``path`` in the structure of ``template``."""
        return checkpoint.from_bytes(template, _read(path), path)

    def load_params(self, config: Config, env, path: str | None = None):
        """``(policy_params, enc_params)`` from a checkpoint (default the newest), for
        inference: only those parts of the saved state are read (no replay buffer)."""
        if path is None:
            latest = self.latest()
            if latest is None:
                raise RunDirError(f"{self.path!r} has no checkpoint yet (is the run still "
                                  "starting?)")
            path = latest[1]
        nets = make_networks(config, env)
        agent, enc = jax.eval_shape(lambda k: init_networks(nets, env.spec, k,
                                                                config.hyper())[:2],
                                    jax.random.PRNGKey(0))
        parts = checkpoint.parts_from_bytes({"agent": agent, "enc_params": enc}, _read(path),
                                            path)
        return nets.learner.policy_params(parts["agent"]), parts["enc_params"]

    # -- evals --
    def write_eval(self, ev: dict, path: str | None = None) -> None:
        write_json(path or self.eval_path, ev)

    def eval(self) -> dict:
        """The final eval (``eval.json``); a ``RunDirError`` where there is none."""
        try:
            with open(self.eval_path) as fh:
                ev = json.load(fh)
        except FileNotFoundError:
            raise RunDirError(f"{self.path!r} has no eval.json (trained with --no-eval, or "
                              "still training?); run `sags-brax eval` or train it to the "
                              "end") from None
        except json.JSONDecodeError as e:
            raise RunDirError(f"{self.eval_path!r} is not valid JSON: {e}") from None
        if not isinstance(ev, dict):
            raise RunDirError(f"{self.eval_path!r} does not hold an eval (a JSON object)")
        return ev

    # -- provenance --
    def provenance(self) -> list[dict]:
        """The records of ``provenance.json``, oldest first (none if it is absent)."""
        try:
            with open(self.provenance_path) as fh:
                records = json.load(fh)
        except (FileNotFoundError, json.JSONDecodeError):
            return []
        return records if isinstance(records, list) else []

    def add_provenance(self, record: dict) -> None:
        """Append ``record`` (``sags_brax.provenance.provenance``) to ``provenance.json``."""
        write_json(self.provenance_path, [*self.provenance(), record])


def _read(path: str) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError as e:
        raise checkpoint.CheckpointError(f"cannot read checkpoint {path!r}: "
                                         f"{e.strerror}") from None
