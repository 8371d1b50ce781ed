"""Checkpoints: the whole ``TrainState`` as flax msgpack bytes, written atomically.

flax serialization rather than orbax: one small file per checkpoint, written to a
temporary name, fsynced and renamed into place (``os.replace`` is atomic on POSIX), so a
crash mid-write never leaves a checkpoint that loads wrong; no background threads.
Each file carries a SHA-256 of its payload, checked on load.
"""

from __future__ import annotations

import glob
import hashlib
import os
import re

from flax import serialization

from sags_brax.errors import InputError

# Format 2: the learner's state under ``agent`` and the encoder's features in the buffer.
MAGIC = b"SAGSCKPT2\n"
OLD_MAGICS = (b"SAGSCKPT1\n",)


class CheckpointError(InputError):
    """A checkpoint is missing, truncated, corrupt or does not fit the config."""


def checkpoint_path(run_dir: str, iteration: int) -> str:
    return os.path.join(run_dir, "checkpoints", f"ckpt_{iteration:08d}.msgpack")


def list_checkpoints(run_dir: str) -> list[str]:
    files = glob.glob(os.path.join(run_dir, "checkpoints", "ckpt_*.msgpack"))
    return sorted(f for f in files if re.search(r"ckpt_\d{8}\.msgpack$", f))


def latest_checkpoint(run_dir: str) -> str | None:
    files = list_checkpoints(run_dir)
    return files[-1] if files else None


def atomic_write(path: str, data: bytes) -> None:
    if os.path.dirname(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f"{path}.tmp{os.getpid()}"
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def save(run_dir: str, iteration: int, state, keep: int) -> str:
    payload = serialization.to_bytes(state)
    digest = hashlib.sha256(payload).hexdigest().encode()
    path = checkpoint_path(run_dir, iteration)
    atomic_write(path, MAGIC + digest + b"\n" + payload)
    for old in list_checkpoints(run_dir)[:-keep]:
        os.remove(old)
    return path


def read_payload(path: str) -> bytes:
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as e:
        raise CheckpointError(f"cannot read checkpoint {path!r}: {e.strerror}") from None
    head = len(MAGIC) + 65
    if data.startswith(OLD_MAGICS):
        raise CheckpointError(f"checkpoint {path!r} was written by an older sags_brax "
                              "(checkpoint format 1); retrain the run with this version")
    if not data.startswith(MAGIC) or len(data) < head:
        raise CheckpointError(f"checkpoint {path!r} is not a sags_brax checkpoint or is "
                              "truncated")
    digest, payload = data[len(MAGIC):head - 1], data[head:]
    if hashlib.sha256(payload).hexdigest().encode() != digest:
        raise CheckpointError(f"checkpoint {path!r} is corrupt or truncated (checksum "
                              "mismatch)")
    return payload


def restore(path: str, template):
    """Restore a ``TrainState`` saved by ``save`` into the structure of ``template``."""
    payload = read_payload(path)
    try:
        state = serialization.from_bytes(template, payload)
    except Exception as e:  # flax raises several types on a mismatched tree
        raise _misfit(path, e) from None
    _check_shapes(path, template, state)
    return state


def restore_params(path: str, config, env=None):
    """``(policy_params, enc_params)`` from a checkpoint, for inference (``env``: the
    config's, if the caller has it). Only those two parts of the saved state are put into
    the networks' structure, the same arrays ``restore`` gives: no template of the whole
    ``TrainState`` (its replay buffer, an env reset traced) is built: loading an Amoeba run
    took 0.65 s with one, 0.19 s now, an Ant run 4.5 s and 3.0 s (docs/scale.md)."""
    import jax

    from sags_brax.train import init_networks, make_env, make_networks

    env = make_env(config) if env is None else env
    nets = make_networks(config, env)
    template = jax.eval_shape(lambda k: init_networks(nets, env.spec, k)[:2],
                              jax.random.PRNGKey(0))
    payload = read_payload(path)
    try:
        saved = serialization.msgpack_restore(payload)
        agent, enc_params = (serialization.from_state_dict(t, saved[name]) for t, name in
                             zip(template, ("agent", "enc_params"), strict=True))
    except Exception as e:  # flax raises several types on a mismatched tree
        raise _misfit(path, e) from None
    _check_shapes(path, template, (agent, enc_params))
    return nets.learner.policy_params(agent), enc_params


def _misfit(path: str, e: Exception) -> CheckpointError:
    return CheckpointError(f"checkpoint {path!r} does not fit this config "
                           f"({type(e).__name__}: {str(e)[:200]})")


def _check_shapes(path: str, template, state) -> None:
    """flax keeps whatever shapes the file holds: check them against the config's
    (``template``: arrays or their shapes)."""
    import jax
    import numpy as np

    want = jax.tree_util.tree_leaves_with_path(template)
    got = jax.tree.leaves(state)
    for (where, a), b in zip(want, got, strict=True):
        if np.shape(a) != np.shape(b):
            raise CheckpointError(
                f"checkpoint {path!r} does not fit this config: "
                f"{jax.tree_util.keystr(where)} has shape {np.shape(b)}, the config needs "
                f"{np.shape(a)}")
