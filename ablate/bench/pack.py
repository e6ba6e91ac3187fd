"""`ablate bench pack`: K jobs packed into one program (`ablate run --pack K`) against one job alone.

In a fresh process, pinned to the idlest core on a CPU, on the default device otherwise, for each preset at
the benchmark's shapes (obs 17, act 6, batch 256, 256-256 networks):
  <device>.<preset>.k<K>.aggregate_steps_per_s  K members trained by the pack's program
                          (Agent.train_chunk_stacked on the stacked data): K x chunk / time
  <device>.<preset>.k<K>.speedup  that over one job alone (Agent.train_chunk), timed in the same rounds
On a CPU: K = 1, 4, 8 of iql and td3_bc, 400-step chunks, 3 rounds, no goal (a record: packing does not pay
there, so `--pack auto` is 1). On a GPU: K = 1, 4, 16, 64 of iql, td3_bc and crr_plus, 2,000-step chunks,
5 rounds, goal >= 8 at K = 16, and
  gpu.iql.million_steps_wall_s    one IQL job alone trained 1M steps in 10,000-step chunks (the quick run
                                  times 100,000 and scales them), goal < 300 on an H100-class GPU
  gpu.sweep.jobs_per_hour.pack_1 / .pack_auto / .ratio
                                  a sweep of 16 IQL jobs (20,000 steps, evaluated every 10,000 with 10 episodes
                                  of HalfCheetah-v5 on random data) run end to end by `ablate run --workers 1`
                                  with --pack 1 and with --pack auto, each on a fresh database: jobs per hour
                                  (full run only)
"""

from __future__ import annotations

import os
import subprocess
import tempfile
import time
from pathlib import Path

from ablate import settings
from ablate.bench import Figure, figure, in_fresh_process

BENCH = "pack"
CPU_PRESETS, GPU_PRESETS = ("iql", "td3_bc"), ("iql", "td3_bc", "crr_plus")
CPU_KS, GPU_KS = (1, 4, 8), (1, 4, 16, 64)
CPU_CHUNK, GPU_CHUNK = 400, 2_000
GPU_GOAL_K, GPU_GOAL = 16, ">= 8"
MILLION, MILLION_CHUNK = 1_000_000, 10_000
SWEEP_JOBS, SWEEP_STEPS = 16, 20_000


def run(quick: bool) -> list[Figure]:
    from ablate.bench.agents import _idlest_core

    core = _idlest_core()
    rows, accelerated = in_fresh_process(_measure, quick, core=core)
    if accelerated:  # the process above pinned itself for nothing: a GPU program's host thread needs one core
        rows += in_fresh_process(_million_steps, quick)
        if not quick:
            rows += _sweep_rows()
    return [figure(BENCH, name, value, unit, goal, low, high) for name, value, unit, goal, low, high in rows]


def _measure(quick: bool) -> tuple[list[tuple], bool]:
    import jax

    from ablate.bench.agents import DATASET_SIZE, random_data

    accelerated = jax.default_backend() != "cpu"
    device = "gpu" if accelerated else "cpu"
    ks = GPU_KS if accelerated else CPU_KS
    presets = (GPU_PRESETS if accelerated else CPU_PRESETS)[:1 if quick else None]
    ks = (ks[0], ks[-2]) if quick else ks
    chunk = (GPU_CHUNK if accelerated else CPU_CHUNK) // (4 if quick else 1)
    goals = {GPU_GOAL_K: GPU_GOAL} if accelerated else {}
    data = random_data(DATASET_SIZE)
    rows = []
    for preset in presets:
        rows += packed_rows(preset, data, ks, chunk, repeats=2 if quick else 5 if accelerated else 3, device=device,
                            min_cpu_share=0.0 if accelerated else 0.9, goals=goals)
    return rows, accelerated


