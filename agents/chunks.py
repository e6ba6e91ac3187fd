"""Big critic passes in pieces small enough that their activations stay in one CPU core's cache.

XLA's CPU backend runs each layer of a pass as its own kernels over the whole array (the matmul, then the
bias and activation, then their gradients); for thousands of rows the arrays (16-80 MB for a twin
256-256 critic) leave the caches between kernels. In pieces of ~2,000 rows under a lax.scan they stay
there. Measured here (one pinned core, paired A/B of the whole update): CRR's forward-only sampled Q
33 ms in chunks against 62-80 ms in one piece; CQL's critic gradient over 256 states x 31 actions 9%
faster in 4 chunks of states, CQL+'s (x 151 actions) 7% faster in 16.

On an accelerator one kernel per layer is best: `chunk_rows` is None there. XLA's cost analysis counts a
loop's body once, so agents that chunk hand their one-piece update to `Algorithm.branches` for FLOP counts.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

FORWARD_ROWS = 2048  # rows of one piece of a forward-only pass (CRR's and OnestepRL's sampled actions)
GRADIENT_ROWS = 2560  # rows of one piece of a pass with its gradient (CQL's penalty actions)


def chunk_rows(max_rows: int = FORWARD_ROWS) -> int | None:
    """max_rows on XLA's CPU backend; None (one piece: one kernel per layer) on an accelerator."""
    return max_rows if jax.default_backend() == "cpu" else None


def sampled_q(critic, params: Any, observations: jax.Array, actions: jax.Array,
              max_rows: int | None = FORWARD_ROWS) -> jax.Array:
    """critic.apply(params, observations, actions) for N actions [N, B, A] sampled at states [B, obs]
    -> [..., N, B], evaluated in chunks of the N axis (lax.map) of at most `max_rows` rows (at least one
    sample per chunk; None: one piece)."""
    k = n_chunks(actions.shape[0], actions.shape[1], max_rows)
    if k == 1:
        return critic.apply({"params": params}, observations, actions)
    q = jax.lax.map(lambda chunk: critic.apply({"params": params}, observations, chunk),
                    split_rows(actions, 0, k))  # [k, ..., N / k, B]
    return merge_rows(q, q.ndim - 3)


def n_chunks(batch: int, rows_per_item: int, max_rows: int | None) -> int:
    """The fewest equal chunks of `batch` items whose rows (rows_per_item each) fit in max_rows; one item
    per chunk when even that does not fit; 1 for max_rows None."""
    if max_rows is None:
        return 1
    return min(k for k in range(1, batch + 1) if batch % k == 0 and (batch // k * rows_per_item <= max_rows
                                                                     or k == batch))


def split_rows(x: jax.Array, axis: int, n: int) -> jax.Array:
    """[..., B, ...] (B on `axis`) -> [n, ..., B / n, ...]: n equal chunks on a new leading axis."""
    x = x.reshape(x.shape[:axis] + (n, x.shape[axis] // n) + x.shape[axis + 1:])
    return jnp.moveaxis(x, axis, 0)


def merge_rows(x: jax.Array, axis: int) -> jax.Array:
    """The inverse of split_rows: [n, ..., B / n, ...] -> [..., B, ...], `axis` counted in the chunk's shape."""
    x = jnp.moveaxis(x, 0, axis)
    return x.reshape(x.shape[:axis] + (-1,) + x.shape[axis + 2:])


def mean_value_and_grad(objective: Callable, params: Any, chunks: tuple[jax.Array, ...]):
    """((mean value, aux stacked over chunks), mean gradient) of objective(params, *chunk) -> (value, aux)
    over the chunks (arrays with a leading chunk axis, from split_rows), one chunk at a time (lax.scan).

    For an objective that is a mean over rows, each row's term depending on that row alone, the means
    over equal chunks are exactly jax.value_and_grad(objective, has_aux=True) of the whole batch.
    """
    value_and_grad = jax.value_and_grad(objective, has_aux=True)
    n = chunks[0].shape[0]
    if n == 1:
        (value, aux), grads = value_and_grad(params, *(chunk[0] for chunk in chunks))
        return (value, jax.tree.map(lambda leaf: leaf[None], aux)), grads

    def accumulate(totals, chunk):
        (value, aux), grads = value_and_grad(params, *chunk)
        return jax.tree.map(jnp.add, totals, (value, grads)), aux

    zeros = (jnp.zeros(()), jax.tree.map(jnp.zeros_like, params))
    (value, grads), aux = jax.lax.scan(accumulate, zeros, chunks)
    return (value / n, aux), jax.tree.map(lambda total: total / n, grads)
