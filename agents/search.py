"""Sampled MuZero's search (Hubert et al. 2021) over a learned model, batched, through mctx.

At every node expanded, root included, N actions a_1..a_N are drawn from the policy pi(.|z); the search
runs over those N as a discrete action set. The sampled actions ride in the node's embedding, and the
recurrent function maps an action index to its continuous action before the dynamics step. The prior of
the search over the samples is beta_hat / beta * pi, beta_hat their empirical distribution and beta the
distribution they were drawn from; with beta = pi (the paper's choice) that is beta_hat, 1/N for each of N
distinct samples: uniform prior logits.

kind 'mcts': MuZero's pUCT search (mctx.muzero_policy, c1 = 1.25, c2 = 19652, no Dirichlet noise: the
    search only ever reanalyses fixed data or acts in evaluation); its policy target is the visit
    distribution over the N samples.
kind 'gumbel': Gumbel MuZero (mctx.gumbel_muzero_policy, Danihelka et al. 2022) over the same samples;
    its policy target is softmax(prior logits + completed Q-values) over the N samples.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mctx

from agents.muzero_model import Model

SEARCH_KINDS = ("mcts", "gumbel")
PB_C_INIT, PB_C_BASE = 1.25, 19652.0  # MuZero's pUCT constants
MAX_CONSIDERED = 16  # Gumbel MuZero's root actions considered by sequential halving (mctx's default)


class Node(NamedTuple):
    """A node's embedding: its latent and the actions sampled from the policy there."""

    latent: jax.Array  # [B, D]
    actions: jax.Array  # [B, N, act_dim]


class SearchResult(NamedTuple):
    actions: jax.Array  # [B, N, act_dim]: the root's samples
    policy: jax.Array  # [B, N]: the search's policy target over them (sums to 1)
    visits: jax.Array  # [B, N] int32: root visit counts (sum to the simulations)
    chosen: jax.Array  # [B] int32: the sample the search picks to act
    value: jax.Array  # [B]: the root's value after the search


def make_search(model: Model, n_samples: int, simulations: int, kind: str):
    """search(params, observations [B, obs], key, discount) -> SearchResult."""
    if kind not in SEARCH_KINDS:
        raise ValueError(f"search kind must be one of {SEARCH_KINDS}, not {kind!r}")

    def sampled(policy, key) -> tuple[jax.Array, jax.Array]:
        """(N actions from the policy, [B, N, A]; their prior logits, uniform: beta = pi)."""
        actions = jnp.moveaxis(policy.sample(key, (n_samples,)), 0, -2)
        return actions, jnp.zeros(actions.shape[:-1], actions.dtype)

    def recurrent_fn(params, key, action_index, node: Node):
        network, discount = params
        actions = jnp.take_along_axis(node.actions, action_index[:, None, None], axis=1)[:, 0]
        latent, reward_logits = model.dynamics_step(network, node.latent, actions)
        policy, value_logits = model.predict(network, latent)
        samples, prior_logits = sampled(policy, key)
        output = mctx.RecurrentFnOutput(
            reward=model.reward_head.scalar(reward_logits),
            discount=jnp.broadcast_to(discount, action_index.shape).astype(latent.dtype),
            prior_logits=prior_logits,
            value=model.value_head.scalar(value_logits))
        return output, Node(latent, samples)

    def search(network, observations: jax.Array, key: jax.Array, discount: jax.Array) -> SearchResult:
        root_key, search_key = jax.random.split(key)
        latent = model.represent(network, observations)
        policy, value_logits = model.predict(network, latent)
        samples, prior_logits = sampled(policy, root_key)
        root = mctx.RootFnOutput(prior_logits=prior_logits, value=model.value_head.scalar(value_logits),
                                 embedding=Node(latent, samples))
        if kind == "mcts":
            output = mctx.muzero_policy((network, discount), search_key, root, recurrent_fn, simulations,
                                        dirichlet_fraction=0.0, pb_c_init=PB_C_INIT, pb_c_base=PB_C_BASE)
            visits = output.search_tree.summary().visit_counts
            chosen = jnp.argmax(visits, axis=-1)
        else:
            output = mctx.gumbel_muzero_policy((network, discount), search_key, root, recurrent_fn, simulations,
                                               max_num_considered_actions=min(MAX_CONSIDERED, n_samples))
            visits = output.search_tree.summary().visit_counts
            chosen = output.action
        value = output.search_tree.summary().value
        return SearchResult(samples, output.action_weights, visits, chosen.astype(jnp.int32), value)

    return search
