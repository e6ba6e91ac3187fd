"""The fused training loop: n gradient steps inside one jit, batches sampled on device.

Key schedule (so one step at a time can reproduce a chunk exactly): the chunk key is split into n_steps
step keys; step key k gives `sample_key, update_key = jax.random.split(k)`; the batch is
`sample_batch(data, sample_key, batch_size)` (or the algorithm's own sampler: MuZero's
sub-trajectories) and the step is `update(state, batch, update_key)`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
from jax import lax

from agents.types import Batch


def sample_batch(data: Batch, key: jax.Array, batch_size: int) -> Batch:
    """batch_size transitions drawn uniformly with replacement from the whole dataset."""
    indices = jax.random.randint(key, (batch_size,), 0, data.observations.shape[0])
    return jax.tree.map(lambda column: column[indices], data)


def sample_stacked(data: Batch, dataset: jax.Array, size: jax.Array, key: jax.Array, batch_size: int) -> Batch:
    """`sample_batch` from dataset `dataset` of several stacked on a leading axis (padded to one length) that
    holds `size` rows: the same key draws the same rows as `sample_batch` on that dataset alone."""
    indices = jax.random.randint(key, (batch_size,), 0, size)
    return jax.tree.map(lambda column: column[dataset, indices], data)


def make_train_chunk(update: Callable, batch_size: int, sample: Callable = sample_batch) -> Callable:
    """train_chunk(state, data, key, n_steps) -> (state, metrics averaged over the n steps); each step's
    batch is sample(data, key, batch_size)."""

    def train_chunk(state: Any, data: Any, key: jax.Array, n_steps: int):
        def step(state, step_key):
            sample_key, update_key = jax.random.split(step_key)
            return update(state, sample(data, sample_key, batch_size), update_key)

        state, metrics = lax.scan(step, state, jax.random.split(key, n_steps))
        return state, jax.tree.map(lambda m: m.mean(axis=0), metrics)

    return train_chunk
