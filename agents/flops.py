"""FLOPs of an agent's updates as they run, from XLA's cost analysis of the compiled programs.

XLA counts a lax.cond or lax.switch at its dearest branch and a loop's body once. So:
  - an update that is a `Phases` (agents.types) is counted one phase at a time, each phase's plain update
    weighted by its share of the steps (the phase index `of(hp, step)` evaluated at every step);
  - a lax.scan (and so a lax.fori_loop with static bounds: MuZero's search simulations) adds its body's
    count once per iteration after the first. A while loop with a traced trip count (mctx's descent of
    the tree) stays counted once: its trip count is not known before it runs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.extend as jex
import jax.numpy as jnp
import numpy as np

from agents.types import Phases


def per_update(update: Callable, state: Any, batch: Any, key: jax.Array, n_steps: int) -> float:
    """The mean FLOPs of the n_steps updates from `state` (its steps state.step .. state.step + n_steps - 1)."""
    if not isinstance(update, Phases):
        return program_flops(update, state, batch, key)
    steps = state.step + jnp.arange(n_steps, dtype=state.step.dtype)
    phases = np.asarray(jax.jit(jax.vmap(update.of, in_axes=(None, 0)))(state.hp, steps))
    shares = np.bincount(phases, minlength=len(update.updates)) / n_steps
    return sum(share * program_flops(phase_update, state, batch, key)
               for share, phase_update in zip(shares, update.updates, strict=True) if share > 0)


def program_flops(fn: Callable, *args: Any) -> float:
    """FLOPs of fn(*args), with every scan counted once per iteration."""
    closed = jax.make_jaxpr(fn)(*args)
    return _compiled_flops(closed) + _uncounted_iterations(closed.jaxpr)


def _uncounted_iterations(jaxpr) -> float:
    """What XLA's count of `jaxpr` misses: the iterations of each scan after its first."""
    missed = 0.0
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "scan":
            body, length = eqn.params["jaxpr"], eqn.params["length"]
            missed += (length - 1) * _compiled_flops(body) + length * _uncounted_iterations(body.jaxpr)
        elif eqn.primitive.name == "cond":  # XLA counts the dearest branch; so do we, for its scans
            missed += max(_uncounted_iterations(branch.jaxpr) for branch in eqn.params["branches"])
        else:
            missed += sum(_uncounted_iterations(inner) for inner in jex.core.jaxprs_in_params(eqn.params))
    return missed


def _compiled_flops(closed) -> float:
    arguments = [jax.ShapeDtypeStruct(aval.shape, aval.dtype) for aval in closed.in_avals]
    cost = jax.jit(jex.core.jaxpr_as_fun(closed)).lower(*arguments).compile().cost_analysis()
    if isinstance(cost, list | tuple):  # older jax: one dict per device
        cost = cost[0]
    return float(cost.get("flops", 0.0))
