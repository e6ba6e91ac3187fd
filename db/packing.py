"""Picking a pack: the jobs one worker leases together to train as one program (`Store.claim_pack`).

The lead is the oldest pending job, as a single claim would take it. Its companions are pending jobs of the
same algorithm and length whose key (a function of the configuration the caller gives: the application
knows which jobs share a compiled program; this layer does not) equals the lead's, oldest first, looked for
among the next WINDOW such jobs, so a claim reads a bounded number of rows however long the queue. Rows
are read `FOR UPDATE SKIP LOCKED` on PostgreSQL (SQLite's BEGIN IMMEDIATE already holds the write lock), so
two workers picking at once never share a job: one skips what the other holds.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence

from sqlalchemy import Connection, select

from db.schema import jobs

WINDOW = 256  # pending jobs of the lead's kind looked at for companions


def pick(connection: Connection, terms: Sequence, size: int, key: Callable[[dict], Hashable | None],
         window: int = WINDOW) -> list[int]:
    """The ids of a pack of at most `size` pending jobs matching `terms`, the lead first; [] if none."""
    pending = (jobs.c.status == "pending", *terms)
    lead = connection.execute(
        select(jobs.c.id, jobs.c.algo, jobs.c.total_steps, jobs.c.config)
        .where(*pending).order_by(jobs.c.id).limit(1).with_for_update(skip_locked=True)
    ).first()
    if lead is None:
        return []
    ids = [lead.id]
    wanted = key(lead.config) if size > 1 else None
    if wanted is None:
        return ids
    candidates = connection.execute(
        select(jobs.c.id, jobs.c.config)
        .where(*pending, jobs.c.algo == lead.algo, jobs.c.total_steps == lead.total_steps, jobs.c.id != lead.id)
        .order_by(jobs.c.id).limit(window).with_for_update(skip_locked=True)
    ).all()
    for row in candidates:
        if len(ids) == size:
            break
        if key(row.config) == wanted:
            ids.append(row.id)
    return ids
