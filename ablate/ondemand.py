"""Datasets on demand: a job whose dataset is made here (dmc:, gym:) and missing makes it before it trains.

The dataset factory's lock (`ablate.data.factory.dataset_lock`, given the worker's database lock: so on
every machine using the database) makes each task once across processes. A worker that finds the lock taken
gives its job back and takes one whose data is there or can be made now; when only jobs waiting for that
dataset are left, it waits for the maker and then trains (see ablate.worker). The dataset is made with the recipe the job's sweep gave (`make:`: size, seed, generator
settings), else with `ablate data make`'s defaults. While a worker makes or waits, its job's `activity` says
so with the stage's progress (`ablate run`'s display and `ablate status` show it), and its log gets a line
at every tenth of each stage.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from typing import Any

from ablate.data import local
from ablate.data.names import DatasetName, parse


class Stopped(Exception):
    """The worker was asked to stop while it made or waited for a dataset (levels already written stay)."""


def missing(config: Mapping[str, Any]) -> DatasetName | None:
    """The job's dataset when it is made here and not made yet, else None."""
    name = parse(config["dataset"])
    return name if name.made_locally and not local.is_made(name) else None


def make_for(config: Mapping[str, Any], *, wait: bool, report: Callable[[str, int, int], None] | None = None,
             log: Callable[[str], None] = print, database_lock=None) -> bool:
    """Make the job's dataset with its sweep's recipe; False when another process is making it (wait=False).
    `database_lock` (the worker's `store.lock`) makes it once across machines, see factory.dataset_lock."""
    from ablate.data.factory import DEFAULT_SIZE, generator_for, make_dataset

    name = parse(config["dataset"])
    recipe = config.get("make") or {}
    return make_dataset(name, size=recipe.get("size") or DEFAULT_SIZE, seed=int(recipe.get("seed") or 0),
                        generator=generator_for(name, recipe.get("generator")), wait=wait, log=log,
                        report=report, database_lock=database_lock)


class Reporter:
    """The factory's `report(stage, done, total)` as the job's activity (written when the percentage moves)
    and a log line per tenth; raises Stopped once `stop` is set, which ends the making."""

    def __init__(self, name: DatasetName, set_activity: Callable[[str], Any], log: Callable[[str], None],
                 stop: threading.Event):
        self.name, self.set_activity, self.log, self.stop = name, set_activity, log, stop
        self._written: tuple | None = None
        self._logged: tuple | None = None

    def __call__(self, stage: str, done: int, total: int) -> None:
        if self.stop.is_set():
            raise Stopped(f"stopped while making dataset {self.name}")
        done = min(done, total)  # a rollout's last episode may run past the size (it is cut when written)
        text = f"making dataset {self.name}: {stage} {done:,}/{total:,}"
        share = done / total if total else 0.0
        if (stage, int(100 * share)) != self._written:
            self._written = (stage, int(100 * share))
            self.set_activity(text)
        if (stage, int(10 * share)) != self._logged:
            self._logged = (stage, int(10 * share))
            self.log(text)
