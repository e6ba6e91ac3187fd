"""The queue under real concurrency: spawned processes against real SQLite files and a real PostgreSQL."""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from datetime import timedelta

import pytest
import store_workers

from db import JobSpec, open_store
from tests.clocks import StoreClock

SPAWN = multiprocessing.get_context("spawn")


def plan(store, count: int, name: str = "sweep"):
    specs = [
        JobSpec(f"hash-{i:04d}", "iql", "d4rl:hopper-medium-v2", i, {"seed": i}, 1000, "baseline")
        for i in range(count)
    ]
    return store.plan_sweep(name, "spec text", specs)


def gather(results, count: int, timeout: float = 60):
    return [results.get(timeout=timeout) for _ in range(count)]


@pytest.mark.slow
def test_six_processes_open_a_new_database_together_then_claim_300_jobs_exactly_once_without_lock_errors(
    db_url,
):
    start, results = SPAWN.Event(), SPAWN.Queue()
    workers = [
        SPAWN.Process(target=store_workers.claim_until_empty, args=(db_url, f"w{i}", start, results))
        for i in range(6)
    ]
    for worker in workers:
        worker.start()
    opened = gather(results, len(workers))  # all six opened the new database at once; some created it
    assert [report for report in opened if report[1] != "ready"] == []
    with open_store(db_url) as store:
        assert store.counts() == {status: 0 for status in store.counts()}
        plan(store, 300)
    start.set()
    reports = gather(results, len(workers))
    for worker in workers:
        worker.join(30)
    failures = [report[2] for report in reports if report[1] is None]
    assert failures == []
    claims = [job_id for _, claimed, _ in reports for job_id in claimed]
    assert len(claims) == 300
    assert len(set(claims)) == 300
    assert sum(lock_errors for *_, lock_errors in reports) == 0
    with open_store(db_url) as store:
        assert store.counts()["done"] == 300
        assert {job.attempts for job in store.jobs()} == {1}


def test_a_killed_workers_job_stays_leased_until_the_lease_expires_then_is_requeued_and_completes_once(db_url):
    lease = 30.0  # the dead worker's lease runs out on the test's clock, not on this machine's speed
    with open_store(db_url) as store:
        (job_id,) = plan(store, 1).new_job_ids
        claimed = SPAWN.Event()
        doomed = SPAWN.Process(target=store_workers.hold_a_lease, args=(db_url, lease, 0.05, claimed))
        doomed.start()
        assert claimed.wait(60), "the worker never claimed its job"
        first_beat = store.job(job_id).heartbeat_at
        deadline = time.monotonic() + 60
        while store.job(job_id).heartbeat_at == first_beat:  # it heartbeats
            assert time.monotonic() < deadline, "the worker never heartbeat"
            time.sleep(0.05)
        os.kill(doomed.pid, signal.SIGKILL)
        doomed.join(30)
        assert doomed.exitcode == -signal.SIGKILL
        held = store.job(job_id)
        assert (held.status, held.worker, held.attempts) == ("running", "doomed", 1)
        assert held.lease_expires_at == held.heartbeat_at + timedelta(seconds=lease)

    clock = StoreClock(held.lease_expires_at - timedelta(milliseconds=1))
    with open_store(db_url, clock=clock) as store:
        assert store.requeue_expired() == 0  # the lease is still valid: not taken away early
        assert store.job(job_id).status == "running"
        clock.advance(0.002)
        assert store.requeue_expired() == 1  # the first reaper pass after it expires
        assert (store.job(job_id).status, store.job(job_id).worker) == ("pending", None)

        rerun = store.claim("survivor", lease_seconds=30)
        assert (rerun.id, rerun.attempts) == (job_id, 2)
        assert store.write_eval(job_id, 1, 1.5, [11.0, 21.0], None) is False  # the dead worker's step stays
        assert store.write_eval(job_id, 2, 3.0, [30.0, 40.0], None) is True
        assert store.finish(job_id, "survivor")
        assert store.claim("survivor", lease_seconds=30) is None
        done = store.job(job_id)
        assert (done.status, done.attempts, done.worker) == ("done", 2, "survivor")
        assert [(e.step, e.returns) for e in store.evals(job_id)] == [(1, [10.0, 20.0]), (2, [30.0, 40.0])]
        assert store.counts() == {**{s: 0 for s in store.counts()}, "done": 1}
