"""The networks' ELU (``sags_brax.networks.elu``, written with ``exp``) against
``jax.nn.elu`` (``expm1``): same values and gradients to float32 rounding."""

import jax
import jax.numpy as jnp
import numpy as np

from sags_brax.networks import MLP, elu


def test_elu_matches_jax_nn_elu_in_value_and_gradient():
    x = jnp.concatenate([jnp.linspace(-30.0, 30.0, 20001), jnp.array([-1e-6, 0.0, 1e-6])])
    np.testing.assert_allclose(elu(x), jax.nn.elu(x), rtol=0, atol=2e-7)
    g = jax.vmap(jax.grad(elu))
    np.testing.assert_allclose(g(x), jax.vmap(jax.grad(jax.nn.elu))(x), rtol=0, atol=2e-7)
    # by hand: identity above 0 (exactly), exp(x) - 1 below, slope exp(x)
    assert float(elu(jnp.float32(2.5))) == 2.5
    assert abs(float(elu(jnp.float32(-1.0))) - (np.exp(-1.0) - 1.0)) < 1e-7
    assert abs(float(jax.grad(elu)(jnp.float32(-2.0))) - np.exp(-2.0)) < 1e-7
    assert float(jax.grad(elu)(jnp.float32(3.0))) == 1.0
    assert float(elu(jnp.float32(-80.0))) == -1.0  # saturates, no overflow or NaN


def test_mlp_uses_it():
    net = MLP(hidden=(16, 16), out=3)
    x = jax.random.normal(jax.random.PRNGKey(0), (5, 4))
    params = net.init(jax.random.PRNGKey(1), x)
    p = params["params"]
    h = x
    for name in ("Dense_0", "Dense_1"):
        h = jax.nn.elu(h @ p[name]["kernel"] + p[name]["bias"])
    want = h @ p["Dense_2"]["kernel"] + p["Dense_2"]["bias"]
    np.testing.assert_allclose(net.apply(params, x), want, rtol=0, atol=1e-5)
