"""Claiming packs (jobs one worker trains as one program), on SQLite and PostgreSQL: one transaction picks the
oldest pending job and its companions of the same key; concurrent packers never share a job."""

from __future__ import annotations

import multiprocessing

import pytest

from db import JobFilter, JobSpec, open_store
from tests.db import store_workers

SPAWN = multiprocessing.get_context("spawn")


def specs(groups: list[str | None], algo: str = "iql", steps: int = 100, dataset: str = "d4rl:a") -> list[JobSpec]:
    return [JobSpec(f"{algo}-{steps}-{dataset}-{i}", algo, dataset, i, {"i": i, "group": group}, steps, "v")
            for i, group in enumerate(groups)]


@pytest.fixture
def store(db_url):
    with open_store(db_url) as opened:
        yield opened


def test_a_pack_is_the_oldest_pending_job_and_the_next_ones_of_its_key_leased_together(store):
    store.plan_sweep("s", "x", specs(["a", "b", "a", "a", "b", "a"]))
    pack = store.claim_pack("w1", 60, 3, store_workers.pack_key, device="cuda:0 test")
    assert [job.config["i"] for job in pack] == [0, 2, 3]
    assert {(job.status, job.worker, job.attempts, job.pack_size, job.device) for job in pack} == {
        ("running", "w1", 1, 3, "cuda:0 test")}
    assert all(job.lease_expires_at is not None for job in pack)
    second = store.claim_pack("w2", 60, 3, store_workers.pack_key)
    assert [job.config["i"] for job in second] == [1, 4]  # group b has two; the pack is what there is
    assert [job.config["i"] for job in store.claim_pack("w3", 60, 3, store_workers.pack_key)] == [5]
    assert store.claim_pack("w3", 60, 3, store_workers.pack_key) == []
    assert store.counts()["running"] == 6


def test_a_job_without_a_key_or_a_pack_of_one_is_claimed_alone(store):
    store.plan_sweep("s", "x", specs([None, None, "a", "a"]))
    assert [job.config["i"] for job in store.claim_pack("w", 60, 4, store_workers.pack_key)] == [0]
    assert [job.config["i"] for job in store.claim_pack("w", 60, 1, store_workers.pack_key)] == [1]
    assert [job.pack_size for job in store.claim_pack("w", 60, 4, store_workers.pack_key)] == [2, 2]
    with pytest.raises(ValueError, match="at least one"):
        store.claim_pack("w", 60, 0, store_workers.pack_key)


def test_companions_share_the_leads_algorithm_and_length_and_honour_the_filter_and_skipped_datasets(store):
    store.plan_sweep("s", "x", specs(["a"] * 2, algo="iql") + specs(["a"] * 2, algo="crr")
                     + specs(["a"] * 2, algo="iql", steps=200) + specs(["a"] * 2, algo="iql", dataset="d4rl:b"))
    pack = store.claim_pack("w", 60, 8, store_workers.pack_key, filter=JobFilter(algo="iql"),
                            skip_datasets=["d4rl:b"])
    assert [(job.algo, job.total_steps, job.dataset) for job in pack] == [("iql", 100, "d4rl:a")] * 2
    rest = store.claim_pack("w", 60, 8, store_workers.pack_key, filter=JobFilter(algo="iql"))
    assert [(job.total_steps, job.dataset) for job in rest] == [(200, "d4rl:a")] * 2
    assert store.claim("w", 60, JobFilter(algo="crr"), device="cpu").device == "cpu"


def test_companions_are_looked_for_within_the_window_only(store):
    store.plan_sweep("s", "x", specs(["a", "b", "b", "a", "a"]))
    pack = store.claim_pack("w", 60, 3, store_workers.pack_key, window=2)
    assert [job.config["i"] for job in pack] == [0]  # jobs 3 and 4 lie past the two rows looked at


def test_four_packers_claim_every_job_exactly_once_in_packs_of_one_key_without_lock_errors(db_url):
    with open_store(db_url) as store:
        store.plan_sweep("s", "x", specs([("a", "b", "c")[i % 3] for i in range(90)]))
    start, results = SPAWN.Event(), SPAWN.Queue()
    workers = [SPAWN.Process(target=store_workers.claim_packs_until_empty, args=(db_url, f"w{i}", 4, start, results))
               for i in range(4)]
    for worker in workers:
        worker.start()
    assert [report for report in (results.get(timeout=60) for _ in workers) if report[1] != "ready"] == []
    start.set()
    reports = [results.get(timeout=120) for _ in workers]
    for worker in workers:
        worker.join(30)
    assert [report[2] for report in reports if report[1] is None] == []
    packs = [pack for _, claimed, _ in reports for pack in claimed]
    claimed = [job_id for pack in packs for job_id, _ in pack]
    assert sorted(claimed) == sorted(set(claimed)) and len(claimed) == 90
    assert all(len({group for _, group in pack}) == 1 and 1 <= len(pack) <= 4 for pack in packs)
    assert sum(lock_errors for *_, lock_errors in reports) == 0
