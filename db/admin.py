"""The store's bulk changes a user or a tuner asks for (`ablate db reset`, `ablate cancel`, a pruned trial) and
the database's named locks: a part of `db.store.Store` (a mixin using its connections and clock)."""

from __future__ import annotations

from contextlib import AbstractContextManager

from sqlalchemy import delete, exists, select, update

from db import locks, planning
from db.filters import JobFilter, conditions
from db.schema import checkpoints, evals, jobs

RESETTABLE = ("failed", "diverged", "pruned", "cancelled")  # reset's statuses unless the filter names some
CANCELLABLE = ("pending", "running")


class Admin:
    """Store's reset, cancel, prune and lock (self._write, self._now and self.engine are the Store's)."""

    def reset(self, filter: JobFilter) -> int:
        """Matching jobs back to pending from scratch (attempts 0, no error); their evals and checkpoint rows
        are deleted (checkpoint files are left on disk). Without a status in the filter, only failed,
        diverged, pruned and cancelled jobs are reset; name 'done' or 'running' to reset those. Returns how many
        changed: a pending job that never ran (no attempt, no step, no result) is left as it is, not counted."""
        untouched = (jobs.c.status == "pending") & (jobs.c.attempts == 0) & (jobs.c.steps_done == 0) & (
            jobs.c.error.is_(None)) & ~exists(select(evals.c.job_id).where(evals.c.job_id == jobs.c.id)) & ~exists(
            select(checkpoints.c.job_id).where(checkpoints.c.job_id == jobs.c.id))
        with self._write() as connection:
            ids = list(
                connection.execute(
                    select(jobs.c.id).where(*conditions(connection, filter, RESETTABLE), ~untouched)
                ).scalars()
            )
            for chunk in planning.chunks(ids):
                connection.execute(delete(evals).where(evals.c.job_id.in_(chunk)))
                connection.execute(delete(checkpoints).where(checkpoints.c.job_id.in_(chunk)))
                connection.execute(
                    update(jobs)
                    .where(jobs.c.id.in_(chunk))
                    .values(
                        status="pending",
                        attempts=0,
                        worker=None,
                        lease_expires_at=None,
                        heartbeat_at=None,
                        started_at=None,
                        finished_at=None,
                        steps_done=0,
                        steps_per_sec=None,
                        error=None,
                    )
                )
        return len(ids)

    def cancel(self, filter: JobFilter) -> int:
        """Matching pending or running jobs to cancelled (a running one's worker loses it at its next
        heartbeat). Jobs in other statuses are left alone, whatever the filter says."""
        now = self._now()
        with self._write() as connection:
            terms = conditions(connection, filter)
            statement = (
                update(jobs)
                .where(jobs.c.status.in_(CANCELLABLE), *terms)
                .values(status="cancelled", finished_at=now, lease_expires_at=None, error="cancelled")
            )
            return connection.execute(statement).rowcount

    def lock(self, name: str, wait: bool = True, stop=None) -> AbstractContextManager[bool]:
        """A lock every process using this database sees, for work that must happen once (see db.locks):
        `with store.lock("dataset:dmc-cheetah-run") as held:`; held is False only when wait=False and another
        process holds it, or `stop` (a threading.Event) was set while waiting."""
        return locks.named_lock(self.engine, name, wait=wait, stop=stop)

    def prune(self, filter: JobFilter, reason: str = "pruned") -> int:
        """Matching pending or running jobs to pruned, from outside their workers (a tuner stopping a trial
        early): their eval rows and checkpoints stay. A running one's worker loses the job at its next
        heartbeat and stops at the end of its chunk without touching it. Other statuses are left alone."""
        with self._write() as connection:
            statement = (
                update(jobs)
                .where(jobs.c.status.in_(CANCELLABLE), *conditions(connection, filter))
                .values(status="pruned", finished_at=self._now(), lease_expires_at=None, error=reason)
            )
            return connection.execute(statement).rowcount
