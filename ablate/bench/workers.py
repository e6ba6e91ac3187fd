"""`ablate bench workers`: the local pool against the same agent alone on one pinned core.

  workers.reference_steps_per_s   one pinned process training the job's agent on the job's data, fused
                                  chunks only (no evaluation, no database): the ceiling per core
  workers.pool_steps_per_s        `ablate run --workers 2` on two such jobs, summed over the workers, from
                                  their evaluation rows (so evaluation every 5,000 steps with 10 episodes,
                                  every database write and checkpoint are inside): per job the median rate
                                  between consecutive evaluations
  workers.pool_cpu_steal_share    the share of CPU time the hypervisor gave to other guests during the pool
                                  run (/proc/stat steal): high means the figure met a noisy host
  workers.pool_share              pool / (workers x reference), goal >= 0.90
  workers.second_job_startup_s    claim to training in a worker that already ran a job of the same shapes
                                  (data, agent, env and state ready, plus the first chunk's extra time over
                                  a later chunk: any compilation shows there), goal < 1

The data is a D4RL-format file of random HalfCheetah-v5 episodes (obs 17, act 6), evaluated on the real env.
"""

from __future__ import annotations

import itertools
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from ablate import settings
from ablate.bench import Figure, figure, in_fresh_process

BENCH = "workers"
PRESET = "td3_bc"
EVAL_EVERY, EVAL_EPISODES = 5_000, 10


def _write_dataset(path: Path, transitions: int) -> None:
    import h5py
    import numpy as np

    from ablate.envs import make_env

    env, rng = make_env("gym:HalfCheetah-v5"), np.random.default_rng(0)
    columns = {k: [] for k in ("observations", "actions", "rewards", "terminals", "timeouts")}
    episode = 0
    while len(columns["rewards"]) < transitions:
        observation, done = env.reset(episode), False
        episode += 1
        while not done:
            action = rng.uniform(-1, 1, env.act_dim).astype(np.float32)
            next_observation, reward, terminated, truncated = env.step(action)
            for key, value in zip(columns, (observation, action, reward, terminated, truncated), strict=True):
                columns[key].append(value)
            observation, done = next_observation, terminated or truncated
    with h5py.File(path, "w") as handle:
        for key, values in columns.items():
            handle.create_dataset(key, data=np.asarray(values))


def _sweep_text(name: str, dataset: Path, seeds: int, steps: int, eval_every: int, quick: bool) -> str:
    from agents.presets import preset

    baseline = f"{{preset: {PRESET}, hidden_dims: [64, 64]}}" if quick else PRESET
    return (f"name: {name}\nalgo: {preset(PRESET).algo}\nbaseline: {baseline}\n"
            f"datasets: ['d4rl:{dataset}']\nseeds: {seeds}\n"
            f"train: {{steps: {steps}, eval_every: {eval_every}, eval_episodes: {EVAL_EPISODES}, running_window: 1}}\n")


def _plan(url: str, text: str) -> None:
    from ablate.plan import build_plan
    from ablate.plan.database import commit
    from db import open_store

    with open_store(url) as store:
        commit(build_plan(text, "bench.yaml"), store)


