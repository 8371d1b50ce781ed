"""The SAGS training loop (Algorithm 1), one jitted step per iteration.

``make_train(config)`` returns ``(init, step)``: pure functions over a ``TrainState``.
One ``step`` = collect ``num_envs`` episodes (``vmap`` over envs, ``scan`` over time, one
skill per episode) -> drop episodes whose physics blew up -> intrinsic rewards with the
encoder as it was before this iteration -> insert into the replay buffer (and relabel
it) -> ``q_updates`` policy updates (the learner of ``sags_brax.agents``: discrete soft-Q
or SAC) -> encoder updates on the new episodes only. Python runs only the outer loop
(``sags_brax.runner``).

The skill prior, the reward and the encoder's objective are the method's
(``sags_brax.methods``: SAGS's eq. 15 and J_L by default; DIAYN, METRA); "encoder" names
whichever representation the method learns.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from sags_brax.buffer import EpisodeBuffer
from sags_brax.build import init_networks, make_env, make_networks
from sags_brax.config import Config
from sags_brax.networks import scaled_update
from sags_brax.parallel import split


@struct.dataclass
class TrainState:
    agent: Any             # the learner's state (sags_brax.agents)
    enc_params: Any
    enc_opt: Any
    buffer: EpisodeBuffer
    key: jax.Array
    iteration: jax.Array   # int32: iterations done
    bad_episodes: jax.Array  # int32: episodes dropped for a physics blow-up, in all


class Draws(NamedTuple):
    """An iteration's random draws before its collection (``Phases.draw``): a function of
    the state's key alone (benchmarks/bench_profile.py times them apart)."""
    key: jax.Array    # the state's next key
    k_q: jax.Array
    k_enc: jax.Array
    a: jax.Array      # [E, n] the episodes' skills (A, C)
    c: jax.Array
    start: Any        # the envs' first states (a batch of ``env.reset``)
    noise: jax.Array  # [T, E, ...] the actions' noise (``learner.noise``), one a step


class Collected(NamedTuple):
    """What an iteration's collection hands to the policy and encoder updates."""
    agent: Any            # the learner's state, its observation statistics updated
    buffer: EpisodeBuffer  # with the new episodes (rewards relabelled when configured)
    feat: jax.Array       # [E, T + 1, F] the new episodes' features
    a: jax.Array          # [E, n] attention
    c: jax.Array          # [E, n] conditions
    r: jax.Array          # [E, T] their rewards
    lat: jax.Array        # [E, T + 1, n] their latents (the encoder before this batch)
    entropy: jax.Array
    bad: jax.Array        # [E] episodes dropped for a physics blow-up
    key: jax.Array        # the state's next key
    k_q: jax.Array
    k_enc: jax.Array
    iteration: jax.Array  # the state's next counts
    bad_episodes: jax.Array


class Phases(NamedTuple):
    """``step`` in its parts: ``draw(key) -> Draws``; ``collect(ts, hp, draws=None) ->
    Collected`` (its draws made from ``ts.key`` when not given); ``q(agent, buffer,
    enc_params, k_q, hp) -> (agent, metrics)`` and ``enc(enc_params, enc_opt, feat, a, c,
    k_enc, hp) -> (params, opt, metrics)``, which do not depend on each other;
    ``collect_metrics(col)``; ``finish(col, agent, enc_params, enc_opt)`` the next
    state (benchmarks/bench_profile.py times each apart)."""
    draw: Any
    collect: Any
    q: Any
    enc: Any
    collect_metrics: Any
    finish: Any


def drop_bad(bad: jax.Array, *episodes):
    """Replace each episode flagged ``bad`` ``[E]`` by the first good one of the batch (a
    static-shaped drop: the buffer sees a duplicate instead of NaN). Returns the cleaned
    arrays, each ``[E, ...]``."""
    good = jnp.argmin(bad)  # first False; 0 if all are bad (then the guard stops the run)
    return tuple(jnp.where(bad.reshape((-1,) + (1,) * (x.ndim - 1)), x[good][None], x)
                 for x in episodes)


