"""Evaluation and dataset-making figures (issue 7).

- cheetah_run_eval_vs_raw: 100 deterministic episodes of dmc:cheetah-run evaluated by the lockstep
  Evaluator (25 envs, one jitted batched SAC policy call per step), divided by the time raw dm_control
  stepping of the same 100 x 1000 steps takes, measured in the same process pinned to one core, with
  JAX's CPU async dispatch off (as workers should run; see _pin). Goal <= 2. The same with async dispatch
  on is reported beside it.
- make_cartpole_seconds: `ablate data make dmc:cartpole-swingup --levels medium,expert,medium-replay
  --size 100000` from nothing (fresh $ABLATE_HOME), wall clock on the whole machine. Goal <= 600 s.
  Not in quick mode.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import tempfile
import time

from ablate import settings
from ablate.bench import Figure, figure, in_fresh_process

BENCH = "eval"
EPISODES = 100
N_ENVS = 25


def run(quick: bool) -> list[Figure]:
    episodes = N_ENVS if quick else EPISODES  # quick: one round of the 25 envs
    timing = _in_pinned_process(episodes, 1 if quick else 3, async_dispatch=False)
    load = os.getloadavg()[0]
    figures = [
        figure(BENCH, f"cheetah_run_{episodes}_episodes_eval_vs_raw", timing["ratio"], "x", "<= 2",
               low=timing["ratio_low"], high=timing["ratio_high"]),
        figure(BENCH, "cheetah_run_eval_seconds", timing["eval"], "s"),
        figure(BENCH, "cheetah_run_raw_step_seconds", timing["raw"], "s"),
        figure(BENCH, "cheetah_run_eval_env_steps_per_s", episodes * 1000 / timing["eval"], "steps/s"),
        figure(BENCH, f"build_{N_ENVS}_envs_seconds", timing["build"], "s"),
        figure(BENCH, "load_average_during_eval", load, ""),
    ]
    if not quick:  # the same with JAX's default async CPU dispatch: each policy call wakes a worker thread
        default = _in_pinned_process(episodes, 3, async_dispatch=True)
        figures.append(figure(BENCH, f"cheetah_run_{episodes}_episodes_eval_vs_raw_async_dispatch",
                              default["ratio"], "x", low=default["ratio_low"], high=default["ratio_high"]))
    if not quick:  # a dataset SAC has learnt anything for takes minutes: not a smoke check
        seconds = _time_make(100_000)
        figures.append(figure(BENCH, "make_cartpole_medium_expert_medium_replay_seconds", seconds, "s", "<= 600"))
        figures.append(figure(BENCH, "load_average_after_make", os.getloadavg()[0], ""))
    return figures


def _in_pinned_process(episodes: int, repeats: int, async_dispatch: bool) -> dict[str, float]:
    return in_fresh_process(_measure_eval, episodes, repeats, async_dispatch, core=max(os.sched_getaffinity(0)))


def _measure_eval(episodes: int, repeats: int, async_dispatch: bool) -> dict[str, float]:
    import jax
    import numpy as np

    # Off: a small policy call runs in the calling thread instead of handing off to (and waking) a worker
    # thread, which on a busy core can cost a millisecond per lockstep step.
    jax.config.update("jax_cpu_enable_async_dispatch", async_dispatch)

    from ablate.envs.quiet import quiet_mujoco

    quiet_mujoco()
    from dm_control import suite

    import agents
    from ablate.envs import Evaluator
    from agents.presets import resolve

    config = resolve("sac")
    agent = agents.make_agent(config, 17, 6)
    state = agent.init(jax.random.key(0), agents.hyperparameters(config, 1000))

    def act_fn(observations, key):
        return agent.act(state, observations, key, True)

    started = time.perf_counter()
    evaluator = Evaluator("dmc:cheetah-run", n_envs=N_ENVS)
    build = time.perf_counter() - started
    np.asarray(act_fn(np.zeros((N_ENVS, 17), np.float32), jax.random.key(1)))  # compile outside the timing

    raw_env = suite.load("cheetah", "run", task_kwargs={"random": 0})
    actions = np.random.default_rng(0).uniform(-1, 1, (1000, 6))

    def raw_stepping() -> float:
        begin = time.perf_counter()
        for _ in range(episodes):
            raw_env.reset()
            for action in actions:
                raw_env.step(action)
        return time.perf_counter() - begin

    def evaluation() -> float:
        begin = time.perf_counter()
        returns = evaluator.evaluate(act_fn, episodes, seed=0)
        assert returns.shape == (episodes,)
        return time.perf_counter() - begin

    raws, evals = [], []
    for _ in range(repeats):  # interleaved, so a burst of load on the shared machine hits both
        raws.append(raw_stepping())
        evals.append(evaluation())
    ratios = [e / r for e, r in zip(evals, raws, strict=True)]
    return {"raw": statistics.median(raws), "eval": statistics.median(evals), "build": build,
            "ratio": statistics.median(ratios), "ratio_low": min(ratios), "ratio_high": max(ratios)}


def _time_make(size: int) -> float:
    with tempfile.TemporaryDirectory() as home:
        env = {**os.environ, "ABLATE_HOME": home, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        command = settings.ablate_command("data", "make", "dmc:cartpole-swingup", "--levels",
                   "medium,expert,medium-replay", "--size", str(size), "--quiet")
        started = time.perf_counter()
        done = subprocess.run(command, env=env, capture_output=True, text=True)
        seconds = time.perf_counter() - started
        if done.returncode != 0:
            raise RuntimeError(f"data make failed: {done.stderr.strip().splitlines()[-1:]}")
        return seconds
