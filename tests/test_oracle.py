"""The oracle probes (sags_brax.methods.oracle): their rewards against hand-computed
velocities, and a trained oracle run whose logged reward is the velocity recomputed from
its own episodes' features (a run that silently trained SAGS's reward would fail)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sags_brax
from sags_brax.config import ConfigError
from sags_brax.methods import REGISTRY, make_method
from sags_brax.methods.oracle import OracleDirection, OracleForward


class _Env:
    dt = 0.05


def test_direction_reward_is_the_velocity_along_the_skill(tiny_config):
    m = make_method(tiny_config(method="oracle_direction", skills=3), _Env())
    p0, p1 = jnp.array([[1.0, 2.0, 7.0]]), jnp.array([[1.3, 2.4, -5.0]])  # feature 3: ignored
    lat0, lat1 = m.represent(None, p0), m.represent(None, p1)
    np.testing.assert_allclose(lat1, [[1.3, 2.4, 0.0]])  # x, y padded to n
    a, c = jnp.array([[0.5, 0.25, 0.25]]), jnp.array([[1.0, -1.0, 1.0]])
    # w_2 = (0.5, -0.25), |w_2| = 0.559; dp = (0.3, 0.4); (0.15 - 0.1) / 0.559 / 0.05
    want = (0.3 * 0.5 - 0.4 * 0.25) / np.hypot(0.5, 0.25) / 0.05
    np.testing.assert_allclose(m.reward(lat0, lat1, a, c, 1.0), [want], rtol=1e-5)
    np.testing.assert_allclose(m.reward(lat0, lat1, a, c, 2.0), [2 * want], rtol=1e-5)


def test_forward_reward_is_the_x_velocity_for_every_skill(tiny_config):
    m = make_method(tiny_config(method="oracle_forward"), _Env())
    lat0, lat1 = jnp.array([[0.0, 0.0], [1.0, 1.0]]), jnp.array([[0.1, 3.0], [0.9, 1.0]])
    a = jnp.array([[1.0, 0.0], [0.0, 1.0]])
    np.testing.assert_allclose(m.reward(lat0, lat1, a, -a, 1.0), [2.0, -2.0], rtol=1e-5)


def test_oracles_are_registered_methods_with_unscaled_rewards(tiny_config):
    assert REGISTRY["oracle_direction"] is OracleDirection
    assert REGISTRY["oracle_forward"] is OracleForward
    assert tiny_config(method="oracle_direction").reward_scale == 1.0
    assert tiny_config(method="sags").reward_scale == 100.0
    with pytest.raises(ConfigError, match="method: 'oracle'.*allowed: sags, diayn"):
        tiny_config(method="oracle")


def _velocity_along_skill(feat, a, c, dt):
    """The oracle's reward recomputed by hand, in numpy: [E, T + 1, F] features -> [E, T]."""
    v = np.diff(np.asarray(feat)[..., :2], axis=1) / dt
    w = (np.asarray(a) * np.asarray(c))[:, None, :2]
    return (v * w).sum(-1) / np.linalg.norm(w, axis=-1)


def test_an_oracle_run_logs_the_velocity_of_its_own_episodes(tiny_config, tmp_path):
    from sags_brax.train import make_train

    cfg = tiny_config(method="oracle_direction", iterations=1)
    init, step = make_train(cfg)
    ts, m = jax.jit(step)(jax.jit(init)(jax.random.PRNGKey(cfg.seed)))
    E = cfg.num_envs
    buf = ts.buffer  # the first iteration's episodes in slots 0 .. E - 1
    want = _velocity_along_skill(buf.feat[:E], buf.a[:E], buf.c[:E], 1.0)  # amoeba: no dt
    assert np.abs(want).mean() > 1e-3  # the episodes moved
    np.testing.assert_allclose(float(m["reward"]), want.mean(), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(np.asarray(buf.reward[:E]), want, rtol=1e-4, atol=1e-5)
    # the public path trains the same probe and loads it back as an oracle
    agent = sags_brax.train(cfg, str(tmp_path / "run"), progress=False,
                            evaluate_at_end=False)
    assert agent.metrics[0]["reward"] == pytest.approx(float(m["reward"]), rel=1e-5)
    assert isinstance(sags_brax.load(str(tmp_path / "run")).nets.method, OracleDirection)
