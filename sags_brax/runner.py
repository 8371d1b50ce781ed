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
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from sags_brax import checkpoint, compile_cache, overlap, parallel
from sags_brax.agents import make_learner
from sags_brax.config import Config, ConfigError, from_dict
from sags_brax.errors import InputError
from sags_brax.stopping import checks_at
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
        v = metrics.get(name, 0.0)  # log_q is absent for a method without it (METRA)
        if not math.isfinite(v):
            raise DivergenceError(f"training diverged at iteration {iteration}: {name} is {v}")
    if metrics["latent_step_max"] > MAX_LATENT_STEP:
        raise DivergenceError(
            f"training diverged at iteration {iteration}: latent step "
            f"{metrics['latent_step_max']:.3g} exceeds {MAX_LATENT_STEP:g}")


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


def prepare_run_dir(out: str, config: Config, force: bool) -> None:
    clear_dir(out, force)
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
          iterations: int | None = None, devices: int | None = None):
    """Train SAGS with ``config``; returns the trained ``Agent`` (``agent.metrics`` holds
    the per-iteration log and ``agent.eval`` the final eval, if run). ``devices`` > 1
    trains data-parallel over that many devices (``sags_brax.parallel``).

    With ``out``, writes a run directory (see the module doc); ``resume=True`` continues
    the run in ``out`` from its last checkpoint with the config saved there. With
    ``resume``, ``iterations`` (if given) replaces the saved iteration count, which extends
    the run (or shortens one not yet that far); it must be at least the iterations already
    done, and the new count is written to ``out/config.json``. Without ``resume``, it
    overrides ``config.iterations``.
    """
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
    parallel.check_devices(devices, config)  # before anything is written
    if not resume and out is not None and parallel.is_main_process():
        prepare_run_dir(out, config, force)
    return train_members([config], [out], resume=resume, progress=progress,
                         evaluate_at_end=evaluate_at_end, eval_seed=eval_seed,
                         devices=devices)[0]


# config fields the training programs do not read: the run's length and checkpointing
RUN_ONLY = ("iterations", "stop_every", "checkpoint_every", "keep_checkpoints")


class _Member:
    """One run's bookkeeping in the loop: its config, directory, log and writer."""

    def __init__(self, config: Config, out: str | None, name: str | None, write: bool):
        self.config, self.out, self.name = config, out, name
        self.write = bool(out) and write  # only process 0 writes the directory
        self.metrics_path = os.path.join(out, "metrics.jsonl") if out else None
        self.log: list[dict] = []
        self.wall_before = 0.0
        self.error: str | None = None
        self.stopped_at: int | None = None  # where the stopping rule stopped it
        self.final = None  # its state from then on (the sweep's program goes on)
        self.writer = None
        if self.write:
            try:
                from tensorboardX import SummaryWriter

                self.writer = SummaryWriter(os.path.join(out, "tb"))
            except Exception:  # logging to TensorBoard is optional
                self.writer = None

    def record(self, it: int, m: dict, wall: float, steps_per_iter: int) -> None:
        rec = {"iteration": it, "env_steps": it * steps_per_iter,
               "wall_time": round(self.wall_before + wall, 3), **m}
        self.log.append(rec)
        if self.write:
            with open(self.metrics_path, "a") as fh:
                fh.write(json.dumps(rec) + "\n")
        if self.writer is not None:
            for k, v in m.items():
                self.writer.add_scalar(k, v, rec["env_steps"])


