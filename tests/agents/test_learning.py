"""Each agent, trained on a small real offline dataset (InvertedPendulum-v5, see offline_pendulum), balances the
pole clearly longer than the random policy does (random: ~5 steps; trained, 3 seeds: BC and TD3+BC 200 of
200, SAC 85-125, CQL 91-117; each takes ~4-12 s, CQL up to ~18 s and so marked slow)."""

import jax
import jax.numpy as jnp
import pytest
from offline_pendulum import HORIZON, evaluate

from agents import Batch, hyperparameters, make_agent
from agents.presets import resolve

SMALL = {"hidden_dims": [64, 64], "batch_size": 256}


def train(preset, overrides, data, steps, seed=0):
    config = resolve(preset, {**SMALL, **overrides})
    agent = make_agent(config, 4, 1)
    state = agent.init(jax.random.key(seed), hyperparameters(config, steps))
    batch = Batch(**{name: jnp.asarray(column) for name, column in data.columns.items()})
    state, metrics = agent.train_chunk(state, batch, jax.random.key(seed + 1), steps)
    assert all(bool(jnp.isfinite(value)) for value in metrics.values()), metrics
    return agent, state


@pytest.mark.slow
def test_bc_learns_to_balance_quickly(pendulum_data):
    assert pendulum_data.random_return < 15 and pendulum_data.episode_returns.max() == HORIZON
    agent, state = train("bc", {"policy_lr": 1e-3}, pendulum_data, steps=500)
    assert evaluate(agent, state, episodes=3) > 5 * pendulum_data.random_return


@pytest.mark.parametrize("preset, overrides, steps", [
    ("bc", {"bc.mode": "nll", "tanh_squash": False, "state_dependent_std": False}, 2000),
    ("td3_bc", {}, 3000),
    ("sac", {}, 3000),
    pytest.param("cql", {"cql.n_actions": 4}, 3000, marks=pytest.mark.slow),  # ~12-18 s
])
@pytest.mark.slow
def test_each_agent_beats_the_random_policy(pendulum_data, preset, overrides, steps):
    agent, state = train(preset, overrides, pendulum_data, steps)
    assert evaluate(agent, state, episodes=5) > 5 * pendulum_data.random_return
