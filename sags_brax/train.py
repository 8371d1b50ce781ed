"""The SAGS training loop (Algorithm 1), one jitted step per iteration.

``make_train(config)`` returns ``(init, step)``: pure functions over a ``TrainState``.
One ``step`` = draw (starts, skills, noise) -> collect ``num_envs`` episodes (``vmap``
over envs, ``scan`` over time, one skill per episode) -> drop episodes whose physics blew
up -> intrinsic rewards with the encoder as it was before this iteration -> insert into the
replay buffer (and relabel it) -> ``q_updates`` policy updates (the learner of
``sags_brax.agents``: discrete soft-Q or SAC) -> encoder updates on the new episodes only.
Python runs only the outer loop (``sags_brax.runner``).

Each phase is a function of this module over a ``Trainer`` (what the phases share:
``make_trainer``): ``draw``, ``collect``, ``update_policy``, ``update_encoder``,
``collect_metrics`` and ``finish``; ``step`` chains them, and the benchmarks time them
apart. The hyperparameters a sweep varies (``config.SWEEPABLE``) are always values, the
dict ``hp`` (``Config.hyper()``) handed to every phase: a plain run's are its config's
(constants of its program), a sweep's are traced, one per member
(``jax.vmap(step)(states, hps)``).

The skill prior, the reward and the encoder's objective are the method's
(``sags_brax.methods``: SAGS's eq. 15 and J_L by default; DIAYN, METRA); "encoder" names
whichever representation the method learns. Where training episodes can end (a suite
body's fall, ``config.end_on_flip``, or Brax's termination), an ended episode stays
frozen, or with ``config.restart_on_end`` starts afresh on the step after its end; the
buffer keeps where each ended (``Episodes.ended``), so that the learner takes no value
past an end and no step from an ended state (``alive``: its reward is 0, and the encoder
sees it as a step that does not move). ``config.alive_bonus`` adds a survival reward
and ``config.action_cost`` a control cost to each step before an end (``learned_reward``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct

from sags_brax.buffer import EpisodeBuffer
from sags_brax.build import Networks, init_networks, make_env, make_networks, training_env
from sags_brax.config import Config
from sags_brax.networks import rate_update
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


class Trainer(NamedTuple):
    """What the phases share: the config, the env, the networks, and how relabelling and
    arrays are split (``make_trainer``)."""
    cfg: Config
    env: Any
    learner: Any          # sags_brax.agents
    method: Any           # sags_brax.methods
    enc_tx: Any           # the method's optimiser at rate 1 (``hp["encoder_lr"]`` scales it)
    relabel: str          # "buffer", "batch" (config.relabel's two ways) or "off"
    by_row: Any           # [E or B, ...] split over the mesh's devices (identity: none)
    by_col: Any           # [updates, B, ...]


class Draws(NamedTuple):
    """An iteration's random draws before its collection: a function of the state's key
    alone."""
    key: jax.Array    # the state's next key
    k_q: jax.Array    # the policy updates' key
    k_enc: jax.Array  # the encoder updates' key
    a: jax.Array      # [E, n] the episodes' skills (A, C)
    c: jax.Array
    start: Any        # the envs' first states (a batch of ``env.reset``)
    noise: jax.Array  # [T, E, ...] the actions' noise (``learner.noise``), one a step
    restart: Any = None  # the envs' fresh starts after an end (``config.restart_on_end``)


class Episodes(NamedTuple):
    """An iteration's new episodes, each ``[E, ...]``."""
    obs: jax.Array     # [E, T + 1, obs]
    feat: jax.Array    # [E, T + 1, F]
    a: jax.Array       # [E, n] attention
    c: jax.Array       # [E, n] conditions
    action: jax.Array  # [E, T, ...] as stored
    ended: jax.Array   # [E, T + 1] 1 where the episode has ended at that state (``done``)
    entropy: jax.Array  # the acting policy's mean entropy
    bad: jax.Array     # [E] episodes whose physics blew up (``drop_bad`` replaces them)


