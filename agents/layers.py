"""The layers of every MLP in either of two layouts of the activations: Dense for both, LayerNorm for
features first (rows first uses flax's nn.LayerNorm).

Rows first ([...rows, features], flax's) is the fastest layout on XLA's CPU backend for a forward pass alone.
Features first ([features, ...rows]) is the fastest where gradients flow back through many rows: each weight
gradient is then a product of two row-contiguous matrices, which runs at ~84-88 GFLOP/s on one core here
against ~64 for the rows-first x^T g (256 x 7,936 x 256). Measured on the whole update (paired A/B on one
core): CQL (31 x 256 rows through the twin critics, forward and backward) 16% faster features first, CQL+
18%; with features first everywhere CRR (sampled actions' Q, forward only) was 6% slower and the other
agents within noise. Parameters are the same in both layouts (flax's Dense and LayerNorm trees), so one
network can be applied either way.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Callable

import flax.linen as nn
import jax
import jax.numpy as jnp


class Dense(nn.Module):
    """concat(inputs) @ kernel + bias, with one kernel of sum(input widths) x features (flax's parameters).

    Inputs' row axes broadcast against each other, leading ones added. When they differ (B states, N
    sampled actions for each: [B, obs] with [N, B, act]) each input meets its own rows of the kernel, so a
    state's projection is computed once, not once per action, then spread over the actions.
    """

    features: int
    kernel_init: Callable
    features_first: bool = False
    rows_first_inputs: bool = False  # with features_first: inputs [...rows, width], output features first

    @nn.compact
    def __call__(self, *inputs: jnp.ndarray) -> jnp.ndarray:
        rows_in = self.rows_first_inputs or not self.features_first
        in_axis, out_axis = -1 if rows_in else 0, 0 if self.features_first else -1
        widths = [x.shape[in_axis] for x in inputs]
        kernel = self.param("kernel", self.kernel_init, (sum(widths), self.features))
        bias = self.param("bias", nn.initializers.zeros, (self.features,))
        if not self.features_first:
            project, spread = _project_rows_first, broadcast_leading
        else:
            project = _project_rows_in if rows_in else _project_features_first
            spread = _spread_features_first
        rows_of = (lambda s: s[:-1]) if rows_in else (lambda s: s[1:])
        same_rows = len({rows_of(x.shape) for x in inputs}) == 1
        if same_rows and len(inputs) > 1 and not self.features_first:
            out = _project_rows_first_concatenated(kernel, inputs)
        elif same_rows:
            out = project(kernel, jnp.concatenate(inputs, axis=in_axis))
        else:
            starts = [0, *itertools.accumulate(widths)]
            projections = [project(kernel[start:stop], x)
                           for x, start, stop in zip(inputs, starts, starts[1:], strict=False)]
            rows = jnp.broadcast_shapes(*(rows_of(x.shape) for x in inputs))
            shape = (self.features, *rows) if self.features_first else (*rows, self.features)
            out = sum(spread(p, shape) for p in projections)
        return out + along(bias, out_axis, out.ndim)


class FeaturesFirstLayerNorm(nn.Module):
    """flax's nn.LayerNorm (same parameters, eps, values) over the first axis of features-first activations.
    The variance is the mean squared deviation (two passes), which XLA's CPU backend runs faster there
    than flax's max(0, E[x^2] - E[x]^2); rows first, flax's own is as fast or faster."""

    epsilon: float = 1e-6

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> jnp.ndarray:
        scale = self.param("scale", nn.initializers.ones, (x.shape[0],))
        bias = self.param("bias", nn.initializers.zeros, (x.shape[0],))
        centred = x - x.mean(axis=0, keepdims=True)
        variance = jnp.mean(centred * centred, axis=0, keepdims=True)
        normalised = centred * jax.lax.rsqrt(variance + self.epsilon)
        return normalised * along(scale, 0, x.ndim) + along(bias, 0, x.ndim)


def along(vector: jnp.ndarray, axis: int, ndim: int) -> jnp.ndarray:
    """A vector shaped to broadcast along `axis` (0 or -1) of an ndim-array."""
    return vector if axis == -1 else vector.reshape((-1,) + (1,) * (ndim - 1))


def _project_rows_first(kernel: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
    return x @ kernel


@jax.custom_vjp
def _project_rows_first_concatenated(kernel: jnp.ndarray, inputs: tuple[jnp.ndarray, ...]) -> jnp.ndarray:
    """concat(inputs) @ kernel for rows-first inputs with the same rows. Each input's gradient is the
    product with its own rows of the kernel, so an unused one is never computed: autodiff's gradient of
    the concatenation is the whole g @ kernel^T, sliced afterwards (SAC's actor needs only the actions'
    6 of the critic's 23 input columns)."""
    return jnp.concatenate(inputs, axis=-1) @ kernel


def _project_rows_first_concatenated_fwd(kernel, inputs):
    return _project_rows_first_concatenated(kernel, inputs), (kernel, inputs)


def _project_rows_first_concatenated_bwd(residuals, g):
    kernel, inputs = residuals
    x = jnp.concatenate(inputs, axis=-1)
    rows = tuple(range(x.ndim - 1))
    kernel_grad = jax.lax.dot_general(x, g, ((rows, rows), ((), ())))
    starts = [0, *itertools.accumulate(part.shape[-1] for part in inputs)]
    input_grads = tuple(g @ kernel[start:stop].T for start, stop in zip(starts, starts[1:], strict=False))
    return kernel_grad, input_grads


_project_rows_first_concatenated.defvjp(_project_rows_first_concatenated_fwd, _project_rows_first_concatenated_bwd)


@jax.custom_vjp
def _project_features_first(kernel: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
    """kernel^T x for kernel [in, out] and x [in, ...rows]: [out, ...rows].

    The gradients are written out so that they stay features first: autodiff's transpose of this dot puts
    the rows first and transposes them back, a copy of every activation per layer. The barrier keeps the
    (small) transposed kernel a real array: folded into the dot as a transposed operand it sends the product
    to a slower kernel (Eigen's, ~65 against ~85 GFLOP/s here)."""
    return jnp.tensordot(jax.lax.optimization_barrier(kernel.T), x, axes=1)


def _project_features_first_fwd(kernel, x):
    return _project_features_first(kernel, x), (kernel, x)


def _project_features_first_bwd(residuals, g):
    kernel, x = residuals
    rows = tuple(range(1, x.ndim))
    return jax.lax.dot_general(x, g, ((rows, rows), ((), ()))), jnp.tensordot(kernel, g, axes=1)


_project_features_first.defvjp(_project_features_first_fwd, _project_features_first_bwd)


@jax.custom_vjp
def _project_rows_in(kernel: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
    """kernel^T x^T for kernel [in, out] and a narrow rows-first x [...rows, in] (a network's inputs):
    [out, ...rows]. The weight gradient reads x as it is, g x ([out, rows] [rows, in]); from the
    features-first copy of x it would transpose the wide g, ~4 ms per critic pair at 7,936 rows."""
    return _project_features_first(kernel, jnp.moveaxis(x, -1, 0))


def _project_rows_in_fwd(kernel, x):
    return _project_rows_in(kernel, x), (kernel, x)


def _project_rows_in_bwd(residuals, g):
    kernel, x = residuals
    rows = tuple(range(x.ndim - 1))
    kernel_grad_t = jax.lax.dot_general(g, x, ((tuple(r + 1 for r in rows), rows), ((), ())))
    return kernel_grad_t.T, jnp.moveaxis(jnp.tensordot(kernel, g, axes=1), 0, -1)


_project_rows_in.defvjp(_project_rows_in_fwd, _project_rows_in_bwd)


def _spread_features_first(x: jnp.ndarray, shape: tuple[int, ...]) -> jnp.ndarray:
    """[features, ...rows] broadcast to `shape`, the missing row axes added after the features (their
    gradient, a reduce over middle axes, is fast in this layout)."""
    return jnp.broadcast_to(x.reshape(x.shape[:1] + (1,) * (len(shape) - x.ndim) + x.shape[1:]), shape)


@functools.partial(jax.custom_vjp, nondiff_argnums=(1,))
def broadcast_leading(x: jnp.ndarray, shape: tuple[int, ...]) -> jnp.ndarray:
    """x broadcast to `shape` by adding leading axes. Its gradient sums over them with a loop of slice
    additions: XLA's CPU backend runs that ~10x faster than its reduce over a middle axis (55 ms -> 4 ms
    for [2, 151, 256, 256] over axis 1, measured here)."""
    return jnp.broadcast_to(x, shape)


def _broadcast_leading_fwd(x, shape):
    return jnp.broadcast_to(x, shape), x.shape


def _broadcast_leading_bwd(shape, x_shape, g):
    extra = g.ndim - len(x_shape)
    if extra:
        g = g.reshape((-1,) + g.shape[extra:])
        g = jax.lax.fori_loop(1, g.shape[0], lambda i, total: total + g[i], g[0])
    stretched = tuple(i for i, (n, m) in enumerate(zip(x_shape, g.shape, strict=True)) if n == 1 and m != 1)
    return (g.sum(axis=stretched, keepdims=True) if stretched else g,)


broadcast_leading.defvjp(_broadcast_leading_fwd, _broadcast_leading_bwd)