def train_members(configs: list[Config], outs: list[str | None], *, names=None,
                  resume: bool = False, progress: bool = True, evaluate_at_end: bool = True,
                  eval_seed: int | None = None, devices: int | None = None):
    """Train runs that differ only in seed and ``config.SWEEPABLE`` values in one compiled
    program (``jax.vmap`` over the whole ``TrainState``), or one run unbatched when
    ``configs`` has one entry and ``names`` is None. Each member's directory (prepared by
    the caller) is a normal run directory. A member that diverges stops being logged and
    checkpointed; the others go on (``agent.error`` says why). A member that meets its
    stopping rule keeps its state there; once those still going fit one a device, they go
    on in a program of their own (``_fewer``). Returns one ``Agent`` each.

    ``devices`` > 1 splits the work over that many devices (``sags_brax.parallel``): a
    sweep's members, or one run's episodes, buffer and minibatches. After
    ``parallel.initialize`` it defaults to every process's devices, and only process 0
    writes, evaluates and shows progress.
    """
    from sags_brax.agent import Agent
    from sags_brax.config import SWEEPABLE
    from sags_brax.evaluation import evaluate

    config = configs[0]
    batched = names is not None
    main = parallel.is_main_process()
    members = [_Member(c, o, n, main) for c, o, n in
               zip(configs, outs, names or [None] * len(configs), strict=True)]
    mesh = parallel.check_devices(devices, config, len(configs) if batched else None)
    ndev = 1 if mesh is None else mesh.devices.size
    env = make_env(config)
    learner = make_learner(config, env)
    init, step = make_train(config, env, mesh=None if batched else mesh)
    if batched:
        import numpy as np

        # constants of the compiled program (the same on every process)
        hps = {k: np.asarray([c.hyper()[k] for c in configs], np.float32) for k in SWEEPABLE}
        keys = np.stack([np.asarray(jax.random.PRNGKey(c.seed)) for c in configs])

        def init_fn():
            return jax.vmap(init)(keys, hps)

        def batch_step(idx):
            """The step of members ``idx`` (a state of theirs alone)."""
            sub = {k: v[list(idx)] for k, v in hps.items()}
            return lambda s: jax.vmap(step)(s, sub)
        step_fn = batch_step(range(len(configs)))
        init_args = ()
    else:
        init_fn, step_fn = init, step
        init_args = (jax.random.PRNGKey(config.seed),)  # an argument: one program any seed
    two_device_step = None
    if mesh is None:
        # warm runs load both programs whole (sags_brax.compile_cache.compiled: pure-jnp
        # envs); what they are built from: the configs but for the run's length and
        # checkpointing
        # (a sweep's seeds and values are constants of its programs; a run's seed is not)
        skip = RUN_ONLY if batched else RUN_ONLY + ("seed",)
        parts = {"batched": batched, "configs": [
            {k: v for k, v in c.to_dict().items() if k not in skip} for c in configs]}
        # the step compiles (or loads) on the other core while init compiles and runs; its
        # argument is init's result, whose types init's arguments determine
        classes, keep = compile_cache.env_classes(env), compile_cache.keeps(env)
        if not batched and overlap.usable(config, devices):
            # the encoder's updates on a second device beside the policy's (bitwise the
            # same run; sags_brax.overlap)
            def two_device_step(like, key_args=None):
                return overlap.make_step(
                    step_fn.phases, like, lambda fn, args, name, donate, options, key_args:
                    compile_cache.compiled(fn, args, name, parts, classes,
                                           donate_argnums=donate, key_args=key_args,
                                           keep=keep, options=options),
                    quick=compile_cache.quick(env), key_args=key_args)

            # for init's result, keyed by init's arguments: traced only to compile
            step_future = _background(
                two_device_step, lambda: jax.eval_shape(init_fn, *init_args), init_args)
        else:
            step_future = _background(
                compile_cache.compiled, step_fn,
                lambda: (jax.eval_shape(init_fn, *init_args),), "step", parts, classes, None,
                0, init_args, keep)
        state = compile_cache.compiled(init_fn, init_args, "init", parts, classes,
                                       keep=keep, options=compile_cache.quick(env))(*init_args)
        run_step = None  # the future's, once the state is final (after a resume's restore)
        shardings = None
    else:
        shardings = parallel.state_shardings(jax.eval_shape(init_fn, *init_args), mesh,
                                             members=batched)
        state = jax.jit(init_fn, out_shardings=shardings,
                        compiler_options=compile_cache.quick(env))(*init_args)
        m_sh = NamedSharding(mesh, P(parallel.AXIS) if batched else P())
        metric_sh = jax.tree.map(lambda _: m_sh, jax.eval_shape(step_fn, state)[1])
        run_step = jax.jit(step_fn, donate_argnums=0, out_shardings=(shardings, metric_sh))

    def member_state(s, k):
        return jax.tree.map(lambda x: x[k], s) if batched else s

    # agents (for the checks and the final eval) get host copies of the parameters when
    # the state is split over devices, or committed to device 0 by the two-device step,
    # whose copies then take the eval's kernels compiled for the untrained row's host
    # arrays (a plain jit compiles again for committed arrays: 11 s on the planar body)
    host_params = mesh is not None or two_device_step is not None

    # a sweep's program computes the members in ``slots`` (member index -> its place in the
    # state); once those still going fit one a device, they go on in a program of their own
    slots = {k: k for k in range(len(members))}
    size = len(members)  # the members the program computes (the live ones, padded)

    def live_state(s, k):
        return member_state(s, slots[k])

    def compact_step(idx, like):
        """The step of members ``idx``, compiled for ``like`` (a state of theirs)."""
        fn = batch_step(idx)
        if mesh is None:
            sub = {**parts, "configs": [parts["configs"][k] for k in idx]}
            return compile_cache.compiled(fn, (like,), "step", sub, classes,
                                          donate_argnums=0, keep=keep)
        return jax.jit(fn, donate_argnums=0, out_shardings=(shardings, metric_sh))

    # the networks as initialised (a host copy: the state is donated), for the eval's
    # untrained row; a resumed run's restore below does not change them
    initial = parallel.to_host((learner.policy_params(state.agent), state.enc_params))

    start_iter = 0
    if resume:
        mem = members[0]
        ckpt = checkpoint.latest_checkpoint(mem.out)
        if ckpt is not None:
            # a template this process can read: split arrays are gathered first
            state = checkpoint.restore(ckpt, state if mesh is None else parallel.to_host(state))
            if shardings is not None:
                state = parallel.place(state, shardings)
            start_iter = int(parallel.to_host(state.iteration))
        if main:
            _truncate_log(mem.metrics_path, start_iter)
        if os.path.exists(mem.metrics_path):
            with open(mem.metrics_path) as fh:
                mem.log = [json.loads(line) for line in fh]
            mem.wall_before = mem.log[-1]["wall_time"] if mem.log else 0.0

    steps_per_iter = config.num_envs * config.episode_length
    # Stopping when done (sags_brax.stopping), one process only (a multi-process run goes
    # to its iterations): a sweep's member stops where its single run would, and keeps
    # that state while the others go on; the program ends when every member has stopped
    stop_every = config.stop_every if jax.process_count() == 1 else 0
    warm = None  # a run that checks needs the eval's kernels mid-run: compile them early
    if main and stop_every and os.environ.get("SAGS_BRAX_WARM_EVAL", "1") != "0":
        warm = _warm_eval(config, env, member_state(initial, 0))
    if run_step is None:
        run_step = step_future.result()
        if start_iter and _types(state) != _types(jax.eval_shape(init_fn, *init_args)):
            # a restored state of other types than init's (jit would retrace for it)
            run_step = two_device_step(state) if two_device_step else compile_cache.compiled(
                step_fn, (state,), "step", parts, classes, donate_argnums=0, keep=keep)
    bar = None
    if progress:
        from tqdm import tqdm

        desc = f"{config.method} {config.env} n={config.skills}" + (
            f" x{len(members)}" if batched else "")
        bar = None if not main else tqdm(total=config.iterations, initial=start_iter,
                                         unit="it", file=sys.stderr, dynamic_ncols=True,
                                         desc=desc)
    t0 = time.time()
    t_last = t0
    try:
        for it in range(start_iter + 1, config.iterations + 1):
            state, m = run_step(state)
            m = parallel.to_host(m)
            live = [k for k, mem in enumerate(members)
                    if not mem.error and mem.stopped_at is None]
            val = {}
            if checks_at(config.env, it, stop_every) and it < config.iterations:
                if warm is not None:
                    warm.join()
                val = _validate(members, live, env, learner, state, host_params,
                                live_state)
            now = time.time()
            passed = {k for k, v in val.items() if v["passed"]}
            saves = it % config.checkpoint_every == 0 or it == config.iterations
            due = saves or bool(passed)
            host = parallel.to_host(state) if due and mesh is not None else state
            shown = []
            for k in live:
                mem = members[k]
                mk = {n: float(v[slots[k]] if batched else v) for n, v in m.items()}
                try:
                    _check_divergence(mk, it)
                except DivergenceError as e:
                    if not batched:
                        raise
                    mem.error = str(e)
                    print(f"{mem.name}: {e}; the other members go on", file=sys.stderr)
                    continue
                if k in val:
                    mk.update({f"val_{n}": v for n, v in val[k].items() if n != "passed"})
                mem.record(it, mk, now - t0, steps_per_iter)
                shown.append(mk)
                if mem.write and (saves or k in passed):
                    checkpoint.save(mem.out, it, live_state(host, k), config.keep_checkpoints)
                if k in passed:
                    mem.stopped_at = it
                    # indexing copies (the state the program goes on with is donated);
                    # the copy is made before the next step is dispatched
                    mem.final = jax.block_until_ready(live_state(host, k)) \
                        if batched else None
            if not shown and not any(mem.stopped_at is not None for mem in members):
                raise DivergenceError(f"training diverged at iteration {it} in every member")
            if bar is not None and shown:
                sps = steps_per_iter * len(shown) / max(now - t_last, 1e-9)
                mean = {n: sum(x[n] for x in shown) / len(shown)
                        for n in ("log_q", "reward", "entropy") if n in shown[0]}
                bar.set_postfix(sps=f"{sps:,.0f}", **({"log_q": f"{mean['log_q']:.3f}"}
                                                      if "log_q" in mean else {}),
                                r=f"{mean['reward']:.2f}", H=f"{mean['entropy']:.2f}",
                                refresh=False)
                bar.update(1)
            t_last = now
            if all(mem.error or mem.stopped_at is not None for mem in members):
                break
            if batched and passed:
                going = [k for k, mem in enumerate(members)
                         if not mem.error and mem.stopped_at is None]
                idx = _fewer(going, size, ndev)
                if idx is not None:
                    for k, mem in enumerate(members):  # a diverged member left behind
                        if k not in idx and mem.final is None:
                            mem.final = jax.block_until_ready(live_state(state, k))
                    state = _gather(state, [slots[k] for k in idx],
                                    None if mesh is None else shardings)
                    run_step = compact_step(idx, state)
                    slots, size = {k: idx.index(k) for k in set(idx)}, len(idx)
                    if bar is not None:
                        bar.set_description(f"{desc} ({len(going)} going)", refresh=False)
    finally:
        if bar is not None:
            bar.close()
        for mem in members:
            if mem.writer is not None:
                mem.writer.close()
    stopped = [mem.stopped_at for mem in members if mem.stopped_at is not None]
    if stopped and main and progress:
        where = (f"iteration {stopped[0]}" if not batched else
                 f"iterations {', '.join(map(str, stopped))} ({len(stopped)} of "
                 f"{len(members)} members)")
        print(f"stopped at {where} of {config.iterations}: the {config.env} stopping rule "
              f"is met on validation goals (checked every {config.stop_every}; "
              "sags_brax.stopping)", file=sys.stderr)

    if warm is not None:
        warm.join()
    agents, dones, walls = [], [], []
    state = parallel.to_host(state) if mesh is not None else state
    for k, mem in enumerate(members):
        ms = live_state(state, k) if mem.final is None else mem.final
        params = (learner.policy_params(ms.agent), ms.enc_params)
        agent = Agent(mem.config, *(parallel.to_host(params) if host_params else params), env)
        agent.metrics, agent.eval, agent.error = mem.log, None, mem.error
        agents.append(agent)
        walls.append(mem.log[-1]["wall_time"] if mem.log else 0.0)
        dones.append(mem.log[-1]["iteration"] if mem.log else start_iter)

    def final_eval(k):
        cfg = members[k].config
        ev = evaluate(agents[k], seed=cfg.seed + 1000 if eval_seed is None else eval_seed,
                      initial=member_state(initial, k))
        ev.update(env_steps=dones[k] * steps_per_iter, train_wall_time=walls[k],
                  iterations=dones[k], stopped_early=members[k].stopped_at is not None)
        return ev

    todo = [k for k, mem in enumerate(members) if not mem.error] \
        if evaluate_at_end and main else []
    for k, ev in zip(todo, _threaded(final_eval, todo), strict=True):
        agents[k].eval = ev
        if members[k].write:
            checkpoint.atomic_write(os.path.join(members[k].out, "eval.json"),
                                    json.dumps(ev, indent=2).encode())
    if progress and not batched and main:
        _print_summary(agents[0], dones[0], steps_per_iter, walls[0], int(state.bad_episodes))
    return agents


