"""Pure JAX agents: networks, distributions, losses and update steps. No I/O, no database, no `ablate`.

    config = agents.presets.resolve("cql_plus")
    agent = make_agent(config, obs_dim, act_dim)
    state = agent.init(key, hyperparameters(config, total_steps))
    state, metrics = agent.train_chunk(state, data_on_device, key, n_steps)   # a Batch; Episodes if agent.episodic
    actions = agent.act(state, observations, key, deterministic=True)
    states = agent.init_many(keys, [hp_1, ..., hp_K])      # K jobs sharing the static choices, stacked
    states, metrics = agent.train_chunk_many(states, data_on_device, keys, n_steps)  # one vmapped program

The names below load lazily, so `import agents.choices` or `agents.presets` (plain Python, read by the planner
and the CLI) does not import JAX.
"""

import importlib

_EXPORTS = {
    "Agent": "agents.core",
    "AgentError": "agents.core",
    "hyperparameters": "agents.core",
    "make_agent": "agents.core",
    "Batch": "agents.types",
    "Episodes": "agents.types",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'agents' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
