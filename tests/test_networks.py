"""The networks' ELU (``sags_brax.networks.elu``, written with ``exp``) against
``jax.nn.elu`` (``expm1``): same values and gradients to float32 rounding, and the
programs XLA compiles for it and the MLP compute ``exp``, never ``expm1`` (the slow form)."""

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


def _exps(fn, *args):
    """How many ``exp`` and ``expm1`` ops the program XLA compiles for ``fn`` holds."""
    hlo = jax.jit(fn).lower(*args).compile().as_text()
    return hlo.count(" exponential("), hlo.count(" exponential-minus-one(")


def test_elu_compiles_to_exp_not_expm1():
    """The fast form: XLA's CPU backend vectorises ``exp``, not ``expm1``; the slow form
    (``jax.nn.elu``'s) compiles to ``exponential-minus-one``, in value and gradient."""
    x = jnp.linspace(-3.0, 3.0, 64).reshape(8, 8)
    assert _exps(jax.nn.elu, x)[1] >= 1  # the count below can tell the two forms
    grad = jax.grad(lambda x: elu(x).sum())
    for fn in (elu, grad):
        n_exp, n_expm1 = _exps(fn, x)
        assert n_exp >= 1 and n_expm1 == 0, (fn, n_exp, n_expm1)
    # and the MLP, forward and backward: one exp a hidden layer forward, none of expm1
    net = MLP(hidden=(16, 16), out=3)
    params = net.init(jax.random.PRNGKey(1), x)
    assert _exps(net.apply, params, x) == (2, 0)
    loss = jax.grad(lambda p, x: (net.apply(p, x) ** 2).sum())
    n_exp, n_expm1 = _exps(loss, params, x)
    assert n_exp >= 2 and n_expm1 == 0, (n_exp, n_expm1)
