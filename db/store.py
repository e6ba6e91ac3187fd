"""The results store and job queue. One module owns the queue's SQL and its guarantees:

- Atomic claim: one statement picks the oldest pending job and leases it (SQLite: `UPDATE ... RETURNING`
  inside BEGIN IMMEDIATE; PostgreSQL: the same with `FOR UPDATE SKIP LOCKED`), so two workers never get
  the same job from one pending state. A pack (`claim_pack`: jobs one program trains together) is picked
  and leased in one transaction the same way. On SQLite a writer waits for the lock (up to 30 s) instead of
  failing with 'database is locked'.
- At-least-once delivery: a worker extends its lease by heartbeats. One that dies stops; `requeue_expired`
  (run by every worker pool, every few seconds) puts a job whose lease expired back to pending, or fails it
  once it used `max_attempts` claims. A job can therefore start more than once, so
- results are idempotent: evals are keyed (job_id, step) and the first write wins; a checkpoint row is
  keyed (job_id, step) and the last path wins.
- Ownership: heartbeat, finish, fail, release, mark_diverged and mark_pruned act only while the caller
  holds the job (status running, worker = its name); otherwise they change nothing and return False. A
  worker whose heartbeat returns False has lost the job (expired, cancelled, pruned or reset) and must stop.
- Every write is one short transaction; leases use this machine's clock (keep cluster clocks in NTP sync).

`attempts` counts claims: a job runs its first attempt with attempts == 1. `release` (Ctrl-C) gives the job
back without counting the attempt. Open one Store per process (spawned workers open their own).

Store is this module's queue (planning, claims, leases, a held job's transitions) with two parts of its own:
db/admin.py (reset, cancel, prune, named locks) and db/results.py (evaluation and checkpoint rows, reads).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from datetime import UTC, datetime, timedelta

from sqlalchemy import Connection, Engine, case, func, literal, null, select, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.exc import OperationalError

from db import migrate, packing, planning
from db.admin import Admin
from db.engine import make_engine, shown, writer
from db.errors import StoreError
from db.filters import JobFilter, conditions, held_by_a_sweep
from db.records import Dropped, Job, JobSpec, PlanResult, job_from_row
from db.results import Results
from db.schema import UTCDateTime, jobs

# Running implies attempts >= 1 (the claim counted it), so the release cannot go below zero.
_RELEASED = dict(status="pending", worker=None, lease_expires_at=None, attempts=jobs.c.attempts - 1)


def open_store(url: str, clock: Callable[[], datetime] | None = None, *, create: bool = True) -> Store:
    """The store at `url`, creating the schema at head in a new database. `clock` (default: this machine's
    UTC clock) is the time leases are taken and judged by; tests pass one they control. create=False (every
    command that only reads or runs what is planned): a database not there yet raises StoreError and
    nothing is created, so a mistyped URL never makes an empty database.

    A database at an older revision raises SchemaError telling the user to run `ablate db upgrade`; one at
    a newer (unknown) revision raises SchemaError naming both revisions. Neither changes the database.
    """
    engine = make_engine(url)
    try:
        if not create:
            migrate.require_database(engine)
        migrate.ensure_head(engine)
    except BaseException:
        engine.dispose()
        raise
    return Store(engine, clock)


def _now() -> datetime:
    return datetime.now(UTC)


def _not_on(datasets: Sequence[str]) -> list:
    return [jobs.c.dataset.not_in(list(datasets))] if datasets else []


class Store(Admin, Results):
    """The queue and results of one database; get one with `open_store(url)`, close it (or use `with`)."""

    def __init__(self, engine: Engine, clock: Callable[[], datetime] | None = None):
        self.engine = engine  # for reading: pandas.read_sql(query, store.engine)
        self._now = clock or _now
        self._writer = writer(engine)
        self._insert = postgresql.insert if engine.dialect.name == "postgresql" else sqlite.insert

    def close(self) -> None:
        self.engine.dispose()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    @contextmanager
    def _write(self) -> Iterator[Connection]:
        try:
            with self._writer.begin() as connection:
                yield connection
        except OperationalError as error:
            if "readonly database" in str(error.orig):
                raise StoreError(f"database {shown(self.engine.url)} is read-only here (its file or folder cannot "
                                 "be written); copy it somewhere writable, or fix its permissions") from None
            raise

    @contextmanager
    def _read(self) -> Iterator[Connection]:
        with self.engine.connect() as connection:
            yield connection

    # ---- planning -------------------------------------------------------------------------------------

    def plan_sweep(self, name: str, spec_text: str, specs: Sequence[JobSpec], *, baseline: str | None = None,
                   running_window: int | None = None, eval_every: int | None = None,
                   prune: bool = False) -> PlanResult:
        """In ONE transaction: upsert the sweep by name (its spec text and report settings replaced: the
        baseline's label, the running window L, the evaluation period), insert the jobs whose config_hash
        is new, and make the sweep's sweep_jobs exactly `specs` (hash, variant) pairs. Job ids are listed
        in the order of the specs' first occurrences.

        Jobs dropped from the sweep keep their rows and results. One that no other sweep holds is in no
        sweep afterwards, and no worker claims it: when any of those is pending or running, the plan raises
        DroppedJobsError and writes nothing, unless `prune`, which cancels them (PlanResult.dropped and
        .cancelled say what went). Planning the same list again inserts nothing. The same hash under two
        variants gives one job with two labels.
        """
        settings = {"baseline": baseline, "running_window": running_window, "eval_every": eval_every}
        with self._write() as connection:
            return planning.plan_sweep(connection, self._insert, name, spec_text, specs, self._now(), settings,
                                       prune)

    def known_hashes(self, hashes: Iterable[str]) -> set[str]:
        """The subset of `hashes` already planned (for `ablate plan --dry-run`)."""
        with self._read() as connection:
            return set(planning.ids_by_hash(connection, list(dict.fromkeys(hashes))))

    def dropped_by(self, name: str, hashes: Iterable[str]) -> Dropped | None:
        """What planning sweep `name` with `hashes` would drop (see plan_sweep); reads only."""
        with self._read() as connection:
            return planning.dropped(connection, name, list(dict.fromkeys(hashes)))

    # ---- the queue ------------------------------------------------------------------------------------

    def claim(
        self,
        worker: str,
        lease_seconds: float,
        filter: JobFilter | None = None,
        code_version: str | None = None,
        skip_datasets: Sequence[str] = (),
        device: str | None = None,
    ) -> Job | None:
        """Lease the oldest pending job (matching `filter`, on none of `skip_datasets`, held by a planned sweep)
        to `worker`, or None when there is none. `device`: where the worker trains it (stored with the job).
        A job that re-planning dropped from every sweep is never claimed."""
        with self._write() as connection:
            candidate = (
                select(jobs.c.id)
                .where(jobs.c.status == "pending", held_by_a_sweep(), *conditions(connection, filter),
                       *_not_on(skip_datasets))
                .order_by(jobs.c.id)
                .limit(1)
                .with_for_update(skip_locked=True)
                .correlate(None)
            )
            statement = (
                update(jobs)
                .where(jobs.c.id == candidate.scalar_subquery())
                .values(**self._claimed(worker, lease_seconds, code_version, device, 1))
                .returning(*jobs.c)
            )
            row = connection.execute(statement).first()
        return None if row is None else job_from_row(row)

    def claim_pack(
        self,
        worker: str,
        lease_seconds: float,
        size: int,
        key: Callable[[dict], Hashable | None],
        filter: JobFilter | None = None,
        code_version: str | None = None,
        skip_datasets: Sequence[str] = (),
        device: str | None = None,
        window: int = packing.WINDOW,
    ) -> list[Job]:
        """Lease a pack to `worker` in ONE transaction: the oldest pending job (as `claim` picks it) and up to
        size - 1 more whose `key(config)` equals its own (not None), oldest first, from the next `window`
        pending jobs of its algorithm and length (see db.packing). [] when nothing is pending; each job
        records the pack's size. The lease, heartbeats and every other transition stay per job."""
        if size < 1:
            raise ValueError(f"a pack holds at least one job, not {size}")
        with self._write() as connection:
            terms = [held_by_a_sweep(), *conditions(connection, filter), *_not_on(skip_datasets)]
            ids = packing.pick(connection, terms, size, key, window)
            if not ids:
                return []
            statement = (
                update(jobs)
                .where(jobs.c.id.in_(ids))
                .values(**self._claimed(worker, lease_seconds, code_version, device, len(ids)))
                .returning(*jobs.c)
            )
            rows = connection.execute(statement).all()
        return sorted((job_from_row(row) for row in rows), key=lambda job: job.id)

    def _claimed(self, worker: str, lease_seconds: float, code_version: str | None, device: str | None,
                 pack_size: int) -> dict:
        now = self._now()
        values = dict(
            status="running",
            worker=worker,
            attempts=jobs.c.attempts + 1,
            heartbeat_at=now,
            lease_expires_at=now + timedelta(seconds=lease_seconds),
            started_at=now,
            finished_at=None,
            activity=None,
            device=device,
            pack_size=pack_size,
        )
        if code_version is not None:
            values["code_version"] = code_version
        return values

    def heartbeat(
        self,
        job_id: int,
        worker: str,
        lease_seconds: float,
        steps_done: int | None = None,
        steps_per_sec: float | None = None,
    ) -> bool:
        """Extend the lease to now + lease_seconds and record progress. False: the lease is lost, stop."""
        now = self._now()
        values = dict(heartbeat_at=now, lease_expires_at=now + timedelta(seconds=lease_seconds))
        if steps_done is not None:
            values["steps_done"] = int(steps_done)
        if steps_per_sec is not None:
            values["steps_per_sec"] = float(steps_per_sec)
        return self._transition(job_id, worker, values)

    def set_activity(self, job_id: int, worker: str, activity: str | None, restart_clock: bool = False) -> bool:
        """Say what the job's worker does before training (None: it trains now). restart_clock: its training
        starts now (started_at), so its speed leaves out the time spent before, e.g. making its dataset."""
        values: dict = dict(activity=activity)
        if restart_clock:
            values["started_at"] = self._now()
        return self._transition(job_id, worker, values)

    def requeue_expired(self) -> int:
        """Expired leases back to pending, or failed once max_attempts claims are used; returns how many."""
        return self._requeue(jobs.c.lease_expires_at < self._now(), "stopped heartbeating")

    def requeue_worker(self, worker: str) -> int:
        """The jobs `worker` holds, as if their leases had expired now: for a worker known to be dead (its
        pool saw the process exit), so its job need not wait out the lease. Returns how many."""
        return self._requeue(jobs.c.worker == worker, "exited while holding the job")

    def _requeue(self, which, why: str) -> int:
        now = self._now()
        exhausted = jobs.c.attempts >= jobs.c.max_attempts
        message = literal("worker ") + func.coalesce(jobs.c.worker, "?") + literal(f" {why}")
        statement = (
            update(jobs)
            .where(jobs.c.status == "running", which)
            .values(
                status=case((exhausted, "failed"), else_="pending"),
                worker=case((exhausted, jobs.c.worker), else_=null()),
                finished_at=case((exhausted, literal(now, UTCDateTime())), else_=null()),
                lease_expires_at=None,
                error=message,
            )
        )
        with self._write() as connection:
            return connection.execute(statement).rowcount

    def release(self, job_id: int, worker: str) -> bool:
        """Give the job back (Ctrl-C): pending again, this attempt not counted against it."""
        return self._transition(job_id, worker, _RELEASED)

    def release_worker(self, worker: str) -> int:
        """Give back every job `worker` holds, attempts not counted (its pool was interrupted)."""
        statement = update(jobs).where(jobs.c.status == "running", jobs.c.worker == worker).values(_RELEASED)
        with self._write() as connection:
            return connection.execute(statement).rowcount

    def finish(self, job_id: int, worker: str) -> bool:
        """The job ran to total_steps: done."""
        return self._transition(
            job_id,
            worker,
            dict(
                status="done",
                finished_at=self._now(),
                lease_expires_at=None,
                error=None,
                steps_done=jobs.c.total_steps,
            ),
        )

    def fail(self, job_id: int, worker: str, error: str, retry: bool) -> bool:
        """Record `error`. retry: pending again unless max_attempts claims are used; else failed now."""
        now = self._now()
        if not retry:
            return self._transition(
                job_id, worker, dict(status="failed", finished_at=now, lease_expires_at=None, error=error)
            )
        exhausted = jobs.c.attempts >= jobs.c.max_attempts
        return self._transition(
            job_id,
            worker,
            dict(
                status=case((exhausted, "failed"), else_="pending"),
                worker=case((exhausted, jobs.c.worker), else_=null()),
                finished_at=case((exhausted, literal(now, UTCDateTime())), else_=null()),
                lease_expires_at=None,
                error=error,
            ),
        )

    def mark_diverged(self, job_id: int, worker: str, step: int, error: str) -> bool:
        """The run produced non-finite values at `step`: diverged, a result of its own (not retried)."""
        return self._transition(
            job_id,
            worker,
            dict(
                status="diverged",
                steps_done=int(step),
                error=error,
                finished_at=self._now(),
                lease_expires_at=None,
            ),
        )

    def mark_pruned(self, job_id: int, worker: str, step: int, reason: str = "pruned") -> bool:
        """Stopped early on purpose at `step` (a tuner's pruner): pruned, not retried."""
        return self._transition(
            job_id,
            worker,
            dict(
                status="pruned", steps_done=int(step), error=reason, finished_at=self._now(), lease_expires_at=None
            ),
        )

    def _transition(self, job_id: int, worker: str, values: dict) -> bool:
        statement = (
            update(jobs)
            .where(jobs.c.id == job_id, jobs.c.worker == worker, jobs.c.status == "running")
            .values(**values)
        )
        with self._write() as connection:
            return connection.execute(statement).rowcount == 1