def _fewer(going: list[int], size: int, devices: int) -> list[int] | None:
    """The members a sweep's smaller program computes, once those still ``going`` fit one
    a device: they, padded (by the last one again) to the ``devices`` the members split
    over; None while more are going, with none going, or when the program's ``size``
    members are already no more than the devices. A step's cost grows with its members
    (8 Amoeba members about 1 s an iteration on 2 cores, one a device about 0.3 s), and
    each new program costs a compile (a few seconds cold): going down by halves (8, 4, 2)
    compiled twice and made a cold 8-seed sweep slower (docs/scale.md, "Eight seeds of the
    bar")."""
    if not going or len(going) > devices or devices >= size:
        return None
    return going + going[-1:] * (devices - len(going))


def _gather(state, places: list[int], shardings=None):
    """The members at ``places`` of a sweep's state, in that order (split over the mesh
    again with ``shardings``)."""
    import jax.numpy as jnp

    at = jnp.asarray(places)
    return jax.jit(lambda s: jax.tree.map(lambda x: x[at], s), out_shardings=shardings)(state)


def _threaded(fn, items: list) -> list:
    """``[fn(x) for x in items]``, on one thread per core: a sweep's evals are many small
    programs, which two threads ran in 0.56 to 0.64 of the time on 2 cores (the same
    numbers; ``batched`` compiles each kernel once, under a lock)."""
    if len(items) < 2:
        return [fn(x) for x in items]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(min(len(items), os.cpu_count() or 1),
                            thread_name_prefix="sags-eval") as pool:
        return list(pool.map(fn, items))