class Collected(NamedTuple):
    """What a collection hands to the updates."""
    agent: Any             # the learner's state, its observation statistics updated
    buffer: EpisodeBuffer  # with the new episodes (rewards relabelled when configured)
    episodes: Episodes     # blow-ups replaced
    reward: jax.Array      # [E, T] their rewards (the method's: without ``alive_bonus``)
    latent: jax.Array      # [E, T + 1, n] their latents (the encoder before this batch)


def relabel_way(cfg: Config) -> str:
    """How ``config.relabel`` gives every sampled transition the current encoder's reward:
    one encoder pass over the whole buffer ((T + 1) states per episode) or on each sampled
    batch (2 states per transition), whichever is fewer states ("off" without it); always
    the buffer's with ``n_step`` > 1."""
    if not cfg.relabel:
        return "off"
    if cfg.n_step > 1:  # an n-step return sums the stored rewards of n steps
        return "buffer"
    buffer_states = cfg.buffer_episodes * (cfg.episode_length + 1)
    return "buffer" if buffer_states <= 2 * cfg.q_updates * cfg.batch_size else "batch"


def make_trainer(config: Config, env=None, mesh=None) -> Trainer:
    """The ``Trainer`` of ``config``. ``mesh`` (``sags_brax.parallel``): the episodes of an
    iteration and every minibatch are split over its devices; the program and its result
    are otherwise the same. ``env`` (default ``make_env(config)``) is trained on as
    ``build.training_env`` gives it."""
    env = training_env(config, env if env is not None else make_env(config))
    nets = make_networks(config, env)
    return Trainer(cfg=config, env=env, learner=nets.learner, method=nets.method,
                   enc_tx=nets.method.optimizer(1.0, config.weight_decay),
                   relabel=relabel_way(config), by_row=split(mesh), by_col=split(mesh, 1))


def make_train(config: Config, env=None, mesh=None):
    """``init(key, hp=None) -> TrainState`` and ``step(state, hp=None) -> (state,
    metrics)`` of ``make_trainer(config, env, mesh)``; ``hp`` left out is the config's
    (``config.hyper()``)."""
    tr = make_trainer(config, env, mesh)
    own = config.hyper()

    def init_fn(key, hp=None):
        return init(tr, key, own if hp is None else hp)

    def step_fn(ts, hp=None):
        return step(tr, ts, own if hp is None else hp)
    return init_fn, step_fn


def init(tr: Trainer, key: jax.Array, hp: dict) -> TrainState:
    cfg, env = tr.cfg, tr.env
    agent, enc_params, key = init_networks(Networks(tr.learner, tr.method), env.spec,
                                           key, hp)
    return TrainState(
        agent=agent, enc_params=enc_params, enc_opt=tr.enc_tx.init(enc_params),
        buffer=EpisodeBuffer.create(cfg.buffer_episodes, cfg.episode_length,
                                    env.observation_size, env.spec.feature_size, cfg.skills,
                                    tr.learner.action_shape, tr.learner.action_dtype),
        key=key, iteration=jnp.zeros((), jnp.int32), bad_episodes=jnp.zeros((), jnp.int32))


def step(tr: Trainer, ts: TrainState, hp: dict):
    """One iteration: ``(state, hp) -> (next state, metrics)``."""
    d = draw(tr, ts.key)
    col = collect(tr, ts, d, hp)
    agent, q_m = update_policy(tr, col.agent, col.buffer, ts.enc_params, d.k_q, hp)
    enc_params, enc_opt, enc_m = update_encoder(tr, ts.enc_params, ts.enc_opt, col.episodes,
                                                d.k_enc, hp)
    new = finish(ts, d, col, agent, enc_params, enc_opt)
    return new, {**collect_metrics(tr, col), **q_m, **enc_m}


