"""K jobs that share the static choices train as one vmapped program, and each member is exactly the job
it stands for: same init from its key and numbers, same chunk from its key."""

import jax
import numpy as np
import pytest
from test_agents import OBS, SMALL, assert_trees_close, dataset

from agents import AgentError, hyperparameters, make_agent
from agents.presets import resolve


@pytest.mark.parametrize("preset, numbers", [
    ("td3_bc", [{"td3_bc.alpha": 2.5}, {"td3_bc.alpha": 1.0}, {"td3_bc.alpha": 5.0}]),
    ("iql", [{"iql.expectile": 0.7}, {"iql.expectile": 0.9}, {"iql.expectile": 0.7}]),
])
def test_each_member_of_a_vmapped_chunk_equals_its_job_trained_alone(preset, numbers):
    configs = [resolve(preset, {**SMALL, **n}) for n in numbers]
    agent = make_agent(configs[0], OBS, 2)
    assert all(make_agent(c, OBS, 2) is agent for c in configs)  # numbers only: one agent
    hps = [hyperparameters(c, 100) for c in configs]
    init_keys = jax.random.split(jax.random.key(0), len(configs))
    chunk_keys = jax.random.split(jax.random.key(1), len(configs))
    data = dataset()
    states = agent.init_many(init_keys, hps)
    trained, metrics = agent.train_chunk_many(states, data, chunk_keys, 4)
    assert jax.tree.leaves(metrics)[0].shape == (len(configs),)
    for k, hp in enumerate(hps):
        alone = agent.init(init_keys[k], hp)
        assert_trees_close(jax.tree.map(lambda leaf, k=k: leaf[k], states), alone, rtol=1e-6, atol=0)
        alone, alone_metrics = agent.train_chunk(alone, data, chunk_keys[k], 4)
        assert_trees_close(jax.tree.map(lambda leaf, k=k: leaf[k], trained), alone)
        for name, value in alone_metrics.items():
            np.testing.assert_allclose(metrics[name][k], value, rtol=2e-4, atol=2e-5)
    # members with different keys really are different jobs
    first, second = (jax.tree.leaves(trained.policy.params)[0][k] for k in (0, 2))
    assert not np.allclose(first, second)


def test_members_on_stacked_datasets_of_different_sizes_each_equal_their_job_on_its_own_dataset():
    config = resolve("iql", SMALL)
    agent = make_agent(config, OBS, 2)
    hp = hyperparameters(config, 100)
    small, large = dataset(n=120, seed=1), dataset(n=300, seed=2)
    stacked = jax.tree.map(lambda a, b: jax.numpy.stack([jax.numpy.pad(a, [(0, 300 - 120)] + [(0, 0)] * (a.ndim - 1)),
                                                         b]), small, large)
    sources, own = [1, 0, 1], [large, small, large]
    init_keys = jax.random.split(jax.random.key(0), 3)
    chunk_keys = jax.random.split(jax.random.key(1), 3)
    states = agent.init_many(init_keys, [hp] * 3)
    trained, _ = agent.train_chunk_stacked(states, stacked, sources, [len(d.rewards) for d in own], chunk_keys, 4)
    for k in range(3):
        alone, _ = agent.train_chunk(agent.init(init_keys[k], hp), own[k], chunk_keys[k], 4)
        assert_trees_close(jax.tree.map(lambda leaf, k=k: leaf[k], trained), alone)
    # the padding is never drawn: a member on the small dataset trains the same with garbage past its rows
    poisoned = stacked._replace(rewards=stacked.rewards.at[0, 120:].set(jax.numpy.nan))
    again, _ = agent.train_chunk_stacked(states, poisoned, sources, [300, 120, 300], chunk_keys, 4)
    assert_trees_close(again, trained, rtol=0, atol=0)


def test_init_many_checks_every_member_and_the_key_count():
    config = resolve("bc", SMALL)
    agent = make_agent(config, OBS, 2)
    hp = hyperparameters(config, 10)
    with pytest.raises(AgentError, match="2 keys for 1"):
        agent.init_many(jax.random.split(jax.random.key(0), 2), [hp])
    with pytest.raises(AgentError, match="missing"):
        agent.init_many(jax.random.split(jax.random.key(0), 2), [hp, {"total_steps": 10.0}])


@pytest.mark.parametrize("preset, steps", [
    ("td3_bc", [0, 1, 0]),  # the delayed actor: members at other parities are in other phases
    ("td3_bc", [1, 1, 1]),  # all in one phase: the pack runs that phase alone
    ("iql_nonjoint", [48, 50, 52]),  # across the critics -> policy boundary of a 100-step run
])
def test_members_in_different_phases_each_equal_their_job_alone(preset, steps):
    """A Phases update chooses one phase for the pack when all members share it, else each member's own."""
    config = resolve(preset, SMALL)
    agent = make_agent(config, OBS, 2)
    hp = hyperparameters(config, 100)
    init_keys = jax.random.split(jax.random.key(0), len(steps))
    chunk_keys = jax.random.split(jax.random.key(1), len(steps))
    data = dataset()
    states = agent.init_many(init_keys, [hp] * len(steps))
    states = states._replace(step=jax.numpy.asarray(steps, states.step.dtype))
    trained, _ = agent.train_chunk_many(states, data, chunk_keys, 5)
    for k, step in enumerate(steps):
        alone = agent.init(init_keys[k], hp)
        alone, _ = agent.train_chunk(alone._replace(step=jax.numpy.asarray(step, alone.step.dtype)), data,
                                     chunk_keys[k], 5)
        assert_trees_close(jax.tree.map(lambda leaf, k=k: leaf[k], trained), alone)
