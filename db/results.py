"""The store's results (evaluations, checkpoint records) and its reads of the queue (queries in db/progress.py):
a part of `db.store.Store` (a mixin using its connections)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from sqlalchemy import delete, select

from db import planning, progress
from db.filters import JobFilter, check_values
from db.records import Checkpoint, Eval, Job, RunningJob, SweepProgress
from db.schema import checkpoints, evals


class Results:
    """Store's evaluation and checkpoint rows and its reads (self._write, self._read, self._insert are the
    Store's)."""

    # ---- results --------------------------------------------------------------------------------------

    def write_eval(
        self,
        job_id: int,
        step: int,
        wall_time: float,
        returns: Sequence[float],
        normalized_mean: float | None,
    ) -> bool:
        """Store one evaluation: every episode's return, their mean and (population) std. Idempotent on
        (job_id, step): True when written, False when that step was already there (nothing changes)."""
        row = planning.eval_row(job_id, step, wall_time, returns, normalized_mean)
        statement = (
            self._insert(evals)
            .values(**row)
            .on_conflict_do_nothing(index_elements=[evals.c.job_id, evals.c.step])
        )
        statement = statement.execution_options(preserve_rowcount=True)  # psycopg: rowcount of an INSERT
        with self._write() as connection:
            return connection.execute(statement).rowcount == 1

    def evals(self, job_id: int) -> list[Eval]:
        with self._read() as connection:
            rows = connection.execute(select(evals).where(evals.c.job_id == job_id).order_by(evals.c.step))
            return [Eval(**row._mapping) for row in rows]

    def add_checkpoint(self, job_id: int, step: int, path: str) -> None:
        """Record a checkpoint's path; the same (job_id, step) again replaces the path."""
        statement = self._insert(checkpoints).values(job_id=job_id, step=int(step), path=str(path))
        statement = statement.on_conflict_do_update(
            index_elements=[checkpoints.c.job_id, checkpoints.c.step], set_={"path": str(path)}
        )
        with self._write() as connection:
            connection.execute(statement)

    def remove_checkpoints(self, job_id: int, steps: Iterable[int]) -> int:
        """Forget the checkpoints of `steps` (their folders were pruned or set aside); returns how many."""
        steps = [int(step) for step in steps]
        if not steps:
            return 0
        with self._write() as connection:
            return connection.execute(
                delete(checkpoints).where(checkpoints.c.job_id == job_id, checkpoints.c.step.in_(steps))
            ).rowcount

    def checkpoints(self, job_id: int) -> list[Checkpoint]:
        """The job's checkpoints, oldest step first."""
        with self._read() as connection:
            rows = connection.execute(
                select(checkpoints.c.step, checkpoints.c.path)
                .where(checkpoints.c.job_id == job_id)
                .order_by(checkpoints.c.step)
            )
            return [Checkpoint(step, path) for step, path in rows]

    # ---- reading (queries in db/progress.py) -----------------------------------------------------------

    def counts(self, sweep: str | None = None) -> dict[str, int]:
        """Jobs per status (every status present, zeros included), over one sweep or all jobs."""
        with self._read() as connection:
            return progress.counts(connection, JobFilter(sweep=sweep))

    def pending_count(self, filter: JobFilter | None = None) -> int:
        """How many matching jobs are pending and held by a planned sweep: the ones a worker may claim."""
        with self._read() as connection:
            return progress.counts(connection, filter, held=True)["pending"]

    def check_filter(self, filter: JobFilter) -> None:
        """FilterError for a value no job in the database has (see db.filters.check_values)."""
        with self._read() as connection:
            check_values(connection, filter)

    def running_count(self, filter: JobFilter | None = None) -> int:
        """How many matching jobs are running (leased to some worker, its lease maybe expired)."""
        with self._read() as connection:
            return progress.counts(connection, filter)["running"]

    def jobs(self, filter: JobFilter | None = None) -> list[Job]:
        """Matching jobs, by id."""
        with self._read() as connection:
            return progress.jobs_matching(connection, filter)

    def job(self, job_id: int) -> Job | None:
        found = self.jobs(JobFilter(job_ids=[job_id]))
        return found[0] if found else None

    def count_worker_jobs(self, worker: str) -> int:
        """Jobs whose latest attempt `worker` ran to an end: done, failed, diverged or pruned."""
        with self._read() as connection:
            return progress.count_worker_jobs(connection, worker)

    def running_jobs(self, workers: Sequence[str], sweep: str | None = None) -> list[RunningJob]:
        """What each of `workers` is running now, with its latest evaluation's mean return."""
        with self._read() as connection:
            return progress.running_jobs(connection, workers, sweep)

    def sweep_progress(self, sweep: str | None = None) -> list[SweepProgress]:
        """Per sweep (or just `sweep`): jobs per status, summed steps/s of its running jobs, steps left."""
        with self._read() as connection:
            return progress.sweep_progress(connection, sweep)
