"""`ablate bench gpu`: the agent figures on an accelerator, and K jobs vmapped into one program.

Runs only when JAX sees a GPU (else the suite is skipped). In a fresh process on the default GPU:
  roofline_gflops, <preset>.steps_per_s / gflop_per_update / roofline_share / fused_speedup
                                  as `ablate bench agents` (obs 17, act 6, batch 256, 256-256), with a fixed
                                  chunk of CHUNK steps; the roofline is a 4096^3 float32 matmul chain at JAX's
                                  default precision, the one the agents run at (no goal: small MLPs leave a
                                  GPU mostly idle, which is what vmapping jobs is for)
  vmap.<preset>.k<K>.aggregate_steps_per_s
                                  K jobs of one configuration with K different seeds (train_chunk_many
                                  also takes different numeric choices) trained by
                                  Agent.train_chunk_many as one program: K x chunk / time
  vmap.<preset>.k<K>.speedup      that over one job trained alone by Agent.train_chunk
"""

from __future__ import annotations

from ablate.bench import Figure, Skipped, figure, in_fresh_process

BENCH = "gpu"
PRESETS = ("bc", "td3_bc", "sac", "cql", "cql_plus", "crr", "crr_plus", "iql", "iql_nonjoint", "onestep")
QUICK_PRESETS = ("td3_bc", "iql")
VMAP_PRESETS = ("td3_bc", "crr_plus", "iql")
QUICK_VMAP_PRESETS = ("iql",)
KS = (1, 4, 16)
CHUNK = 2_000


def run(quick: bool) -> list[Figure]:
    rows = in_fresh_process(_measure, quick)
    if rows is None:
        raise Skipped("JAX sees no GPU")
    return [figure(BENCH, name, value, unit, goal, low, high) for name, value, unit, goal, low, high in rows]


def _measure(quick: bool) -> list[tuple] | None:
    import jax

    from ablate.bench.agents import DATASET_SIZE, _measure_agent, _roofline, agent_rows, random_data

    if jax.default_backend() != "gpu":
        return None
    repeats = 2 if quick else 5
    data = random_data(DATASET_SIZE)
    roof = _roofline(repeats, size=4096, min_cpu_share=0.0)
    measured = [_measure_agent(preset, data, roof, quick, repeats, n_steps=CHUNK, min_cpu_share=0.0)
                for preset in (QUICK_PRESETS if quick else PRESETS)]
    rows = [row for row in agent_rows(measured, roof, roof, "") if not row[0].endswith(".cpu_share")]
    for preset in QUICK_VMAP_PRESETS if quick else VMAP_PRESETS:
        rows += vmapped_rows(preset, data, KS, CHUNK // 4 if quick else CHUNK, repeats)
    return rows


def vmapped_rows(preset: str, data, ks, n_steps: int, repeats: int,
                 overrides: dict | None = None) -> list[tuple]:
    """Aggregate steps/s of K vmapped jobs of `preset` (K keys split from one) and its ratio to one job alone."""
    import jax

    from ablate.bench.agents import ACT_DIM, BATCH, OBS_DIM, _best_of
    from agents import hyperparameters, make_agent
    from agents.choices import resolve

    config = resolve(preset, {"batch_size": BATCH, "hidden_dims": [256, 256], **(overrides or {})})
    agent = make_agent(config, OBS_DIM, ACT_DIM)
    hp = hyperparameters(config, n_steps)
    key = jax.random.key(0)
    alone = agent.init(key, hp)
    jax.block_until_ready(agent.train_chunk(alone, data, key, n_steps))
    single, _, _ = _best_of(lambda: jax.block_until_ready(agent.train_chunk(alone, data, key, n_steps)),
                            repeats, 0.0)
    single_rate = n_steps / single
    rows = []
    for k in ks:
        keys = jax.random.split(key, k)
        states = agent.init_many(keys, [hp] * k)
        jax.block_until_ready(agent.train_chunk_many(states, data, keys, n_steps))
        best, worst, _ = _best_of(
            lambda states=states, keys=keys: jax.block_until_ready(agent.train_chunk_many(states, data, keys, n_steps)),
            repeats, 0.0)
        rate, rate_worst = k * n_steps / best, k * n_steps / worst
        rows += [(f"vmap.{preset}.k{k}.aggregate_steps_per_s", rate, "steps/s", "", rate_worst, rate),
                 (f"vmap.{preset}.k{k}.speedup", rate / single_rate, "x", "", None, None)]
    return rows