def packed_rows(preset: str, data, ks, n_steps: int, repeats: int, device: str = "cpu",
                min_cpu_share: float = 0.9, goals: dict[int, str] | None = None,
                overrides: dict | None = None) -> list[tuple]:
    """Aggregate steps/s of packs of K members of `preset` (K seeds) and its ratio to one job alone, all timed
    in the same rounds (ablate.bench.agents._best_of_each)."""
    import jax
    import jax.numpy as jnp

    from ablate.bench.agents import ACT_DIM, BATCH, OBS_DIM, _best_of_each
    from agents import hyperparameters, make_agent
    from agents.presets import resolve

    config = resolve(preset, {"batch_size": BATCH, "hidden_dims": [256, 256], **(overrides or {})})
    agent = make_agent(config, OBS_DIM, ACT_DIM)
    hp = hyperparameters(config, n_steps)
    key = jax.random.key(0)
    alone = agent.init(key, hp)
    stacked = jax.tree.map(lambda column: column[None], data)
    rows_in_data = int(data.rewards.shape[0])
    timed = {"alone": lambda: jax.block_until_ready(agent.train_chunk(alone, data, key, n_steps))}
    for k in ks:
        keys = jax.random.split(key, k)
        states = agent.init_many(keys, [hp] * k)
        sources, sizes = jnp.zeros(k, jnp.int32), jnp.full(k, rows_in_data, jnp.int32)
        timed[k] = (lambda states=states, keys=keys, sources=sources, sizes=sizes: jax.block_until_ready(
            agent.train_chunk_stacked(states, stacked, sources, sizes, keys, n_steps)))
    for fn in timed.values():
        fn()  # compiled and warmed up before any timing
    best = _best_of_each(timed, repeats, min_cpu_share)
    single_rate = n_steps / best["alone"][0]
    rows = [(f"{device}.{preset}.alone_steps_per_s", single_rate, "steps/s", "", n_steps / best["alone"][1],
             single_rate)]
    for k in ks:
        rate, rate_worst = k * n_steps / best[k][0], k * n_steps / best[k][1]
        rows += [(f"{device}.{preset}.k{k}.aggregate_steps_per_s", rate, "steps/s", "", rate_worst, rate),
                 (f"{device}.{preset}.k{k}.speedup", rate / single_rate, "x", (goals or {}).get(k, ""), None, None)]
    return rows


def _million_steps(quick: bool) -> list[tuple]:
    """gpu.iql.million_steps_wall_s: one IQL job alone, fused chunks (training only), as a worker trains it."""
    import jax

    from ablate.bench.agents import ACT_DIM, BATCH, DATASET_SIZE, OBS_DIM, random_data
    from agents import hyperparameters, make_agent
    from agents.presets import resolve

    config = resolve("iql", {"batch_size": BATCH, "hidden_dims": [256, 256]})
    agent = make_agent(config, OBS_DIM, ACT_DIM)
    data = random_data(DATASET_SIZE)
    state = agent.init(jax.random.key(0), hyperparameters(config, MILLION))
    key = jax.random.key(1)
    jax.block_until_ready(agent.train_chunk(state, data, key, MILLION_CHUNK))  # compiled
    chunks = (MILLION // 10 if quick else MILLION) // MILLION_CHUNK
    started = time.perf_counter()
    for i in range(chunks):
        state, _ = agent.train_chunk(state, data, jax.random.fold_in(key, i), MILLION_CHUNK)
    jax.block_until_ready(state)
    seconds = (time.perf_counter() - started) * MILLION / (chunks * MILLION_CHUNK)
    return [("gpu.iql.million_steps_wall_s", seconds, "s", "< 300", None, None)]


def _sweep_rows() -> list[tuple]:
    """gpu.sweep.*: the same small sweep run end to end with --pack 1 and with --pack auto."""
    from ablate.bench.workers import _plan, _write_dataset

    with tempfile.TemporaryDirectory(prefix="ablate-bench-pack-") as tmp:
        root = Path(tmp)
        dataset = root / "halfcheetah-random-v2.hdf5"
        _write_dataset(dataset, 100_000)
        text = (f"name: packs\nalgo: iql\nbaseline: iql\ndatasets: ['d4rl:{dataset}']\nseeds: {SWEEP_JOBS}\n"
                f"train: {{steps: {SWEEP_STEPS}, eval_every: 10000, eval_episodes: 10, running_window: 1}}\n")
        per_hour = {}
        for pack in ("1", "auto"):
            url = f"sqlite:///{root / f'pack-{pack}.db'}"
            _plan(url, text)
            env = {**os.environ, "ABLATE_HOME": str(root / "home")}  # one home: the compile cache is shared
            started = time.perf_counter()
            done = subprocess.run(settings.ablate_command("run", "--workers", "1", "--pack", pack, "--db", url,
                                                          "--plain"), env=env, capture_output=True, text=True)
            if done.returncode != 0:
                raise RuntimeError(f"ablate run --pack {pack} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}")
            per_hour[pack] = SWEEP_JOBS / (time.perf_counter() - started) * 3600
    return [("gpu.sweep.jobs_per_hour.pack_1", per_hour["1"], "jobs/h", "", None, None),
            ("gpu.sweep.jobs_per_hour.pack_auto", per_hour["auto"], "jobs/h", "", None, None),
            ("gpu.sweep.jobs_per_hour.ratio", per_hour["auto"] / per_hour["1"], "x", "", None, None)]
