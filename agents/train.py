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
import jax.numpy as jnp
from jax import lax

from agents.types import Batch, Phases


def sample_batch(data: Batch, key: jax.Array, batch_size: int) -> Batch:
    """batch_size transitions drawn uniformly with replacement from the whole dataset."""
    indices = jax.random.randint(key, (batch_size,), 0, data.observations.shape[0])
    return jax.tree.map(lambda column: column[indices], data)


def sample_stacked(data: Batch, dataset: jax.Array, size: jax.Array, key: jax.Array, batch_size: int) -> Batch:
    """`sample_batch` from dataset `dataset` of several stacked on a leading axis (padded to one length) that
    holds `size` rows: the same key draws the same rows as `sample_batch` on that dataset alone."""
    indices = jax.random.randint(key, (batch_size,), 0, size)
    return jax.tree.map(lambda column: column[dataset, indices], data)


def one_step(update: Callable, sample: Callable, data: Any, batch_size: int) -> Callable:
    """step(state, step_key) -> (state, metrics): one step of the key schedule above."""

    def step(state: Any, step_key: jax.Array):
        sample_key, update_key = jax.random.split(step_key)
        return update(state, sample(data, sample_key, batch_size), update_key)

    return step


def make_train_chunk(update: Callable, batch_size: int, sample: Callable = sample_batch) -> Callable:
    """train_chunk(state, data, key, n_steps) -> (state, metrics averaged over the n steps); each step's
    batch is sample(data, key, batch_size)."""

    def train_chunk(state: Any, data: Any, key: jax.Array, n_steps: int):
        step = one_step(update, sample, data, batch_size)
        state, metrics = lax.scan(step, state, jax.random.split(key, n_steps))
        return state, jax.tree.map(lambda m: m.mean(axis=0), metrics)

    return train_chunk


def make_packed_chunk(update: Callable, batch_size: int, sample: Callable) -> Callable:
    """packed_chunk(states, data, members, keys, n_steps) -> (states, metrics): `make_train_chunk`'s chunk
    for each of K stacked members in one program, member k equal to its own chunk with key keys[k].
    sample(data, member, key, batch_size) draws a member's batch; `members` (arrays with a leading axis K)
    holds what it reads of each member (e.g. which stacked dataset).

    The scan over steps runs outside the vmap over members, so that a `Phases` update can choose its phase
    once for the pack: under vmap, a switch on the members' (batched) step counters runs every phase at every
    step and selects. When all members are in one phase (members that start together stay in lockstep), that
    phase alone runs; otherwise each member's is selected, as under a plain vmap.
    """

    def packed_chunk(states: Any, data: Any, members: Any, keys: jax.Array, n_steps: int):
        def vmapped(one_update: Callable) -> Callable:
            def member_step(state, member, step_key):
                def member_sample(data, key, batch_size):
                    return sample(data, member, key, batch_size)

                return one_step(one_update, member_sample, data, batch_size)(state, step_key)

            return jax.vmap(member_step)

        def step(states, step_keys):
            if not isinstance(update, Phases):
                return vmapped(update)(states, members, step_keys)
            phase = jax.vmap(update.of)(states.hp, states.step)
            one_phase = [lambda s, k, u=u: vmapped(u)(s, members, k) for u in update.updates]
            return lax.cond(jnp.all(phase == phase[0]),
                            lambda s, k: lax.switch(phase[0], one_phase, s, k),
                            lambda s, k: vmapped(update)(s, members, k),
                            states, step_keys)

        step_keys = jax.vmap(lambda key: jax.random.split(key, n_steps))(keys)  # (K, n_steps)
        states, metrics = lax.scan(step, states, jnp.swapaxes(step_keys, 0, 1))
        return states, jax.tree.map(lambda m: m.mean(axis=0), metrics)

    return packed_chunk
