"""The trainer: target refresh, relabelling, determinism, and a short run that learns."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sags_brax
from sags_brax.agent import Agent
from sags_brax.evaluation import EvalProtocol, evaluate
from sags_brax.train import init as init_state
from sags_brax.train import make_train, make_trainer
from sags_brax.train import step as train_step


def one_step(cfg):
    init, step = make_train(cfg)
    s0 = init(jax.random.PRNGKey(cfg.seed))
    s1, m = jax.jit(step)(s0)
    return s0, s1, m, make_train


def tree_equal(a, b):
    return all(bool(jnp.array_equal(x, y)) for x, y in zip(jax.tree.leaves(a),
                                                           jax.tree.leaves(b), strict=True))


def test_target_network_really_refreshes(tiny_config):
    # one training iteration of 10 updates with a refresh every 5: the target is the latest
    s0, s1, _, _ = one_step(tiny_config(q_updates=10, target_period=5))
    q1 = s1.agent  # the soft-Q learner's state
    assert int(q1.steps) == 10 and tree_equal(q1.target, q1.q)
    # the same 10 updates of the learner alone (a small program, not a whole iteration)
    # from that iteration's buffer, with other periods
    from sags_brax.agents import make_learner
    from sags_brax.build import make_env

    idx = s1.buffer.sample_indices(jax.random.PRNGKey(3), (10, 32))

    def ten_updates(period):
        cfg = tiny_config(q_updates=10, target_period=period)
        learner = make_learner(cfg, make_env(cfg))
        body = lambda agent, i: (learner.update(agent, s1.buffer.gather(*i), None,
                                                cfg.hyper())[0], ())
        return jax.jit(lambda agent: jax.lax.scan(body, agent, idx)[0])(s0.agent)

    a = ten_updates(7)  # refreshed once (after update 7): neither initial nor latest
    assert int(a.steps) == 10
    assert not tree_equal(a.target, a.q) and not tree_equal(a.target, s0.agent.q)
    a = ten_updates(11)  # never refreshed
    assert tree_equal(a.target, s0.agent.q) and not tree_equal(a.q, s0.agent.q)


def test_the_learner_takes_n_step_returns_from_the_buffer(tiny_config):
    """``n_step``: the trainer's policy updates are the learner's on the buffer's n-step
    transitions (``gather(e, t, n)``), which differ from one-step ones."""
    from sags_brax.train import relabel_way, update_policy

    cfg = tiny_config(n_step=3, q_updates=4, discount=0.9)
    assert relabel_way(cfg) == "buffer"  # n-step sums the stored rewards
    _, s1, _, _ = one_step(cfg)
    tr, key = make_trainer(cfg), jax.random.PRNGKey(5)
    got, _ = jax.jit(lambda a: update_policy(tr, a, s1.buffer, s1.enc_params, key,
                                             cfg.hyper()))(s1.agent)
    idx = s1.buffer.sample_indices(key, (cfg.q_updates, cfg.batch_size))
    keys = jax.random.split(jax.random.fold_in(key, 1), cfg.q_updates)

    def updates(n):
        body = lambda agent, xs: (tr.learner.update(
            agent, s1.buffer.gather(*xs[0], n=n, discount=0.9), xs[1], cfg.hyper())[0], ())
        return jax.jit(lambda a: jax.lax.scan(body, a, (idx, keys))[0])(s1.agent)

    assert tree_equal(got.q, updates(3).q)
    assert not tree_equal(got.q, updates(1).q)
    with pytest.raises(Exception, match="n_step: 60 is longer than an episode"):
        tiny_config(n_step=60)


@pytest.mark.parametrize("relabel", [True, False])
def test_rewards_use_encoder_before_its_update_and_relabel(relabel, tiny_config):
    from sags_brax.encoder import encode
    from sags_brax.skills import sags_reward

    cfg = tiny_config(relabel=relabel, encoder_lr=1e-2, q_updates=1)
    tr = make_trainer(cfg)._replace(relabel="buffer" if relabel else "off")
    hp = cfg.hyper()
    s0 = init_state(tr, jax.random.PRNGKey(0), hp)
    jstep = jax.jit(lambda s: train_step(tr, s, hp))
    s1, _ = jstep(s0)
    s2, _ = jstep(s1)
    assert not tree_equal(s1.enc_params, s0.enc_params)
    b = s2.buffer
    from sags_brax.build import make_env, make_networks

    nets = make_networks(cfg, make_env(cfg))

    def r_with(params):
        lat = encode(nets.method.net, params, b.feat, cfg.latent_scale)
        return sags_reward(b.a[:, None], b.c[:, None], lat[:, :-1], lat[:, 1:],
                           cfg.reward_scale, cfg.sigmoid_floor)

    n = cfg.num_envs
    # float32 rounding differs between batch shapes: rewards are scaled by 100
    TOL = 0.03
    # ... and the encoder moved far more than that, so the checks below can tell
    assert np.abs(r_with(s1.enc_params) - r_with(s0.enc_params))[: 2 * n].max() > 30 * TOL
    old, new = slice(0, n), slice(n, 2 * n)   # episodes of iteration 1 and 2
    np.testing.assert_allclose(b.reward[new], r_with(s1.enc_params)[new], rtol=0, atol=TOL)
    if relabel:   # iteration-1 episodes relabelled by the encoder of iteration 2
        np.testing.assert_allclose(b.reward[old], r_with(s1.enc_params)[old], rtol=0,
                                   atol=TOL)
    else:         # kept as stored at collection
        np.testing.assert_allclose(b.reward[old], r_with(s0.enc_params)[old], rtol=0,
                                   atol=TOL)


@pytest.mark.slow  # 40 s
def test_relabelling_by_batch_equals_relabelling_the_buffer(tiny_config):
    """The two relabelling passes give the updates the same rewards: after two iterations
    (the second relabels the first's episodes with a moved encoder) the Q-networks agree."""
    cfg = tiny_config(relabel=True, encoder_lr=1e-2, q_updates=3)
    out = []
    for how in ("buffer", "batch"):
        tr = make_trainer(cfg)._replace(relabel=how)
        s = init_state(tr, jax.random.PRNGKey(0), cfg.hyper())
        jstep = jax.jit(lambda s, tr=tr: train_step(tr, s, cfg.hyper()))
        s, _ = jstep(s)
        s, m = jstep(s)
        out.append((s, m))
    (sb, mb), (sa, ma) = out
    # the losses agree to float32 rounding of the rewards' batch shapes (3.5e-6 relative
    # here); relabelling or not moves them some 0.4 (below)
    RTOL = 1e-4
    np.testing.assert_allclose(float(mb["q_loss"]), float(ma["q_loss"]), rtol=RTOL)
    # The networks agree to rounding, entry by entry, but for the rare entry whose gradient
    # is rounding noise: Adam's first steps are about lr * sign(g) whatever |g| is, so
    # such an entry may move +-lr on one path and -+lr on the other (one entry of 16,384,
    # by 5e-5, once the ELU was written with exp). Different rewards would move most.
    for x, y in zip(jax.tree.leaves(sb.agent.q), jax.tree.leaves(sa.agent.q), strict=True):
        x, y = np.asarray(x), np.asarray(y)
        close = np.isclose(x, y, rtol=1e-3, atol=1e-5)
        assert close.mean() >= 0.999, (close.mean(), np.abs(x - y).max())
        assert np.abs(x - y).max() <= 2 * cfg.lr * 2 * cfg.q_updates  # Adam's bound
    # and not trivially: without relabelling the second iteration's losses differ
    init, step = make_train(cfg.replace(relabel=False))
    s = init(jax.random.PRNGKey(0))
    s, _ = jax.jit(step)(s)
    _, m0 = jax.jit(step)(s)
    # (by far more than the tolerance above accepts: 100 times)
    q0, qb = float(m0["q_loss"]), float(mb["q_loss"])
    assert abs(q0 - qb) > 100 * RTOL * abs(qb), (q0, qb)


def test_same_seed_same_metrics_other_seed_differs(tiny_config):
    runs = [sags_brax.train(tiny_config(seed=s), progress=False, evaluate_at_end=False).metrics
            for s in (0, 0, 1)]
    strip = lambda log: [{k: v for k, v in r.items() if k != "wall_time"} for r in log]
    assert strip(runs[0]) == strip(runs[1])
    assert strip(runs[0]) != strip(runs[2])


def test_short_training_beats_untrained_on_goal_hit():
    cfg = sags_brax.Config(skills=8, iterations=40, seed=3)
    protocol = EvalProtocol(goals=30, tours=2)
    init, _ = make_train(cfg)
    s0 = init(jax.random.PRNGKey(cfg.seed))
    untrained = evaluate(Agent(cfg, s0.agent.q, s0.enc_params), seed=7, protocol=protocol,
                         chance=False)
    trained = sags_brax.train(cfg, progress=False, evaluate_at_end=False)
    ev = evaluate(trained, seed=7, protocol=protocol, chance=False)
    assert untrained["goal_hit"] <= 0.2
    assert ev["goal_hit"] >= 0.6 and ev["goal_hit"] > untrained["goal_hit"] + 0.4
    assert ev["coverage"] > untrained["coverage"] + 0.2
