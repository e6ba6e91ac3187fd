"""agents.chunks: chunked passes equal the one-piece pass (sampled Q, gradients of a mean over rows), the
chunk arithmetic, and CQL's critic update in chunks of states equal to its update in one piece."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from stepping import OBS, SMALL, agent_and_state, assert_trees_close, dataset

from agents import chunks, cql
from agents.choices import resolve
from agents.networks import critic_ensemble, net_spec
from agents.train import sample_batch


@pytest.mark.parametrize("n_critics, n_samples, max_rows", [(1, 6, 14), (2, 6, 14), (2, 5, 14), (2, 3, 1000)])
def test_sampled_q_in_chunks_equals_one_broadcast_call(n_critics, n_samples, max_rows):
    spec = net_spec(resolve("crr_plus", SMALL), "critic")
    critic = critic_ensemble(spec, n_critics)
    observations = jax.random.normal(jax.random.key(0), (7, OBS))
    actions = jax.random.uniform(jax.random.key(1), (n_samples, 7, 2), minval=-1.0, maxval=1.0)
    params = critic.init(jax.random.key(2), observations, actions[0])["params"]
    expected = critic.apply({"params": params}, observations, actions)
    got = chunks.sampled_q(critic, params, observations, actions, max_rows=max_rows)  # chunks of 2, 1, 3 samples
    assert got.shape == (n_critics, n_samples, 7)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("batch, rows_per_item, max_rows, expected", [
    (256, 31, 2560, 4),  # CQL: 64 states x 31 actions = 1,984 rows per chunk
    (256, 151, 2560, 16),  # CQL+: 16 x 151 = 2,416
    (256, 31, None, 1),  # an accelerator: one piece
    (256, 1, 2560, 1),  # fits in one piece
    (7, 31, 100, 7),  # a prime batch that does not fit: one state per chunk
    (12, 10, 45, 3),  # 4 states of 10 rows fit, 6 do not
    (4, 3000, 2560, 4),  # even one item is over the limit
])
def test_n_chunks_is_the_fewest_equal_chunks_that_fit(batch, rows_per_item, max_rows, expected):
    assert chunks.n_chunks(batch, rows_per_item, max_rows) == expected


@pytest.mark.parametrize("shape, axis", [((12, 3), 0), ((5, 12, 2), 1), ((2, 4, 12), 2)])
def test_split_rows_makes_equal_chunks_and_merge_rows_undoes_it(shape, axis):
    x = jnp.arange(np.prod(shape), dtype=jnp.float32).reshape(shape)
    pieces = chunks.split_rows(x, axis, 4)
    assert pieces.shape[0] == 4 and pieces.shape[1 + axis] == 3
    np.testing.assert_array_equal(pieces[1], jnp.take(x, jnp.arange(3, 6), axis=axis))
    np.testing.assert_array_equal(chunks.merge_rows(pieces, axis), x)


@pytest.mark.parametrize("n", [1, 3])
def test_mean_value_and_grad_over_chunks_equals_value_and_grad_of_the_whole_batch(n):
    params = {"w": jax.random.normal(jax.random.key(0), (4, 2)), "b": jnp.ones(2)}
    x, y = jax.random.normal(jax.random.key(1), (9, 4)), jax.random.normal(jax.random.key(2), (2, 9))

    def objective(params, x, y):  # a mean over rows; y has its rows on axis 1
        prediction = jnp.tanh(x @ params["w"] + params["b"]).T
        return jnp.mean(jnp.square(prediction - y)), (prediction, jnp.mean(prediction))

    (value, (prediction, mean)), grads = jax.value_and_grad(objective, has_aux=True)(params, x, y)
    (got_value, (got_prediction, got_mean)), got_grads = chunks.mean_value_and_grad(
        objective, params, (chunks.split_rows(x, 0, n), chunks.split_rows(y, 1, n)))
    np.testing.assert_allclose(got_value, value, rtol=1e-6)
    assert got_prediction.shape == (n, 2, 9 // n)
    np.testing.assert_allclose(chunks.merge_rows(got_prediction, 1), prediction, rtol=1e-6)
    np.testing.assert_allclose(jnp.mean(got_mean), mean, rtol=1e-5)
    assert_trees_close(got_grads, grads, rtol=1e-5, atol=1e-6)


def test_cql_update_in_chunks_of_states_equals_the_update_in_one_piece():
    """64 states x (1 + 3 x 3) actions in chunks of 160 rows: 4 chunks of 16 states; with the Lagrange
    multiplier, whose update reads the penalty."""
    agent, state = agent_and_state("cql", {"cql.n_actions": 3, "cql.lagrange": True})
    algorithm = cql.build(agent.static, OBS, 2)
    batch, key = sample_batch(dataset(), jax.random.key(0), agent.batch_size), jax.random.key(1)
    assert chunks.n_chunks(agent.batch_size, 10, 160) == 4
    whole, whole_metrics = jax.jit(lambda s, b, k: algorithm.update(s, b, k, max_rows=None))(state, batch, key)
    chunked, chunked_metrics = jax.jit(lambda s, b, k: algorithm.update(s, b, k, max_rows=160))(state, batch, key)
    assert_trees_close(chunked, whole)
    assert not np.allclose(chunked.critic.params["MLP_0"]["Dense_0"]["kernel"],
                           state.critic.params["MLP_0"]["Dense_0"]["kernel"])
    for name, value in whole_metrics.items():
        np.testing.assert_allclose(chunked_metrics[name], value, rtol=1e-5, atol=1e-6, err_msg=name)
