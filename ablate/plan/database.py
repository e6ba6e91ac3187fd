"""A plan into the results store: in one transaction, or (dry run) compared with it without writing."""

from __future__ import annotations

import json

from sqlalchemy import select

from ablate.plan.expand import Plan
from ablate.plan.speed import SpeedModel
from db import JobSpec, PlanResult, Store, open_store
from db.migrate import check, current
from db.schema import jobs


def job_specs(plan: Plan) -> list[JobSpec]:
    return [JobSpec(config_hash=job.config_hash, algo=job.algo, dataset=job.dataset, seed=job.seed,
                    config=job.config, total_steps=job.total_steps, variant=job.variant) for job in plan.jobs]


def commit(plan: Plan, store: Store) -> PlanResult:
    """Upsert the sweep, insert its new jobs and set its labels, all in the store's one transaction."""
    train = plan.sweep.train
    return store.plan_sweep(plan.sweep.name, plan.text, job_specs(plan), baseline=plan.baseline,
                            running_window=train.running_window, eval_every=train.eval_every)


def preview(plan: Plan, url: str) -> tuple[set[str], SpeedModel]:
    """(hashes already planned, measured speeds) for a dry run; writes nothing, creates no file.

    A database that does not exist yet (or has no ablate schema) holds nothing; one at another schema
    revision is refused as `open_store` would refuse it.
    """
    state = current(url)
    check(state)
    if not state.exists or state.fresh:
        return set(), SpeedModel()
    with open_store(url) as store:
        return store.known_hashes(job.config_hash for job in plan.jobs), measured_speeds(store)


def measured_speeds(store: Store) -> SpeedModel:
    """A speed model from the finished jobs: total steps over wall time for a job that ran in one go
    (evaluation included), else the rate its worker last reported; a job trained in a pack of K counts K
    times that, its worker's throughput."""
    query = select(jobs.c.config, jobs.c.total_steps, jobs.c.attempts, jobs.c.started_at, jobs.c.finished_at,
                   jobs.c.steps_per_sec, jobs.c.pack_size).where(jobs.c.status == "done")
    finished = []
    with store.engine.connect() as connection:
        for config, total, attempts, started, ended, reported, pack in connection.execute(query):
            config = json.loads(config) if isinstance(config, str) else config
            seconds = (ended - started).total_seconds() if started and ended else 0.0
            rate = total / seconds if attempts == 1 and seconds > 0 else reported
            finished.append((config, rate * (pack or 1) if rate else rate))
    return SpeedModel(finished)
