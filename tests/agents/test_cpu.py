"""agents.cpu: the CPU backend's speed work computes what the plain flax build computes, from the same
parameter trees, and is switched on by the backend alone."""

from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from stepping import ACT, OBS, SMALL, assert_trees_close, dataset

from agents import cpu, cql, hyperparameters
from agents.choices import resolve
from agents.networks import Critic, NetSpec, critic_ensemble
from agents.train import sample_batch


def plain():
    """The plain flax build, as on a GPU or TPU."""
    return mock.patch.object(cpu, "enabled", lambda: False)


def test_the_switch_is_the_default_backend():
    assert cpu.enabled() == (jax.default_backend() == "cpu")


@pytest.mark.parametrize(("activation", "layer_norm"), [("relu", False), ("elu", True)])
def test_a_critic_has_the_plain_parameters_values_and_gradients(activation, layer_norm):
    """States broadcast over sampled actions; gradients with respect to the parameters (the critics') and to
    the actions (the actor's)."""
    spec = NetSpec((32, 32), activation, layer_norm, "lecun")
    critic = critic_ensemble(spec, 2)
    obs, act = jax.random.normal(jax.random.key(0), (5, OBS)), jax.random.uniform(jax.random.key(1), (3, 5, ACT))

    def value_and_grads():
        params = critic.init(jax.random.key(2), obs, act[0])["params"]
        loss = lambda p, a: jnp.sum(jnp.sin(critic.apply({"params": p}, obs, a)))  # noqa: E731
        return params, jax.value_and_grad(loss, argnums=(0, 1))(params, act)

    params, (value, grads) = value_and_grads()
    with plain():
        plain_params, (plain_value, plain_grads) = value_and_grads()
    assert jax.tree.structure(params) == jax.tree.structure(plain_params)
    assert_trees_close(params, plain_params, rtol=0, atol=0)  # the same initialisation
    np.testing.assert_allclose(value, plain_value, rtol=1e-5)
    assert_trees_close(grads, plain_grads, rtol=1e-4, atol=1e-6)


def test_the_cpu_critic_is_features_first_and_the_plain_one_is_not():
    """On the CPU backend the critic's products are agents.cpu's custom-gradient ones; the plain build has
    none (so a GPU runs flax's own layers)."""
    critic = Critic(NetSpec((16,), "relu", False, "lecun"))
    obs = jnp.ones((4, OBS))
    params = critic.init(jax.random.key(0), obs)

    def has_custom_gradients():
        return "custom_vjp_call" in str(jax.make_jaxpr(lambda p: critic.apply(p, obs))(params))

    assert has_custom_gradients() == (jax.default_backend() == "cpu")
    with plain():
        assert not has_custom_gradients()


def test_chunks_are_equal_and_hold_at_most_gradient_rows():
    assert cpu._n_chunks(256, 31) == 4  # CQL: 1 + 3 x 10 actions per state, 1,984 rows a chunk
    assert cpu._n_chunks(256, 151) == 16  # CQL+: 1 + 3 x 50, 2,416 rows a chunk
    assert cpu._n_chunks(6, 1000) == 3  # 2,000 rows a chunk
    assert cpu._n_chunks(6, 3000) == 6  # one state a chunk when even that is too many rows


def test_elu_matches_flax_and_its_gradient():
    x = jnp.linspace(-6.0, 3.0, 1001)
    np.testing.assert_allclose(cpu.elu(x), jax.nn.elu(x), atol=1e-7)
    np.testing.assert_allclose(jax.vmap(jax.grad(cpu.elu))(x), jax.vmap(jax.grad(jax.nn.elu))(x), atol=1e-6)


def test_a_cql_update_is_the_same_either_way():
    """CQL, whose critics run over (1 + 3n) x B rows, features first and (with chunks of at most 200 rows:
    4 of 16 states) chunked: one update from the same state gives the same state and metrics."""
    config = resolve("cql_plus", {**SMALL, "cql.n_actions": 4})
    batch, key = sample_batch(dataset(), jax.random.key(0), SMALL["batch_size"]), jax.random.key(1)

    def one_update():
        algorithm = cql.build(config, OBS, ACT)
        state = algorithm.init(jax.random.key(2), {k: jnp.float32(v) for k, v in hyperparameters(config, 10).items()})
        return jax.jit(algorithm.update)(state, batch, key)

    assert cpu._n_chunks(SMALL["batch_size"], 1 + 3 * 4) == 1  # at the default GRADIENT_ROWS
    with mock.patch.object(cpu, "GRADIENT_ROWS", 200):
        assert cpu._n_chunks(SMALL["batch_size"], 1 + 3 * 4) == 4
        fast, fast_metrics = one_update()
    with plain():
        slow, slow_metrics = one_update()
    assert jax.tree.structure(fast) == jax.tree.structure(slow)
    assert_trees_close(fast, slow, rtol=1e-4, atol=1e-5)
    assert_trees_close(fast_metrics, slow_metrics, rtol=1e-4, atol=1e-5)
