"""The tables, as SQLAlchemy Core metadata. Users query them directly (SQL, pandas), so names are the API.

The migrations under db/migrations/versions create exactly this schema; tests/db/test_schema.py compares the
two on both engines. Change one, change the other (new revision, never an edited old one).

Timestamps are UTC. On PostgreSQL they are `timestamptz`; on SQLite, ISO text without an offset, read back
as timezone-aware UTC datetimes.
"""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import (
    JSON,
    CheckConstraint,
    Column,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Table,
    Text,
    TypeDecorator,
)
from sqlalchemy.dialects.postgresql import JSONB

# pending -> running -> done | failed | diverged | pruned; cancelled from pending or running.
STATUSES = ("pending", "running", "done", "failed", "diverged", "pruned", "cancelled")
FINISHED = ("done", "failed", "diverged", "pruned", "cancelled")

metadata = MetaData(
    naming_convention={
        "ix": "ix_%(table_name)s_%(column_0_N_name)s",
        "uq": "uq_%(table_name)s_%(column_0_N_name)s",
        "ck": "ck_%(table_name)s_%(constraint_name)s",
        "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
        "pk": "pk_%(table_name)s",
    }
)

# JSON text on SQLite, binary jsonb on PostgreSQL (indexable, `config->>'policy_lr'` works on both).
JSONType = JSON().with_variant(JSONB(), "postgresql")


class UTCDateTime(TypeDecorator):
    """Aware UTC datetimes in and out. SQLite keeps naive ISO text, so offsets are stripped on the way in."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError(f"naive datetime {value!r}: pass an aware UTC datetime")
        value = value.astimezone(UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


sweeps = Table(
    "sweeps",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("name", String(200), nullable=False, unique=True),
    Column("spec", Text, nullable=False),  # the sweep file's text as last planned
    Column("created_at", UTCDateTime, nullable=False),
    # what reports need, as the planner resolved them (NULL: not given, e.g. a benchmark has no baseline)
    Column("baseline", String(200)),  # the baseline variant's label
    Column("running_window", Integer),  # train.running_window: L of the running metric
    Column("eval_every", Integer),  # train.eval_every
)

jobs = Table(
    "jobs",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("config_hash", String(64), nullable=False, unique=True),
    Column("algo", String(64), nullable=False),
    Column("dataset", String(200), nullable=False),
    Column("seed", Integer, nullable=False),
    Column("config", JSONType, nullable=False),
    Column("status", String(16), nullable=False),
    Column("attempts", Integer, nullable=False),  # claims so far; a released claim is not counted
    Column("max_attempts", Integer, nullable=False),
    Column("worker", String(200)),
    Column("lease_expires_at", UTCDateTime),
    Column("heartbeat_at", UTCDateTime),
    Column("created_at", UTCDateTime, nullable=False),
    Column("started_at", UTCDateTime),  # start of the latest attempt
    Column("finished_at", UTCDateTime),
    Column("steps_done", Integer, nullable=False),
    Column("total_steps", Integer, nullable=False),
    Column("steps_per_sec", Float),
    Column("error", Text),  # the latest failure's text
    Column("code_version", String(64)),  # the ablate version of the latest attempt
    Column("activity", Text),  # while running: what the worker does before training (e.g. making its dataset)
    Column("device", String(200)),  # where the latest attempt trains, e.g. 'cuda:0 NVIDIA H100' or 'cpu'
    Column("pack_size", Integer),  # jobs its worker claimed with it to train as one program (1: alone)
    CheckConstraint("status IN ('" + "', '".join(STATUSES) + "')", name="status"),
    CheckConstraint("attempts >= 0 AND max_attempts >= 1", name="attempts"),
    Index(None, "status", "id"),  # claim: the oldest pending job
    Index(None, "status", "lease_expires_at"),  # reaper: expired leases
    Index(None, "algo", "dataset"),
)

sweep_jobs = Table(
    "sweep_jobs",
    metadata,
    Column("sweep_id", ForeignKey("sweeps.id", ondelete="CASCADE"), primary_key=True),
    Column("job_id", ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
    Column("variant", String(200), primary_key=True),  # the label this sweep gives the job
    Index(None, "job_id"),
)

evals = Table(
    "evals",
    metadata,
    Column("job_id", ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
    Column("step", Integer, primary_key=True),  # (job_id, step) is unique: repeated writes are ignored
    Column("wall_time", Float, nullable=False),
    Column("return_mean", Float, nullable=False),
    Column("return_std", Float, nullable=False),
    Column("normalized_mean", Float),
    Column("returns", JSONType, nullable=False),  # every episode's return
)

checkpoints = Table(
    "checkpoints",
    metadata,
    Column("job_id", ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
    Column("step", Integer, primary_key=True),
    Column("path", Text, nullable=False),
)

TABLES = ("sweeps", "jobs", "sweep_jobs", "evals", "checkpoints")
