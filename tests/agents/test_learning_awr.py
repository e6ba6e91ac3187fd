"""CRR, CRR+, IQL (joint and non-joint) and OnestepRL, trained on the small real offline dataset
(InvertedPendulum-v5, see offline_pendulum), balance the pole clearly longer than the random policy does.
Rewards are normalised where the preset says so, as the training loop does."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from offline_pendulum import evaluate

from agents import Batch, hyperparameters, make_agent
from agents.presets import resolve

SMALL = {"hidden_dims": [64, 64], "batch_size": 256}


def train(preset, overrides, data, steps, seed=0):
    config = resolve(preset, {**SMALL, **overrides})
    agent = make_agent(config, 4, 1)
    state = agent.init(jax.random.key(seed), hyperparameters(config, steps))
    columns = dict(data.columns)
    if config["reward_norm"]:  # as the training loop does (ablate.data.Dataset.reward_scale): 1000 / return range
        columns["rewards"] = columns["rewards"] * (1000.0 / float(np.ptp(data.episode_returns)))
    batch = Batch(**{name: jnp.asarray(column) for name, column in columns.items()})
    state, metrics = agent.train_chunk(state, batch, jax.random.key(seed + 1), steps)
    assert all(bool(jnp.isfinite(value)) for value in metrics.values()), metrics
    return agent, state


@pytest.mark.slow
def test_iql_learns_to_balance_quickly(pendulum_data):
    agent, state = train("iql", {"reward_norm": False}, pendulum_data, steps=1000)
    assert evaluate(agent, state, episodes=3) > 5 * pendulum_data.random_return


@pytest.mark.slow
@pytest.mark.parametrize("preset, overrides, steps", [
    ("crr", {"crr.n_samples": 10}, 2000),
    ("crr_plus", {"crr.n_samples": 10}, 2000),
    ("iql", {}, 3000),
    ("iql_nonjoint", {}, 4000),
    ("onestep", {}, 3000),
])
def test_each_agent_beats_the_random_policy(pendulum_data, preset, overrides, steps):
    agent, state = train(preset, overrides, pendulum_data, steps)
    assert evaluate(agent, state, episodes=5) > 5 * pendulum_data.random_return
    if preset == "onestep":  # the evaluated policy is pi of the AWR phase, no longer beta
        assert not all(bool(jnp.array_equal(a, b)) for a, b in zip(
            jax.tree.leaves(state.policy.params), jax.tree.leaves(state.behaviour.params), strict=True))
