"""`ablate bench gpu`: the agent figures on an accelerator (K jobs packed into one program: `ablate bench pack`).

Runs only when JAX sees a GPU (else the suite is skipped). In a fresh process on the default GPU:
  roofline_gflops, <preset>.steps_per_s / gflop_per_update / roofline_share / fused_speedup
                                  as `ablate bench agents` (obs 17, act 6, batch 256, 256-256), with a fixed
                                  chunk of CHUNK steps; the roofline is a 4096^3 float32 matmul chain at JAX's
                                  default precision, the one the agents run at (no goal: small MLPs leave a
                                  GPU mostly idle, which is what packing jobs is for)
"""

from __future__ import annotations

from ablate.bench import Figure, Skipped, figure, in_fresh_process

BENCH = "gpu"
PRESETS = ("bc", "td3_bc", "sac", "cql", "cql_plus", "crr", "crr_plus", "iql", "iql_nonjoint", "onestep")
QUICK_PRESETS = ("td3_bc", "iql")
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
    return [row for row in agent_rows(measured, roof, roof, "") if not row[0].endswith(".cpu_share")]
