"""The episode replay buffer, by value: which episode sits in which slot as the ring wraps,
``size`` and ``ptr``, what ``gather`` returns, and what ``sample_indices`` may draw."""

import jax
import jax.numpy as jnp
import numpy as np

from sags_brax.buffer import EpisodeBuffer

CAP, T, OBS, FEAT, N = 5, 3, 2, 1, 2


def episodes(ids):
    """Episodes whose every field encodes (episode id, step): obs[t] = [10 e + t, -e],
    feat[t] = 100 e + t, a = [e, 0], c = [0, -e], action[t] = e + t, reward[t] = e + t / 10.
    """
    e = np.asarray(ids, np.float32)
    t1 = np.arange(T + 1, dtype=np.float32)
    t = np.arange(T, dtype=np.float32)
    obs = np.stack([10 * e[:, None] + t1, np.broadcast_to(-e[:, None], (len(e), T + 1))], -1)
    feat = (100 * e[:, None] + t1)[..., None]
    a = np.stack([e, np.zeros_like(e)], -1)
    c = np.stack([np.zeros_like(e), -e], -1)
    action = (np.asarray(ids)[:, None] + np.arange(T)).astype(np.int32)
    reward = e[:, None] + t / 10
    return tuple(jnp.asarray(x) for x in (obs, feat, a, c, action, reward))


def stored_ids(buf):
    """The episode id in each slot, read back from every field (they must agree)."""
    ids = np.asarray(buf.obs)[:, 0, 0] / 10
    np.testing.assert_allclose(np.asarray(buf.obs)[:, :, 1], -ids[:, None] * np.ones(T + 1))
    np.testing.assert_allclose(np.asarray(buf.feat)[:, 0, 0], 100 * ids)
    np.testing.assert_allclose(np.asarray(buf.a)[:, 0], ids)
    np.testing.assert_allclose(np.asarray(buf.c)[:, 1], -ids)
    np.testing.assert_array_equal(np.asarray(buf.action)[:, 0], ids.astype(np.int32))
    np.testing.assert_allclose(np.asarray(buf.reward)[:, 0], ids)
    return ids.round().astype(int).tolist()


def fresh():
    return EpisodeBuffer.create(CAP, T, OBS, FEAT, N)


def test_create_shapes_and_empty():
    buf = fresh()
    assert buf.capacity == CAP
    assert buf.obs.shape == (CAP, T + 1, OBS) and buf.feat.shape == (CAP, T + 1, FEAT)
    assert buf.a.shape == buf.c.shape == (CAP, N)
    assert buf.action.shape == (CAP, T) and buf.action.dtype == jnp.int32
    assert buf.reward.shape == (CAP, T)
    assert int(buf.size) == 0 and int(buf.ptr) == 0
    cont = EpisodeBuffer.create(CAP, T, OBS, FEAT, N, action_shape=(2,),
                                action_dtype=jnp.float32)
    assert cont.action.shape == (CAP, T, 2) and cont.action.dtype == jnp.float32


def test_ring_wraps_oldest_first():
    insert = jax.jit(EpisodeBuffer.insert)
    buf = fresh()
    # ids are 1-based so that an unwritten (all-zero) slot reads as id 0
    assert np.asarray(buf.slots(3)).tolist() == [0, 1, 2]
    buf = insert(buf, *episodes([1, 2, 3]))
    assert stored_ids(buf) == [1, 2, 3, 0, 0]
    assert int(buf.size) == 3 and int(buf.ptr) == 3

    assert np.asarray(buf.slots(3)).tolist() == [3, 4, 0]     # wraps past the end
    buf = insert(buf, *episodes([4, 5, 6]))
    assert stored_ids(buf) == [6, 2, 3, 4, 5]                   # 6 overwrote the oldest, 1
    assert int(buf.size) == CAP and int(buf.ptr) == 1

    assert np.asarray(buf.slots(3)).tolist() == [1, 2, 3]
    buf = insert(buf, *episodes([7, 8, 9]))
    assert stored_ids(buf) == [6, 7, 8, 9, 5]                   # 2, 3, 4 overwritten
    assert int(buf.size) == CAP and int(buf.ptr) == 4           # size stays saturated


