"""CRR and CRR+: advantages and weights by hand (mean / max, exp / binary, with and without AN), double-Q,
targets from the target policy, the actor loss recomputed from the networks, fused == stepped."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from stepping import agent_and_state, assert_chunk_equals_steps, dataset

from agents import crr
from agents.networks import critic_ensemble, gaussian_policy, net_spec
from agents.train import sample_batch

CHUNK = 4
N_SAMPLES = 64


def test_advantage_baselines_are_the_mean_or_max_of_the_sampled_q():
    q_data = jnp.array([1.0, 2.0])
    q_sampled = jnp.array([[0.0, 3.0], [2.0, 1.0], [1.0, 1.0]])  # [N = 3, B = 2]
    np.testing.assert_allclose(crr.advantages(q_data, q_sampled, "mean"), [0.0, 2.0 - 5.0 / 3.0], rtol=1e-6)
    np.testing.assert_allclose(crr.advantages(q_data, q_sampled, "max"), [-1.0, -1.0])


def test_exp_weights_are_exp_of_a_over_beta_clipped():
    adv = jnp.array([1.0, -0.5, 3.0, 0.0])
    got = crr.policy_weights(adv, beta=1.0, weight_clip=20.0, kind="exp", normalise=False)
    np.testing.assert_allclose(got, [math.e, math.exp(-0.5), 20.0, 1.0], rtol=1e-6)  # e^3 = 20.09 -> 20
    got = crr.policy_weights(adv, beta=2.0, weight_clip=20.0, kind="exp", normalise=False)
    np.testing.assert_allclose(got, [math.exp(0.5), math.exp(-0.25), math.exp(1.5), 1.0], rtol=1e-6)


def test_advantage_normalisation_makes_exp_weights_a_batch_softmax_of_mean_one():
    adv = jnp.array([1.0, -0.5, 3.0, 0.0])
    exps = np.exp(np.asarray(adv) / 2.0)
    expected = 4 * exps / exps.sum()
    got = crr.policy_weights(adv, beta=2.0, weight_clip=20.0, kind="exp", normalise=True)
    np.testing.assert_allclose(got, expected, rtol=1e-6)
    assert float(jnp.mean(got)) == pytest.approx(1.0)
    # the normalisation replaces the clip, is blind to a shift of every advantage, and stays finite
    np.testing.assert_allclose(crr.policy_weights(adv, 2.0, 0.01, "exp", True), expected, rtol=1e-6)
    np.testing.assert_allclose(crr.policy_weights(adv + 1000.0, 2.0, 20.0, "exp", True), expected, rtol=1e-5)


def test_binary_weights_are_the_indicator_of_a_positive_advantage():
    adv = jnp.array([0.3, -2.0, 5.0, 0.0])
    np.testing.assert_array_equal(crr.policy_weights(adv, 1.0, 20.0, "binary", False), [1.0, 0.0, 1.0, 0.0])
    np.testing.assert_array_equal(crr.policy_weights(adv, 1.0, 20.0, "binary", True), [2.0, 0.0, 2.0, 0.0])
    none_positive = crr.policy_weights(-jnp.ones(4), 1.0, 20.0, "binary", True)
    np.testing.assert_array_equal(none_positive, np.zeros(4))


@pytest.mark.parametrize("preset, n_critics, layer_norm", [("crr", 1, False), ("crr_plus", 2, True)])
def test_presets_set_the_critics_and_layer_norm(preset, n_critics, layer_norm):
    _, state = agent_and_state(preset)
    kernel = state.critic.params["MLP_0"]["Dense_0"]["kernel"]
    assert kernel.shape[0] == n_critics
    assert ("LayerNorm_0" in state.critic.params["MLP_0"]) == layer_norm
    assert ("LayerNorm_0" in state.policy.params["MLP_0"]) == layer_norm
    assert float(state.hp["policy_lr"]) == pytest.approx(1e-4)


@pytest.mark.parametrize("overrides", [
    {},
    {"crr.adv": "max", "crr.adv_norm": True},
    {"crr.weight": "binary", "crr.double_q": False},
])
def test_the_actor_loss_is_the_weighted_likelihood_with_advantages_from_the_min_critic(overrides):
    """The update's actor loss, recomputed from the networks: A = min_i Q_i(s, a) - baseline over n_samples
    actions of pi(.|s) (evaluated in chunks by the update), weights per the choices, -mean f log pi(a|s)."""
    agent, state = agent_and_state("crr_plus", {"crr.n_samples": N_SAMPLES, **overrides})
    config = agent.static
    policy, critic = gaussian_policy(config, 2), critic_ensemble(net_spec(config, "critic"), 2 if config["crr.double_q"] else 1)
    batch, key = sample_batch(dataset(), jax.random.key(0), agent.batch_size), jax.random.key(1)
    _, metrics = agent.update(state, batch, key)

    _, sample_key = jax.random.split(key)
    pi = policy.apply({"params": state.policy.params}, batch.observations)
    sampled = pi.sample(sample_key, (N_SAMPLES,))
    q_data = critic.apply({"params": state.critic.params}, batch.observations, batch.actions).min(axis=0)
    q_sampled = np.asarray(critic.apply({"params": state.critic.params}, batch.observations, sampled).min(axis=0))
    baseline = q_sampled.max(axis=0) if config["crr.adv"] == "max" else q_sampled.mean(axis=0)
    adv = np.asarray(q_data) - baseline
    if config["crr.weight"] == "binary":
        weights = (adv > 0).astype(np.float64)
    elif config["crr.adv_norm"]:
        weights = len(adv) * np.exp(adv - adv.max()) / np.exp(adv - adv.max()).sum()
    else:
        weights = np.minimum(np.exp(adv / 1.0), 20.0)
    expected = -np.mean(weights * np.asarray(pi.log_prob(batch.actions)))
    np.testing.assert_allclose(float(metrics["actor_loss"]), expected, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(float(metrics["q"]), float(q_data.mean()), rtol=1e-5, atol=1e-6)


def test_td_targets_come_from_the_target_policy_and_critics():
    agent, state = agent_and_state("crr_plus")
    batch, key = sample_batch(dataset(), jax.random.key(0), agent.batch_size), jax.random.key(1)
    scrambled = jax.tree.map(lambda p: p + 0.5, state.policy.params)
    _, reference = agent.update(state, batch, key)
    _, online_changed = agent.update(state._replace(policy=state.policy._replace(params=scrambled)), batch, key)
    _, target_changed = agent.update(state._replace(target_policy=scrambled), batch, key)
    _, target_critic_changed = agent.update(
        state._replace(target_critic=jax.tree.map(lambda p: p + 0.5, state.target_critic)), batch, key)
    assert float(online_changed["critic_loss"]) == pytest.approx(float(reference["critic_loss"]), rel=1e-6)
    assert float(target_changed["critic_loss"]) != pytest.approx(float(reference["critic_loss"]), rel=1e-3)
    assert float(target_critic_changed["critic_loss"]) != pytest.approx(float(reference["critic_loss"]), rel=1e-3)


@pytest.mark.parametrize("preset", ["crr", "crr_plus"])
def test_train_chunk_equals_the_same_steps_one_at_a_time(preset):
    agent, state = agent_and_state(preset)
    fused, _ = assert_chunk_equals_steps(agent, state, dataset(), jax.random.key(7), CHUNK)
    for before, after in [(state.policy.params, fused.policy.params), (state.critic.params, fused.critic.params),
                          (state.target_policy, fused.target_policy), (state.target_critic, fused.target_critic)]:
        moved = [not np.array_equal(a, b) for a, b in zip(jax.tree.leaves(before), jax.tree.leaves(after), strict=True)]
        assert all(moved)
