"""Benchmarks: each module `ablate.bench.<name>` exposes `run(quick: bool) -> list[Figure]`.

A figure is one measured number beside its goal. Benchmarks measure their own reference in the same run
(a matmul roofline, raw env stepping speed, one pinned agent alone), so figures can be ratios that survive
a noisy shared machine.
"""

from __future__ import annotations

import multiprocessing
import os
import statistics
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass


def in_fresh_process(fn: Callable, *args, core: int | None = None):
    """fn(*args) in a fresh spawned interpreter, pinned to `core` (when given) before anything there imports
    JAX (XLA sizes its thread pool from the affinity mask); returns fn's result, or re-raises its exception."""
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"), initializer=_pin,
                             initargs=(core,)) as pool:
        return pool.submit(fn, *args).result()


def _pin(core: int | None) -> None:
    if core is not None:
        os.sched_setaffinity(0, {core})


class Skipped(Exception):  # noqa: N818 - a suite raises it to say why it has nothing to measure here
    """A suite that cannot run on this machine (e.g. no GPU); the runner prints the reason and goes on."""


@dataclass(frozen=True)
class Figure:
    bench: str
    figure: str
    value: float
    unit: str
    goal: str  # e.g. ">= 0.75", "< 2"; empty when the figure is informational
    passed: bool | None  # None when there is no goal
    low: float | None = None  # min over repeats
    high: float | None = None  # max over repeats

    def as_json(self) -> dict:
        row = asdict(self)
        row["pass"] = row.pop("passed")
        return row


def meets(value: float, goal: str) -> bool | None:
    """Whether `value` meets a goal written as '>= 0.75', '> 1', '<= 2', '< 3'; None for no goal."""
    goal = goal.strip()
    if not goal:
        return None
    for op in (">=", "<=", ">", "<"):
        if goal.startswith(op):
            bound = float(goal[len(op):].split()[0])
            return {">=": value >= bound, "<=": value <= bound, ">": value > bound, "<": value < bound}[op]
    raise ValueError(f"goal {goal!r} is not of the form '>= x', '<= x', '> x' or '< x'")


@dataclass(frozen=True)
class Timing:
    median: float
    low: float
    high: float
    samples: tuple[float, ...]


def time_repeated(fn: Callable[[], object], repeats: int = 5, warmup: int = 1) -> Timing:
    """Seconds per call of `fn`: `warmup` calls discarded, then `repeats` timed calls."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return Timing(statistics.median(samples), min(samples), max(samples), tuple(samples))


def figure(bench: str, name: str, value: float, unit: str, goal: str = "",
           low: float | None = None, high: float | None = None) -> Figure:
    """A Figure of plain Python numbers: a suite may hand in numpy or JAX scalars (whose comparisons give
    numpy bools, which json cannot write)."""
    value = float(value)
    return Figure(bench, name, value, unit, goal, meets(value, goal),
                  None if low is None else float(low), None if high is None else float(high))