def _background(fn, *args):
    """``fn(*args)`` in a thread: a future (its ``result()`` re-raises what it raised)."""
    from concurrent.futures import ThreadPoolExecutor

    pool = ThreadPoolExecutor(1, thread_name_prefix="sags-compile")
    future = pool.submit(fn, *args)
    pool.shutdown(wait=False)
    return future


def _types(tree):
    return jax.tree.structure(tree), [str(jax.typeof(x)) for x in jax.tree.leaves(tree)]


def _warm_eval(config: Config, env, initial):
    """Compile the eval's kernels while training runs (runs that check a stopping rule):
    a thread evaluates the networks as initialised (goals, tours, coverage; no chance
    rows), which fills the jit caches that the checks and the final eval then hit.
    Nothing it computes is kept, and it draws no random numbers of the run's.
    ``SAGS_BRAX_WARM_EVAL=0`` turns it off."""
    import threading

    from sags_brax.agent import Agent
    from sags_brax.evaluation import evaluate

    def work():
        try:
            evaluate(Agent(config, *initial, env), seed=0, chance=False)
        except Exception:  # noqa: BLE001 - only a head start: the eval compiles again itself
            pass

    t = threading.Thread(target=work, name="sags-warm-eval", daemon=True)
    t.start()
    return t


def _validate(members, ks, env, learner, state, host: bool, member_state) -> dict:
    """``{k: validation}``: the stopping rule's validation eval (``stopping.validate``) of
    members ``ks``' agents in the state (``member_state(tree, k)``: member k's part), from
    host copies of their parameters if ``host``."""
    from sags_brax.agent import Agent
    from sags_brax.stopping import validate

    params = (learner.policy_params(state.agent), state.enc_params)
    params = parallel.to_host(params) if host else params

    def one(k):
        pp, ep = member_state(params, k)
        return validate(Agent(members[k].config, pp, ep, env))

    return dict(zip(ks, _threaded(one, ks), strict=True))


def _print_summary(agent, iterations: int, steps_per_iter: int, train_wall: float,
                   bad: int) -> None:
    summary = f"done: {iterations} iterations, {iterations * steps_per_iter:,} "\
              f"env steps in {train_wall:.1f} s"
    if bad:
        summary += f"; {bad} episodes dropped for a physics blow-up"
    if agent.eval:
        e = agent.eval
        summary += "; " + " ".join(
            f"{k} {e[k]:.{d}f}" for k, d in (("goal_hit", 2), ("goal_end", 2),
                                              ("goal_steps", 1), ("coverage", 2),
                                              ("log_q", 3)) if e.get(k) is not None)
    print(summary, file=sys.stderr)