def test_gather_returns_the_right_episode_and_next_state():
    buf = fresh()
    for ids in ([1, 2, 3], [4, 5, 6], [7, 8, 9]):
        buf = buf.insert(*episodes(ids))
    # slots now hold [6, 7, 8, 9, 5]
    e = jnp.array([0, 3, 4, 1])
    t = jnp.array([2, 0, 1, 2])   # t = T - 1: next_obs is the episode's last state
    b = buf.gather(e, t)
    ep = np.array([6, 9, 5, 7], np.float32)
    tt = np.asarray(t, np.float32)
    np.testing.assert_allclose(b.obs, np.stack([10 * ep + tt, -ep], -1))
    np.testing.assert_allclose(b.next_obs, np.stack([10 * ep + tt + 1, -ep], -1))
    np.testing.assert_allclose(b.feat[:, 0], 100 * ep + tt)
    np.testing.assert_allclose(b.next_feat[:, 0], 100 * ep + tt + 1)
    np.testing.assert_allclose(b.a, np.stack([ep, 0 * ep], -1))
    np.testing.assert_allclose(b.c, np.stack([0 * ep, -ep], -1))
    np.testing.assert_array_equal(b.action, (ep + tt).astype(np.int32))
    np.testing.assert_allclose(b.reward, ep + tt / 10, rtol=1e-6)


def test_sample_indices_stay_inside_the_filled_part():
    buf = fresh().insert(*episodes([1, 2]))          # 2 of 5 slots filled
    e, t = buf.sample_indices(jax.random.PRNGKey(0), (4000,))
    e, t = np.asarray(e), np.asarray(t)
    assert e.shape == t.shape == (4000,)
    assert set(e.tolist()) == {0, 1}                  # never an empty slot, both filled ones
    assert set(t.tolist()) == set(range(T))           # every step, never t = T
    b = buf.sample(jax.random.PRNGKey(1), 512)
    assert set(np.asarray(b.obs[:, 1]).round().tolist()) <= {-1.0, -2.0}
    np.testing.assert_allclose(b.next_obs[:, 0], b.obs[:, 0] + 1)   # same episode, t + 1

    buf = buf.insert(*episodes([3, 4, 5, 6]))         # now full and wrapped
    e, _ = buf.sample_indices(jax.random.PRNGKey(2), (4000,))
    assert set(np.asarray(e).tolist()) == set(range(CAP))


def test_n_step_transitions_stop_at_an_end_and_at_the_cut():
    """``gather(e, t, n)`` by hand: episodes of 6 steps, rewards 1..6, gamma 0.5, n 3.
    Frozen after a fall at state 4 (``ended`` 0 0 0 0 1 1 1) and restarted after a fall at
    state 2 (0 0 1 0 0 0 0): the return stops at the end, no further; the last steps are
    cut at the episode's last state."""
    S = 6
    buf = EpisodeBuffer.create(2, S, 1, 1, N)
    obs = jnp.broadcast_to(jnp.arange(S + 1.0)[None, :, None], (2, S + 1, 1))
    ended = jnp.array([[0, 0, 0, 0, 1, 1, 1], [0, 0, 1, 0, 0, 0, 0]], jnp.float32)
    buf = buf.insert(obs, obs, jnp.ones((2, N)), jnp.ones((2, N)),
                     jnp.zeros((2, S), jnp.int32),
                     jnp.broadcast_to(jnp.arange(1.0, S + 1), (2, S)), ended)
    e = jnp.array([0, 0, 0, 0, 1, 1, 1])
    t = jnp.array([0, 2, 4, 5, 0, 1, 3])
    b = buf.gather(e, t, n=3, discount=0.5)
    np.testing.assert_allclose(b.reward, [1 + 1 + 0.75, 3 + 2, 5, 6, 1 + 1, 2, 4 + 2.5 + 1.5])
    np.testing.assert_array_equal(b.steps, [3, 2, 1, 1, 2, 1, 3])
    np.testing.assert_array_equal(b.next_obs[:, 0], [3, 4, 5, 6, 2, 2, 6])
    np.testing.assert_array_equal(b.done, [0, 1, 1, 1, 1, 1, 0])
    np.testing.assert_array_equal(b.alive, [1, 1, 0, 0, 1, 1, 1])
    one = buf.gather(e, t)  # n = 1: one step, as before
    np.testing.assert_array_equal(one.next_obs[:, 0], np.asarray(t) + 1)
    assert one.steps == 1.0
