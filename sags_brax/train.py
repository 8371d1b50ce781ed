"""The SAGS training loop (Algorithm 1), one jitted step per iteration.

``make_train(config)`` returns ``(init, step)``: pure functions over a ``TrainState``.
One ``step`` = collect ``num_envs`` episodes (``vmap`` over envs, ``scan`` over time, one
skill per episode) -> SAGS rewards with the encoder as it was before this iteration ->
insert into the replay buffer (and relabel it) -> ``q_updates`` soft-Q updates -> encoder
updates on the new episodes only. Python runs only the outer loop (``sags_brax.runner``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from sags_brax import envs
from sags_brax.agents import soft_q
from sags_brax.buffer import EpisodeBuffer
from sags_brax.config import Config
from sags_brax.encoder import encode, encoder_loss, make_encoder
from sags_brax.networks import MLP, q_input
from sags_brax.skills import log_q, sags_reward, sample_skills


@struct.dataclass
class TrainState:
    q_params: Any
    target_params: Any
    q_opt: Any
    enc_params: Any
    enc_opt: Any
    buffer: EpisodeBuffer
    key: jax.Array
    iteration: jax.Array   # int32: iterations done
    q_steps: jax.Array     # int32: Q updates done (drives the target refresh)


class Networks(NamedTuple):
    q: MLP
    encoder: MLP


def make_networks(config: Config, env) -> Networks:
    hidden = (config.hidden_size,) * config.hidden_layers
    n_actions = envs.action_table(env).shape[0]
    return Networks(q=MLP(hidden=hidden, out=n_actions),
                    encoder=make_encoder(config.skills, config.hidden_layers, config.hidden_size))


def make_env(config: Config):
    return envs.make(config.env, random_start=config.random_start)


def make_train(config: Config, env=None):
    """Build ``init(key) -> TrainState`` and ``step(state) -> (state, metrics)``."""
    cfg = config
    env = env if env is not None else make_env(cfg)
    nets = make_networks(cfg, env)
    table = envs.action_table(env)
    n, E, T = cfg.skills, cfg.num_envs, cfg.episode_length
    obs_size = env.observation_size
    q_tx = optax.adamw(cfg.lr, weight_decay=cfg.weight_decay)
    enc_tx = optax.adamw(cfg.encoder_lr, weight_decay=cfg.weight_decay)

    def L(params, obs):
        return encode(nets.encoder, params, obs, cfg.encoder_features, cfg.latent_scale)

    def rewards(enc_params, obs, a, c):
        """Eq. 15 along episodes: obs ``[..., T + 1, obs]``, a/c ``[..., n]`` -> rewards
        ``[..., T]`` and the latents ``[..., T + 1, n]`` they came from."""
        lat = L(enc_params, obs)
        r = sags_reward(a[..., None, :], c[..., None, :], lat[..., :-1, :], lat[..., 1:, :],
                        cfg.reward_scale, cfg.sigmoid_floor)
        return r, lat

    def init(key: jax.Array) -> TrainState:
        kq, ke, key = jax.random.split(key, 3)
        dummy_obs = jnp.zeros((1, obs_size))
        q_params = nets.q.init(kq, q_input(dummy_obs, jnp.zeros((1, n))))
        enc_params = nets.encoder.init(ke, jnp.zeros((1, 2 if cfg.encoder_features == "xy"
                                                      else obs_size)))
        return TrainState(
            q_params=q_params, target_params=q_params, q_opt=q_tx.init(q_params),
            enc_params=enc_params, enc_opt=enc_tx.init(enc_params),
            buffer=EpisodeBuffer.create(cfg.buffer_episodes, T, obs_size, n),
            key=key, iteration=jnp.zeros((), jnp.int32), q_steps=jnp.zeros((), jnp.int32))

    def collect(q_params, key):
        k_reset, k_skill, k_act = jax.random.split(key, 3)
        a, c = sample_skills(k_skill, E, n, cfg.attention)
        w = a * c
        state0 = jax.vmap(env.reset)(jax.random.split(k_reset, E))

        def body(state, k):
            q = nets.q.apply(q_params, q_input(state.obs, w))
            idx = soft_q.act(k, q, cfg.alpha)
            nxt = jax.vmap(env.step)(state, table[idx])
            return nxt, (state.obs, idx, soft_q.policy_entropy(q, cfg.alpha))

        last, (obs, actions, entropy) = jax.lax.scan(body, state0, jax.random.split(k_act, T))
        obs = jnp.concatenate([obs, last.obs[None]], axis=0)  # [T + 1, E, obs]
        return jnp.swapaxes(obs, 0, 1), a, c, actions.T.astype(jnp.int32), entropy.mean()

    def q_update(carry, idx):
        q_params, target, opt, steps, buffer = carry
        o, o1, a, c, act, r = buffer.gather(*idx)
        w = a * c

        def loss_fn(p):
            q = nets.q.apply(p, q_input(o, w))
            q_sa = jnp.take_along_axis(q, act[:, None], axis=-1)[:, 0]
            q_next = nets.q.apply(target, q_input(o1, w))
            return soft_q.td_loss(q_sa, r, q_next, cfg.alpha, cfg.discount), q_sa.mean()

        (loss, q_mean), grads = jax.value_and_grad(loss_fn, has_aux=True)(q_params)
        upd, opt = q_tx.update(grads, opt, q_params)
        q_params = optax.apply_updates(q_params, upd)
        steps = steps + 1
        refresh = steps % cfg.target_period == 0
        target = jax.lax.cond(refresh, lambda: q_params, lambda: target)
        return (q_params, target, opt, steps, buffer), (loss, q_mean)

    def enc_update(carry, batch):
        params, opt = carry
        o, o1, a, c = batch

        def loss_fn(p):
            return encoder_loss(L(p, o1), L(p, o), a, c, cfg.lambda_l_value, cfg.sigmoid_floor,
                                cfg.l2_penalty)

        loss, grads = jax.value_and_grad(loss_fn)(params)
        upd, opt = enc_tx.update(grads, opt, params)
        return (optax.apply_updates(params, upd), opt), loss

    def step(ts: TrainState):
        key, k_col, k_q, k_enc = jax.random.split(ts.key, 4)
        obs, a, c, actions, entropy = collect(ts.q_params, k_col)
        # Rewards with the encoder as it was before it sees this batch (Sec. III-E).
        if cfg.relabel:  # one pass over the whole buffer, the new episodes included
            buffer = ts.buffer.insert(obs, a, c, actions, jnp.zeros((E, T)))
            r_all, lat_all = rewards(ts.enc_params, buffer.obs, buffer.a, buffer.c)
            buffer = buffer.replace(reward=r_all)
            new = (ts.buffer.ptr + jnp.arange(E)) % buffer.capacity
            r, lat = r_all[new], lat_all[new]
        else:
            r, lat = rewards(ts.enc_params, obs, a, c)
            buffer = ts.buffer.insert(obs, a, c, actions, r)

        carry = (ts.q_params, ts.target_params, ts.q_opt, ts.q_steps, buffer)
        carry, (q_loss, q_mean) = jax.lax.scan(q_update, carry,
                                               buffer.sample_indices(
                                                   k_q, (cfg.q_updates, cfg.batch_size)))
        q_params, target, q_opt, q_steps, _ = carry

        # Encoder: epochs over the new transitions only.
        o = obs[:, :-1].reshape(E * T, -1)
        o1 = obs[:, 1:].reshape(E * T, -1)
        aa = jnp.repeat(a, T, axis=0)
        cc = jnp.repeat(c, T, axis=0)
        per_epoch = (E * T) // cfg.encoder_batch_size
        perms = jax.vmap(lambda k: jax.random.permutation(k, E * T)[
            : per_epoch * cfg.encoder_batch_size])(jax.random.split(k_enc, cfg.encoder_epochs))
        idx = perms.reshape(-1, cfg.encoder_batch_size)
        (enc_params, enc_opt), enc_loss = jax.lax.scan(
            enc_update, (ts.enc_params, ts.enc_opt), (o[idx], o1[idx], aa[idx], cc[idx]))

        dl = lat[:, 1:] - lat[:, :-1]
        metrics = {
            "log_q": log_q(a, c, lat[:, -1] - lat[:, 0]).mean(),
            "reward": r.mean(),
            "reward_abs": jnp.abs(r).mean(),
            "entropy": entropy,
            "q_loss": q_loss.mean() if cfg.q_updates else jnp.float32(0),
            "q_mean": q_mean.mean() if cfg.q_updates else jnp.float32(0),
            "encoder_loss": enc_loss.mean() if cfg.encoder_updates else jnp.float32(0),
            "latent_step": jnp.abs(dl).mean(),
            "latent_step_max": jnp.abs(dl).max(),
            "latent_abs_max": jnp.abs(lat).max(),
        }
        new = TrainState(q_params=q_params, target_params=target, q_opt=q_opt,
                         enc_params=enc_params, enc_opt=enc_opt, buffer=buffer, key=key,
                         iteration=ts.iteration + 1, q_steps=q_steps)
        return new, metrics

    return init, step
