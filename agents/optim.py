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


def apply_gradients(trained: TrainState, grads: Any, learning_rate: jax.Array) -> TrainState:
    """One step of optax's Adam (b1 0.9, b2 0.999, eps 1e-8) at `learning_rate`: optax.adam is
    scale_by_adam then a scale by -learning_rate, written as the two here so that the learning rate can
    change from step to step (a schedule, a traced hyperparameter) while the state stays scale_by_adam's."""
    updates, opt_state = optax.scale_by_adam().update(grads, trained.opt_state)
    updates = jax.tree.map(lambda update: -learning_rate * update, updates)
    return TrainState(optax.apply_updates(trained.params, updates), opt_state)


def policy_learning_rate(hp: dict[str, jax.Array], step: jax.Array) -> jax.Array:
    """The policy lr at `step`: constant, or cosine-decayed to 0 over total_steps when the schedule flag is 1
    (agents.choices maps policy_lr_schedule 'constant' -> 0.0, 'cosine' -> 1.0)."""
    progress = jnp.minimum(step.astype(jnp.float32) / hp["total_steps"], 1.0)
    cosine = 0.5 * (1.0 + jnp.cos(jnp.pi * progress))
    return hp["policy_lr"] * jnp.where(hp["policy_lr_schedule"] > 0.5, cosine, 1.0)


def polyak(target: Any, online: Any, tau: jax.Array) -> Any:
    """target <- tau * online + (1 - tau) * target."""
    return jax.tree.map(lambda t, o: t + tau * (o - t), target, online)
