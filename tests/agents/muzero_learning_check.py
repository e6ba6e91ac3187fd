"""Issue 36's learning check at equal steps, too long for a test: MuZero's preset search in agents/muzero.py's
own pUCT loop against the same search through mctx.muzero_policy (through_mctx=True), both trained on the
pendulum learning test's data and configuration (test_learning_muzero.py) from many seeds, each state scored
acting by search and by the policy alone (muzero.act: policy).

    .venv/bin/python tests/agents/muzero_learning_check.py --seeds 32 [--episodes 10] [--out FILE]

One process per build, each pinned to its own core when there are two; the rows go to FILE (JSON lines), the
summary (mean, standard error, the seed-paired difference) to stdout. Results: docs/PERFORMANCE.md.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BUILDS = ("own", "mctx")


def train_and_score(build: str, seeds: list[int], episodes: int, out: Path) -> None:
    sys.path[:0] = [str(HERE), str(HERE.parents[1])]
    import jax
    from offline_pendulum import collect, evaluate
    from test_learning_muzero import SMALL, STEPS, pendulum_episodes

    import agents.muzero as muzero
    from agents import hyperparameters, make_agent
    from agents.presets import resolve

    if build == "mctx":
        muzero.make_search = functools.partial(muzero.make_search, through_mctx=True)
    data = collect([(0.1, 0.0)] * 10 + [(0.3, 0.0)] * 10 + [(0.3, 0.2)] * 20 + [(0.0, 1.0)] * 50, seed=0)
    config = resolve("muzero", SMALL)
    agent = make_agent(config, 4, 1)
    by_policy = make_agent(resolve("muzero", {**SMALL, "muzero.act": "policy"}), 4, 1)
    dataset = pendulum_episodes(data)
    for seed in seeds:
        started = time.process_time()
        state = agent.init(jax.random.key(seed), hyperparameters(config, STEPS))
        state, _ = agent.train_chunk(state, dataset, jax.random.key(seed + 1), STEPS)
        jax.block_until_ready(state)
        row = {"build": build, "seed": seed, "train_cpu_s": round(time.process_time() - started, 2),
               "search": evaluate(agent, state, episodes=episodes),
               "policy": evaluate(by_policy, state, episodes=episodes)}
        with open(out, "a") as file:
            file.write(json.dumps(row) + "\n")


def summary(rows: list[dict]) -> list[str]:
    import numpy as np

    def mean_se(values) -> str:
        values = np.asarray(values, float)
        return f"{values.mean():6.1f} +- {values.std(ddof=1) / np.sqrt(len(values)):4.1f}"

    by = {(row["build"], row["seed"]): row for row in rows}
    seeds = sorted({seed for build, seed in by if all((b, seed) in by for b in BUILDS)})
    lines = [f"{len(seeds)} seeds in both builds; mean return +- standard error"]
    for mode in ("search", "policy"):
        cells = [f"{build} {mean_se([by[build, s][mode] for s in seeds])}" for build in BUILDS]
        paired = mean_se([by["own", s][mode] - by["mctx", s][mode] for s in seeds])
        lines.append(f"acting by {mode:6s}: " + ", ".join(cells) + f"; own - mctx per seed {paired}")
    for build in BUILDS:
        gains = [by[build, s]["search"] - by[build, s]["policy"] for s in seeds]
        lines.append(f"{build}: search - policy {mean_se(gains)}")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=32)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--out", type=Path, default=Path("muzero-learning.jsonl"))
    parser.add_argument("--build", choices=BUILDS, help=argparse.SUPPRESS)  # one build's process
    args = parser.parse_args()
    seeds = list(range(args.seeds))
    if args.build:
        train_and_score(args.build, seeds, args.episodes, args.out)
        return
    args.out.unlink(missing_ok=True)
    cores = sorted(os.sched_getaffinity(0))
    children = []
    for index, build in enumerate(BUILDS):
        pin = ["taskset", "-c", str(cores[index % len(cores)])] if len(cores) > 1 else []
        children.append(subprocess.Popen([*pin, sys.executable, __file__, "--build", build, "--seeds",
                                          str(args.seeds), "--episodes", str(args.episodes), "--out", str(args.out)]))
    if any(child.wait() for child in children):
        sys.exit("a build's process failed")
    print("\n".join(summary([json.loads(line) for line in args.out.read_text().splitlines()])))


if __name__ == "__main__":
    main()