def draw(tr: Trainer, key: jax.Array) -> Draws:
    """The random draws of an iteration's collection: the env's random starts, the
    skills, the actions' noise of every step (what ``learner.act`` would draw from each
    step's key) and the keys of the updates."""
    E, T = tr.cfg.num_envs, tr.cfg.episode_length
    key, k_col, k_q, k_enc = jax.random.split(key, 4)
    k_reset, k_skill, k_act = jax.random.split(k_col, 3)
    a, c = tr.method.sample(k_skill, E)
    start = jax.vmap(tr.env.reset)(jax.random.split(k_reset, E))
    noise = jax.vmap(lambda k: tr.learner.noise(k, E))(jax.random.split(k_act, T))
    restart = None
    if tr.cfg.restart_on_end:  # one fresh start per env, for each of its ends
        restart = jax.vmap(tr.env.reset)(jax.random.split(jax.random.fold_in(k_reset, 1), E))
    return Draws(key=key, k_q=k_q, k_enc=k_enc, a=a, c=c, start=start, noise=noise,
                 restart=restart)


def rollout(tr: Trainer, policy, d: Draws, alpha) -> Episodes:
    """The episodes of skills ``d.a * d.c`` from ``d.start`` at temperature ``alpha``.
    An episode that has ended stays frozen (the env's step), or with ``d.restart`` goes
    on from its fresh start on the next step, the same skill (``restart_on_end``)."""
    env, spec, learner, by_row = tr.env, tr.env.spec, tr.learner, tr.by_row
    w = d.a * d.c

    ends = tr.cfg.episodes_end  # else ``done`` means nothing here
    ended = (lambda s: (s.done > 0).astype(jnp.float32)) if ends else (
        lambda s: jnp.zeros(s.obs.shape[:1], jnp.float32))
    restart = None if d.restart is None else by_row(d.restart)

    def body(state, noise):
        act, stored, ent = learner.act(policy, state.obs, w, None, alpha, alpha=alpha,
                                       noise=by_row(noise))
        nxt = by_row(jax.vmap(env.step)(state, act))
        if restart is not None:
            nxt = restarted(nxt, restart, state.done > 0)
        return nxt, (state.obs, jax.vmap(spec.features)(state), stored, ended(state), ent)

    last, (obs, feat, actions, end, entropy) = jax.lax.scan(body, by_row(d.start), d.noise)
    obs = jnp.concatenate([obs, last.obs[None]], axis=0)  # [T + 1, E, obs]
    feat = jnp.concatenate([feat, jax.vmap(spec.features)(last)[None]], axis=0)
    end = jnp.concatenate([end, ended(last)[None]], axis=0)
    bad = last.info["bad"] > 0 if "bad" in last.info else jnp.zeros((d.a.shape[0],), bool)
    obs, feat, actions, end = (by_row(jnp.swapaxes(x, 0, 1))
                               for x in (obs, feat, actions, end))
    return Episodes(obs=obs, feat=feat, a=by_row(d.a), c=by_row(d.c), action=actions,
                    ended=end, entropy=entropy.mean(), bad=bad)


def restarted(nxt, restart, end: jax.Array):
    """``nxt`` with each env whose last state had ended (``end``, ``[E]``) at its fresh
    start ``restart`` instead; a physics blow-up stays flagged (``info["bad"]``)."""
    def pick(fresh, old):
        return jnp.where(end.reshape(end.shape + (1,) * (old.ndim - 1)), fresh, old)
    out = jax.tree.map(pick, restart, nxt)
    return out.replace(info={**out.info, "bad": nxt.info["bad"]})


def drop_bad(ep: Episodes) -> Episodes:
    """Replace each episode flagged ``ep.bad`` by the first good one of the batch (a
    static-shaped drop: the buffer sees a duplicate instead of NaN)."""
    good = jnp.argmin(ep.bad)  # first False; 0 if all are bad (then the guard stops the run)

    def clean(x):
        return jnp.where(ep.bad.reshape((-1,) + (1,) * (x.ndim - 1)), x[good][None], x)
    return ep._replace(**{k: clean(getattr(ep, k)) for k in ("obs", "feat", "a", "c",
                                                             "action", "ended")})


