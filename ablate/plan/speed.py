"""How fast a job will train on one core here: measured where jobs of its structure finished, else estimated.

An update costs a fixed overhead (the many small XLA kernels of one step, ~1 ms on one core) plus work that
grows with the batch, the networks' matmuls and the sampled actions pushed through them. The work is a rough
closed form per algorithm (`work`), calibrated against a throughput:
  - measured: finished jobs with the same structure (algorithm and static choices): their mean speed;
  - scaled: finished jobs of the same algorithm with other sizes: their throughput, applied to this work;
  - default: the speeds `ablate bench agents` measured for each preset at obs 17, act 6, batch 256, 256-256
    networks on one pinned core of this machine, applied to this work; for an algorithm not measured there
    yet, DEFAULT_STEPS_PER_SEC, the same for every configuration.
A finished job's speed is its total steps over its wall time (evaluation included) when it ran in one go.
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from agents.choices import split
from agents.presets import resolve

OVERHEAD_SECONDS = 1.0e-3
# `ablate bench agents`, 2-core VM, December 2026. muzero: 0.183 steps/s measured beside IQL's 121.6 on another
# of these VMs' CPUs (IQL's figure below is 162), so 0.183 x 162 / 121.6
REFERENCE_STEPS_PER_SEC: dict[str, tuple[str, float]] = {
    "bc": ("bc", 752.0),
    "td3_bc": ("td3_bc", 216.0),
    "sac": ("sac", 118.0),
    "cql": ("cql_plus", 1.65),
    "crr": ("crr_plus", 22.0),
    "iql": ("iql", 162.0),
    "onestep": ("onestep", 299.0),
    "muzero": ("muzero", 0.24),
}
# An algorithm without a reference above nor finished jobs: about the median of the references (a guess,
# said as such in the plan's table), until `ablate bench agents` measures it and it gets a line there.
DEFAULT_STEPS_PER_SEC = 150.0
DEFAULT_NETWORK_PASSES = 12.0  # per transition, for scaling measured jobs of an algorithm without a formula
BENCH_SHAPE = {"batch_size": 256, "hidden_dims": [256, 256]}
# what differed from today's preset, in the work model, when its reference speed was measured
REFERENCE_CHANGES: dict[str, dict[str, Any]] = {"sac": {"sac.backup": "sample"}}
_IN, _OUT = 24, 12  # typical input (obs + act) and output widths; only the hidden layers matter much


@dataclass(frozen=True)
class Speed:
    steps_per_sec: float
    finished_jobs: int  # how many finished jobs the figure comes from (0: the benchmark reference)
    source: str  # "measured", "scaled", "default" (the benchmark's reference) or "guess" (DEFAULT_STEPS_PER_SEC)


def network_passes(config: Mapping[str, Any]) -> float:
    """Network passes per transition in one update (forward = 1, forward + backward = 3), roughly."""
    algo = config["algo"]
    if algo == "bc":
        return 3.0
    if algo == "td3_bc":
        return 12.0  # twin critics trained, target actor and critics, the actor every second step
    if algo == "sac":  # the max backup pushes backup_samples next actions through both target critics
        return 18.0 + (2.0 * (config["sac.backup_samples"] - 1) if config["sac.backup"] == "max" else 0.0)
    if algo == "cql":
        return 18.0 + 18.0 * config["cql.n_actions"]  # 3 n sampled actions through both critics, trained
    if algo == "crr":
        critics = 2 if config["crr.double_q"] else 1
        return 3 * critics + 1 + critics + 3 + critics * config["crr.n_samples"]
    if algo == "iql":
        return 14.0
    if algo == "onestep":
        behaviour, sarsa = config["onestep.beta_fraction"], config["onestep.q_fraction"]
        return 3 * behaviour + 4 * sarsa + (3 + config["onestep.n_samples"]) * (1 - behaviour - sarsa)
    if algo == "muzero":
        unroll, td_steps = config["muzero.unroll"], config["muzero.td_steps"]
        trained = 3 * (2 * unroll + 2)  # h, K steps of g, K + 1 of f; forward and backward
        bootstraps = 2 * (unroll + td_steps + 1)  # the target network's h and f at every observation
        reanalysed = (unroll + 1) * (2 + 2 * config["muzero.simulations"])  # h and f, then g and f per simulation
        return trained + bootstraps + reanalysed
    return DEFAULT_NETWORK_PASSES


def work(config: Mapping[str, Any]) -> float:
    dims = list(config["hidden_dims"])
    layers = _IN * dims[0] + sum(a * b for a, b in zip(dims, dims[1:], strict=False)) + dims[-1] * _OUT
    return float(config["batch_size"]) * layers * network_passes(config)


def _throughput(config: Mapping[str, Any], steps_per_sec: float) -> float | None:
    compute = 1.0 / steps_per_sec - OVERHEAD_SECONDS
    return work(config) / compute if compute > 0.1 * OVERHEAD_SECONDS else None


def _speed(config: Mapping[str, Any], throughput: float) -> float:
    return 1.0 / (OVERHEAD_SECONDS + work(config) / throughput)


class SpeedModel:
    """Speeds for planned configurations from finished jobs' (configuration, steps/s) pairs."""

    def __init__(self, finished: Iterable[tuple[Mapping[str, Any], float]] = ()):
        by_structure: dict[tuple, list[float]] = {}
        by_algo: dict[str, list[float]] = {}
        for config, steps_per_sec in finished:
            if not steps_per_sec or steps_per_sec <= 0:
                continue
            by_structure.setdefault(split(config)[0], []).append(steps_per_sec)
            throughput = _throughput(config, steps_per_sec)
            if throughput is not None:
                by_algo.setdefault(config["algo"], []).append(throughput)
        self._structure = {key: (statistics.fmean(v), len(v)) for key, v in by_structure.items()}
        self._algo = {key: (statistics.fmean(v), len(v)) for key, v in by_algo.items()}

    def speed(self, config: Mapping[str, Any]) -> Speed:
        measured = self._structure.get(split(config)[0])
        if measured is not None:
            return Speed(measured[0], measured[1], "measured")
        algo = config["algo"]
        if algo in self._algo:
            throughput, count = self._algo[algo]
            return Speed(_speed(config, throughput), count, "scaled")
        if algo not in REFERENCE_STEPS_PER_SEC:
            return Speed(DEFAULT_STEPS_PER_SEC, 0, "guess")
        return Speed(_speed(config, reference_throughput(algo)), 0, "default")


def reference_throughput(algo: str) -> float:
    preset, steps_per_sec = REFERENCE_STEPS_PER_SEC[algo]
    throughput = _throughput(resolve(preset, {**BENCH_SHAPE, **REFERENCE_CHANGES.get(algo, {})}), steps_per_sec)
    assert throughput is not None, f"reference speed of {preset} is above the overhead's ceiling"
    return throughput
