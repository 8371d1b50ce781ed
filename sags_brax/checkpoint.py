"""Checkpoints as bytes: a pytree (the whole ``TrainState``) <-> flax msgpack bytes.

flax serialization rather than orbax: one small file per checkpoint, with no background
threads; ``RunDir`` (``sags_brax.rundir``) names the files and writes them atomically.
The bytes carry a magic line and a SHA-256 of the payload, checked on load, so that a
truncated or corrupt file is refused with one line instead of loading wrong.
"""

from __future__ import annotations

import hashlib

import jax
import numpy as np
from flax import serialization

from sags_brax.errors import InputError

# Format 2: the learner's state under ``agent`` and the encoder's features in the buffer.
MAGIC = b"SAGSCKPT2\n"
OLD_MAGICS = (b"SAGSCKPT1\n",)


class CheckpointError(InputError):
    """A checkpoint is missing, truncated, corrupt or does not fit the config."""


def to_bytes(state) -> bytes:
    """``state`` (a pytree of arrays) as checkpoint bytes."""
    payload = serialization.to_bytes(state)
    return MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload


def payload_of(data: bytes, where: str) -> bytes:
    """The checked payload of checkpoint bytes ``data`` (``where``: the file, for errors)."""
    head = len(MAGIC) + 65
    if data.startswith(OLD_MAGICS):
        raise CheckpointError(f"checkpoint {where!r} was written by an older sags_brax "
                              "(checkpoint format 1); retrain the run with this version")
    if not data.startswith(MAGIC) or len(data) < head:
        raise CheckpointError(f"checkpoint {where!r} is not a sags_brax checkpoint or is "
                              "truncated")
    digest, payload = data[len(MAGIC):head - 1], data[head:]
    if hashlib.sha256(payload).hexdigest().encode() != digest:
        raise CheckpointError(f"checkpoint {where!r} is corrupt or truncated (checksum "
                              "mismatch)")
    return payload


def from_bytes(template, data: bytes, where: str):
    """The pytree saved in ``data``, in the structure of ``template`` (arrays or their
    shapes), every leaf's shape checked against it."""
    payload = payload_of(data, where)
    try:
        state = serialization.from_bytes(template, payload)
    except Exception as e:  # flax raises several types on a mismatched tree
        raise _misfit(where, e) from None
    _check_shapes(where, template, state)
    return state


def parts_from_bytes(templates: dict, data: bytes, where: str) -> dict:
    """Only the named top-level parts of a saved state (``{name: template}``), without a
    template of the rest: loading an agent reads its networks, not the replay buffer."""
    payload = payload_of(data, where)
    try:
        saved = serialization.msgpack_restore(payload)
        parts = {k: serialization.from_state_dict(t, saved[k]) for k, t in templates.items()}
    except Exception as e:  # flax raises several types on a mismatched tree
        raise _misfit(where, e) from None
    _check_shapes(where, templates, parts)
    return parts


def _misfit(where: str, e: Exception) -> CheckpointError:
    return CheckpointError(f"checkpoint {where!r} does not fit this config "
                           f"({type(e).__name__}: {str(e)[:200]})")


def _check_shapes(where: str, template, state) -> None:
    """flax keeps whatever shapes the file holds: check them against the template's."""
    want = jax.tree_util.tree_leaves_with_path(template)
    got = jax.tree.leaves(state)
    for (path, a), b in zip(want, got, strict=True):
        if np.shape(a) != np.shape(b):
            raise CheckpointError(
                f"checkpoint {where!r} does not fit this config: "
                f"{jax.tree_util.keystr(path)} has shape {np.shape(b)}, the config needs "
                f"{np.shape(a)}")