def rewards(tr: Trainer, enc_params, feat, a, c, scale, live=None):
    """The method's reward (SAGS: eq. 15) along episodes: features ``[..., T + 1, F]``,
    a/c ``[..., n]`` -> rewards ``[..., T]`` and the latents ``[..., T + 1, n]`` they
    came from; 0 on the steps from an ended state where ``live`` (``alive``) is given."""
    lat = tr.method.represent(enc_params, feat)
    r = tr.method.reward(lat[..., :-1, :], lat[..., 1:, :], a[..., None, :],
                         c[..., None, :], scale)
    return (r if live is None else r * live), lat


def alive(ended) -> jax.Array:
    """``[..., T]``: 1 for each step from a state whose episode is still going, 0 for
    one from a state where it has ended (``ended`` ``[..., T + 1]``): a frozen step, or
    with ``restart_on_end`` the step into the fresh start."""
    return 1.0 - ended[..., :-1]


def learned_reward(tr: Trainer, r, live, action):
    """What the policy learns from: the method's reward ``r``, plus ``config.alive_bonus``
    and minus ``config.action_cost * |action|^2`` on every step of an episode still going
    (``live``: ``alive``; ``action`` ``[..., T, A]``, continuous), as Brax's locomotion
    rewards have a survival reward and a control cost."""
    cfg = tr.cfg
    if cfg.alive_bonus:
        r = r + cfg.alive_bonus * live
    if cfg.action_cost:
        r = r - cfg.action_cost * jnp.sum(jnp.square(action), axis=-1) * live
    return r


def collect(tr: Trainer, ts: TrainState, d: Draws, hp: dict) -> Collected:
    """Collect an iteration's episodes, drop blow-ups, reward them with the encoder as it
    was before this batch (Sec. III-E) and insert them into the buffer."""
    ep = drop_bad(rollout(tr, tr.learner.policy_params(ts.agent), d, hp["alpha"]))
    agent = tr.learner.observe(ts.agent, ep.obs)
    E, T = tr.cfg.num_envs, tr.cfg.episode_length
    if tr.relabel == "buffer":  # one pass over the whole buffer, the new episodes included
        new = ts.buffer.slots(E)
        buffer = ts.buffer.insert(ep.obs, ep.feat, ep.a, ep.c, ep.action, jnp.zeros((E, T)),
                                  ep.ended)
        live = alive(buffer.ended)
        r_all, lat_all = rewards(tr, ts.enc_params, buffer.feat, buffer.a, buffer.c,
                                 hp["reward_scale"], live)
        buffer = buffer.replace(reward=learned_reward(tr, r_all, live, buffer.action))
        r, lat = r_all[new], lat_all[new]
    else:
        live = alive(ep.ended)
        r, lat = rewards(tr, ts.enc_params, ep.feat, ep.a, ep.c, hp["reward_scale"], live)
        buffer = ts.buffer.insert(ep.obs, ep.feat, ep.a, ep.c, ep.action,
                                  learned_reward(tr, r, live, ep.action), ep.ended)
    return Collected(agent=agent, buffer=buffer, episodes=ep, reward=r, latent=lat)


def update_policy(tr: Trainer, agent, buffer: EpisodeBuffer, enc_params, k_q, hp: dict):
    """``q_updates`` learner updates on minibatches of the buffer -> (agent, metrics)."""
    cfg, method = tr.cfg, tr.method

    def one(carry, xs):
        idx, k = xs
        batch = tr.by_row(buffer.gather(*idx, n=cfg.n_step, discount=cfg.discount))
        if tr.relabel == "batch":  # the buffer pass's rewards, for the sampled ones only
            r = method.reward(method.represent(enc_params, batch.feat),
                              method.represent(enc_params, batch.next_feat), batch.a, batch.c,
                              hp["reward_scale"]) * batch.alive
            batch = batch._replace(reward=learned_reward(tr, r, batch.alive, batch.action))
        return tr.learner.update(carry, batch, k, hp)

    idx = buffer.sample_indices(k_q, (cfg.q_updates, cfg.batch_size))
    keys = jax.random.split(jax.random.fold_in(k_q, 1), cfg.q_updates)
    agent, upd = jax.lax.scan(one, agent, (idx, keys))
    return agent, _means(upd, cfg.q_updates)


