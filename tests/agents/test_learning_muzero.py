"""MuZero Unplugged, trained on the small real offline dataset (InvertedPendulum-v5, see offline_pendulum: a
replay-style mixture of a noisy controller, the controller with random actions, and a random policy), acts by
search and balances the pole clearly longer than the random policy does, and acting by search scores at least
as well as acting by the policy alone (random: ~5 steps; the preset, 3000 steps, seeds 0, 1, 2: by search 27,
43, 108, by the policy 22, 47, 39; the search before muzero.completion existed: 23, 29, 20). Over 32 seeds and
against the same search through mctx: muzero_learning_check.py, docs/PERFORMANCE.md."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from offline_pendulum import evaluate

from agents import Batch, Episodes, hyperparameters, make_agent
from agents.presets import resolve


def pendulum_episodes(data) -> Episodes:
    """The pendulum transitions with their episode ends (a terminal, or the next row starting elsewhere)."""
    columns = data.columns
    n = len(columns["rewards"])
    ends_here = columns["terminals"] > 0.5
    ends_here[:-1] |= np.any(columns["next_observations"][:-1] != columns["observations"][1:], axis=1)
    ends_here[-1] = True
    last_rows = np.flatnonzero(ends_here)
    episode_ends = last_rows[np.searchsorted(last_rows, np.arange(n))] + 1
    batch = Batch(**{name: jnp.asarray(column) for name, column in columns.items()})
    return Episodes(batch, jnp.asarray(episode_ends, jnp.int32))


SMALL = {"hidden_dims": [64, 64], "batch_size": 64, "muzero.n_samples": 8, "muzero.simulations": 8, "muzero.unroll": 3,
         "muzero.td_steps": 5, "muzero.support": 20, "lr": 1e-3}
STEPS = 3000
SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def trained(pendulum_data):
    """(agent acting by search, the same agent acting by its policy, [state trained from each seed])."""
    config = resolve("muzero", SMALL)
    agent = make_agent(config, 4, 1)
    by_policy = make_agent(resolve("muzero", {**SMALL, "muzero.act": "policy"}), 4, 1)
    states = []
    for seed in SEEDS:
        state = agent.init(jax.random.key(seed), hyperparameters(config, STEPS))
        state, metrics = agent.train_chunk(state, pendulum_episodes(pendulum_data), jax.random.key(seed + 1), STEPS)
        assert all(bool(jnp.isfinite(value)) for value in metrics.values()), metrics
        states.append(state)
    return agent, by_policy, states


@pytest.mark.slow  # ~1-2 minutes per seed on one core
def test_muzero_beats_the_random_policy(trained, pendulum_data):
    agent, _, states = trained
    assert evaluate(agent, states[0], episodes=5) > 5 * pendulum_data.random_return


@pytest.mark.slow  # shares the trained states above
def test_acting_by_search_scores_at_least_as_well_as_acting_by_the_policy(trained):
    agent, by_policy, states = trained
    by_search = [evaluate(agent, state, episodes=5) for state in states]
    alone = [evaluate(by_policy, state, episodes=5) for state in states]
    assert np.mean(by_search) >= np.mean(alone), (by_search, alone)
