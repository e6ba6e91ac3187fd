"""agents.cpu: the CPU backend's speed work computes what the plain flax build computes, from the same
parameter trees, and is switched on by the backend alone."""

from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from stepping import ACT, OBS, SMALL, assert_trees_close, dataset

from agents import cpu, cql, crr, hyperparameters
from agents.networks import Critic, NetSpec, critic_ensemble, net_spec
from agents.presets import resolve
from agents.train import sample_batch


def plain():
    """The plain flax build, as on a GPU or TPU."""
    return mock.patch.object(cpu, "enabled", lambda: False)


def test_the_switch_is_the_default_backend_and_features_first_is_cqls_alone():
    assert cpu.enabled() == (jax.default_backend() == "cpu")
    on_cpu = jax.default_backend() == "cpu"
    for preset in ("sac", "cql", "cql_plus", "crr_plus", "iql", "onestep", "td3_bc"):
        config = resolve(preset)
        assert net_spec(config, "critic").features_first == (on_cpu and config["algo"] == "cql"), preset
        assert not net_spec(config, "policy").features_first
        with plain():
            assert not net_spec(config, "critic").features_first


@pytest.mark.parametrize(("activation", "layer_norm"), [("relu", False), ("elu", True)])
def test_a_critic_has_the_plain_parameters_values_and_gradients(activation, layer_norm):
    """States broadcast over sampled actions; gradients with respect to the parameters (the critics') and to
    the actions (the actor's)."""
    obs, act = jax.random.normal(jax.random.key(0), (5, OBS)), jax.random.uniform(jax.random.key(1), (3, 5, ACT))

    def value_and_grads(features_first):
        critic = critic_ensemble(NetSpec((32, 32), activation, layer_norm, "lecun", features_first), 2)
        params = critic.init(jax.random.key(2), obs, act[0])["params"]
        loss = lambda p, a: jnp.sum(jnp.sin(critic.apply({"params": p}, obs, a)))  # noqa: E731
        return params, jax.value_and_grad(loss, argnums=(0, 1))(params, act)

    params, (value, grads) = value_and_grads(True)
    plain_params, (plain_value, plain_grads) = value_and_grads(False)
    assert jax.tree.structure(params) == jax.tree.structure(plain_params)
    assert_trees_close(params, plain_params, rtol=0, atol=0)  # the same initialisation
    np.testing.assert_allclose(value, plain_value, rtol=1e-5)
    assert_trees_close(grads, plain_grads, rtol=1e-4, atol=1e-6)


def test_a_features_first_critic_runs_agents_cpus_products_and_a_plain_one_flaxs():
    obs = jnp.ones((4, OBS))

    def has_custom_gradients(features_first):
        critic = Critic(NetSpec((16,), "relu", False, "lecun", features_first))
        params = critic.init(jax.random.key(0), obs)
        return "custom_vjp_call" in str(jax.make_jaxpr(lambda p: critic.apply(p, obs))(params))

    assert has_custom_gradients(True) and not has_custom_gradients(False)


def test_chunks_are_equal_and_hold_at_most_gradient_rows():
    assert cpu._n_chunks(256, 31, cpu.GRADIENT_ROWS) == 4  # CQL: 1 + 3 x 10 actions per state, 1,984 rows
    assert cpu._n_chunks(256, 151, cpu.GRADIENT_ROWS) == 16  # CQL+: 1 + 3 x 50, 2,416 rows a chunk
    assert cpu._n_chunks(50, 256, cpu.FORWARD_ROWS) == 10  # CRR: 50 samples x 256 states, 5 samples a chunk
    assert cpu._n_chunks(6, 1000, 2560) == 3  # 2,000 rows a chunk
    assert cpu._n_chunks(6, 3000, 2560) == 6  # one item a chunk when even that is too many rows


def test_sampled_q_in_chunks_is_the_plain_pass():
    config = resolve("crr_plus", SMALL)
    critic = critic_ensemble(net_spec(config, "critic"), 2)
    obs, act = jax.random.normal(jax.random.key(0), (64, OBS)), jax.random.uniform(jax.random.key(1), (12, 64, ACT))
    params = critic.init(jax.random.key(2), obs, act[0])["params"]
    with mock.patch.object(cpu, "FORWARD_ROWS", 256):  # 4 samples x 64 states a chunk: 3 chunks
        assert cpu._n_chunks(12, 64, cpu.FORWARD_ROWS) == 3
        chunked = cpu.sampled_q(critic, params, obs, act)
    np.testing.assert_allclose(chunked, critic.apply({"params": params}, obs, act), rtol=1e-5, atol=1e-6)
    assert chunked.shape == (2, 12, 64) and crr.sampled_q is cpu.sampled_q


def test_elu_matches_flax_and_its_gradient():
    x = jnp.linspace(-6.0, 3.0, 1001)
    np.testing.assert_allclose(cpu.elu(x), jax.nn.elu(x), atol=1e-7)
    np.testing.assert_allclose(jax.vmap(jax.grad(cpu.elu))(x), jax.vmap(jax.grad(jax.nn.elu))(x), atol=1e-6)


@pytest.mark.slow
def test_a_cql_update_is_the_same_either_way():
    """CQL, whose critics run over (1 + 3n) x B rows, features first and (with chunks of at most 208 rows:
    4 of 16 states) chunked: one update from the same state gives the same state and metrics."""
    config = resolve("cql_plus", {**SMALL, "cql.n_actions": 4})
    batch, key = sample_batch(dataset(), jax.random.key(0), SMALL["batch_size"]), jax.random.key(1)

    def one_update():
        algorithm = cql.build(config, OBS, ACT)
        state = algorithm.init(jax.random.key(2), {k: jnp.float32(v) for k, v in hyperparameters(config, 10).items()})
        return jax.jit(algorithm.update)(state, batch, key)

    assert cpu._n_chunks(SMALL["batch_size"], 1 + 3 * 4, cpu.GRADIENT_ROWS) == 1
    with mock.patch.object(cpu, "GRADIENT_ROWS", 208):
        assert cpu._n_chunks(SMALL["batch_size"], 1 + 3 * 4, cpu.GRADIENT_ROWS) == 4
        fast, fast_metrics = one_update()
    with plain():
        slow, slow_metrics = one_update()
    assert jax.tree.structure(fast) == jax.tree.structure(slow)
    assert_trees_close(fast, slow, rtol=1e-4, atol=1e-5)
    assert_trees_close(fast_metrics, slow_metrics, rtol=1e-4, atol=1e-5)
