"""Helpers of the CRR / IQL / OnestepRL tests: a small random dataset, agents at a small size, stepping one
update at a time with the fused chunk's key schedule, and tree comparisons."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from agents import Batch, hyperparameters, make_agent
from agents.presets import resolve
from agents.train import sample_batch

OBS, ACT = 5, 2
SMALL = {"hidden_dims": [32, 32], "batch_size": 64}


def dataset(n=300, seed=0) -> Batch:
    keys = jax.random.split(jax.random.key(seed), 4)
    obs = jax.random.normal(keys[0], (n, OBS))
    actions = jnp.tanh(obs[:, :ACT] + 0.1 * jax.random.normal(keys[1], (n, ACT)))
    return Batch(obs, actions, jax.random.normal(keys[2], (n,)), jax.random.normal(keys[3], (n, OBS)),
                 (jnp.arange(n) % 50 == 49).astype(jnp.float32), jnp.roll(actions, -1, axis=0))


def agent_and_state(preset, overrides=None, total_steps=100, seed=0):
    config = resolve(preset, {**SMALL, **(overrides or {})})
    agent = make_agent(config, OBS, ACT)
    return agent, agent.init(jax.random.key(seed), hyperparameters(config, total_steps))


def step_by_step(agent, state, data, key, n):
    """The states after each of n single updates (the chunk's key schedule) and their metrics."""
    states, history = [state], []
    for step_key in jax.random.split(key, n):
        sample_key, update_key = jax.random.split(step_key)
        state, metrics = agent.update(state, sample_batch(data, sample_key, agent.batch_size), update_key)
        states.append(state)
        history.append(metrics)
    return states, history


def assert_chunk_equals_steps(agent, state, data, key, n):
    fused, fused_metrics = agent.train_chunk(state, data, key, n)
    states, history = step_by_step(agent, state, data, key, n)
    assert int(fused.step) == int(states[-1].step) == int(state.step) + n
    assert_trees_close(fused, states[-1])
    assert set(fused_metrics) == set(history[0])
    for name, value in fused_metrics.items():
        np.testing.assert_allclose(value, np.mean([float(m[name]) for m in history]), rtol=1e-4, atol=1e-6)
    return fused, states


def assert_trees_close(a, b, rtol=2e-4, atol=2e-5):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=atol)


def same(a, b) -> bool:
    """Bit-for-bit equal trees."""
    return all(np.array_equal(np.asarray(x), np.asarray(y))
               for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))
