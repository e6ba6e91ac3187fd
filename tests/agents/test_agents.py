"""The agent surface: memoised agents sharing compilations, the fused chunk equal to single steps, the
numeric choices living in the state, and the algorithm-specific update rules (TD3+BC's target actor and
delay, CQL's Lagrange multiplier)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents import AgentError, Batch, hyperparameters, make_agent
from agents.presets import resolve
from agents.train import sample_batch

OBS, ACT = 5, 2
SMALL = {"hidden_dims": [32, 32], "batch_size": 64}
PRESETS = [("bc", {}), ("bc", {"bc.mode": "nll", "tanh_squash": False}), ("td3_bc", {}), ("sac", {}),
           ("cql", {"cql.n_actions": 2}),
           pytest.param("cql", {"cql.n_actions": 2, "cql.lagrange": True}, marks=pytest.mark.slow)]
CHUNK = 4  # one chunk length throughout, so tests reuse each other's compiled programs


def dataset(n=300, seed=0) -> Batch:
    keys = jax.random.split(jax.random.key(seed), 4)
    obs = jax.random.normal(keys[0], (n, OBS))
    actions = jnp.tanh(obs[:, :ACT] + 0.1 * jax.random.normal(keys[1], (n, ACT)))
    return Batch(obs, actions, jax.random.normal(keys[2], (n,)), jax.random.normal(keys[3], (n, OBS)),
                 (jnp.arange(n) % 50 == 49).astype(jnp.float32), jnp.roll(actions, -1, axis=0))


def agent_and_state(preset, overrides, total_steps=100, seed=0):
    config = resolve(preset, {**SMALL, **overrides})
    agent = make_agent(config, OBS, ACT)
    return agent, agent.init(jax.random.key(seed), hyperparameters(config, total_steps))


def assert_trees_close(a, b, rtol=2e-4, atol=2e-5):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=atol)


@pytest.mark.slow
@pytest.mark.parametrize("preset, overrides", PRESETS)
def test_train_chunk_equals_the_same_steps_one_at_a_time(preset, overrides):
    agent, state = agent_and_state(preset, overrides)
    data, key, n = dataset(), jax.random.key(7), CHUNK
    fused, fused_metrics = agent.train_chunk(state, data, key, n)
    stepped, history = state, []
    for step_key in jax.random.split(key, n):
        sample_key, update_key = jax.random.split(step_key)
        stepped, metrics = agent.update(stepped, sample_batch(data, sample_key, agent.batch_size), update_key)
        history.append(metrics)
    assert int(fused.step) == int(stepped.step) == n
    assert_trees_close(fused, stepped)
    for name, value in fused_metrics.items():
        np.testing.assert_allclose(value, np.mean([float(m[name]) for m in history]), rtol=1e-4, atol=1e-6)
    changed = [not np.allclose(a, b) for a, b in zip(jax.tree.leaves(state.policy.params),
                                                       jax.tree.leaves(fused.policy.params), strict=True)]
    assert all(changed)


def test_numeric_choices_share_one_agent_and_one_compilation():
    base = resolve("sac", SMALL)
    other = resolve("sac", {**SMALL, "policy_lr": 1e-3, "lr": 1e-3, "discount": 0.9, "tau": 0.05,
                            "policy_lr_schedule": "cosine"})
    agent = make_agent(base, OBS, ACT)
    assert make_agent(other, OBS, ACT) is agent
    assert make_agent({**other, "seed": 3, "dataset": "x"}, OBS, ACT) is agent  # extra keys are ignored
    assert make_agent(resolve("sac", {**SMALL, "layer_norm": True}), OBS, ACT) is not agent
    assert make_agent(base, OBS + 1, ACT) is not agent
    data, key = dataset(), jax.random.key(1)
    a, _ = agent.train_chunk(agent.init(key, hyperparameters(base, 100)), data, key, CHUNK)
    agent.update(a, sample_batch(data, key, 64), key)
    agent.act(a, data.observations[:3], key, True)
    traced = dict(agent.traces)
    assert traced["train_chunk"] >= 1 and traced["update"] >= 1
    b, _ = agent.train_chunk(agent.init(key, hyperparameters(other, 100)), data, key, CHUNK)
    agent.update(b, sample_batch(data, key, 64), key)
    agent.act(b, data.observations[:3], key, True)
    assert agent.traces == traced  # the second job traced nothing: it reuses every compiled program
    # the numbers really enter the program: same keys, different learning rates, different parameters
    assert not np.allclose(a.policy.params["MLP_0"]["Dense_0"]["kernel"], b.policy.params["MLP_0"]["Dense_0"]["kernel"])
    assert float(b.hp["discount"]) == pytest.approx(0.9) and b.hp["discount"].dtype == jnp.float32


def test_hyperparameters_are_the_numeric_choices_plus_total_steps():
    config = resolve("cql_plus")
    hp = hyperparameters(config, 5000)
    assert hp["total_steps"] == 5000.0 and hp["cql.alpha"] == 5.0 and hp["policy_lr"] == 1e-4
    assert "cql.n_actions" not in hp and "activation" not in hp
    assert hp["policy_lr_schedule"] == 0.0 and hyperparameters(resolve("iql"), 10)["policy_lr_schedule"] == 1.0
    with pytest.raises(AgentError):
        hyperparameters(config, 0)


def test_init_rejects_missing_or_unknown_hyperparameters():
    agent, _ = agent_and_state("td3_bc", {})
    hp = hyperparameters(resolve("td3_bc", SMALL), 10)
    with pytest.raises(AgentError, match="td3_bc.alpha"):
        agent.init(jax.random.key(0), {k: v for k, v in hp.items() if k != "td3_bc.alpha"})
    with pytest.raises(AgentError, match="cql.alpha"):
        agent.init(jax.random.key(0), {**hp, "cql.alpha": 1.0})


@pytest.mark.parametrize("preset", ["bc", "td3_bc", "sac", "cql"])
def test_act_returns_bounded_actions_and_deterministic_ignores_the_key(preset):
    agent, state = agent_and_state(preset, {"cql.n_actions": 2} if preset == "cql" else {})
    obs = 3.0 * jax.random.normal(jax.random.key(0), (16, OBS))
    actions = agent.act(state, obs, jax.random.key(1), deterministic=True)
    assert actions.shape == (16, ACT) and bool(jnp.all(jnp.abs(actions) <= 1.0))
    np.testing.assert_array_equal(actions, agent.act(state, obs, jax.random.key(2), deterministic=True))
    if preset != "td3_bc":
        sampled = agent.act(state, obs, jax.random.key(1), deterministic=False)
        assert bool(jnp.all(jnp.abs(sampled) <= 1.0)) and not np.allclose(sampled, actions)


def test_td3_bc_targets_come_from_the_target_actor():
    agent, state = agent_and_state("td3_bc", {"td3_bc.policy_noise": 0.0})
    batch, key = sample_batch(dataset(), jax.random.key(0), 64), jax.random.key(1)
    scrambled = jax.tree.map(lambda p: p + 1.0, state.policy.params)
    _, reference = agent.update(state, batch, key)
    _, online_changed = agent.update(state._replace(policy=state.policy._replace(params=scrambled)), batch, key)
    _, target_changed = agent.update(state._replace(target_policy=scrambled), batch, key)
    assert float(online_changed["critic_loss"]) == pytest.approx(float(reference["critic_loss"]), rel=1e-6)
    assert float(target_changed["critic_loss"]) != pytest.approx(float(reference["critic_loss"]), rel=1e-3)


@pytest.mark.slow
def test_td3_bc_updates_the_actor_and_targets_every_policy_delay_steps():
    agent, state = agent_and_state("td3_bc", {"td3_bc.policy_delay": 3})
    data, key = dataset(), jax.random.key(0)
    leaf = lambda tree: np.asarray(jax.tree.leaves(tree)[0])  # noqa: E731
    history = [state]
    for step_key in jax.random.split(key, 6):
        history.append(agent.update(history[-1], sample_batch(data, step_key, 64), step_key)[0])
    steps = list(zip(history, history[1:], strict=False))
    policy_moved = [not np.allclose(leaf(a.policy.params), leaf(b.policy.params)) for a, b in steps]
    target_moved = [not np.allclose(leaf(a.target_critic), leaf(b.target_critic)) for a, b in steps]
    critic_moved = [not np.allclose(leaf(a.critic.params), leaf(b.critic.params)) for a, b in steps]
    assert policy_moved == target_moved == [False, False, True, False, False, True]
    assert all(critic_moved)


@pytest.mark.slow
def test_cql_lagrange_tunes_alpha_prime_only_when_on():
    data, key = dataset(), jax.random.key(0)
    for lagrange in (False, True):
        agent, state = agent_and_state("cql", {"cql.n_actions": 2, "cql.lagrange": lagrange, "cql.target_gap": 1e3})
        new, metrics = agent.update(state, sample_batch(data, key, agent.batch_size), key)
        moved = float(new.log_alpha_prime.params) - float(state.log_alpha_prime.params)
        # the gap is far above the penalty, so dual ascent lowers the multiplier
        assert (moved < 0) if lagrange else (moved == 0)
        assert float(metrics["alpha_prime"]) == pytest.approx(float(jnp.exp(state.log_alpha_prime.params)))


def test_cql_penalty_weight_changes_the_critic_update():
    data, key = dataset(), jax.random.key(0)
    results = []
    for weight in (0.0, 5.0):
        agent, state = agent_and_state("cql", {"cql.n_actions": 2, "cql.alpha": weight})
        results.append(agent.train_chunk(state, data, key, CHUNK)[0].critic.params)
    assert not np.allclose(jax.tree.leaves(results[0])[0], jax.tree.leaves(results[1])[0])


@pytest.mark.slow
def test_the_state_is_plain_arrays_and_survives_an_orbax_round_trip(tmp_path):
    import orbax.checkpoint as ocp

    agent, state = agent_and_state("cql", {"cql.n_actions": 2})
    state, _ = agent.train_chunk(state, dataset(), jax.random.key(0), CHUNK)
    assert all(isinstance(leaf, jax.Array) for leaf in jax.tree.leaves(state))
    checkpointer = ocp.StandardCheckpointer()
    checkpointer.save(tmp_path / "state", state)
    checkpointer.wait_until_finished()
    restored = checkpointer.restore(tmp_path / "state", jax.tree.map(ocp.utils.to_shape_dtype_struct, state))
    assert type(restored) is type(state)
    assert_trees_close(restored, state, rtol=0, atol=0)
    continued, _ = agent.train_chunk(restored, dataset(), jax.random.key(1), CHUNK)
    assert int(continued.step) == 2 * CHUNK