def _reference(dataset: str, steps: int, chunk: int, quick: bool) -> list[float]:
    """In a fresh pinned process: the agent alone on the job's data, fused chunks as long as the job's."""
    import jax

    from ablate.data import load_dataset
    from agents import hyperparameters, make_agent
    from agents.presets import resolve

    config = resolve(PRESET, {"hidden_dims": [64, 64]} if quick else None)
    data = load_dataset(dataset)
    agent = make_agent(config, data.obs_dim, data.act_dim)
    state = agent.init(jax.random.PRNGKey(0), hyperparameters(config, steps))
    batch = data.to_device()
    key = jax.random.PRNGKey(1)
    state, _ = agent.train_chunk(state, batch, key, chunk)  # compile
    jax.block_until_ready(state)
    rates = []
    for i in range(max(1, steps // chunk)):
        start = time.perf_counter()
        state, _ = agent.train_chunk(state, batch, jax.random.fold_in(key, i), chunk)
        jax.block_until_ready(state)
        rates.append(chunk / (time.perf_counter() - start))
    return rates


def _startup(core: int, url: str, home: str) -> float:
    """In a fresh pinned process: one worker runs two jobs of the same shapes; the second's start-up cost."""
    os.environ["ABLATE_HOME"] = home
    from ablate.worker import Worker, WorkerOptions, checkpoint_root, configure_process

    configure_process(core)
    import jax

    jax.config.update("jax_cpu_enable_async_dispatch", False)
    from db import JobFilter, open_store

    with open_store(url) as store:
        worker = Worker(store, "bench-startup", checkpoint_root(url), JobFilter(sweep="startup"),
                        WorkerOptions(max_jobs=2, recycle_after=None))
        worker.serve()
        second = worker.trainer.timings[1]
    later = statistics.median(second["chunks"][1:]) if len(second["chunks"]) > 1 else 0.0
    return second["prepare"] + max(0.0, second["chunks"][0] - later)


def _pool_rate(url: str, sweep: str) -> tuple[float, list[float]]:
    """Sum over the jobs of each job's median rate between consecutive evaluations (training, evaluation,
    row write and checkpoint of each interval inside; the median, as for the reference, so one interval a
    neighbour on the shared host slowed does not decide the figure)."""
    from db import JobFilter, open_store

    with open_store(url) as store:
        rates = []
        for job in store.jobs(JobFilter(sweep=sweep)):
            evals = store.evals(job.id)
            intervals = [(b.step - a.step) / (b.wall_time - a.wall_time)
                         for a, b in itertools.pairwise(evals)]
            rates.append(statistics.median(intervals))
    return sum(rates), rates


def _steal_ticks() -> tuple[int, int]:
    """(steal, total) CPU ticks of the whole machine so far, from /proc/stat; (0, 0) where unreadable."""
    try:
        with open("/proc/stat") as stat:
            fields = [int(v) for v in stat.readline().split()[1:]]
    except (OSError, ValueError):
        return 0, 0
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


def run(quick: bool) -> list[Figure]:
    # quick: 64-64 networks and evaluation every 2,000 steps, so a smoke check of the machinery whose share
    # evaluation dominates; the figure (and its goal) is the full run's
    steps, eval_every, reference_steps = (4_000, 2_000, 4_000) if quick else (20_000, EVAL_EVERY, 15_000)
    cores = sorted(os.sched_getaffinity(0))
    workers = min(2, len(cores))
    with tempfile.TemporaryDirectory(prefix="ablate-bench-workers-") as tmp:
        root = Path(tmp)
        dataset = root / "halfcheetah-random-v2.hdf5"
        _write_dataset(dataset, 10_000 if quick else 100_000)
        name = f"d4rl:{dataset}"
        url = f"sqlite:///{root / 'bench.db'}"
        _plan(url, _sweep_text("pool", dataset, workers, steps, eval_every, quick))
        _plan(url, _sweep_text("startup", dataset, 2, 2 * 1_000, 1_000, quick).replace("seeds: 2", "seeds: [100, 101]"))
        env = {**os.environ, "ABLATE_HOME": str(root / "home")}
        reference = in_fresh_process(_reference, name, reference_steps, eval_every, quick, core=cores[0])
        started, steal_before = time.perf_counter(), _steal_ticks()
        done = subprocess.run(settings.ablate_command("run", "--workers", str(workers), "--db", url,
                               "--sweep", "pool", "--plain"), env=env, capture_output=True, text=True)
        wall, steal_after = time.perf_counter() - started, _steal_ticks()
        if done.returncode != 0:
            raise RuntimeError(f"ablate run failed ({done.returncode}):\n{done.stdout}\n{done.stderr}")
        pool, per_job = _pool_rate(url, "pool")
        startup = in_fresh_process(_startup, cores[0], url, str(root / "home"), core=cores[0])
    ref = statistics.median(reference)
    return [
        figure(BENCH, "reference_steps_per_s", ref, "steps/s", low=min(reference), high=max(reference)),
        figure(BENCH, "pool_steps_per_s", pool, "steps/s", low=min(per_job), high=max(per_job)),
        figure(BENCH, "pool_share", pool / (workers * ref), "", "" if quick else ">= 0.90"),
        figure(BENCH, "pool_wall_s", wall, "s"),
        figure(BENCH, "pool_cpu_steal_share", (steal_after[0] - steal_before[0]) / max(1, steal_after[1] - steal_before[1]),
               ""),
        figure(BENCH, "second_job_startup_s", startup, "s", "< 1"),
    ]
