"""Worker bodies for the multi-process tests: run in spawned processes, so importable and JAX-free."""

from __future__ import annotations

import time
import traceback

from sqlalchemy.exc import OperationalError

from db import open_store


def claim_until_empty(url: str, worker: str, start, results) -> None:
    """Open the store (maybe creating it), report ready, wait for `start`, then claim and finish jobs until
    none is pending; report (worker, claimed ids, lock errors), or (worker, None, traceback) on failure."""
    try:
        with open_store(url) as store:
            results.put((worker, "ready", 0))
            if not start.wait(60):
                raise TimeoutError("never told to start")
            claimed, lock_errors = [], 0
            while True:
                try:
                    job = store.claim(worker, lease_seconds=60)
                except OperationalError as error:
                    if "locked" not in str(error):
                        raise
                    lock_errors += 1
                    continue
                if job is None:
                    break
                claimed.append(job.id)
                assert store.finish(job.id, worker)
            results.put((worker, claimed, lock_errors))
    except BaseException:
        results.put((worker, None, traceback.format_exc()))


def hold_a_lease(url: str, lease_seconds: float, beat_seconds: float, claimed) -> None:
    """Claim one job, write its first evaluation, then heartbeat forever (until SIGKILLed)."""
    with open_store(url) as store:
        job = store.claim("doomed", lease_seconds)
        store.write_eval(job.id, 1, 1.0, [10.0, 20.0], None)
        claimed.set()
        while store.heartbeat(job.id, "doomed", lease_seconds, steps_done=1):
            time.sleep(beat_seconds)


def hold_a_lock(url: str, name: str, held) -> None:
    """Take the named lock, report it, then hold it forever (until SIGKILLed)."""
    with open_store(url) as store, store.lock(name) as got:
        assert got
        held.set()
        while True:
            time.sleep(1)


def pack_key(config: dict):
    """The key a packing worker would give: jobs of one `group` share a program."""
    return config.get("group")


def claim_packs_until_empty(url: str, worker: str, size: int, start, results) -> None:
    """As claim_until_empty, with packs of up to `size` jobs of one group: report (worker, packs, lock errors)."""
    try:
        with open_store(url) as store:
            results.put((worker, "ready", 0))
            if not start.wait(60):
                raise TimeoutError("never told to start")
            packs, lock_errors = [], 0
            while True:
                try:
                    pack = store.claim_pack(worker, 60, size, pack_key)
                except OperationalError as error:
                    if "locked" not in str(error):
                        raise
                    lock_errors += 1
                    continue
                if not pack:
                    break
                packs.append([(job.id, job.config["group"]) for job in pack])
                for job in pack:
                    assert store.finish(job.id, worker)
            results.put((worker, packs, lock_errors))
    except BaseException:
        results.put((worker, None, traceback.format_exc()))
