"""Training over many devices and hosts with JAX's own sharding.

Data parallel (one run): a 1-D ``Mesh`` named ``data`` over the devices. The episodes of
an iteration, the replay buffer's episodes and every sampled minibatch are split along
it (``NamedSharding(mesh, P("data"))``); parameters and optimiser states are replicated.
The program is the single-device one: ``jax.jit`` partitions it (GSPMD), so a loss that
averages a split batch all-reduces its gradients across the mesh, and the result equals
one device's to float tolerance (``tests/test_parallel.py``).

Sweeps (``sags_brax.sweep``): the member axis of the vmapped state is split instead; the
members never talk to each other.

Multi-host: ``initialize(coordinator, num_processes, process_id)`` wraps
``jax.distributed.initialize``; afterwards ``jax.devices()`` lists every process's
devices, the same mesh spans them, and each process runs the same program on its part
(CPU processes talk through gloo). Only process 0 writes the run directory.

On a CPU machine each XLA host device runs on about one core; to use N cores set
``XLA_FLAGS=--xla_force_host_platform_device_count=N`` before JAX starts (docs/runs.md, "Devices").
"""

from __future__ import annotations

import socket
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from sags_brax.errors import InputError

AXIS = "data"


class ParallelError(InputError):
    """A device count, mesh split or coordinator that cannot be used."""


def make_mesh(devices: int) -> Mesh:
    """A 1-D mesh over the first ``devices`` of ``jax.devices()`` (all processes')."""
    avail = jax.devices()
    if isinstance(devices, bool) or not isinstance(devices, int) or devices < 1:
        raise ParallelError(f"--devices {devices!r} is out of range; allowed: an integer "
                            f">= 1")
    if devices > len(avail):
        hint = (" (on CPU, start with XLA_FLAGS=--xla_force_host_platform_device_count="
                f"{devices} to split the cores into devices)"
                if avail[0].platform == "cpu" else "")
        raise ParallelError(f"--devices {devices}: only {len(avail)} {avail[0].platform} "
                            f"device(s) exist; allowed: 1 to {len(avail)}{hint}")
    return Mesh(np.array(avail[:devices]), (AXIS,))


def check_split(config, devices: int) -> None:
    """Every batch dimension the data-parallel program splits must divide evenly."""
    sizes = {"num_envs": config.num_envs, "buffer episodes (buffer_size / episode_length)":
             config.buffer_episodes, "batch_size": config.batch_size,
             "encoder_batch_size": config.encoder_batch_size}
    for name, size in sizes.items():
        if size % devices:
            raise ParallelError(f"{name} {size} does not split over {devices} devices; "
                                f"allowed: a multiple of {devices}")


def check_devices(devices: int | None, config, members: int | None = None) -> Mesh | None:
    """The mesh for ``devices`` (``None`` for one device), after every check of the
    split: a run's batch sizes, or a sweep's member count. Raises before anything is
    written."""
    if devices is None:
        devices = len(jax.devices()) if jax.process_count() > 1 else 1
    mesh = make_mesh(devices)
    if devices == 1:
        return None
    if members is not None:
        if members % devices:
            raise ParallelError(f"{members} sweep members do not split over {devices} "
                                f"devices; allowed: a multiple of {devices}")
    else:
        check_split(config, devices)
    return mesh


def split(mesh: Mesh | None, axis: int = 0):
    """``constrain(x)``: inside jitted code, ask for ``x`` split along ``axis`` over the
    mesh (a pytree: every leaf but a scalar, such as a ``Batch``'s default ``steps``);
    the identity without a mesh."""
    if mesh is None:
        return lambda x: x
    spec = P(*([None] * axis + [AXIS]))
    sharding = NamedSharding(mesh, spec)
    return lambda x: jax.tree.map(lambda v: v if jnp.ndim(v) == 0 else
                                  jax.lax.with_sharding_constraint(v, sharding), x)


def state_shardings(state, mesh: Mesh, members: bool = False):
    """Shardings for a ``TrainState``: with ``members`` (a vmapped sweep), every leaf
    split on its leading (member) axis; else the replay buffer's episode arrays split and
    the rest replicated."""
    split_ = NamedSharding(mesh, P(AXIS))
    repl = NamedSharding(mesh, P())
    if members:
        return jax.tree.map(lambda _: split_, state)
    sh = jax.tree.map(lambda _: repl, state)
    buf = state.buffer
    buf_sh = buf.replace(**{f: split_ for f in ("obs", "feat", "a", "c", "action", "reward",
                                                "ended")},
                         size=repl, ptr=repl)
    return sh.replace(buffer=buf_sh)


def initialize(coordinator: str, num_processes: int, process_id: int,
               timeout: int = 60) -> None:
    """``jax.distributed.initialize``, after checks that turn the errors a user can cause
    into one line: the runtime aborts the process (no Python exception) when the
    coordinator cannot be reached, so a process other than 0 first waits up to
    ``timeout`` s for its address to accept connections, and process 0 checks that it can
    listen on the port."""
    if num_processes < 1 or not 0 <= process_id < num_processes:
        raise ParallelError(f"--process-id {process_id} with --num-processes "
                            f"{num_processes}: allowed: 0 <= process-id < num-processes")
    host, _, port = coordinator.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ParallelError(f"--coordinator {coordinator!r}: expected host:port with a port "
                            "in 1 to 65535")
    if process_id == 0:
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind(("", int(port)))
        except OSError as e:
            raise ParallelError(f"--coordinator {coordinator}: process 0 cannot listen on "
                                f"port {port} ({e.strerror})") from None
    else:
        deadline = time.monotonic() + timeout
        while True:
            try:
                socket.create_connection((host, int(port)), timeout=1).close()
                break
            except socket.gaierror as e:
                raise ParallelError(f"--coordinator {coordinator}: unknown host {host!r} "
                                    f"({e.strerror})") from None
            except OSError:
                if time.monotonic() > deadline:
                    raise ParallelError(f"--coordinator {coordinator} cannot be reached: "
                                        f"nothing accepted a connection within {timeout} s "
                                        "(is process 0 started, at this address?)") from None
                time.sleep(0.2)
    jax.distributed.initialize(coordinator, num_processes, process_id,
                               initialization_timeout=timeout)


def place(tree, shardings):
    """Host values (the same on every process) as global arrays with ``shardings``."""
    return jax.tree.map(lambda x, sh: jax.make_array_from_callback(
        np.shape(x), sh, lambda idx: np.asarray(x)[idx]), tree, shardings)


def is_main_process() -> bool:
    return jax.process_index() == 0


def to_host(tree):
    """A pytree of (possibly multi-process) arrays as numpy on this process: gathered
    from every process when split across them."""
    if jax.process_count() == 1:
        return jax.device_get(tree)
    return multihost_utils.process_allgather(tree, tiled=True)
