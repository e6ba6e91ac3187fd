"""Optimisers and target networks. Learning rates are traced values read from the state's hyperparameters,
so jobs that differ only in them share one compiled program."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax


class TrainState(NamedTuple):
    """The parameters of one network (or one scalar such as log alpha) and its Adam moments."""

    params: Any
    opt_state: Any


def adam(params: Any) -> TrainState:
    return TrainState(params, optax.scale_by_adam().init(params))


ADAM_B1, ADAM_B2, ADAM_EPS = 0.9, 0.999, 1e-8  # optax.scale_by_adam's defaults


def apply_gradients(trained: TrainState, grads: Any, learning_rate: jax.Array) -> TrainState:
    """One Adam step, optax.scale_by_adam's moments, bias correction and state, then
    params <- params - lr * mu_hat / (sqrt(nu_hat) + eps).

    The bias corrections and the learning rate are folded into two scalars, so each parameter costs one
    divide and one square root; optax's mu / (1 - b1^t) and nu / (1 - b2^t) add two divides per parameter,
    which bound the update of the biggest kernels on XLA's CPU backend (SAC's critics: 200 -> 135 us per step
    on one core here)."""
    state = trained.opt_state
    count = optax.safe_increment(state.count)
    mu = jax.tree.map(lambda m, g: (1 - ADAM_B1) * g + ADAM_B1 * m, state.mu, grads)
    nu = jax.tree.map(lambda v, g: (1 - ADAM_B2) * jnp.square(g) + ADAM_B2 * v, state.nu, grads)
    t = count.astype(jnp.float32)
    step = learning_rate / (1 - ADAM_B1**t)
    nu_scale = 1 / (1 - ADAM_B2**t)
    params = jax.tree.map(lambda p, m, v: p - step * m / (jnp.sqrt(v * nu_scale) + ADAM_EPS), trained.params, mu, nu)
    return TrainState(params, optax.ScaleByAdamState(count=count, mu=mu, nu=nu))


def policy_learning_rate(hp: dict[str, jax.Array], step: jax.Array) -> jax.Array:
    """The policy lr at `step`: constant, or cosine-decayed to 0 over total_steps when the schedule flag is 1
    (agents.choices maps policy_lr_schedule 'constant' -> 0.0, 'cosine' -> 1.0)."""
    progress = jnp.minimum(step.astype(jnp.float32) / hp["total_steps"], 1.0)
    cosine = 0.5 * (1.0 + jnp.cos(jnp.pi * progress))
    return hp["policy_lr"] * jnp.where(hp["policy_lr_schedule"] > 0.5, cosine, 1.0)


def polyak(target: Any, online: Any, tau: jax.Array) -> Any:
    """target <- tau * online + (1 - tau) * target."""
    return jax.tree.map(lambda t, o: t + tau * (o - t), target, online)