def encoder_steps(ep: Episodes):
    """The new episodes' steps as the encoder learns from them, ``[E * T, ...]`` each:
    features before and after, the skill's ``a`` and ``c``. A step from an ended state
    does not move (frozen; with ``restart_on_end`` the jump to the fresh start is not a
    step the skill took)."""
    E, T = ep.action.shape[:2]
    f = ep.feat[:, :-1]
    f1 = jnp.where(alive(ep.ended)[..., None] > 0, ep.feat[:, 1:], f)
    return (f.reshape(E * T, -1), f1.reshape(E * T, -1), jnp.repeat(ep.a, T, axis=0),
            jnp.repeat(ep.c, T, axis=0))


def update_encoder(tr: Trainer, enc_params, enc_opt, ep: Episodes, k_enc, hp: dict):
    """Encoder updates: epochs over the new transitions only -> (params, opt, metrics)."""
    cfg, method = tr.cfg, tr.method
    E, T, B = cfg.num_envs, cfg.episode_length, cfg.encoder_batch_size
    f, f1, aa, cc = encoder_steps(ep)
    per_epoch = (E * T) // B
    perms = jax.vmap(lambda k: jax.random.permutation(k, E * T)[: per_epoch * B])(
        jax.random.split(k_enc, cfg.encoder_epochs))
    eidx = perms.reshape(-1, B)

    def one(carry, batch):
        params, opt = carry

        def loss_fn(p):
            return method.loss(p, *batch, hp["lambda_l"])

        (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(params)
        params, opt = rate_update(tr.enc_tx, hp["encoder_lr"], grads, opt, params)
        return (params, opt), {"encoder_loss": loss, **aux}

    (enc_params, enc_opt), m = jax.lax.scan(
        one, (enc_params, enc_opt), tr.by_col((f[eidx], f1[eidx], aa[eidx], cc[eidx])))
    # the method's own (METRA's dual, DIAYN's accuracy) beside the loss
    return enc_params, enc_opt, _means(m, cfg.encoder_updates)


def _means(per_update: dict, count: int) -> dict:
    """The mean of each metric over a scan's updates (0 where there were none)."""
    return {k: v.mean() if count else jnp.float32(0) for k, v in per_update.items()}


def collect_metrics(tr: Trainer, col: Collected) -> dict:
    ep, lat = col.episodes, col.latent
    dl = (lat[:, 1:] - lat[:, :-1]) * alive(ep.ended)[..., None]  # not a restart's jump
    m = {
        "reward": col.reward.mean(),
        "reward_abs": jnp.abs(col.reward).mean(),
        "entropy": ep.entropy,
        "latent_step": jnp.abs(dl).mean(),
        "latent_step_max": jnp.abs(dl).max(),
        "latent_abs_max": jnp.abs(lat).max(),
        "bad_episodes": jnp.sum(ep.bad).astype(jnp.float32),
        "all_bad": jnp.all(ep.bad).astype(jnp.float32),
    }
    if tr.cfg.episodes_end:  # the fraction of steps after an end
        m["ended"] = 1.0 - alive(ep.ended).mean()
    score = tr.method.score(ep.a, ep.c, lat[:, 0], lat[:, -1])  # eq. 13
    if score is not None:  # (absent for METRA)
        m["log_q"] = score.mean()
    return m


def finish(ts: TrainState, d: Draws, col: Collected, agent, enc_params, enc_opt):
    """The next state."""
    return TrainState(agent=agent, enc_params=enc_params, enc_opt=enc_opt,
                      buffer=col.buffer, key=d.key, iteration=ts.iteration + 1,
                      bad_episodes=ts.bad_episodes
                      + jnp.sum(col.episodes.bad).astype(jnp.int32))


__all__ = ["Collected", "Draws", "Episodes", "TrainState", "Trainer", "alive", "collect",
           "collect_metrics", "draw", "encoder_steps", "finish", "learned_reward", "make_train",
           "make_trainer", "relabel_way", "restarted", "rollout", "step", "update_encoder",
           "update_policy"]