def make_train(config: Config, env=None, relabel_pass: str | None = None, mesh=None):
    """Build ``init(key, hp=None) -> TrainState`` and ``step(state, hp=None) -> (state,
    metrics)``. ``relabel_pass`` (``buffer`` or ``batch``) forces how relabelling is done
    (tests); by default the cheaper one.

    ``hp`` is ``None`` (the config's values, compiled in as constants) or a dict like
    ``config.hyper()`` whose values may be traced: ``jax.vmap(step)(states, hps)`` trains
    many seeds and hyperparameters in one program (``sags_brax.sweep``).

    ``mesh`` (``sags_brax.parallel``): the episodes of an iteration and every minibatch
    are split over its devices; the program and its result are otherwise the same."""
    cfg = config
    env = env if env is not None else make_env(cfg)
    spec = env.spec
    nets = make_networks(cfg, env)
    learner, method = nets.learner, nets.method
    E, T = cfg.num_envs, cfg.episode_length
    enc_tx = method.optimizer(cfg.encoder_lr, cfg.weight_decay)
    enc_unit = method.optimizer(1.0, cfg.weight_decay)  # traced rate (sweeps)
    by_row = split(mesh)      # [E or B, ...] split over the mesh's devices (identity: none)
    by_col = split(mesh, 1)   # [updates, B, ...]

    # Relabelling (config.relabel) gives every sampled transition the reward of the current
    # encoder. It is done by one encoder pass over the whole buffer ((T + 1) states per
    # episode) or on each sampled batch (2 states per transition), whichever is fewer.
    buffer_states = cfg.buffer_episodes * (T + 1)
    if relabel_pass is None:
        cheaper = buffer_states <= 2 * cfg.q_updates * cfg.batch_size
        relabel_pass = "buffer" if cheaper else "batch"
    relabel_buffer = cfg.relabel and relabel_pass == "buffer"
    relabel_batch = cfg.relabel and relabel_pass == "batch"

    L = method.represent

    def rewards(enc_params, feat, a, c, scale):
        """The method's reward (SAGS: eq. 15) along episodes: features ``[..., T + 1, F]``,
        a/c ``[..., n]`` -> rewards ``[..., T]`` and the latents ``[..., T + 1, n]`` they
        came from."""
        lat = L(enc_params, feat)
        r = method.reward(lat[..., :-1, :], lat[..., 1:, :], a[..., None, :], c[..., None, :],
                          scale)
        return r, lat

    def init(key: jax.Array, hp=None) -> TrainState:
        agent, enc_params, key = init_networks(nets, spec, key, hp)
        return TrainState(
            agent=agent, enc_params=enc_params, enc_opt=enc_tx.init(enc_params),
            buffer=EpisodeBuffer.create(cfg.buffer_episodes, T, env.observation_size,
                                        spec.feature_size, cfg.skills, learner.action_shape,
                                        learner.action_dtype),
            key=key, iteration=jnp.zeros((), jnp.int32),
            bad_episodes=jnp.zeros((), jnp.int32))

    def draw(key: jax.Array) -> Draws:
        """The random draws of an iteration's collection: the env's random starts, the
        skills, the actions' noise of every step (what ``learner.act`` would draw from
        each step's key) and the keys of the updates."""
        key, k_col, k_q, k_enc = jax.random.split(key, 4)
        k_reset, k_skill, k_act = jax.random.split(k_col, 3)
        a, c = method.sample(k_skill, E)
        start = jax.vmap(env.reset)(jax.random.split(k_reset, E))
        noise = jax.vmap(lambda k: learner.noise(k, E))(jax.random.split(k_act, T))
        return Draws(key=key, k_q=k_q, k_enc=k_enc, a=a, c=c, start=start, noise=noise)

    def collect(policy, d: Draws, alpha):
        a, c = d.a, d.c
        w = a * c
        state0 = by_row(d.start)

        def body(state, noise):
            act, stored, ent = learner.act(policy, state.obs, w, None, alpha, alpha=alpha,
                                           noise=by_row(noise))
            nxt = by_row(jax.vmap(env.step)(state, act))
            return nxt, (state.obs, jax.vmap(spec.features)(state), stored, ent)

        last, (obs, feat, actions, entropy) = jax.lax.scan(body, state0, d.noise)
        obs = jnp.concatenate([obs, last.obs[None]], axis=0)  # [T + 1, E, obs]
        feat = jnp.concatenate([feat, jax.vmap(spec.features)(last)[None]], axis=0)
        bad = last.info["bad"] > 0 if "bad" in last.info else jnp.zeros((E,), bool)
        return (*by_row((jnp.swapaxes(obs, 0, 1), jnp.swapaxes(feat, 0, 1), a, c,
                         jnp.swapaxes(actions, 0, 1))), entropy.mean(), bad)

    def enc_update(carry, batch, hp):
        params, opt = carry
        f, f1, a, c = batch
        lam = cfg.lambda_l_value if hp is None else hp["lambda_l"]

        def loss_fn(p):
            return method.loss(p, f, f1, a, c, lam)

        (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(params)
        upd, opt = scaled_update(enc_tx, enc_unit, hp, "encoder_lr", grads, opt, params)
        return (optax.apply_updates(params, upd), opt), (loss, aux)

    def collect_phase(ts: TrainState, hp=None, draws: Draws | None = None) -> Collected:
        """Collect an iteration's episodes, drop blow-ups, reward them with the encoder as
        it was before this batch (Sec. III-E) and insert them into the buffer. ``draws``:
        ``draw(ts.key)``, made here when not given."""
        d = draw(ts.key) if draws is None else draws
        alpha = cfg.alpha if hp is None else hp["alpha"]
        r_scale = cfg.reward_scale if hp is None else hp["reward_scale"]
        obs, feat, a, c, actions, entropy, bad = collect(learner.policy_params(ts.agent), d,
                                                         alpha)
        obs, feat, a, c, actions = drop_bad(bad, obs, feat, a, c, actions)
        agent = learner.observe(ts.agent, obs)
        if relabel_buffer:  # one pass over the whole buffer, the new episodes included
            new = ts.buffer.slots(E)
            buffer = ts.buffer.insert(obs, feat, a, c, actions, jnp.zeros((E, T)))
            r_all, lat_all = rewards(ts.enc_params, buffer.feat, buffer.a, buffer.c, r_scale)
            buffer = buffer.replace(reward=r_all)
            r, lat = r_all[new], lat_all[new]
        else:
            r, lat = rewards(ts.enc_params, feat, a, c, r_scale)
            buffer = ts.buffer.insert(obs, feat, a, c, actions, r)
        return Collected(agent=agent, buffer=buffer, feat=feat, a=a, c=c, r=r, lat=lat,
                         entropy=entropy, bad=bad, key=d.key, k_q=d.k_q, k_enc=d.k_enc,
                         iteration=ts.iteration + 1,
                         bad_episodes=ts.bad_episodes + jnp.sum(bad).astype(jnp.int32))

    def q_phase(agent, buffer: EpisodeBuffer, enc_params, k_q, hp=None):
        """``q_updates`` learner updates on minibatches of the buffer -> (agent, metrics)."""
        r_scale = cfg.reward_scale if hp is None else hp["reward_scale"]

        def q_update(carry, xs):
            idx, k = xs
            batch = by_row(buffer.gather(*idx))
            if relabel_batch:  # the same rewards as a buffer pass, for the sampled ones only
                batch = batch._replace(reward=method.reward(
                    L(enc_params, batch.feat), L(enc_params, batch.next_feat),
                    batch.a, batch.c, r_scale))
            agent, m = learner.update(carry, batch, k, hp)
            return agent, m

        idx = buffer.sample_indices(k_q, (cfg.q_updates, cfg.batch_size))
        keys = jax.random.split(jax.random.fold_in(k_q, 1), cfg.q_updates) \
            if learner.name != "soft_q" else None
        agent, upd = jax.lax.scan(q_update, agent, (idx, keys))
        zero = jnp.float32(0)
        return agent, {k_: v.mean() if cfg.q_updates else zero for k_, v in upd.items()}

    def enc_phase(enc_params, enc_opt, feat, a, c, k_enc, hp=None):
        """Encoder updates: epochs over the new transitions only -> (params, opt, metrics)."""
        f = feat[:, :-1].reshape(E * T, -1)
        f1 = feat[:, 1:].reshape(E * T, -1)
        aa = jnp.repeat(a, T, axis=0)
        cc = jnp.repeat(c, T, axis=0)
        per_epoch = (E * T) // cfg.encoder_batch_size
        perms = jax.vmap(lambda k: jax.random.permutation(k, E * T)[
            : per_epoch * cfg.encoder_batch_size])(jax.random.split(k_enc, cfg.encoder_epochs))
        eidx = perms.reshape(-1, cfg.encoder_batch_size)
        (enc_params, enc_opt), (enc_loss, enc_aux) = jax.lax.scan(
            lambda carry, b: enc_update(carry, b, hp), (enc_params, enc_opt),
            by_col((f[eidx], f1[eidx], aa[eidx], cc[eidx])))
        zero = jnp.float32(0)
        # the method's own (METRA's dual, DIAYN's accuracy) beside the loss
        m = {k_: v.mean() if cfg.encoder_updates else zero
             for k_, v in {"encoder_loss": enc_loss, **enc_aux}.items()}
        return enc_params, enc_opt, m

    def collect_metrics(col: Collected) -> dict:
        dl = col.lat[:, 1:] - col.lat[:, :-1]
        n_bad = jnp.sum(col.bad).astype(jnp.int32)
        m = {
            "reward": col.r.mean(),
            "reward_abs": jnp.abs(col.r).mean(),
            "entropy": col.entropy,
            "latent_step": jnp.abs(dl).mean(),
            "latent_step_max": jnp.abs(dl).max(),
            "latent_abs_max": jnp.abs(col.lat).max(),
            "bad_episodes": n_bad.astype(jnp.float32),
            "all_bad": jnp.all(col.bad).astype(jnp.float32),
        }
        score = method.score(col.a, col.c, col.lat[:, 0], col.lat[:, -1])  # eq. 13
        if score is not None:  # (absent for METRA)
            m["log_q"] = score.mean()
        return m

    def finish(col: Collected, agent, enc_params, enc_opt) -> TrainState:
        return TrainState(agent=agent, enc_params=enc_params, enc_opt=enc_opt,
                          buffer=col.buffer, key=col.key, iteration=col.iteration,
                          bad_episodes=col.bad_episodes)

    def step(ts: TrainState, hp=None):
        col = collect_phase(ts, hp)
        agent, q_m = q_phase(col.agent, col.buffer, ts.enc_params, col.k_q, hp)
        enc_params, enc_opt, enc_m = enc_phase(ts.enc_params, ts.enc_opt, col.feat, col.a,
                                               col.c, col.k_enc, hp)
        new = finish(col, agent, enc_params, enc_opt)
        return new, {**collect_metrics(col), **q_m, **enc_m}

    step.phases = Phases(draw=draw, collect=collect_phase, q=q_phase, enc=enc_phase,
                         collect_metrics=collect_metrics, finish=finish)
    return init, step
